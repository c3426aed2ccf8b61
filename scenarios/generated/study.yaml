# Experiment two over the 50 generated environments of seed 0.
study: generated
description: 'experiment two: every controller once in each generated environment'
scenarios: [gen-000.yaml, gen-001.yaml, gen-002.yaml, gen-003.yaml, gen-004.yaml, gen-005.yaml, gen-006.yaml, gen-007.yaml,
  gen-008.yaml, gen-009.yaml, gen-010.yaml, gen-011.yaml, gen-012.yaml, gen-013.yaml, gen-014.yaml, gen-015.yaml, gen-016.yaml,
  gen-017.yaml, gen-018.yaml, gen-019.yaml, gen-020.yaml, gen-021.yaml, gen-022.yaml, gen-023.yaml, gen-024.yaml, gen-025.yaml,
  gen-026.yaml, gen-027.yaml, gen-028.yaml, gen-029.yaml, gen-030.yaml, gen-031.yaml, gen-032.yaml, gen-033.yaml, gen-034.yaml,
  gen-035.yaml, gen-036.yaml, gen-037.yaml, gen-038.yaml, gen-039.yaml, gen-040.yaml, gen-041.yaml, gen-042.yaml, gen-043.yaml,
  gen-044.yaml, gen-045.yaml, gen-046.yaml, gen-047.yaml, gen-048.yaml, gen-049.yaml]
controllers: [mb1, mb2, mb3, rand, rhgn]
seeds: 1
