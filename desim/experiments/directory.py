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

__all__ = ["check_study", "locked", "read_json", "rebuild_summary", "record_study", "remove_stale",
           "run_damage", "studies", "study_digest", "summary_table"]

#: Summary columns in docs/results.md order; grid columns follow, then anything unknown.
_SUMMARY_COLUMNS = (
    "run_id", "scenario", "label", "scenario_hash", "controller", "seed", "p", "p_s",
    "acks_delivered", "T", "T_s", "fitness", "completed", "n_agents", "stages", "wall_seconds",
    "sim_seconds", "version", "early_stop", "end_step", "idle_stopped", "error",
)
_INT_COLUMNS = ("seed", "p", "p_s", "acks_delivered", "T", "T_s", "n_agents", "stages", "end_step")
#: summary.json / error.json keys that do not become columns: the label set is per-controller
#: bookkeeping, a traceback is read from error.json when needed.
_NOT_COLUMNS = frozenset({"labels", "grid", "traceback"})
#: Grid keys whose value the summary already shows under the same name: an override of the
#: scenario's ``label`` is the run's ``label``. (``seed``, by contrast, is the scenario seed in a
#: grid but the run seed in a summary, so a grid over it becomes the column ``grid.seed``.)
_SAME_AS_SUMMARY = frozenset({"label"})




# --------------------------------------------------------------------------------------------
# Which studies a directory holds: <out>/study.json
# --------------------------------------------------------------------------------------------

_STUDY_FILE = "study.json"


def study_digest(tasks: Any) -> str:
    """A study's identity apart from its seeds: sha256 over the sorted distinct (scenario content
    hash, controller) pairs of its runs. More or fewer seeds (``--seeds N``) keep it; another
    scenario, grid value or controller changes it."""
    import hashlib

    pairs = sorted({f"{t.scenario_hash}:{t.controller}" for t in tasks})
    return hashlib.sha256("\n".join(pairs).encode()).hexdigest()


def studies(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The studies recorded in ``<out>/study.json`` (name, digest, runs), oldest first."""
    path = Path(out) / _STUDY_FILE
    if not path.is_file():
        return []
    data = read_json(path)
    return list(data.get("studies", [])) if isinstance(data, dict) else []


def check_study(out: Path, name: str, digest: str, add: bool) -> None:
    """Refuse (DesimError) to sweep study ``name``/``digest`` into a directory that holds
    another study's runs, unless ``add``. A directory of runs and no record (made before desim
    kept one) counts as another study's."""
    if add:
        return
    recorded = studies(out)
    if any(r.get("name") == name and r.get("digest") == digest for r in recorded):
        return
    runs = out / "runs"
    has_runs = runs.is_dir() and any(not p.name.startswith(".") for p in runs.iterdir())
    if not recorded and not has_runs:
        return
    if recorded:
        held = ", ".join(sorted({str(r.get("name")) for r in recorded}))
        same = any(r.get("name") == name for r in recorded)
        what = (f"holds study {held} with other scenarios or controllers" if same
                else f"holds the runs of study {held}")
    else:
        what = "holds runs of no recorded study"
    raise DesimError(f"{out}: {what}; sweeping {name} into it would mix the two in one summary. "
                     f"Choose another --out, or give --add to sweep into it anyway")


def record_study(out: Path, name: str, digest: str, runs: int) -> None:
    """Add (or update) the record of study ``name`` in ``<out>/study.json``, atomically."""
    from desim.record.results import write_atomic_text

    recorded = [r for r in studies(out) if not (r.get("name") == name and r.get("digest") == digest)]
    recorded.append({"name": name, "digest": digest, "runs": runs})
    write_atomic_text(out / _STUDY_FILE, json.dumps({"studies": recorded}, indent=2) + "\n")


def read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DesimError(f"{path}: unreadable ({exc}); remove that run directory and sweep again") from None


#: The traces every run writes (docs/results.md); a complete run directory without one is damaged.
_TRACES = ("agents", "steps")
_PARQUET_MAGIC = b"PAR1"


def run_damage(run_dir: Path) -> str | None:
    """Why a run directory with a summary.json is not a complete run after all, or None.

    Damaged means changed after it was written (runs are written whole, atomically): a
    summary.json that is not JSON, not a mapping or without the keys of a run (``{}``), a trace
    missing, or a ``.parquet`` file without its Parquet header and footer (truncated). A resumed
    sweep runs such a run again instead of keeping it. Cost: one small JSON read and, per trace,
    one stat and two 4-byte reads.
    """
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        return f"summary.json: unreadable ({' '.join(str(exc).split())[:80]})"
    if not isinstance(summary, dict):
        return "summary.json: not a mapping"
    for key in ("scenario", "scenario_hash", "controller", "version"):
        if not isinstance(summary.get(key), str) or not summary.get(key):
            return f"summary.json: no {key!r}"
    for key, kinds in (("seed", (int,)), ("fitness", (int, float))):
        if isinstance(summary.get(key), bool) or not isinstance(summary.get(key), kinds):
            return f"summary.json: no {key!r} number"
    for name in _TRACES:
        if not (run_dir / f"{name}.parquet").is_file():
            return f"{name}.parquet: missing"
    for trace in sorted(run_dir.glob("*.parquet")):
        try:
            with open(trace, "rb") as fh:
                head = fh.read(4)
                size = fh.seek(0, os.SEEK_END)
                fh.seek(max(size - 4, 0))
                tail = fh.read(4)
        except OSError as exc:
            return f"{trace.name}: unreadable ({exc.strerror or exc})"
        if size < 12 or head != _PARQUET_MAGIC or tail != _PARQUET_MAGIC:
            return f"{trace.name}: truncated or not Parquet (no header or footer)"
    return None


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


_INT64 = (-(2**63), 2**63 - 1)


def _record_problem(row: dict[str, Any]) -> str | None:
    """Why a summary.json cannot be a row as it is (edited by hand or damaged), or None. The
    offending integer cells are cleared so the column keeps its type; the row keeps the reason
    in ``error`` and analysis lists it as failed."""
    if row.get("error") is None:
        for key in ("scenario", "controller"):
            if not isinstance(row.get(key), str) or not row.get(key):
                return f"summary.json: no {key!r}"
    problem = None
    for col in _INT_COLUMNS:
        v = row.get(col)
        if v is None:
            continue
        ok = (isinstance(v, int) and not isinstance(v, bool) and _INT64[0] <= v <= _INT64[1]) or (
            isinstance(v, float) and v.is_integer() and abs(v) < 2**53)
        if not ok:
            shown = str(v) if len(str(v)) <= 30 else str(v)[:27] + "..."
            problem = problem or f"summary.json: {col} {shown} is not an integer 0..2**63-1"
            row[col] = None
    return problem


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
            name = "summary.json" if (d / "summary.json").is_file() else "error.json"
            if not (d / name).is_file():
                continue
            try:
                rec = read_json(d / name)
            except DesimError:   # damaged by hand or by the disk: a row that says so
                rec = {"error": f"{name}: unreadable (not JSON)"}
            if not isinstance(rec, dict):
                rec = {"error": f"{name}: not a mapping"}
            if name == "summary.json":
                rec.setdefault("error", None)
            row = {"run_id": d.name, **{k: v for k, v in rec.items() if k not in _NOT_COLUMNS}}
            problem = _record_problem(row)
            if problem is not None and row.get("error") is None:
                row["error"] = problem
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
    for col in ("completed", "early_stop", "idle_stopped"):
        if col in table:
            table[col] = table[col].astype("boolean")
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
    from desim.record.results import write_atomic_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = summary_table(out)
    from desim.record.results import public

    fd, tmp = tempfile.mkstemp(dir=out, prefix=".summary.parquet.", suffix=".tmp")
    os.close(fd)
    try:
        public(tmp)
        table.to_parquet(tmp, index=False)
        os.replace(tmp, out / "summary.parquet")
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    write_atomic_text(out / "summary.csv", table.to_csv(index=False))
    return table
