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

from analysis.loading import AnalysisError, environment_order

__all__ = ["PAPER_FILE", "GENERATED", "PaperError", "PaperCell", "PaperTable", "PaperText",
           "Paper", "load_paper", "paper_cell"]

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


