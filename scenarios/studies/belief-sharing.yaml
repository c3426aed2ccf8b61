# What does sharing beliefs cost the channel? R-HGN with its beliefs on the beacon (the default,
# no data slot) against a dedicated belief frame that replaces the sharer's data transmission
# and contends like data (DESIGN §4.12), in the Env 1.x environments, where the chain is the
# bottleneck, and Env 2.3, where the jammer already takes capacity. Paired seeds.
#   python -m desim sweep scenarios/studies/belief-sharing.yaml --out results/belief-sharing
#   python -m analysis report results/belief-sharing --out reports/belief-sharing
study: belief-sharing
description: R-HGN belief sharing on the beacon versus as a dedicated frame
scenarios:
  - ../designed/env-1.1.yaml
  - ../designed/env-1.2.yaml
  - ../designed/env-1.3.yaml
  - ../designed/env-2.3.yaml
controllers: [rhgn]
seeds: 10
grid:
  rhgn.share: [beacon, frame]
