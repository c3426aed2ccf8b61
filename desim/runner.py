"""Running one scenario with one controller and seed: `desim.run`."""

from __future__ import annotations

import os
import time
from typing import Any, Callable

from .fitness import fitness
from .results import RunResult
from .simulation import Simulation

__all__ = ["run", "version"]


def version() -> str:
    from importlib.metadata import PackageNotFoundError, version as _v

    try:
        return _v("desim")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


def run(
    scenario: Any,
    controller: str | None = None,
    seed: int = 0,
    *,
    steps: int | None = None,
    early_stop: bool = True,
    debug: bool = False,
    trace_every: int = 1,
    record_patterns: bool = False,
    grid: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
    scenario_dir: str | None = None,
) -> RunResult:
    """Run ``scenario`` (a `Scenario` or a path to a YAML file) and return its `RunResult`.

    ``controller`` defaults to the scenario's ``controller`` key. Same scenario, controller and
    seed give identical results. ``record_patterns`` stores every agent's 49-component pattern
    every step in ``result.patterns``. ``scenario_dir`` resolves a relative ``rhgn.model``
    (default: the scenario file's directory when ``scenario`` is a path).
    """
    from .scenario import load_scenario, scenario_hash, scenario_to_dict

    if isinstance(scenario, (str, os.PathLike)):
        scenario_dir = os.path.dirname(os.path.abspath(scenario))
        scenario = load_scenario(scenario)
    controller = controller or scenario.controller
    observers = []
    recorder = None
    if record_patterns:
        from .patterns import PatternRecorder

        recorder = PatternRecorder(scenario.label)
        observers.append(recorder)
    t0 = time.perf_counter()
    sim = Simulation(scenario, controller, seed, steps=steps, early_stop=early_stop, debug=debug,
                     trace_every=trace_every, observers=observers, scenario_dir=scenario_dir,
                     progress=progress)
    sim.run()
    wall = time.perf_counter() - t0
    tr = sim.traffic
    completed = sim.completed_step is not None
    t_s = sim.completed_step if completed else sim.T
    summary = {
        "scenario": scenario.name,
        "label": scenario.label,
        "scenario_hash": scenario_hash(scenario),
        "controller": controller,
        "seed": int(seed),
        "p": sim.total_packets,
        "p_s": int(tr.delivered_data),
        "acks_delivered": int(tr.delivered_acks),
        "T": sim.T,
        "T_s": int(t_s),
        "fitness": fitness(int(tr.delivered_data), sim.total_packets, int(t_s), sim.T),
        "completed": bool(completed),
        "n_agents": sim.A,
        "stages": len(scenario.stages),
        "labels": list(sim.controller.labels),
        "grid": dict(grid or {}),
        "wall_seconds": round(wall, 3),
        "sim_seconds": round(t_s * sim.dt, 3),
        # DESIGN §4.6 liveness: packets flagged as not moving for 2,000 steps with a route
        "stalled_packets": len(sim.stalls),
        # ... and those their holders kept sending without success (contention, marginal links)
        "starved_packets": len(sim.starved),
        # ... and those whose every next hop on a route was full (back-pressure)
        "blocked_packets": len(sim.blocked),
        "version": version(),
    }
    traces = {"agents": sim.trace.frame(list(sim.controller.labels)), "steps": sim.links.frame()}
    return RunResult(summary, traces, scenario_to_dict(scenario), recorder)
