"""The experiment directory of a sweep (docs/results.md): its lock, the temporaries interrupted
writers leave, and the summary table rebuilt from the run directories."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from desim.errors import DesimError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["locked", "read_json", "rebuild_summary", "remove_stale", "summary_table"]

#: Summary columns in docs/results.md order; grid columns follow, then anything unknown.
_SUMMARY_COLUMNS = (
    "run_id", "scenario", "label", "scenario_hash", "controller", "seed", "p", "p_s",
    "acks_delivered", "T", "T_s", "fitness", "completed", "n_agents", "stages", "wall_seconds",
    "sim_seconds", "version", "error",
)
_INT_COLUMNS = ("seed", "p", "p_s", "acks_delivered", "T", "T_s", "n_agents", "stages")
#: summary.json / error.json keys that do not become columns: the label set is per-controller
#: bookkeeping, a traceback is read from error.json when needed.
_NOT_COLUMNS = frozenset({"labels", "grid", "traceback"})
#: Grid keys whose value the summary already shows under the same name: an override of the
#: scenario's ``label`` is the run's ``label``. (``seed``, by contrast, is the scenario seed in a
#: grid but the run seed in a summary, so a grid over it becomes the column ``grid.seed``.)
_SAME_AS_SUMMARY = frozenset({"label"})




def read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DesimError(f"{path}: unreadable ({exc}); remove that run directory and sweep again") from None


def remove_stale(out: Path) -> None:
    """Remove what interrupted writers leave: ``runs/.<id>.tmp-*``, ``runs/.<id>.old-*`` and
    temporary summary files. Only called while this sweep holds the directory's lock."""
    runs = out / "runs"
    if runs.is_dir():
        for p in runs.iterdir():
            if p.name.startswith(".") and (".tmp-" in p.name or ".old-" in p.name):
                shutil.rmtree(p, ignore_errors=True)
    for p in out.glob(".summary.*.tmp"):
        p.unlink(missing_ok=True)


@contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``<out>/.sweep.lock`` exclusively for the sweep.

    Two sweeps into one directory would delete each other's temporary directories. The lock is
    an advisory flock, so the kernel drops it when its holder dies (kill -9 included) and a
    resumed sweep never finds a stale lock.
    """
    try:
        import fcntl
    except ImportError:  # Windows: no flock; sweeps into one directory must not overlap
        yield
        return
    path = out / ".sweep.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise DesimError(f"{out}: another sweep (pid {holder}) is writing to this directory; "
                             f"wait for it or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def _flat(value: Any) -> Any:
    """A grid value as one table cell: lists and mappings become their JSON text."""
    return json.dumps(value) if isinstance(value, (list, tuple, dict)) else value


def summary_table(out: str | os.PathLike[str]) -> pd.DataFrame:
    """The summary table of an experiment directory, rebuilt from ``<out>/runs/*/``.

    One row per run directory: the keys of its summary.json (or error.json, for a failed run)
    except ``labels``, ``grid`` and ``traceback``; ``run_id``; ``error`` (null for a complete
    run); one column per grid key, named by the dotted key (``grid.<key>`` where it would clash
    with a summary key of another meaning, e.g. ``seed``; a ``label`` override is the ``label``
    column itself). Sorted by run id. Cost: one small JSON read per run.
    """
    import pandas as pd

    runs = Path(out) / "runs"
    rows: list[dict[str, Any]] = []
    grid_cols: dict[str, None] = {}  # ordered set, first appearance first
    if runs.is_dir():
        for d in sorted(runs.iterdir()):
            if d.name.startswith(".") or not d.is_dir():
                continue
            if (d / "summary.json").is_file():
                rec = read_json(d / "summary.json")
                rec.setdefault("error", None)
            elif (d / "error.json").is_file():
                rec = read_json(d / "error.json")
            else:
                continue
            row = {"run_id": d.name, **{k: v for k, v in rec.items() if k not in _NOT_COLUMNS}}
            for key, value in (rec.get("grid") or {}).items():
                if key in _SAME_AS_SUMMARY:
                    continue
                col = f"grid.{key}" if key in _SUMMARY_COLUMNS or key in _NOT_COLUMNS else key
                grid_cols[col] = None
                row[col] = _flat(value)
            rows.append(row)
    known = [c for c in _SUMMARY_COLUMNS if any(c in r for r in rows)] if rows else list(_SUMMARY_COLUMNS)
    extra = sorted({k for r in rows for k in r} - set(known) - set(grid_cols))
    table = pd.DataFrame(rows, columns=[*known, *grid_cols, *extra])
    for col in _INT_COLUMNS:
        if col in table:
            table[col] = table[col].astype("Int64")
    if "completed" in table:
        table["completed"] = table["completed"].astype("boolean")
    for col in table.columns:
        if table[col].dtype == object:
            kinds = {type(v) for v in table[col] if v is not None and not (isinstance(v, float) and math.isnan(v))}
            if len(kinds - {int, float}) and len(kinds) > 1:
                # Parquet wants one type per column; mixed grid values are kept as text.
                table[col] = table[col].map(lambda v: v if v is None else str(v))
    return table.sort_values("run_id", kind="stable").reset_index(drop=True)


def rebuild_summary(out: str | os.PathLike[str]) -> pd.DataFrame:
    """Rebuild ``<out>/summary.parquet`` and ``<out>/summary.csv`` from the run directories,
    each written atomically; return the table (see `summary_table`)."""
    from desim.results import write_atomic_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(out)
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".summary.parquet.", suffix=".tmp")
    os.close(fd)
    try:
        table.to_parquet(tmp, index=False)
        os.replace(tmp, out / "summary.parquet")
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    write_atomic_text(out / "summary.csv", table.to_csv(index=False))
    return table
