# Experiment one of the paper: the eight designed environments (six trained, 3.1 and 3.2 unseen)
# x the three fixed behaviours, Rand(MB) and R-HGN x 50 seeds (2,000 runs). `seeds: 50` expands to
# run seeds 0..49: every seed is below 100, the seeds from 100 upwards are kept for independent
# checks. Paired seeds: run i of every controller starts from the same placement and traffic.
#   python -m desim sweep scenarios/studies/paper-exp1.yaml --out results/paper-exp1
#   python -m analysis report results/paper-exp1 --out reports/paper-exp1 --paper
study: paper-exp1
description: 'experiment one: designed environments 1.1-3.2 x mb1, mb2, mb3, rand, rhgn x seeds 0-49'
scenarios:
  - ../designed/env-1.1.yaml
  - ../designed/env-1.2.yaml
  - ../designed/env-1.3.yaml
  - ../designed/env-2.1.yaml
  - ../designed/env-2.2.yaml
  - ../designed/env-2.3.yaml
  - ../designed/env-3.1.yaml
  - ../designed/env-3.2.yaml
controllers: [mb1, mb2, mb3, rand, rhgn]
seeds: 50
