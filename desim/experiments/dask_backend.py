"""The Dask back end of sweeps: the runs of `desim.experiments.sweep.run_specs` as tasks on a Dask cluster.

`run_specs` imports this module only when it is given a ``distributed.Client``, so a sweep in
local worker processes never imports Dask (``pip install 'desim[dask]'``). Each run is one task
that calls `desim.experiments.sweep.execute_task` on a cluster worker and writes its run directory there, exactly
as a local pool worker does: the summary table is the same bit for bit. The workers must import
desim and see the experiment directory at the same path (a shared filesystem).
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any

from distributed import KilledWorker, wait

from desim.experiments.tasks import RunOutcome, Task, execute_task

__all__ = ["DaskBackend"]


class DaskBackend:
    """Tasks submitted to a ``distributed.Client``; the cluster's workers run ``execute_task``.

    The scheduler already restarts a task whose worker died (up to its ``allowed-failures``);
    only a task that exhausted them (KilledWorker) or was cancelled comes back as lost.
    """

    def __init__(self, client: Any) -> None:
        self.client = client
        self._futures: list[Any] = []
        self._stopped_early = False

    def window(self) -> int:
        # Re-read on each refill so workers that join mid-sweep are used at once.
        threads = sum(self.client.nthreads().values())
        return max(2, 2 * threads)

    def submit(self, task: Task) -> Any:
        fut = self.client.submit(execute_task, task, key=f"desim-{task.run_id}-{uuid.uuid4().hex[:8]}",
                                 pure=False)
        self._futures.append(fut)
        return fut

    def wait(self, futures: Sequence[Any]) -> set[Any]:
        return set(wait(list(futures), return_when="FIRST_COMPLETED").done)

    def wait_all(self, futures: Sequence[Any]) -> None:
        wait(list(futures))

    def outcome(self, future: Any) -> RunOutcome | Exception:
        if future.status == "finished":
            return future.result()
        if future.status == "cancelled":
            return _Cancelled("task was cancelled on the cluster")
        try:
            exc = future.exception()
        except Exception as err:  # noqa: BLE001 - the future itself may be gone with its scheduler
            return err
        return exc if isinstance(exc, Exception) else RuntimeError(str(exc))

    @staticmethod
    def is_lost(exc: Exception) -> bool:
        return isinstance(exc, (KilledWorker, _Cancelled, OSError))

    def restart(self) -> None:
        """Nothing to restart: the cluster manages its own workers."""

    def close(self, now: bool = False) -> None:
        if now:
            self._stopped_early = True
            pending = [f for f in self._futures if not f.done()]
            if pending:
                # Running tasks cannot be stopped on a Dask worker; they finish and write their
                # run directory atomically, which a later sweep then skips.
                self.client.cancel(pending)
        self._futures.clear()

    @property
    def quiescent(self) -> bool:
        """After close(): False after an early stop (``now``): running tasks may still write."""
        return not self._stopped_early


class _Cancelled(Exception):
    """A Dask future came back cancelled."""
