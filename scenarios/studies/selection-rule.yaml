# Does weighing what each behaviour costs where the collection might be wrong help R-HGN in
# unseen environments? R-HGN's selection by its most probable environment (the paper's rule,
# the shipped map's) against the behaviour of the best expected fitness under its collection
# (rhgn.select: expected, docs/rhgn.md), in experiment two's 50 generated environments, run
# seed 0 as there. docs/reproduction.md §13 has the figures (and the tuning sets that decided
# the default).
#   python -m desim sweep scenarios/studies/selection-rule.yaml --idle-stop --out results/selection-rule
#   python -m analysis report results/selection-rule --out reports/selection-rule
study: selection-rule
description: R-HGN selection by the most probable environment versus by expected fitness, generated environments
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
controllers: [rhgn]
seeds: 1
grid:
  rhgn.select: [label, expected]
