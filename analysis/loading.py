"""Experiment loading: run discovery, the summary table, scenarios and column-wise trace reads."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

__all__ = [
    "AnalysisError",
    "Experiment",
    "load_experiment",
    "read_scenario",
    "read_run_summary",
    "read_trace",
    "controller_order",
    "environment_order",
]

Environment = str
Controller = str

#: Keys of `summary.json` / `error.json` (docs/results.md); every other column is a grid key.
_SUMMARY_KEYS = frozenset({
    "scenario", "label", "scenario_hash", "controller", "seed", "p", "p_s", "acks_delivered", "T",
    "T_s", "fitness", "completed", "n_agents", "stages", "labels", "grid", "wall_seconds",
    "sim_seconds", "version", "error", "traceback", "run_id", "run_dir", "environment",
    "early_stop", "end_step", "idle_stopped",
})
#: Top-level scenario keys: an unprefixed summary column is a grid key only if its dotted path
#: starts with one of these (guards against extra bookkeeping columns a summary writer may add).
_SCENARIO_KEYS = frozenset({
    "name", "label", "description", "steps", "step_seconds", "arena", "radio", "swarm", "nodes",
    "walls", "jammers", "node_speed", "stages", "controller", "mac", "behaviours", "rhgn",
    "idle_stop",
})
#: The paper's order: MB-1, MB-2, MB-3, R-HGN, Rand(MB); other controllers follow alphabetically.
_CONTROLLER_ORDER = ("mb1", "mb2", "mb3", "rhgn", "rand")


class AnalysisError(Exception):
    """A problem with the results directory or the report options a user gave.

    `analysis` never imports the simulator, so it cannot raise `desim.DesimError`; this class plays
    the same role (one-line message naming the value, the rule and the fix; exit status 2).
    """


@dataclass(frozen=True)
class Experiment:
    """The runs of one results directory.

    runs: one row per successful run, the summary keys plus `run_id`, `run_dir` (str, or None when
    the run directory is not on disk) and `environment` (the scenario label, else its name); grid
    keys are columns named by their dotted key, listed in `grid_keys`.
    failed: one row per failed run (`run_id`, `environment`, `controller`, `seed`, `error`).
    """

    root: Path
    runs: pd.DataFrame
    failed: pd.DataFrame
    grid_keys: tuple[str, ...]
    source: str
    #: grid keys with more than one value among the runs: the study's axes. A run's
    #: `environment` names its grid point on these (`2.3 · jammers[0].power_dbm=3`), so no
    #: statistic pools grid points; `base_environment` is the label (or name) alone.
    grid_axes: tuple[str, ...] = ()
    #: grid keys with a single value among the runs: fixed settings (e.g. sweep --steps), not axes
    fixed_settings: dict[str, Any] = field(default_factory=dict)

    @property
    def environments(self) -> list[Environment]:
        """Environments in natural order (1.2 before 1.10, labels before names)."""
        return environment_order(self.runs["environment"].unique())

    @property
    def controllers(self) -> list[Controller]:
        """Controllers in the paper's order, others alphabetically after them."""
        return controller_order(self.runs["controller"].unique())


def environment_order(names: Iterable[str]) -> list[str]:
    """Sort environment names naturally: numeric parts compare as numbers."""
    def key(name: str) -> list[tuple[int, Any]]:
        return [(0, int(t)) if t.isdigit() else (1, t) for t in re.split(r"(\d+)", str(name)) if t]
    return sorted({str(n) for n in names}, key=key)


def controller_order(names: Iterable[str]) -> list[str]:
    """Sort controllers in the paper's order (mb1, mb2, mb3, rhgn, rand), then alphabetically."""
    rank = {c: i for i, c in enumerate(_CONTROLLER_ORDER)}
    return sorted({str(n) for n in names}, key=lambda c: (rank.get(c, len(rank)), c))


def _environment(label: Any, scenario: Any) -> str:
    """The environment of a run: its scenario label when set, else the scenario name."""
    if _is_null(label) or str(label) == "":
        return str(scenario)
    return str(label)


def _is_null(value: Any) -> bool:
    """None, NaN or pandas NA (a missing cell of any dtype); lists and dicts are not null."""
    return value is None or (not isinstance(value, (list, dict, tuple)) and bool(pd.isna(value)))


def _run_id(row: dict[str, Any]) -> str:
    """`<scenario name>-<scenario hash[:12]>-<controller>-s<seed>` (docs/results.md).

    Characters of the name other than letters, digits and `._-` become `_`, as the writer does.
    """
    name = "".join(c if c.isalnum() or c in "._-" else "_" for c in str(row["scenario"]))
    return f"{name}-{str(row['scenario_hash'])[:12]}-{row['controller']}-s{int(row['seed'])}"


def _safe_run_id(row: dict[str, Any]) -> str:
    try:
        return _run_id(row)
    except (KeyError, TypeError, ValueError):
        return "?"


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise AnalysisError(f"{path}: cannot be read as JSON ({exc}); remove the run directory and "
                            f"re-run the sweep") from exc


def _json_or_problem(path: Path) -> tuple[dict[str, Any], str | None]:
    """A run's summary.json or error.json as a dict, and why it cannot be used (None if it can):
    a damaged file is a failed run with a reason, never an error that stops the report."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return {}, f"{path.name}: unreadable ({' '.join(str(exc).split())[:60]})"
    if not isinstance(data, dict):
        return {}, f"{path.name}: not a mapping"
    return data, None


#: The summary keys a parquet row must share with its run's summary.json to be used as it is.
_IDENTITY = ("scenario", "scenario_hash", "controller", "seed", "fitness", "version", "T_s")


def _same_run(row: dict[str, Any], run_dir: Path) -> bool:
    """Whether a summary.parquet row still says what its run's summary.json says (the keys of
    _IDENTITY both have). False when the json was damaged or rewritten after the parquet."""
    data, problem = _json_or_problem(run_dir / "summary.json")
    if problem is not None:
        return False
    for key in _IDENTITY:
        if key not in data and _is_null(row.get(key)):
            continue
        a, b = row.get(key), data.get(key)
        if _is_null(a) or b is None:
            return False
        if isinstance(b, (int, float)) and not isinstance(b, bool):
            try:
                if float(a) != float(b):
                    return False
            except (TypeError, ValueError):
                return False
        elif str(a) != str(b):
            return False
    return True


def _run_dirs(root: Path) -> dict[str, Path]:
    """Run directories by run id: `root/runs/*`, else `root/*`, else `root` itself."""
    base = root / "runs" if (root / "runs").is_dir() else root
    found = {d.name: d for d in sorted(base.iterdir()) if d.is_dir() and not d.name.startswith(".")
             and ((d / "summary.json").is_file() or (d / "error.json").is_file())}
    if not found and ((root / "summary.json").is_file() or (root / "error.json").is_file()):
        found = {root.name: root}
    return found


def _grid_columns(row: dict[str, Any]) -> dict[str, Any]:
    """A summary.json's grid dict as columns named by the dotted key (lists become strings)."""
    grid = row.get("grid") or {}
    return {str(k): (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in grid.items()}


def _is_grid_key(column: str) -> bool:
    if column in _SUMMARY_KEYS:
        return False
    return re.split(r"[.\[]", column, maxsplit=1)[0] in _SCENARIO_KEYS


_SEED_MAX = 2**63 - 1


def _row_problem(row: dict[str, Any], run_dir: Path | None) -> str | None:
    """Why a run's summary cannot be analysed (keys missing or of the wrong kind, a seed out of
    range, a result file that cannot be read), or None. Such a run is listed as failed."""
    for key in ("scenario", "controller", "scenario_hash"):
        if not isinstance(row.get(key), str) or not row.get(key):
            return f"summary.json: no {key!r}"
    seed = row.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or \
            not 0 <= int(seed) <= _SEED_MAX:
        if not (isinstance(seed, float) and seed.is_integer() and 0 <= seed <= _SEED_MAX):
            return f"summary.json: seed {str(seed)[:30]} is not an integer 0..2**63-1"
    fit = row.get("fitness")
    if isinstance(fit, bool) or not isinstance(fit, (int, float, np.number)) or not np.isfinite(fit):
        return f"summary.json: fitness {str(fit)[:30]} is not a number"
    if run_dir is not None:
        for trace in sorted(run_dir.glob("*.parquet")):
            try:
                pq.read_metadata(trace)
            except (OSError, pa.ArrowException) as exc:
                return f"{trace.name}: unreadable ({' '.join(str(exc).split())[:80]})"
    return None


def load_experiment(results_dir: str | Path) -> Experiment:
    """Load the run table of an experiment directory (or of a directory of run directories).

    Reads `summary.parquet` when present (adding runs on disk that it misses), else rebuilds the
    table from every `runs/*/summary.json`. A parquet row is used only while the run's
    summary.json still says the same (`_same_run`): a summary.json damaged since (`{}`, not
    JSON) or rewritten is read instead, so a stale row never passes for a good run. Runs with
    `error.json`, a non-null `error`, or a summary.json or trace that cannot be read go to
    `failed` with the reason. Cost: one stat and one small JSON read per run directory.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise AnalysisError(f"{root}: results directory does not exist; pass an experiment "
                            f"directory (runs/<run_id>/... + summary.parquet)")
    dirs = _run_dirs(root)
    parquet = root / "summary.parquet"
    rows: list[dict[str, Any]] = []
    failed: list[dict[str, Any]] = []
    known: set[str] = set()
    stale: dict[str, dict[str, Any]] = {}   # parquet rows their summary.json no longer matches
    source = "summary.json files"
    if parquet.is_file():
        table = pd.read_parquet(parquet)
        table = table.rename(columns={c: c[len("grid."):] for c in table.columns
                                      if c.startswith("grid.")})
        source = "summary.parquet"
        for row in table.to_dict("records"):
            if isinstance(row.get("grid"), dict):
                row.update(_grid_columns(row))
            rid = str(row["run_id"]) if not _is_null(row.get("run_id")) else _run_id(row)
            row["run_id"] = rid
            err = row.get("error")
            run_dir = dirs.get(rid)
            if run_dir is not None and (run_dir / "summary.json").is_file() and not _same_run(row, run_dir):
                stale[rid] = row   # read from its summary.json below, as a run the parquet misses
                continue
            known.add(rid)
            if not _is_null(err) or (
                    run_dir is not None and not (run_dir / "summary.json").is_file()):
                detail, problem = _json_or_problem(run_dir / "error.json") if run_dir is not None and (
                    run_dir / "error.json").is_file() else (row, None)
                failed.append({**row, "error": problem or detail.get("error")})
                continue
            problem = _row_problem(row, run_dir)
            if problem is not None:
                failed.append({**row, "error": problem})
                continue
            row["run_dir"] = str(run_dir) if run_dir is not None else None
            rows.append(row)
    for rid, run_dir in dirs.items():
        if rid in known:
            continue
        if (run_dir / "summary.json").is_file():
            row, problem = _json_or_problem(run_dir / "summary.json")
            if problem is None:
                problem = _row_problem(row, run_dir)
            if problem is not None:
                # A damaged summary names no environment or seed; the stale row still does.
                failed.append({**stale.get(rid, {}), **row, "run_id": rid, "error": problem})
                continue
            row.update(_grid_columns(row))
            row["run_id"], row["run_dir"] = rid, str(run_dir)
            rows.append(row)
        else:
            err, problem = _json_or_problem(run_dir / "error.json")
            failed.append({**err, "run_id": rid, **({"error": problem} if problem else {})})
    if not rows and not failed:
        raise AnalysisError(f"{root}: no runs found; expected runs/<run_id>/summary.json (an "
                            f"experiment directory) or <run_id>/summary.json; run a sweep first")
    runs = pd.DataFrame(rows).drop(columns=["labels", "grid", "error", "traceback"], errors="ignore")
    if not rows:
        runs = pd.DataFrame(columns=["run_id", "run_dir", "scenario", "label", "controller",
                                     "seed", "fitness", "completed"])
    for column in ("scenario", "controller", "fitness", "seed"):
        if column not in runs.columns:
            raise AnalysisError(f"{root}: summary has no '{column}' column; docs/results.md lists "
                                f"the keys every summary must have")
    label = runs["label"] if "label" in runs.columns else pd.Series([None] * len(runs))
    runs["environment"] = [_environment(lab, sc) for lab, sc in zip(label, runs["scenario"])]
    runs["fitness"] = runs["fitness"].astype(float)
    runs["seed"] = runs["seed"].astype(int)
    runs["controller"] = runs["controller"].astype(str)
    if "completed" in runs.columns:
        runs["completed"] = runs["completed"].astype(bool)
    grid_keys = tuple(c for c in runs.columns if _is_grid_key(c) and runs[c].notna().any())
    axes = tuple(k for k in grid_keys if runs[k].dropna().map(_cell).nunique() > 1)
    fixed = {k: runs[k].dropna().iloc[0] for k in grid_keys if k not in axes}
    runs["base_environment"] = runs["environment"]
    if axes:
        runs["environment"] = [
            env + "".join(f" · {k}={_cell(row[k])}" for k in axes if not _is_null(row[k]))
            for env, (_, row) in zip(runs["base_environment"], runs[list(axes)].iterrows())]
    fail = pd.DataFrame([{
        "run_id": f.get("run_id") or _safe_run_id(f),
        "environment": _environment(f.get("label"), f.get("scenario")),
        "controller": f.get("controller"), "seed": f.get("seed"),
        "error": str(f.get("error") or "").splitlines()[0] if f.get("error") else "",
    } for f in failed], columns=["run_id", "environment", "controller", "seed", "error"])
    return Experiment(root=root, runs=runs.reset_index(drop=True), failed=fail,
                      grid_keys=grid_keys, source=source, grid_axes=axes, fixed_settings=fixed)


def _cell(value: Any) -> str:
    """A grid value as it reads in an environment's name: 3, 0.5, free_space, [1, 2]."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return str(value)


def read_scenario(run_dir: str | Path) -> dict[str, Any]:
    """The validated scenario of a run (`scenario.yaml`, safe-loaded), or {} when absent."""
    path = Path(run_dir) / "scenario.yaml"
    if not path.is_file():
        return {}
    try:
        return yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise AnalysisError(f"{path}: not valid YAML ({exc}); re-run that run") from exc


def read_run_summary(run_dir: str | Path) -> dict[str, Any]:
    """A run's `summary.json` as a dict ({} when absent)."""
    path = Path(run_dir) / "summary.json"
    return _read_json(path) if path.is_file() else {}


def read_trace(run_dir: str | Path, name: str, columns: Sequence[str]) -> pa.Table | None:
    """Only `columns` of a run's `<name>.parquet` (those the file has), or None when absent.

    Reading by column keeps a report over thousands of runs within memory: a 50,000-step,
    8-agent agents.parquet holds 400k rows, of which a report needs two to five columns.
    String columns stay dictionary-encoded (`read_dictionary`), so predictions cost an int32 each.
    """
    path = Path(run_dir) / f"{name}.parquet"
    if not path.is_file():
        return None
    schema = pq.read_schema(path)
    present = [c for c in columns if c in schema.names]
    dictionary = [c for c in present if pa.types.is_string(schema.field(c).type)
                  or pa.types.is_large_string(schema.field(c).type)]
    return pq.read_table(path, columns=present, read_dictionary=dictionary or None)
