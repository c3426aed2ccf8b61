# Experiment two of the paper: the 50 generated environments of generator seed 0
# (scenarios/generated/gen-000..049.yaml, label `generated`) x the three fixed behaviours,
# Rand(MB) and R-HGN, once each (250 runs). `seeds: 1` is run seed 0 (below 100; the seeds from
# 100 upwards are kept for independent checks). The report pools the 50 instances, as the paper's
# generated-environment tables do.
#   python -m desim sweep scenarios/studies/paper-exp2.yaml --out results/paper-exp2
#   python -m analysis report results/paper-exp2 --out reports/paper-exp2 --paper
study: paper-exp2
description: 'experiment two: generated environments gen-000..049 x mb1, mb2, mb3, rand, rhgn, run seed 0'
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
seeds: 1
