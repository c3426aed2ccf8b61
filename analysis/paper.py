"""The paper's published values (analysis/paper.json) and desim's values beside them.

`load_paper` reads and checks the data file; `beside_paper` computes desim's Mann-Whitney
p-values, "≥ 95%" shares and accuracy/F1 with the functions the report uses
(`analysis.statistics.mann_whitney`, `analysis.statistics.at_least_95`,
`analysis.accuracy.accuracy_table`, `analysis.fitness.fitness_table`) and puts each beside the
paper's value of the same table, environment and column.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.fitness import fitness_table
from analysis.loading import AnalysisError, controller_order, environment_order
from analysis.statistics import at_least_95, mann_whitney

__all__ = ["PAPER_FILE", "GENERATED", "PaperError", "PaperCell", "PaperTable", "PaperText",
           "Paper", "load_paper", "paper_cell", "paper_runs", "beside_mann_whitney",
           "beside_at_least_95", "beside_accuracy", "beside_text", "beside_paper"]

#: The data file shipped with the package.
PAPER_FILE = Path(__file__).with_name("paper.json")
#: Environment (row) name of the paper's generated-environment tables, and the label the
#: generator gives every generated scenario.
GENERATED = "generated"
#: The table kinds and the unit each must state.
_UNITS = {"mann_whitney": "p-value", "at_least_95": "percent", "accuracy": "percent"}
_TEXT_UNITS = {"at_least_95_pooled": "percent", "completion": "percent"}
#: Significance level of the "same verdict" column of the Mann-Whitney tables.
ALPHA = 0.05
#: A printed bound such as "≪0.01" (far below 0.01) or "<0.01".
_BOUND = re.compile(r"\s*(≪|<)\s*([0-9]*\.?[0-9]+)\s*")


class PaperError(AnalysisError):
    """The paper data file is missing or malformed; the message names the file and the key."""


@dataclass(frozen=True)
class PaperCell:
    """One printed cell: the text as printed, its number and whether that number is a bound.

    printed: the cell as the paper prints it ("0.12", "≪0.01", "98").
    value: the number (for a bound, the bound itself).
    relation: "=" for an exact value, "≪" or "<" when the paper prints only an upper bound.
    """

    printed: str
    value: float
    relation: str

    @property
    def exact(self) -> bool:
        """True when the paper prints the value itself, not a bound."""
        return self.relation == "="


@dataclass(frozen=True)
class PaperTable:
    """One of the paper's tables: rows are environments, columns controllers or measures.

    key: the key in the data file ("table3"). number: the paper's table number. source: the
    .tex label it was read from. kind: "mann_whitney", "at_least_95" or "accuracy".
    environments: "designed" or "generated". subject: the paper's reference controller
    (Mann-Whitney) or the controller scored (accuracy); None for "≥ 95%" tables, whose columns
    name the controller. columns: column key → the paper's heading. rows: environment →
    column key → cell.
    """

    key: str
    number: int
    source: str
    caption: str
    kind: str
    environments: str
    unit: str
    meaning: str
    subject: str | None
    columns: dict[str, str]
    rows: dict[str, dict[str, PaperCell]]

    @property
    def title(self) -> str:
        """"Table 3" and so on."""
        return f"Table {self.number}"


@dataclass(frozen=True)
class PaperText:
    """Values the paper states in its text rather than a table (same fields, no rows)."""

    key: str
    source: str
    kind: str
    environments: tuple[str, ...]
    unit: str
    meaning: str
    values: dict[str, PaperCell]


@dataclass(frozen=True)
class Paper:
    """The whole data file: tables by key, text values by key, notes and the file read.

    path: the data file read. name: the paper's title. source_file: the .tex the values were
    copied from.
    """

    path: Path
    name: str
    source_file: str
    tables: dict[str, PaperTable]
    text: dict[str, PaperText]
    notes: tuple[str, ...]

    def find(self, kind: str, environments: str) -> PaperTable | None:
        """The table of a kind ("at_least_95", ...) for "designed" or "generated", if any."""
        return next((t for t in self.tables.values()
                     if t.kind == kind and t.environments == environments), None)

    @property
    def designed(self) -> list[str]:
        """Every designed-environment row the tables hold, in natural order."""
        return environment_order({env for t in self.tables.values()
                                  if t.environments == "designed" for env in t.rows})


# --------------------------------------------------------------------------------------------
# Loading and checking
# --------------------------------------------------------------------------------------------


def _fail(path: Path, where: str, rule: str) -> PaperError:
    return PaperError(f"{path}: {where}: {rule}; the values must be copied from "
                      f"shared/reference/rhgn-paper.tex as docs/analysis.md describes")


def _need(data: Mapping[str, Any], key: str, kind: type | tuple[type, ...], path: Path,
          where: str) -> Any:
    if key not in data:
        raise _fail(path, f"{where}.{key}" if where else key, "missing")
    value = data[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise _fail(path, f"{where}.{key}" if where else key,
                    f"must be {names}, got {json.dumps(value, ensure_ascii=False)}")
    if isinstance(value, (str, dict, list)) and not value:
        raise _fail(path, f"{where}.{key}" if where else key, "must not be empty")
    return value


def paper_cell(value: Any, unit: str) -> PaperCell:
    """Read one printed cell in `unit` ("p-value": 0..1, "percent": 0..100).

    A number is an exact value; a p-value may also be a printed bound "≪0.01" or "<0.01".
    Raises ValueError with the rule broken.
    """
    top = 1.0 if unit == "p-value" else 100.0
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number, printed, relation = float(value), json.dumps(value), "="
    elif isinstance(value, str) and unit == "p-value" and _BOUND.fullmatch(value):
        m = _BOUND.fullmatch(value)
        number, printed, relation = float(m.group(2)), value.strip(), m.group(1)
    else:
        bound = " or a bound such as \"≪0.01\"" if unit == "p-value" else ""
        raise ValueError(f"must be a number{bound}, got {json.dumps(value, ensure_ascii=False)}")
    if not (math.isfinite(number) and 0 <= number <= top):
        raise ValueError(f"a {unit} must lie in [0, {top:g}], got {printed}")
    return PaperCell(printed, number, relation)


def _table(key: str, data: Any, path: Path) -> PaperTable:
    where = f"tables.{key}"
    if not isinstance(data, dict):
        raise _fail(path, where, "must be a mapping")
    number = _need(data, "number", int, path, where)
    kind = _need(data, "kind", str, path, where)
    if kind not in _UNITS:
        raise _fail(path, f"{where}.kind", f"must be one of {', '.join(_UNITS)}, got {kind!r}")
    unit = _need(data, "unit", str, path, where)
    if unit != _UNITS[kind]:
        raise _fail(path, f"{where}.unit", f"a {kind} table is in {_UNITS[kind]!r}, got {unit!r}")
    envs = _need(data, "environments", str, path, where)
    if envs not in ("designed", "generated"):
        raise _fail(path, f"{where}.environments", f"must be designed or generated, got {envs!r}")
    subject = None
    if kind != "at_least_95":
        subject = _need(data, "reference" if kind == "mann_whitney" else "controller", str,
                        path, where)
    columns = _need(data, "columns", dict, path, where)
    for col, heading in columns.items():
        if kind == "at_least_95" and not re.fullmatch(r"[a-z][a-z0-9]*:[a-z][a-z0-9]*", col):
            raise _fail(path, f"{where}.columns.{col}",
                        "a ≥ 95% column is named controller:versus, e.g. rhgn:max")
        if not isinstance(heading, str) or not heading:
            raise _fail(path, f"{where}.columns.{col}", "the heading must be a non-empty string")
    rows = _need(data, "rows", dict, path, where)
    cells: dict[str, dict[str, PaperCell]] = {}
    for env, row in rows.items():
        if envs == "generated" and env != GENERATED:
            raise _fail(path, f"{where}.rows.{env}",
                        f"a generated-environment table has the single row {GENERATED!r}")
        if not isinstance(row, dict):
            raise _fail(path, f"{where}.rows.{env}", "must be a mapping of column → value")
        if set(row) != set(columns):
            missing, extra = sorted(set(columns) - set(row)), sorted(set(row) - set(columns))
            raise _fail(path, f"{where}.rows.{env}",
                        f"must have exactly the columns {', '.join(columns)}"
                        + (f" (missing {', '.join(missing)})" if missing else "")
                        + (f" (unknown {', '.join(extra)})" if extra else ""))
        cells[env] = {}
        for col in columns:
            try:
                cells[env][col] = paper_cell(row[col], unit)
            except ValueError as exc:
                raise _fail(path, f"{where}.rows.{env}.{col}", str(exc)) from None
    return PaperTable(key=key, number=number, source=_need(data, "source", str, path, where),
                      caption=_need(data, "caption", str, path, where), kind=kind,
                      environments=envs, unit=unit,
                      meaning=_need(data, "meaning", str, path, where), subject=subject,
                      columns=dict(columns), rows=cells)


def _text(key: str, data: Any, path: Path) -> PaperText:
    where = f"text.{key}"
    if not isinstance(data, dict):
        raise _fail(path, where, "must be a mapping")
    kind = _need(data, "kind", str, path, where)
    if kind not in _TEXT_UNITS:
        raise _fail(path, f"{where}.kind", f"must be one of {', '.join(_TEXT_UNITS)}, got {kind!r}")
    unit = _need(data, "unit", str, path, where)
    if unit != _TEXT_UNITS[kind]:
        raise _fail(path, f"{where}.unit", f"a {kind} value is in {_TEXT_UNITS[kind]!r}, got "
                                            f"{unit!r}")
    envs = _need(data, "environments", list, path, where)
    if not all(isinstance(e, str) and e for e in envs):
        raise _fail(path, f"{where}.environments", "must be a list of environment labels")
    values = {}
    for col, v in _need(data, "values", dict, path, where).items():
        try:
            values[col] = paper_cell(v, unit)
        except ValueError as exc:
            raise _fail(path, f"{where}.values.{col}", str(exc)) from None
    return PaperText(key=key, source=_need(data, "source", str, path, where), kind=kind,
                     environments=tuple(envs), unit=unit,
                     meaning=_need(data, "meaning", str, path, where), values=values)


def load_paper(path: str | Path | None = None) -> Paper:
    """Read and check the paper data file (default: analysis/paper.json).

    Parameters
    ----------
    path
        A JSON file in the format of analysis/paper.json; None for the shipped file.

    Returns
    -------
    Paper
        Every table (cells parsed into `PaperCell`) and text value.

    Raises
    ------
    PaperError
        The file is missing, not JSON, or breaks a rule: a missing or mistyped key, an unknown
        kind, a unit that does not fit the kind, a row without exactly the table's columns, a
        cell that is not a number in range (p-values may be a printed bound "≪0.01"), or two
        tables with one number. The message names the file and the key path.
    """
    path = Path(path) if path is not None else PAPER_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PaperError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise PaperError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _fail(path, "top level", "must be a mapping")
    fmt = _need(data, "format", int, path, "")
    if fmt != 1:
        raise _fail(path, "format", f"this version reads format 1, got {fmt}")
    tables = {key: _table(key, t, path) for key, t in _need(data, "tables", dict, path, "").items()}
    seen: dict[int, str] = {}
    for key, t in tables.items():
        if t.number in seen:
            raise _fail(path, f"tables.{key}.number", f"{t.number} is also tables.{seen[t.number]}")
        seen[t.number] = key
    text = {key: _text(key, t, path) for key, t in (data.get("text") or {}).items()}
    notes = data.get("notes") or []
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise _fail(path, "notes", "must be a list of strings")
    return Paper(path=path, name=_need(data, "paper", str, path, ""),
                 source_file=_need(data, "source_file", str, path, ""), tables=tables, text=text,
                 notes=tuple(notes))


# --------------------------------------------------------------------------------------------
# desim's values beside the paper's
# --------------------------------------------------------------------------------------------


def _is_generated(environment: str) -> bool:
    return environment == GENERATED or environment.startswith("gen-")


def paper_runs(runs: pd.DataFrame, paper: Paper, grid_keys: tuple[str, ...] = ()
               ) -> tuple[pd.DataFrame, pd.DataFrame, int]:
    """Split an experiment's runs into those the paper's designed and generated rows compare.

    Designed: runs whose environment (scenario label) is a designed row of the paper (1.1 ...
    3.2). Generated: runs labelled `generated` (the generator's label) or whose environment
    starts with `gen-`; their environment becomes `generated` so the statistics pool every
    generated instance, each instance still told apart by its scenario hash (or scenario name).
    Runs with a grid override (any of `grid_keys` set) are not the paper's environments and are
    left out.

    Returns
    -------
    designed, generated, skipped
        The two run tables and the number of runs left out for a grid override.
    """
    keep = pd.Series(True, index=runs.index)
    for key in grid_keys:
        if key in runs:
            keep &= runs[key].isna()
    skipped = int((~keep).sum())
    runs = runs[keep]
    envs = runs["environment"].astype(str)
    designed = runs[envs.isin(paper.designed)].reset_index(drop=True)
    generated = runs[envs.map(_is_generated)].copy()
    instance = generated["scenario"].astype(str)
    if "scenario_hash" in generated:
        instance = instance + ":" + generated["scenario_hash"].astype(str)
    generated["scenario_hash"] = instance
    generated["environment"] = GENERATED
    return designed, generated.reset_index(drop=True), skipped


def _same_verdict(ours: float, cell: PaperCell) -> bool:
    """Whether both p-values fall on the same side of ALPHA (a printed bound ≤ ALPHA is below)."""
    paper_low = cell.value < ALPHA if cell.exact else cell.value <= ALPHA
    return bool(ours < ALPHA) == paper_low


def beside_mann_whitney(runs: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's Mann-Whitney p-values beside a paper table of kind "mann_whitney".

    `analysis.statistics.mann_whitney(runs, table.subject)` (two-sided) per environment of
    `runs`, kept where the paper has the same environment and controller.

    Returns
    -------
    DataFrame
        table, environment, controller, n_reference, n_controller, U, desim_p, paper (as printed),
        paper_p (its number), paper_relation ("=" or the bound's sign), difference (desim − paper,
        exact paper values only), same_verdict (both below ALPHA, or both not).
    """
    cols = ["table", "environment", "controller", "n_reference", "n_controller", "U", "desim_p",
            "paper", "paper_p", "paper_relation", "difference", "same_verdict"]
    if runs.empty or table.subject not in set(runs["controller"]):
        return pd.DataFrame(columns=cols)
    rows = []
    for r in mann_whitney(runs, table.subject).itertuples(index=False):
        cell = table.rows.get(str(r.environment), {}).get(r.controller)
        if cell is None:
            continue
        rows.append({"table": table.title, "environment": r.environment,
                     "controller": r.controller, "n_reference": r.n_reference,
                     "n_controller": r.n_controller, "U": r.U, "desim_p": r.p,
                     "paper": cell.printed, "paper_p": cell.value,
                     "paper_relation": cell.relation,
                     "difference": r.p - cell.value if cell.exact else math.nan,
                     "same_verdict": _same_verdict(r.p, cell)})
    return pd.DataFrame(rows, columns=cols)


def beside_at_least_95(runs: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's "≥ 95%" shares, in percent, beside a paper table of kind "at_least_95".

    `analysis.statistics.at_least_95` over the paired instances of `runs`, for every
    controller the table's columns name (controller:versus).

    Returns
    -------
    DataFrame
        table, environment, column (controller:versus), heading (the paper's), n (instances),
        passed, desim (%), paper (%), difference (percentage points).
    """
    cols = ["table", "environment", "column", "heading", "n", "passed", "desim", "paper",
            "difference"]
    controllers = list(dict.fromkeys(c.split(":")[0] for c in table.columns))
    if runs.empty or not set(controllers) & set(runs["controller"]):
        return pd.DataFrame(columns=cols)
    share = at_least_95(runs, controllers[0], others=controllers[1:])
    rows = []
    for r in share.itertuples(index=False):
        col = f"{r.controller}:{r.versus}"
        cell = table.rows.get(str(r.environment), {}).get(col)
        if cell is None:
            continue
        rows.append({"table": table.title, "environment": r.environment, "column": col,
                     "heading": table.columns[col], "n": r.n, "passed": r.passed,
                     "desim": 100 * r.share, "paper": cell.value,
                     "difference": 100 * r.share - cell.value})
    out = pd.DataFrame(rows, columns=cols)
    order = {c: i for i, c in enumerate(table.columns)}
    envs = {e: i for i, e in enumerate(environment_order(out["environment"]))}
    return out.sort_values(["environment", "column"], key=lambda s: s.map(
        envs if s.name == "environment" else order), ignore_index=True)


def beside_accuracy(accuracy: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's accuracy and F1, in percent, beside a paper table of kind "accuracy".

    accuracy: the `analysis.accuracy.accuracy_table` of the experiment (the report's
    `accuracy` table); only the rows of the table's controller (rhgn) and environments are kept.

    Returns
    -------
    DataFrame
        table, environment, measure (a column key of the table: accuracy, f1), heading, runs,
        n (agent-steps of that environment), k (labels desim scored against; the paper's 6),
        desim (%), paper (%), difference (percentage points).
    """
    cols = ["table", "environment", "measure", "heading", "runs", "n", "k", "desim", "paper",
            "difference"]
    if accuracy is None or accuracy.empty:
        return pd.DataFrame(columns=cols)
    mine = accuracy[accuracy["controller"] == table.subject]
    rows = []
    for r in mine.itertuples(index=False):
        paper_row = table.rows.get(str(r.environment))
        if paper_row is None:
            continue
        for measure, cell in paper_row.items():
            ours = 100 * float(getattr(r, measure))
            rows.append({"table": table.title, "environment": r.environment, "measure": measure,
                         "heading": table.columns[measure], "runs": r.runs, "n": r.n, "k": r.k,
                         "desim": ours, "paper": cell.value, "difference": ours - cell.value})
    return pd.DataFrame(rows, columns=cols)


def beside_text(designed: pd.DataFrame, paper: Paper) -> pd.DataFrame:
    """desim's values beside the numbers the paper states in its text (not in a table).

    "at_least_95_pooled": the ≥ 95% share pooled over the instances of the listed environments
    (from `at_least_95`, passed / instances summed); rows only when every listed environment has
    runs. "completion": the completion rate of `analysis.fitness.fitness_table`.

    Returns
    -------
    DataFrame
        value (the key in the data file), environments, column, n, desim (%), paper (%),
        difference (percentage points), source.
    """
    cols = ["value", "environments", "column", "n", "desim", "paper", "difference", "source"]
    rows = []
    present = set(designed["environment"]) if len(designed) else set()
    for key, item in paper.text.items():
        if not set(item.environments) <= present:
            continue
        sub = designed[designed["environment"].isin(item.environments)]
        envs = ", ".join(item.environments)
        if item.kind == "at_least_95_pooled":
            ctls = list(dict.fromkeys(c.split(":")[0] for c in item.values))
            if not set(ctls) & set(sub["controller"]):
                continue
            share = at_least_95(sub, ctls[0], others=ctls[1:])
            share = share[share["environment"] != "overall"]
            for col, cell in item.values.items():
                ctl, versus = col.split(":")
                hit = share[(share["controller"] == ctl) & (share["versus"] == versus)]
                if hit.empty or set(hit["environment"]) != set(item.environments):
                    continue
                n, passed = int(hit["n"].sum()), int(hit["passed"].sum())
                rows.append({"value": key, "environments": envs, "column": col, "n": n,
                             "desim": 100 * passed / n, "paper": cell.value,
                             "difference": 100 * passed / n - cell.value, "source": item.source})
        elif item.kind == "completion":
            fit = fitness_table(sub)
            for ctl in controller_order(fit["controller"]):
                cell = item.values.get(ctl)
                got = fit[fit["controller"] == ctl]
                if cell is None or len(got) != len(item.environments):
                    continue
                n = int(got["n"].sum())
                rate = 100 * float((got["completion_rate"] * got["n"]).sum()) / n
                rows.append({"value": key, "environments": envs, "column": ctl, "n": n,
                             "desim": rate, "paper": cell.value, "difference": rate - cell.value,
                             "source": item.source})
    return pd.DataFrame(rows, columns=cols)


def beside_paper(runs: pd.DataFrame, accuracy: pd.DataFrame | None = None,
                 paper: Paper | None = None, grid_keys: tuple[str, ...] = ()
                 ) -> dict[str, pd.DataFrame]:
    """Every side-by-side table the experiment's runs allow.

    Parameters
    ----------
    runs
        `Experiment.runs`.
    accuracy
        The experiment's `accuracy_table` (None: no accuracy comparison).
    paper
        The paper data (default `load_paper()`).
    grid_keys
        `Experiment.grid_keys`: runs with an override are left out (see `paper_runs`).

    Returns
    -------
    dict
        "paper_<table key>" (e.g. "paper_table4") → the `beside_*` frame of that table, and
        "paper_text" → `beside_text`; only frames with at least one row, in table-number order.
    """
    paper = paper or load_paper()
    designed, generated, _ = paper_runs(runs, paper, grid_keys)
    out: dict[str, pd.DataFrame] = {}
    for table in sorted(paper.tables.values(), key=lambda t: t.number):
        sub = designed if table.environments == "designed" else generated
        if table.kind == "mann_whitney":
            frame = beside_mann_whitney(sub, table)
        elif table.kind == "at_least_95":
            frame = beside_at_least_95(sub, table)
        else:
            frame = beside_accuracy(accuracy, table) if table.environments == "designed" \
                else pd.DataFrame()
        if len(frame):
            out[f"paper_{table.key}"] = frame
    text = beside_text(designed, paper)
    if len(text):
        out["paper_text"] = text
    return out
