"""The local backend of a sweep: a pool of worker processes that follow their parent's life,
restarted once when a worker dies."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from desim.experiments.tasks import (
    RunOutcome,
    Task,
    execute_task,
)

_log = logging.getLogger("desim.experiments.sweep")

__all__ = ['Backend', 'NotStarted', 'PoolBackend', 'default_workers', 'worker_init']


#: Seconds between a worker's checks that the sweep process that started it is still alive.
_PARENT_POLL_S = 0.5


def worker_init(parent_pid: int) -> None:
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


class Backend(Protocol):
    """What `_drive` asks of a back end: `PoolBackend` below, or `desim.experiments.dask_backend.DaskBackend`.

    Futures are the back end's own; ``outcome`` gives a finished one's RunOutcome or the exception
    that ended its task, and ``is_lost`` tells whether that exception means the worker died.
    """

    def window(self) -> int:
        """How many tasks to keep in flight (asked before each refill)."""

    def submit(self, task: Task) -> Any:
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


class PoolBackend:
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
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=worker_init,
                                      initargs=(os.getpid(),))

    def window(self) -> int:
        # Two tasks per worker keep every worker busy while the parent collects results.
        return 2 * self.workers

    def submit(self, task: Task) -> cf.Future:
        try:
            return self._pool.submit(execute_task, task)
        except BrokenProcessPool:
            # A worker died after the last wait: hand back a future that says so, and the
            # task is queued again without counting against it.
            fut: cf.Future = cf.Future()
            fut.set_exception(NotStarted("the pool broke before the run was started"))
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


class NotStarted(BrokenProcessPool):
    """A task that could not be submitted because the pool had just broken."""


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    counter = getattr(os, "process_cpu_count", None)  # Python 3.13+
    if counter is not None:
        return max(1, counter() or 1)
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)
