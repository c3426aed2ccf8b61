"""Speed of a full-length run beside a bare SimPy loop of the same step count (same process).

    python benchmarks/run_speed.py                       # env-2.2, MB-1, 50,000 steps
    python benchmarks/run_speed.py --env env-2.3 --controllers mb1 mb2 mb3 --patterns
    python benchmarks/run_speed.py --steps 5000          # a quick look

Early termination is off, so every run simulates all steps. Prints the wall time of each run,
the baseline, their ratio and the peak resident memory. Asserts nothing.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import simpy

import desim
from desim.core.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def bare_simpy(processes: int, steps: int) -> float:
    """Seconds for `processes` SimPy processes each yielding `steps` unit timeouts."""
    env = simpy.Environment()

    def proc(env):
        for _ in range(steps):
            yield env.timeout(1)

    for _ in range(processes):
        env.process(proc(env))
    t0 = time.perf_counter()
    env.run()
    return time.perf_counter() - t0


def timed_run(scenario, controller: str, steps: int, patterns: bool) -> tuple[float, Simulation]:
    observers = []
    if patterns:
        from desim.sensing.patterns import PatternBuilder

        builder = PatternBuilder(scenario.swarm.size)
        observers.append(lambda sim, obs: builder.update(obs))
    sim = Simulation(scenario, controller, 0, steps=steps, early_stop=False, observers=observers)
    t0 = time.perf_counter()
    sim.run()
    return time.perf_counter() - t0, sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="env-2.2")
    ap.add_argument("--controllers", nargs="+", default=["mb1"])
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--patterns", action="store_true",
                    help="also compute the 49-component observation of every agent every step")
    args = ap.parse_args()
    sc = desim.load_scenario(ROOT / "scenarios" / "designed" / f"{args.env}.yaml")
    base = bare_simpy(sc.swarm.size, args.steps)
    print(f"bare SimPy loop: {sc.swarm.size} processes x {args.steps} timeouts: {base:.3f} s")
    for c in args.controllers:
        wall, sim = timed_run(sc, c, args.steps, args.patterns)
        per = wall / args.steps * 1e6
        print(f"{args.env} {c} {args.steps} steps{' + patterns' if args.patterns else ''}: "
              f"{wall:.2f} s ({per:.0f} us/step), ratio to bare SimPy {wall / base:.1f}, "
              f"delivered {sim.traffic.delivered_data}/{sim.total_packets}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak_mb:.0f} MB")


if __name__ == "__main__":
    main()
