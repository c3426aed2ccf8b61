"""One run of a sweep as a task: its options, what it returns, and how a worker executes it
(the run written atomically into the runs directory, or its error recorded there)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import traceback
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from desim.errors import DesimError
from desim.experiments.directory import (
    read_json,
)

RunId = str
Status = Literal["done", "failed", "skipped", "lost"]

__all__ = ["RunId", "Status", 'RunOptions', 'RunOutcome', 'Task', 'execute_task', 'one_line']


@dataclass(frozen=True)
class RunOptions:
    """How each run of a sweep is recorded; none of these changes a run's summary.

    Anything that changes results (``steps``, radio parameters...) belongs in the scenario, where
    it is part of the content hash and so of the run id: a resumed sweep can then never mix runs
    made under different settings.

    debug: check packet conservation every step (slower).
    trace_every: record agent traces every N steps (selections always).
    record_patterns: store every agent's 49-component pattern every step (patterns.npz).
    record: names of registered recorders (entry-point group desim.recorders) whose frames each
        run writes as ``<name>.parquet``.
    """

    debug: bool = False
    trace_every: int = 1
    record_patterns: bool = False
    record: tuple[str, ...] = ()   # registered recorders (desim.recorders), by name
    trace_hops: bool = False       # hops.parquet: every hand-over

    def __post_init__(self) -> None:
        if isinstance(self.trace_every, bool) or not isinstance(self.trace_every, int) or self.trace_every < 1:
            raise DesimError(f"trace_every: {self.trace_every!r} must be an integer >= 1")


@dataclass(frozen=True)
class RunOutcome:
    """What became of one run: ``done`` (ran now), ``failed`` (raised; error.json written),
    ``skipped`` (complete before this sweep) or ``lost`` (its worker died; nothing recorded, a
    later sweep runs it). ``summary`` is the run's summary dict when known."""

    run_id: RunId
    status: Status
    summary: Mapping[str, Any] | None = None
    error: str | None = None


@dataclass(frozen=True)
class Task:
    """Everything a worker needs, as plain picklable data (no Scenario objects cross)."""

    run_id: RunId
    runs_dir: str  # absolute: Dask workers on other hosts resolve it on a shared filesystem
    scenario: dict[str, Any]
    scenario_hash: str
    controller: str
    seed: int
    grid: dict[str, Any]
    options: RunOptions
    scenario_dir: str | None = None  # resolves a relative rhgn.model as `desim run FILE` does
    replace: bool = False  # run again although a summary.json exists (stale runs, --stale rerun)


def one_line(exc: BaseException) -> str:
    text = str(exc) if isinstance(exc, DesimError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def execute_task(task: Task) -> RunOutcome:
    """Run one task in a worker and write its run directory (or its error.json) atomically.

    Returns the summary dict, never the traces: they go straight to disk, so the parent's memory
    does not grow with the sweep.
    """
    final = Path(task.runs_dir) / task.run_id
    if not task.replace and (final / "summary.json").is_file():
        # Another sweep (or an orphan of a killed one) finished it meanwhile.
        return RunOutcome(task.run_id, "skipped", read_json(final / "summary.json"))
    try:
        from desim.core.runner import run
        from desim.record.results import write_run
        from desim.scenario.loading import parse_scenario

        scenario = parse_scenario(task.scenario, source=task.run_id)
        result = run(scenario, task.controller, task.seed, grid=task.grid, grid_applied=True,
                     debug=task.options.debug,
                     trace_every=task.options.trace_every,
                     record_patterns=task.options.record_patterns,
                     scenario_dir=task.scenario_dir, recorders=list(task.options.record),
                     trace_hops=task.options.trace_hops)
        write_run(result, task.runs_dir, name=task.run_id)
    except Exception as exc:  # noqa: BLE001 - any failure of one run is recorded, the sweep goes on
        message = one_line(exc)
        _write_error(task, message, traceback.format_exc())
        return RunOutcome(task.run_id, "failed", error=message)
    return RunOutcome(task.run_id, "done", result.summary)


def _write_error(task: Task, message: str, trace: str) -> None:
    """Write ``<run_id>/error.json`` (the summary keys known before the run, plus the error)
    through a temporary directory renamed into place, like a run directory."""
    from desim.core.runner import version

    sc = task.scenario
    record = {
        "scenario": sc.get("name"), "label": sc.get("label"),
        "scenario_hash": task.scenario_hash, "controller": task.controller, "seed": task.seed,
        "p": sum(int(s.get("packets", 0)) for s in sc.get("stages", [])), "T": sc.get("steps"),
        "n_agents": (sc.get("swarm") or {}).get("size"), "stages": len(sc.get("stages", [])),
        "grid": task.grid, "version": version(), "error": message, "traceback": trace,
    }
    runs = Path(task.runs_dir)
    runs.mkdir(parents=True, exist_ok=True)
    final = runs / task.run_id
    from desim.record.results import public

    tmp = Path(tempfile.mkdtemp(dir=runs, prefix=f".{task.run_id}.tmp-"))
    try:
        public(tmp, directory=True)
        (tmp / "error.json").write_text(json.dumps(record, indent=2, sort_keys=True, default=str) + "\n")
        if (final / "summary.json").is_file() and not task.replace:
            return  # a complete run wins over a failure recorded by a racing duplicate
        if final.exists():  # an earlier failure of the same run: replace it
            old = runs / f".{task.run_id}.old-{uuid.uuid4().hex[:8]}"
            os.replace(final, old)
            shutil.rmtree(old, ignore_errors=True)
        try:
            os.replace(tmp, final)
        except OSError:
            pass  # a racing writer put a directory there first; it is as good as ours
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
