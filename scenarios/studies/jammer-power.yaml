# What if the jammer were weaker or stronger? Env 2.3 (all-to-all traffic, jammer on at the
# triangle's centre) at four jammer powers, for the non-jamming chain (MB-1), the jamming-aware
# behaviour (MB-3) and R-HGN. Paired seeds: run i of every controller starts alike.
#   python -m desim sweep scenarios/studies/jammer-power.yaml --out results/jammer-power
#   python -m analysis report results/jammer-power --out reports/jammer-power
study: jammer-power
description: Env 2.3 at jammer powers -5 to 7 dBm (the designed value is -1 dBm)
scenario: ../designed/env-2.3.yaml
controllers: [mb1, mb3, rhgn]
seeds: 20
grid:
  "jammers[0].power_dbm":
    - -5
    - -1
    - 3
    - 7
