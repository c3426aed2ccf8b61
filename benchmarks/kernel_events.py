"""SimPy events per step of the kernel, by environment and controller, and what they cost.

    python benchmarks/kernel_events.py                 # 5,000 steps per cell
    python benchmarks/kernel_events.py --steps 20000

Each activity of a step is a SimPy process of its own (docs/performance.md, "Event schedule"):
the agents' tick, the medium (one event per *occupied* CSMA mini-slot, then reception), the
movement tick, node mobility (only while waypoints remain), the controller's activities and
recording. This counts the events every run schedules, times one event in a bare SimPy loop
measured in the same process, and prints the share of the run's time the event machinery
costs. Asserts nothing.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import simpy

from desim.core.simulation import Simulation
from desim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
ENVS = ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3", "env-3.1", "env-3.2"]


def event_seconds(n: int = 200_000) -> float:
    """Seconds per event of a bare SimPy process yielding unit timeouts."""
    env = simpy.Environment()

    def proc():
        for _ in range(n):
            yield env.timeout(1)

    env.process(proc())
    t0 = time.perf_counter()
    env.run()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--controllers", nargs="+", default=["mb1", "mb2", "mb3", "rhgn"])
    args = ap.parse_args()
    per_event = event_seconds()
    print(f"bare SimPy: {per_event * 1e6:.2f} µs per event")
    print(f"{'env':8} {'ctl':5} {'events/step':>11} {'µs/step':>8} {'events share':>12}")
    for env_name in ENVS:
        sc = load_scenario(ROOT / "scenarios" / "designed" / f"{env_name}.yaml")
        for ctl in args.controllers:
            sim = Simulation(sc, ctl, 0, steps=args.steps, early_stop=False)
            count = [0]
            schedule = sim.env.schedule

            def counted(*a, _s=schedule, **k):
                count[0] += 1
                return _s(*a, **k)

            sim.env.schedule = counted
            t0 = time.perf_counter()
            sim.run()
            step_s = (time.perf_counter() - t0) / args.steps
            eps = count[0] / args.steps
            print(f"{env_name:8} {ctl:5} {eps:11.2f} {step_s * 1e6:8.0f} "
                  f"{eps * per_event / step_s:11.1%}", flush=True)


if __name__ == "__main__":
    main()
