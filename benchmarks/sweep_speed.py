"""Sweep throughput: 1 vs 2 local worker processes, and a local Dask cluster vs the process pool.

Prints figures; asserts nothing. Usage: python benchmarks/sweep_speed.py [--runs N] [--steps T]

Each sweep runs the same N short runs of Env 1.1 (8 agents, T steps, mb1/mb3, paired seeds) into a
fresh experiment directory, so nothing is skipped. Times are wall-clock for the whole
``run_specs`` call: worker start-up (each spawned worker imports desim once) included. The Dask
cluster (2 worker processes, 1 thread each) is started before its timer, as a user's cluster is
already running; it is measured with Dask's default configuration and with its statistical
profiler off, as docs/experiments.md recommends for sweeps. Targets: 2 workers ≥ 1.8× faster than 1
on a 2-core machine; Dask within 10% of the 2-worker pool. Other load on the machine slows every
run ("mean run" grows) and distorts the ratios; "busy" shows the sweep's own overhead regardless.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from desim.experiments.pool import default_workers
from desim.experiments.sweep import run_specs
from desim.scenario.loading import load_scenario, parse_scenario, scenario_to_dict
from desim.scenario.study import RunSpec

ENV = Path(__file__).resolve().parents[1] / "scenarios" / "designed" / "env-1.1.yaml"


def specs(runs: int, steps: int) -> list[RunSpec]:
    """``runs`` runs of Env 1.1 cut to ``steps`` steps: two controllers × runs/2 seeds."""
    data = scenario_to_dict(load_scenario(ENV))
    data["steps"] = steps
    sc = parse_scenario(data, source=str(ENV))
    return [RunSpec(sc, str(ENV), c, s) for s in range(runs // 2) for c in ("mb1", "mb3")]


def timed(label: str, todo: list[RunSpec], slots: int, **kwargs: object) -> tuple[float, float]:
    """Run ``todo`` once; print elapsed time, throughput and how busy the workers were; return
    (elapsed seconds, busy fraction).

    busy = Σ run wall time / (elapsed × slots): the share of worker time spent inside runs, so
    start-up, scheduling and idle tails show up in it while a slower machine (other load) does not.
    """
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    with tempfile.TemporaryDirectory(prefix="desim-sweep-bench-") as out:
        t0 = time.perf_counter()
        report = run_specs(todo, out, **kwargs)
        seconds = time.perf_counter() - t0
    if not report.ok:
        raise SystemExit(f"{label}: runs failed: {dict(report.failed)}")
    in_runs = float(report.summary["wall_seconds"].sum())
    print(f"{label:<26} {seconds:7.2f} s  {len(todo) / seconds:5.2f} runs/s  mean run "
          f"{in_runs / len(todo):.2f} s  busy {100 * in_runs / (seconds * slots):5.1f}%  "
          f"(load before {load:.1f})")
    return seconds, in_runs / (seconds * slots)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    todo = specs(args.runs, args.steps)
    print(f"{len(todo)} runs of Env 1.1, {args.steps} steps each; {default_workers()} usable cores")

    one, busy_one = timed("process pool, 1 worker", todo, 1, workers=1)
    two, busy_two = timed("process pool, 2 workers", todo, 2, workers=2)
    print(f"speed-up 2 workers vs 1: {one / two:.2f}x measured (target >= 1.8x); "
          f"{2 * busy_two / busy_one:.2f}x from the sweep's own overhead (2 x busy ratio, what free "
          f"cores would give)")

    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        print("dask: not installed (pip install 'desim[dask]'); skipped")
        return
    for label, profile in (("dask, 2 workers", True), ("dask, 2 workers, no profiler", False)):
        # Dask's statistical profiler samples every worker thread's stack every 10 ms; with the
        # simulation's deep generator stacks that costs measurable time (docs/experiments.md).
        with dask.config.set({"distributed.worker.profile.enabled": profile}):
            t0 = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                started = time.perf_counter() - t0
                seconds, busy = timed(label, todo, 2, client=client)
        print(f"  cluster start-up {started:.2f} s (not timed); overhead vs 2-worker pool: "
              f"{100 * (seconds / two - 1):+.1f}% measured (target <= 10%), "
              f"{100 * (busy_two / busy - 1):+.1f}% from the sweep's own overhead (busy ratio)")


if __name__ == "__main__":  # spawned workers import this file as __mp_main__: no work at import
    main()
