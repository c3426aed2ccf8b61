"""Running one scenario with one controller and seed: `desim.run`."""

from __future__ import annotations

import functools
import gc
import logging
import os
import time
from typing import Any, Callable

from desim.core.simulation import Simulation
from desim.record.fitness import fitness
from desim.record.results import RunResult

__all__ = ["run", "version"]


#: The packages whose files decide a run's results: the kernel, the behaviours (with the
#: shipped R-HGN model and its behaviour map) and the classifier.
_RESULT_PACKAGES = ("desim", "radio", "behaviours", "rhgn")


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """sha256 (hex) of every .py, .npz and .json file of the packages that decide results, by
    relative path and content. Any edit to the code or the shipped model changes it; docs,
    tests and analysis do not. About 10 ms, once per process; the packages are not imported."""
    import hashlib
    import importlib.util
    from pathlib import Path

    h = hashlib.sha256()
    for name in _RESULT_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(list(spec.submodule_search_locations)[0])
        files = sorted(p for p in root.rglob("*") if p.suffix in (".py", ".npz", ".json")
                       and "__pycache__" not in p.parts and p.is_file())
        for p in files:
            h.update(f"{name}/{p.relative_to(root).as_posix()}\0".encode())
            h.update(p.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def version() -> str:
    """desim's version as recorded in every run: ``<release>+src.<12 hex digits>``, the release
    from the installed metadata and the digest of the sources that decide results
    (`source_digest`). Two runs with one version were made by the same code and model."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _v

    try:
        release = _v("desim")
    except PackageNotFoundError:  # running from a source tree that is not installed
        release = "0"
    return f"{release}+src.{source_digest()[:12]}"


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
    recorders: list | tuple = (),
    trace_hops: bool = False,
    grid_applied: bool = False,
) -> RunResult:
    """Run ``scenario`` (a `Scenario` or a path to a YAML file) and return its `RunResult`.

    ``controller`` defaults to the scenario's ``controller`` key. Same scenario, controller and
    seed give identical results. ``record_patterns`` stores every agent's 49-component pattern
    every step in ``result.patterns``. ``scenario_dir`` resolves a relative ``rhgn.model``
    (default: the scenario file's directory when ``scenario`` is a path). ``grid``: dotted-key
    overrides (``{"radio.model": "free_space"}``), applied to the scenario and recorded in the
    summary; ``grid_applied``: the scenario already has them (a sweep's expanded run), so they
    are only recorded. ``recorders``: objects of desim.record.recorders.Recorder (or names of registered ones)
    whose frames join ``result.traces`` (``<name>.parquet`` when written). ``trace_hops``:
    also record every hand-over (``result.traces["hops"]``, hops.parquet).
    """
    from desim.core.behaviour import check_controller
    from desim.core.seeds import check_seed
    from desim.errors import DesimError
    from desim.scenario.fields import MAX_STEPS
    from desim.scenario.loading import (
        load_scenario,
        parse_scenario,
        scenario_hash,
        scenario_to_dict,
    )

    seed = check_seed(seed)
    source = "<scenario>"
    if isinstance(scenario, (str, os.PathLike)):
        source = os.fspath(scenario)
        scenario_dir = os.path.dirname(os.path.abspath(scenario))
        scenario = load_scenario(scenario)
    if grid and not grid_applied:
        from desim.scenario.study import apply_overrides

        data = apply_overrides(scenario_to_dict(scenario), dict(grid), source)
        scenario = parse_scenario(data, source=source)
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
            raise DesimError(f"steps: {steps!r} must be an integer 1..{MAX_STEPS:,}")
        if steps != scenario.steps:
            # The override becomes part of the scenario: its hash (so the run id) and the stored
            # scenario.yaml then say what was run, and a shortened run never replaces a full one.
            scenario = parse_scenario({**scenario_to_dict(scenario), "steps": steps}, source=source)
        steps = None
    controller = controller or scenario.controller
    problem = check_controller(controller)
    if problem is not None:
        raise DesimError(f"controller: {problem}")
    observers = []
    recorder = None
    if any(isinstance(r, str) for r in recorders):
        from desim.record.recorders import make_recorders

        recorders = [*(r for r in recorders if not isinstance(r, str)),
                     *make_recorders([r for r in recorders if isinstance(r, str)])]
    for r in recorders:
        if getattr(r, "name", None) in ("agents", "steps", "packets", "hops", "edges", "nodes", "summary", "scenario",
                                         "patterns"):
            raise DesimError(f"recorders: {r.name!r} is the name of a file desim writes itself")
        observers.append(r.on_step)
    if record_patterns:
        from desim.sensing.patterns import PatternRecorder

        recorder = PatternRecorder(scenario.label)
        observers.append(recorder)
    t0 = time.perf_counter()
    sim = Simulation(scenario, controller, seed, steps=steps, early_stop=early_stop, debug=debug,
                     trace_every=trace_every, observers=observers, scenario_dir=scenario_dir,
                     progress=progress)
    if trace_hops:
        sim.traffic.hop_log = []
    sim.run()
    wall = time.perf_counter() - t0
    logging.getLogger("desim.core.runner").info("%s %s seed %d: %d steps in %.2f s", scenario.name,
                                           controller, seed, sim.end_step or sim.T, wall)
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
        "early_stop": bool(early_stop),
        # the steps simulated (T_s, T, or where the scenario's idle_stop ended an idle run)
        "end_step": int(sim.end_step if sim.end_step is not None else sim.T),
        "idle_stopped": bool(sim.stopped_idle),
    }
    traces = {"agents": sim.trace.frame(list(sim.controller.labels)), "steps": sim.links.frame(),
              "packets": sim.traffic.packet_frame(sim.node_ids),
              "edges": sim.links.edge_frame(), "nodes": _node_frame(sim)}
    if trace_hops:
        traces["hops"] = sim.traffic.hop_frame()
    for r in recorders:
        frame = r.frame()
        if frame is not None:
            traces[r.name] = frame
    # The simulation holds reference cycles (SimPy's processes and their events), so it would
    # outlive this call until the collector next ran. Freed now, its memory is reused by what
    # the caller does next (writing the results) instead of adding to the run's peak.
    del sim
    gc.collect()
    return RunResult(summary, traces, scenario_to_dict(scenario), recorder)


def _node_frame(sim: Simulation):
    """nodes.parquet: each network node's position at step 0 and at every step it moved."""
    import pandas as pd

    df = pd.DataFrame(sim.node_track, columns=["step", "node", "x", "y"])
    df["node"] = pd.Categorical([sim.node_ids[i] for i in df["node"]], categories=sim.node_ids)
    return df.astype({"step": "int32", "x": "float32", "y": "float32"})
