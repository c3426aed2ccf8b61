"""Experiment sweeps: many runs in worker processes or on a Dask cluster, resumable.

`run_specs` keeps a bounded window of runs in flight on a back end; each run writes its own
directory under ``<out>/runs/`` atomically, so calling it again resumes an interrupted sweep;
then the summary table is rebuilt from those directories. The back end is a local pool of
spawned worker processes (here) or a Dask client (desim.experiments.dask_backend, imported only when a
client is given).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import logging
import multiprocessing
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
import uuid
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

from desim.errors import DesimError
from desim.experiments.directory import (
    locked,
    read_json,
    rebuild_summary,
    remove_stale,
    summary_table,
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

RunId = str
Status = Literal["done", "failed", "skipped", "lost"]

#: How many times a run whose worker died (kill -9, out of memory) is started again within one
#: sweep before it is reported as lost. Once: a second death points at the run itself.
_RETRIES_AFTER_WORKER_DEATH = 1
#: Seconds between a worker's checks that the sweep process that started it is still alive.
_PARENT_POLL_S = 0.5


# --------------------------------------------------------------------------------------------
# Public records
# --------------------------------------------------------------------------------------------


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
class SweepReport:
    """The result of `run_specs`: what happened to every run, and the rebuilt summary table.

    ``runs`` counts the distinct runs asked for; ``failed`` maps run id to the one-line error. ``summary`` is the experiment directory's table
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


@dataclass(frozen=True)
class _Task:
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


def _one_line(exc: BaseException) -> str:
    text = str(exc) if isinstance(exc, DesimError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def _execute(task: _Task) -> RunOutcome:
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
        result = run(scenario, task.controller, task.seed, grid=task.grid, debug=task.options.debug,
                     trace_every=task.options.trace_every,
                     record_patterns=task.options.record_patterns,
                     scenario_dir=task.scenario_dir, recorders=list(task.options.record),
                     trace_hops=task.options.trace_hops)
        write_run(result, task.runs_dir, name=task.run_id)
    except Exception as exc:  # noqa: BLE001 - any failure of one run is recorded, the sweep goes on
        message = _one_line(exc)
        _write_error(task, message, traceback.format_exc())
        return RunOutcome(task.run_id, "failed", error=message)
    return RunOutcome(task.run_id, "done", result.summary)


def _write_error(task: _Task, message: str, trace: str) -> None:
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


def _worker_init(parent_pid: int) -> None:
    """Initializer of every pool worker.

    Ctrl-C goes to the whole terminal process group; workers ignore it so that only the parent
    decides (it stops them and keeps what is finished). A watchdog thread ends the worker when
    its parent is gone (kill -9 of the sweep): an orphan would otherwise finish its run, then
    wait forever on the pool's queue, holding CPU and racing the resumed sweep.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="desim-parent-watchdog", daemon=True).start()


# --------------------------------------------------------------------------------------------
# Backends: a local process pool or a Dask client, behind one small interface
# --------------------------------------------------------------------------------------------


class _Backend(Protocol):
    """What `_drive` asks of a back end: `_PoolBackend` below, or `desim.experiments.dask_backend.DaskBackend`.

    Futures are the back end's own; ``outcome`` gives a finished one's RunOutcome or the exception
    that ended its task, and ``is_lost`` tells whether that exception means the worker died.
    """

    def window(self) -> int:
        """How many tasks to keep in flight (asked before each refill)."""

    def submit(self, task: _Task) -> Any:
        """Start one task; return its future."""

    def wait(self, futures: Sequence[Any]) -> set[Any]:
        """The futures that are done, once at least one is."""

    def wait_all(self, futures: Sequence[Any]) -> None:
        """Return when every future is done."""

    def outcome(self, future: Any) -> RunOutcome | Exception:
        """The worker's RunOutcome, or the exception that ended the task."""

    def is_lost(self, exc: Exception) -> bool:
        """True if ``exc`` means the task's worker died (the task may be started again)."""

    def restart(self) -> None:
        """Replace workers after a death, where the back end needs it."""

    def close(self, now: bool = False) -> None:
        """Shut down; with ``now`` stop or cancel what has not finished."""

    @property
    def quiescent(self) -> bool:
        """After close(): no worker can still be writing into the run directory."""


class _PoolBackend:
    """A ``concurrent.futures.ProcessPoolExecutor`` with the "spawn" start method.

    Why spawn: the parent may run threads (tqdm's monitor, a Dask client's event loop in a
    notebook), and fork() copies locks held by other threads, which can deadlock a child; spawn
    starts clean interpreters that hold exactly what a Dask worker process holds, so a run's
    result can depend on nothing but its task; and it is the one method available on Linux,
    macOS and Windows alike. Its cost, importing desim once per worker (~2 s), is paid once
    per worker, not per run: ``max_tasks_per_child`` is left unset because all of a run's state
    lives on one Simulation object, so nothing accumulates in a worker between runs.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._ctx = multiprocessing.get_context("spawn")
        self._pool = self._start()

    def _start(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_worker_init,
                                      initargs=(os.getpid(),))

    def window(self) -> int:
        # Two tasks per worker keep every worker busy while the parent collects results.
        return 2 * self.workers

    def submit(self, task: _Task) -> cf.Future:
        try:
            return self._pool.submit(_execute, task)
        except BrokenProcessPool:
            # A worker died after the last wait: hand back a future that says so, and the
            # task is queued again without counting against it.
            fut: cf.Future = cf.Future()
            fut.set_exception(_NotStarted("the pool broke before the run was started"))
            return fut

    def wait(self, futures: Sequence[Any]) -> set[Any]:
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED).done

    def wait_all(self, futures: Sequence[Any]) -> None:
        cf.wait(futures)

    def outcome(self, future: cf.Future) -> RunOutcome | Exception:
        """The worker's RunOutcome, or the exception that ended the task."""
        exc = future.exception()
        return future.result() if exc is None else exc

    @staticmethod
    def is_lost(exc: Exception) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        """Replace a broken pool (a worker died; the executor has terminated the others)."""
        _log.info("a worker process died; restarting the pool of %d", self.workers)
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._start()

    def close(self, now: bool = False) -> None:
        if now:
            # No public way to stop running tasks before Python 3.14's terminate_workers().
            stop = getattr(self._pool, "terminate_workers", None)
            if stop is not None:
                stop()
            else:
                for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                    proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)

    @property
    def quiescent(self) -> bool:
        """After close(): no worker can still be writing into the run directory."""
        return True


class _NotStarted(BrokenProcessPool):
    """A task that could not be submitted because the pool had just broken."""


# --------------------------------------------------------------------------------------------
# Running a list of specs
# --------------------------------------------------------------------------------------------


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    counter = getattr(os, "process_cpu_count", None)  # Python 3.13+
    if counter is not None:
        return max(1, counter() or 1)
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _tasks(specs: Sequence[RunSpec], runs_dir: Path, options: RunOptions) -> list[_Task]:
    """One task per distinct run id, in spec order (a duplicate spec is the same run)."""
    from desim.record.results import run_id
    from desim.scenario.loading import scenario_hash, scenario_to_dict

    # Specs of one grid point share one Scenario object: hash and dump it once, not per run.
    cache: dict[int, tuple[str, dict[str, Any]]] = {}
    tasks: dict[str, _Task] = {}
    for spec in specs:
        key = id(spec.scenario)
        if key not in cache:
            cache[key] = (scenario_hash(spec.scenario), scenario_to_dict(spec.scenario))
        digest, data = cache[key]
        rid = run_id(spec.scenario.name, digest, spec.controller, spec.seed)
        if rid not in tasks:
            where = os.path.dirname(os.path.abspath(spec.scenario_path)) \
                if spec.scenario_path else None
            tasks[rid] = _Task(rid, str(runs_dir), data, digest, spec.controller, int(spec.seed),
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
) -> SweepReport:
    """Run every spec not already complete in ``<out>/runs/`` and rebuild the summary table.

    A run is identified by (scenario content hash, controller, seed): its directory
    ``<out>/runs/<run_id>/`` is written atomically by the worker that ran it; a directory with a
    summary.json is complete and skipped, so calling this again resumes an interrupted sweep.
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

    Raises DesimError for bad arguments, a directory another sweep holds, another study or stale
    runs; SweepInterrupted (a KeyboardInterrupt) on Ctrl-C or SIGTERM, after stopping the
    workers and rebuilding the summary (further signals are ignored until it is rebuilt).
    Cost in the parent: O(runs) small records; traces never leave the workers.
    """
    from desim.core.runner import version
    from desim.experiments.directory import check_study, record_study, study_digest
    from desim.record.results import check_out_dir

    if client is None:
        workers = default_workers() if workers is None else workers
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise DesimError(f"workers: {workers!r} must be an integer >= 1")
    if stale not in ("refuse", "keep", "rerun"):
        raise DesimError(f"stale: {stale!r} must be refuse, keep or rerun")
    options = options or RunOptions()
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
        current = version()
        old = {rid: v for rid in complete
               if (v := read_json(runs_dir / rid / "summary.json").get("version")) != current}
        if old and stale == "refuse":
            made = ", ".join(sorted({str(v) for v in old.values()})[:3])
            raise DesimError(
                f"{out}: {len(old)} of the {len(complete)} complete runs were made by another "
                f"desim version ({made}; this is {current}); --stale rerun runs them again, "
                f"--stale keep keeps them as they are")
        if stale == "rerun":
            complete -= set(old)
            tasks = [dataclasses.replace(t, replace=True) if t.run_id in old else t for t in tasks]
        if study is not None:
            record_study(out, study, digest, len(tasks))
        skipped = [t.run_id for t in tasks if t.run_id in complete]
        todo = [t for t in tasks if t.run_id not in complete]
        _log.info("%s: %d runs asked for, %d complete (skipped), %d to run", out, len(tasks),
                  len(skipped), len(todo))
        state = _State(skipped=list(skipped))
        callback = progress if callable(progress) else None
        bar = _bar(progress is True, len(todo), desc, len(skipped))
        if callback is not None:
            for rid in skipped:
                callback(RunOutcome(rid, "skipped"))
        backend: _Backend | None = None
        interrupted = False
        signal_exc: BaseException | None = None
        previous = None
        try:
            if todo:
                if client is not None:
                    from desim.experiments.dask_backend import DaskBackend

                    backend = DaskBackend(client)
                else:
                    backend = _PoolBackend(min(workers, len(todo)))
                _drive(backend, todo, runs_dir, state, lambda o: _report(o, bar, callback, state))
        except KeyboardInterrupt as exc:
            interrupted, signal_exc = True, exc
            # A second Ctrl-C (or a scheduler's repeated SIGTERM) must not cut the clean-up
            # short: the summary is rebuilt first, then the signals are restored.
            previous = _ignore_signals()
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
                if previous is not None:
                    _restore_signals(previous)
    report = SweepReport(out, len(tasks), tuple(state.done), dict(state.failed), tuple(state.skipped),
                         tuple(state.lost), time.perf_counter() - t0, table, interrupted)
    if interrupted:
        raise SweepInterrupted(report) from signal_exc
    return report


_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s)


def _ignore_signals() -> dict[int, Any] | None:
    """Ignore SIGINT and SIGTERM (main thread only); return the handlers to restore."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return {s: signal.signal(s, signal.SIG_IGN) for s in _SIGNALS}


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


def _drive(backend: _Backend, todo: list[_Task], runs_dir: Path, state: _State,
           report: Callable[[RunOutcome], None]) -> None:
    """Keep a bounded window of tasks in flight until every task has an outcome."""
    queue: deque[_Task] = deque(todo)
    deaths: Counter[RunId] = Counter()
    inflight: dict[Any, _Task] = {}

    def settle(fut: Any) -> bool:
        """Report one finished future; True when its worker died (the pool may be broken)."""
        task = inflight.pop(fut)
        got = backend.outcome(fut)
        if isinstance(got, RunOutcome):
            report(got)
            return False
        if not backend.is_lost(got):
            # The task itself raised outside the run (e.g. error.json could not be written).
            report(RunOutcome(task.run_id, "failed", error=_one_line(got)))
            return False
        done = runs_dir / task.run_id / "summary.json"
        if isinstance(got, _NotStarted):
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
        if broken and isinstance(backend, _PoolBackend):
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
