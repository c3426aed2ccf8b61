"""Experiment one with and without ``idle_stop``: time, steps simulated, and whether any result changed.

Prints figures; asserts nothing. Usage: python benchmarks/idle_stop.py [--seeds N] [--workers K]

Runs the first N seeds of ``scenarios/studies/paper-exp1.yaml`` (8 environments × 5 controllers
× N seeds, early stop on, traces written as ``desim sweep`` writes them) twice in this process,
into fresh directories: at full length, then with every scenario given ``idle_stop: {}`` (the
defaults, as ``desim sweep --idle-stop`` does). Prints each sweep's wall time, the steps its runs
simulated and the sum of the runs' own times, the ratios, the extrapolation to the study's 2,000
runs, and every run whose ``p_s``, ``acks_delivered``, ``T_s``, ``fitness`` or ``completed``
differs between the two (docs/performance.md, "Idle runs"). Other load on the machine slows both
sweeps alike only if it is steady: run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from desim.cli.common import idle_stop_specs
from desim.experiments.sweep import run_specs
from desim.experiments.tasks import RunOptions
from desim.scenario.study import load_study

STUDY = Path(__file__).resolve().parents[1] / "scenarios" / "studies" / "paper-exp1.yaml"
COMPARED = ("p_s", "acks_delivered", "T_s", "fitness", "completed")


def sweep(label: str, specs: list, workers: int):
    """Run ``specs`` into a fresh directory; print and return (seconds, summary table)."""
    with tempfile.TemporaryDirectory(prefix="desim-idle-bench-") as out:
        t0 = time.perf_counter()
        report = run_specs(specs, out, workers=workers, options=RunOptions(), desc=label,
                           study="paper-exp1")
        seconds = time.perf_counter() - t0
    if not report.ok:
        raise SystemExit(f"{label}: runs failed: {dict(report.failed)}")
    table = report.summary
    print(f"{label:<12} {seconds:8.1f} s  {int(table['end_step'].sum()):>11,} steps  "
          f"runs' own time {float(table['wall_seconds'].sum()):8.1f} s  "
          f"ended idle {int(table['idle_stopped'].sum())} of {len(table)}", flush=True)
    return seconds, table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1, help="first N seeds of the study (default 1)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    args = ap.parse_args()
    study = load_study(str(STUDY))
    keep = set(study.seeds[: args.seeds])
    specs = [sp for sp in study.expand() if sp.seed in keep]
    full_s, full = sweep("full length", specs, args.workers)
    idle_s, idle = sweep("idle_stop", idle_stop_specs(specs), args.workers)   # as --idle-stop
    key = ["scenario", "controller", "seed"]
    both = full.merge(idle, on=key, suffixes=("_full", "_idle"))
    changed = both[(both[[f"{c}_full" for c in COMPARED]].to_numpy()
                    != both[[f"{c}_idle" for c in COMPARED]].to_numpy()).any(axis=1)]
    scale = study.n_runs / len(specs)
    print(f"ratio idle / full: wall {idle_s / full_s:.3f}, steps "
          f"{idle['end_step'].sum() / full['end_step'].sum():.3f}; 2,000 runs extrapolated: "
          f"{full_s * scale / 3600:.2f} h full, {idle_s * scale / 3600:.2f} h with idle_stop")
    print(f"runs whose result differs: {len(changed)} of {len(both)}")
    for row in changed.itertuples():
        print(f"  {row.scenario} {row.controller} seed {row.seed}: p_s {row.p_s_full} -> "
              f"{row.p_s_idle}, fitness {row.fitness_full} -> {row.fitness_idle}")


if __name__ == "__main__":
    main()
