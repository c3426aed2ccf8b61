# Experiment two at three run seeds: the 50 generated environments of generator seed 0
# (scenarios/generated/gen-000..049.yaml) x the three fixed behaviours, Rand(MB) and R-HGN x
# run seeds 0, 1 and 2 (750 runs; seed 0's are paper-exp2.yaml's runs). The paper runs each
# generated environment once; at three seeds the report's "at least 95 %" tables pool 150
# instances (environment, seed), so the share is measured three times over instead of once
# (docs/reproduction.md, "Experiment two at three run seeds").
#   python -m desim sweep scenarios/studies/paper-exp2-seeds.yaml --idle-stop --out results/paper-exp2-seeds
#   python -m analysis report results/paper-exp2-seeds --out reports/paper-exp2-seeds --paper
study: paper-exp2-seeds
description: 'experiment two at three run seeds: generated environments gen-000..049 x mb1, mb2, mb3, rand, rhgn, run seeds 0-2'
scenarios:
  - ../generated/gen-000.yaml
  - ../generated/gen-001.yaml
  - ../generated/gen-002.yaml
  - ../generated/gen-003.yaml
  - ../generated/gen-004.yaml
  - ../generated/gen-005.yaml
  - ../generated/gen-006.yaml
  - ../generated/gen-007.yaml
  - ../generated/gen-008.yaml
  - ../generated/gen-009.yaml
  - ../generated/gen-010.yaml
  - ../generated/gen-011.yaml
  - ../generated/gen-012.yaml
  - ../generated/gen-013.yaml
  - ../generated/gen-014.yaml
  - ../generated/gen-015.yaml
  - ../generated/gen-016.yaml
  - ../generated/gen-017.yaml
  - ../generated/gen-018.yaml
  - ../generated/gen-019.yaml
  - ../generated/gen-020.yaml
  - ../generated/gen-021.yaml
  - ../generated/gen-022.yaml
  - ../generated/gen-023.yaml
  - ../generated/gen-024.yaml
  - ../generated/gen-025.yaml
  - ../generated/gen-026.yaml
  - ../generated/gen-027.yaml
  - ../generated/gen-028.yaml
  - ../generated/gen-029.yaml
  - ../generated/gen-030.yaml
  - ../generated/gen-031.yaml
  - ../generated/gen-032.yaml
  - ../generated/gen-033.yaml
  - ../generated/gen-034.yaml
  - ../generated/gen-035.yaml
  - ../generated/gen-036.yaml
  - ../generated/gen-037.yaml
  - ../generated/gen-038.yaml
  - ../generated/gen-039.yaml
  - ../generated/gen-040.yaml
  - ../generated/gen-041.yaml
  - ../generated/gen-042.yaml
  - ../generated/gen-043.yaml
  - ../generated/gen-044.yaml
  - ../generated/gen-045.yaml
  - ../generated/gen-046.yaml
  - ../generated/gen-047.yaml
  - ../generated/gen-048.yaml
  - ../generated/gen-049.yaml
controllers: [mb1, mb2, mb3, rand, rhgn]
seeds: 3
