"""Experiment sweeps: many runs in worker processes or on a Dask cluster, resumable.

`run_specs` keeps a bounded window of runs in flight on a back end; each run writes its own
directory under ``<out>/runs/`` atomically, so calling it again resumes an interrupted sweep;
then the summary table is rebuilt from those directories. The back end is a local pool of
spawned worker processes (here) or a Dask client (desim.experiments.dask_backend, imported only when a
client is given).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from desim.errors import DesimError
from desim.experiments.directory import (
    locked,
    read_json,
    rebuild_summary,
    remove_stale,
    run_damage,
    summary_table,
)
from desim.experiments.pool import (
    Backend,
    NotStarted,
    PoolBackend,
    default_workers,
)
from desim.experiments.tasks import (
    RunId,
    RunOptions,
    RunOutcome,
    Task,
    one_line,
)

if TYPE_CHECKING:
    import pandas as pd

    from desim.scenario.study import RunSpec, Study

__all__ = [
    "RunOptions",
    "RunOutcome",
    "SweepInterrupted",
    "SweepReport",
    "default_out",
    "default_workers",
    "rebuild_summary",
    "run_specs",
    "summary_table",
    "sweep",
]

_log = logging.getLogger("desim.experiments.sweep")


#: How many times a run whose worker died (kill -9, out of memory) is started again within one
#: sweep before it is reported as lost. Once: a second death points at the run itself.
_RETRIES_AFTER_WORKER_DEATH = 1


# --------------------------------------------------------------------------------------------
# Public records
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepReport:
    """The result of `run_specs`: what happened to every run, and the rebuilt summary table.

    ``runs`` counts the distinct runs asked for; ``failed`` maps run id to the one-line error;
    ``damaged`` the complete runs found damaged, which were run again (they count among done or
    failed). ``summary`` is the experiment directory's table
    (every run on disk, docs/results.md), as written to ``summary.parquet``.
    """

    out: Path
    runs: int
    done: tuple[RunId, ...]
    failed: Mapping[RunId, str]
    skipped: tuple[RunId, ...]
    lost: tuple[RunId, ...]
    seconds: float
    summary: pd.DataFrame = field(repr=False, compare=False)
    interrupted: bool = False
    #: complete runs found damaged (`run_damage`) and so run again: run id -> why
    damaged: Mapping[RunId, str] = field(default_factory=dict)

    @property
    def not_run(self) -> int:
        """Runs without an outcome: left over when the sweep was interrupted."""
        return self.runs - len(self.done) - len(self.failed) - len(self.skipped) - len(self.lost)

    @property
    def ok(self) -> bool:
        """True when every run is complete: none failed, none lost, not interrupted."""
        return not self.failed and not self.lost and not self.interrupted


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep. Workers are stopped, finished runs are kept and the summary table is
    rebuilt; ``report`` says how far it got. A KeyboardInterrupt, so it stops a notebook cell."""

    def __init__(self, report: SweepReport) -> None:
        super().__init__("sweep interrupted")
        self.report = report


ProgressCallback = Callable[[RunOutcome], None]


# --------------------------------------------------------------------------------------------
# The worker side: one task = one run, written atomically
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Backends: a local process pool or a Dask client, behind one small interface
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Running a list of specs
# --------------------------------------------------------------------------------------------


def _tasks(specs: Sequence[RunSpec], runs_dir: Path, options: RunOptions) -> list[Task]:
    """One task per distinct run id, in spec order (a duplicate spec is the same run)."""
    from desim.record.results import run_id
    from desim.scenario.loading import scenario_hash, scenario_to_dict

    # Specs of one grid point share one Scenario object: hash and dump it once, not per run.
    cache: dict[int, tuple[str, dict[str, Any]]] = {}
    tasks: dict[str, Task] = {}
    for spec in specs:
        key = id(spec.scenario)
        if key not in cache:
            cache[key] = (scenario_hash(spec.scenario), scenario_to_dict(spec.scenario))
        digest, data = cache[key]
        rid = run_id(spec.scenario.name, digest, spec.controller, spec.seed)
        if rid not in tasks:
            where = os.path.dirname(os.path.abspath(spec.scenario_path)) \
                if spec.scenario_path else None
            tasks[rid] = Task(rid, str(runs_dir), data, digest, spec.controller, int(spec.seed),
                               dict(spec.grid), options, where)
    return list(tasks.values())


def _bar(enabled: bool, total: int, desc: str, skipped: int) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc=desc, unit="run", dynamic_ncols=True, mininterval=0.5, file=sys.stderr)
    bar.set_postfix(failed=0, skipped=skipped, refresh=False)
    return bar


StalePolicy = Literal["refuse", "keep", "rerun"]


def run_specs(
    specs: Sequence[RunSpec],
    out: str | os.PathLike[str],
    workers: int | None = None,
    client: Any = None,
    progress: bool | ProgressCallback = False,
    *,
    options: RunOptions | None = None,
    desc: str = "runs",
    study: str | None = None,
    add: bool = False,
    stale: StalePolicy = "refuse",
    exit_on_interrupt: bool = False,
) -> SweepReport:
    """Run every spec not already complete in ``<out>/runs/`` and rebuild the summary table.

    A run is identified by (scenario content hash, controller, seed): its directory
    ``<out>/runs/<run_id>/`` is written atomically by the worker that ran it; a directory with a
    summary.json is complete and skipped, so calling this again resumes an interrupted sweep.
    One changed since it was written (`run_damage`: a summary.json emptied, a trace truncated) is
    damaged and run again, whatever ``stale`` says; ``SweepReport.damaged`` lists them.
    A run that raises writes error.json and the others go on (a later call retries it). A run
    whose worker process died is started once more on a fresh pool, then reported as lost.

    workers: local worker processes (default: the usable cores); ignored with ``client``.
    client: a ``distributed.Client``; its workers must import desim and see ``out`` at the same
        path (a shared filesystem). Results are the same bit for bit as with the local pool.
    progress: True for a tqdm bar on stderr (with ETA), or a callable given each RunOutcome.
    options: how runs are recorded (RunOptions); it does not enter run ids.
    desc: label of the progress bar.
    study: the study's name. The directory records the studies swept into it
        (``<out>/study.json``, desim.experiments.directory); another study (another name, or other scenarios
        or controllers; more or fewer seeds are the same study) is refused unless ``add``.
        None: no record and no check (a library call with specs of its own making).
    stale: what to do with complete runs that another desim version made (their summary's
        ``version`` is not `desim.core.runner.version()`): ``refuse`` (DesimError naming how many),
        ``keep`` them as they are, or ``rerun`` them.

    Raises DesimError for bad arguments, inputs a run's controller would fail on (a missing rhgn
    model or a bad behaviour map, `check_run_inputs`), a directory another sweep holds, another
    study or stale runs; SweepInterrupted (a KeyboardInterrupt) on Ctrl-C or SIGTERM, after stopping the
    workers and rebuilding the summary (further signals are ignored until it is rebuilt, then
    the caller's handlers are back; with ``exit_on_interrupt``, for a command that exits after
    an interrupted sweep, they stay ignored, so a second Ctrl-C cannot land in its exit).
    Cost in the parent: O(runs) small records; traces never leave the workers.
    """
    from desim.core.runner import version
    from desim.experiments.directory import check_study, record_study, study_digest
    from desim.record.results import check_out_dir
    from desim.scenario.study import check_run_inputs

    if client is None:
        workers = default_workers() if workers is None else workers
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise DesimError(f"workers: {workers!r} must be an integer >= 1")
    if stale not in ("refuse", "keep", "rerun"):
        raise DesimError(f"stale: {stale!r} must be refuse, keep or rerun")
    options = options or RunOptions()
    check_run_inputs(specs)   # a missing rhgn model fails here, not in every run
    out = Path(out).absolute()
    if out.exists() and not out.is_dir():
        raise DesimError(f"{out}: exists and is not a directory; choose another --out")
    runs_dir = out / "runs"
    check_out_dir(runs_dir, "--out")
    t0 = time.perf_counter()
    with locked(out):
        remove_stale(out)
        tasks = _tasks(specs, runs_dir, options)
        digest = study_digest(tasks) if study is not None else None
        if study is not None:
            check_study(out, study, digest, add)
        complete = {t.run_id for t in tasks if (runs_dir / t.run_id / "summary.json").is_file()}
        # A complete run changed since (a summary.json emptied, a trace truncated) is run again,
        # whatever --stale says: it is no run of any version.
        damaged = {rid: why for rid in sorted(complete) if (why := run_damage(runs_dir / rid))}
        complete -= set(damaged)
        current = version()
        old = {rid: v for rid in complete
               if (v := read_json(runs_dir / rid / "summary.json").get("version")) != current}
        if old and stale == "refuse":
            made = ", ".join(sorted({str(v) for v in old.values()})[:3])
            raise DesimError(
                f"{out}: {len(old)} of the {len(complete)} complete runs were made by another "
                f"desim version ({made}; this is {current}); --stale rerun runs them again, "
                f"--stale keep keeps them as they are")
        again = set(damaged) | (set(old) if stale == "rerun" else set())
        complete -= again
        tasks = [dataclasses.replace(t, replace=True) if t.run_id in again else t for t in tasks]
        for rid, why in damaged.items():
            _log.info("%s: damaged (%s); running it again", rid, why)
        if study is not None:
            record_study(out, study, digest, len(tasks))
        skipped = [t.run_id for t in tasks if t.run_id in complete]
        todo = [t for t in tasks if t.run_id not in complete]
        _log.info("%s: %d runs asked for, %d complete (skipped), %d damaged, %d to run", out,
                  len(tasks), len(skipped), len(damaged), len(todo))
        state = _State(skipped=list(skipped))
        callback = progress if callable(progress) else None
        bar = _bar(progress is True, len(todo), desc, len(skipped))
        if callback is not None:
            for rid in skipped:
                callback(RunOutcome(rid, "skipped"))
        backend: Backend | None = None
        interrupted = False
        signal_exc: BaseException | None = None
        previous = _arm_signals()
        try:
            if todo:
                if client is not None:
                    from desim.experiments.dask_backend import DaskBackend

                    backend = DaskBackend(client)
                else:
                    backend = PoolBackend(min(workers, len(todo)))
                _drive(backend, todo, runs_dir, state, lambda o: _report(o, bar, callback, state))
        except KeyboardInterrupt as exc:
            interrupted, signal_exc = True, exc
            # A second Ctrl-C (or a scheduler's repeated SIGTERM) must not cut the clean-up
            # short: the summary is rebuilt first, then the signals are restored. The armed
            # handlers already ignore every signal after the first; this covers an interrupt
            # raised some other way.
            _ignore_signals()
        finally:
            try:
                if backend is not None:
                    backend.close(now=interrupted)
                if bar is not None:
                    bar.close()
                if backend is None or backend.quiescent:
                    remove_stale(out)
                table = rebuild_summary(out)
            finally:
                if previous is not None and not (interrupted and exit_on_interrupt):
                    _restore_signals(previous)
    report = SweepReport(out, len(tasks), tuple(state.done), dict(state.failed), tuple(state.skipped),
                         tuple(state.lost), time.perf_counter() - t0, table, interrupted, damaged)
    if interrupted:
        raise SweepInterrupted(report) from signal_exc
    return report


_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s)


def _arm_signals() -> dict[int, Any] | None:
    """While a sweep runs (main thread only): the first SIGINT or SIGTERM makes every later one
    ignored (`_swallow`), at once, and then does what its own handler does (Ctrl-C: KeyboardInterrupt; the
    CLI's SIGTERM: `_Terminated`). So a second signal, however soon, cannot land in the clean-up
    and cut it short. Signals left at SIG_DFL or SIG_IGN are not touched. Returns the handlers
    to restore."""
    if threading.current_thread() is not threading.main_thread():
        return None
    saved = {s: signal.getsignal(s) for s in _SIGNALS}

    def first(signum: int, frame: Any) -> None:
        for s in _SIGNALS:
            signal.signal(s, _swallow)
        saved[signum](signum, frame)
        raise KeyboardInterrupt   # a handler that returned

    for s, handler in saved.items():
        if callable(handler):
            signal.signal(s, first)
    return saved


def _swallow(signum: int, frame: Any) -> None:
    """A handler that does nothing: a signal ignored. (SIG_IGN set while a signal is already
    pending makes CPython print "Signal N ignored due to race condition" with a traceback.)"""


def _ignore_signals() -> dict[int, Any] | None:
    """Ignore SIGINT and SIGTERM (main thread only); return the handlers to restore."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return {s: signal.signal(s, _swallow) for s in _SIGNALS}


def _restore_signals(previous: dict[int, Any]) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


@dataclass
class _State:
    """Mutable bookkeeping of one run_specs call (kept off the module, per convention)."""

    done: list[RunId] = field(default_factory=list)
    failed: dict[RunId, str] = field(default_factory=dict)
    skipped: list[RunId] = field(default_factory=list)
    lost: list[RunId] = field(default_factory=list)


def _report(outcome: RunOutcome, bar: Any, callback: ProgressCallback | None, state: _State) -> None:
    if outcome.status == "failed":
        state.failed[outcome.run_id] = outcome.error or "failed"
    elif outcome.status == "lost":
        state.lost.append(outcome.run_id)
    elif outcome.status == "skipped":  # completed by a racing sweep after this one started
        state.skipped.append(outcome.run_id)
    else:
        state.done.append(outcome.run_id)
    if bar is not None:
        bar.update(1)
        bar.set_postfix(failed=len(state.failed), skipped=len(state.skipped), refresh=False)
    if callback is not None:
        callback(outcome)


def _drive(backend: Backend, todo: list[Task], runs_dir: Path, state: _State,
           report: Callable[[RunOutcome], None]) -> None:
    """Keep a bounded window of tasks in flight until every task has an outcome."""
    queue: deque[Task] = deque(todo)
    deaths: Counter[RunId] = Counter()
    inflight: dict[Any, Task] = {}

    def settle(fut: Any) -> bool:
        """Report one finished future; True when its worker died (the pool may be broken)."""
        task = inflight.pop(fut)
        got = backend.outcome(fut)
        if isinstance(got, RunOutcome):
            report(got)
            return False
        if not backend.is_lost(got):
            # The task itself raised outside the run (e.g. error.json could not be written).
            report(RunOutcome(task.run_id, "failed", error=one_line(got)))
            return False
        done = runs_dir / task.run_id / "summary.json"
        if isinstance(got, NotStarted):
            queue.appendleft(task)
        elif done.is_file():  # it finished writing just before its worker was killed
            report(RunOutcome(task.run_id, "done", read_json(done)))
        elif deaths[task.run_id] < _RETRIES_AFTER_WORKER_DEATH:
            deaths[task.run_id] += 1
            queue.appendleft(task)
        else:
            report(RunOutcome(task.run_id, "lost", error="its worker process died"))
        return True

    while queue or inflight:
        room = backend.window() - len(inflight)
        while queue and room > 0:
            task = queue.popleft()
            inflight[backend.submit(task)] = task
            room -= 1
        broken = False
        for fut in backend.wait(list(inflight)):
            broken |= settle(fut)
        if broken and isinstance(backend, PoolBackend):
            # A dead worker breaks the whole pool: every other future fails promptly too.
            backend.wait_all(list(inflight))
            for fut in list(inflight):
                settle(fut)
            backend.restart()


# --------------------------------------------------------------------------------------------
# Studies
# --------------------------------------------------------------------------------------------


def default_out(study: Study) -> Path:
    """Where a study's results go unless told otherwise: ``results/<study name>``."""
    return Path("results") / study.study


def sweep(
    study: Study | str | os.PathLike[str],
    workers: int | None = None,
    client: Any = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool | ProgressCallback = False,
    *,
    options: RunOptions | None = None,
) -> pd.DataFrame:
    """Run a study (a path to a study file, or a `Study`) and return its summary table.

    Every run of ``study.expand()`` not already complete in ``out`` (default
    ``results/<study name>``) is run in worker processes, or on a Dask cluster with ``client``;
    see `run_specs`. The table is the experiment directory's ``summary.parquet``: one row per
    run, sorted by run id, grid values as columns, ``error`` non-null for failed runs. Counts
    are in ``table.attrs["sweep"]`` (done, failed, skipped, lost).
    """
    from desim.scenario.study import Study, load_study

    if not isinstance(study, Study):
        study = load_study(study)
    report = run_specs(study.expand(), out if out is not None else default_out(study), workers,
                       client, progress, options=options, desc=study.study)
    table = report.summary
    table.attrs["sweep"] = {"done": len(report.done), "failed": len(report.failed),
                            "skipped": len(report.skipped), "lost": len(report.lost)}
    return table
