"""Where the R-HGN controller's model file is and the behaviour map beside it: what a run of
rhgn reads before it starts, checked without loading the model (validate, sweep)."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from desim.core.behaviour import behaviour_numbers
from desim.errors import DesimError

__all__ = ["PAPER_MAP", "SELECTIONS", "TOLERANCE", "check_model", "default_model_path",
           "expected_choice", "model_path", "read_behaviour_map", "read_carry", "read_selection"]

#: How an R-HGN agent turns its collection into a behaviour (`read_selection`): "label" maps
#: its most probable environment (the paper's); "expected" takes the behaviour of the best
#: expected fitness under the collection's distribution (`expected_choice`).
SELECTIONS = ("label", "expected")

#: The leniency of the robust map and of the expected rule: within 5 % of the best (the reports'
#: "≥ 95 % of f").
TOLERANCE = 0.05

#: The paper's environment → behaviour map (Table 2), used when a model has no map beside it.
PAPER_MAP = {"1.1": 1, "1.2": 2, "1.3": 1, "2.1": 1, "2.2": 1, "2.3": 3}


def default_model_path() -> str:
    """The model trained on the designed environments that ships with desim."""
    return os.path.join(os.path.dirname(__file__), "models", "rhgn-designed.npz")


def model_path(options: dict[str, Any], scenario_dir: str | None) -> str:
    """The model file a run of rhgn reads: the scenario's ``rhgn.model``, a relative path taken
    from the scenario file's directory (``scenario_dir``), else the shipped model."""
    path = options.get("model") or default_model_path()
    if not os.path.isabs(path) and scenario_dir and options.get("model"):
        path = os.path.join(scenario_dir, path)
    return path


def check_model(options: dict[str, Any], scenario_dir: str | None) -> str:
    """The model path (`model_path`) once it is known to exist and its behaviour map to be
    valid; else the one-line DesimError a run would raise. Reads the map, never the model, so
    `python -m desim validate` and a sweep make this check before anything runs."""
    path = model_path(options, scenario_dir)
    if not os.path.isfile(path):
        what = "not a file" if os.path.exists(path) else "model file not found"
        raise DesimError(f"rhgn.model: {path}: {what} (train one with `python -m desim train`)")
    read_behaviour_map(path)
    read_carry(path)
    read_selection(path)
    return path


_NO_MAP = object()   # `_map_file`'s JSON where no map file exists (a file may hold null)


def _map_file(model_path: str) -> tuple[str, Any]:
    """(path, parsed JSON) of the behaviour map beside a model; the JSON is ``_NO_MAP`` where
    there is no map. An unreadable or malformed file is a one-line DesimError naming it."""
    side = os.path.splitext(model_path)[0] + ".map.json"
    if not os.path.exists(side):
        return side, _NO_MAP
    try:
        with open(side, encoding="utf-8") as fh:
            return side, json.load(fh)
    except (OSError, ValueError) as err:
        raise DesimError(f"{side}: not a behaviour map ({' '.join(str(err).split())})") from None


def read_behaviour_map(model_path: str) -> dict[str, int]:
    """The environment → behaviour map beside a model (``<model>.map.json``), else the paper's.

    The file must hold ``{"map": {label: n}}`` with each n a behaviour number of
    a registered behaviour (`desim.core.behaviour.behaviour_numbers`); anything else is a one-line DesimError naming the file and the key.
    """
    side, data = _map_file(model_path)
    if data is _NO_MAP:
        return dict(PAPER_MAP)
    numbers = behaviour_numbers()
    known = ", ".join(str(n) for n in sorted(numbers))
    if not isinstance(data, dict) or not isinstance(data.get("map"), dict) or not data["map"]:
        got = "no map key" if not isinstance(data, dict) or "map" not in data else \
            f"got {json.dumps(data['map'])[:40]}"
        raise DesimError(f"{side}: map: must be a mapping of environment label to behaviour "
                         f"number ({known}), {got}")
    out: dict[str, int] = {}
    for label, number in data["map"].items():
        if isinstance(number, bool) or not isinstance(number, int) or number not in numbers:
            raise DesimError(f"{side}: map.{label}: must be a behaviour number ({known}), "
                             f"got {json.dumps(number)[:40]}")
        out[str(label)] = number
    return out


def valid_carry(value: object) -> bool:
    """Whether ``value`` is a carry (`RHGNController._reselect`): a number in [0, 1), not a bool.
    The one rule behind every carry check: the behaviour map's (`read_carry`), ``desim train
    --carry`` and the controller's options (the scenario schema states it as ``ge=0, lt=1``)."""
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and 0.0 <= value < 1.0)


def read_carry(model_path: str) -> float:
    """The ``carry`` a model's behaviour map declares (``<model>.map.json``: the fraction of its
    collection an R-HGN agent keeps at a selection, `RHGNController._reselect`); 0 (the paper's
    clearing) when the map or the key is absent. Anything but a number in [0, 1) is a one-line
    DesimError naming the file and the key."""
    side, data = _map_file(model_path)
    value = data.get("carry", 0.0) if isinstance(data, dict) else 0.0
    if not valid_carry(value):
        raise DesimError(f"{side}: carry: must be a number in [0, 1), got {json.dumps(value)[:40]}")
    return float(value)


def read_selection(model_path: str) -> tuple[str, dict[str, dict[int, float]] | None]:
    """The selection rule a model's behaviour map declares (``select``, default "label": the
    paper's) and its ``fitness`` table {label: {behaviour number: median fitness of that MB's
    training runs}} (written by ``desim train``; None where the map has none), which "expected"
    needs. A table must give every label of the map the same behaviour numbers, each a
    registered behaviour, with finite numbers; anything else is a one-line DesimError naming
    the file and the key."""
    side, data = _map_file(model_path)
    select = data.get("select", "label") if isinstance(data, dict) else "label"
    if select not in SELECTIONS:
        raise DesimError(f"{side}: select: must be one of {', '.join(SELECTIONS)}, got "
                         f"{json.dumps(select)[:40]}")
    table = data.get("fitness") if isinstance(data, dict) else None
    if table is None and select == "label":
        return "label", None
    labels = list(read_behaviour_map(model_path))
    if not isinstance(table, dict) or sorted(table) != sorted(labels):
        raise DesimError(f"{side}: fitness: must map every label of the map "
                         f"({', '.join(labels)}) to {{behaviour number: median fitness}}")
    numbers = behaviour_numbers()
    out: dict[str, dict[int, float]] = {}
    first: list[int] | None = None
    for label in labels:
        row = table[label]
        try:
            got = {int(b): float(v) for b, v in row.items()
                   if not isinstance(v, bool) and isinstance(v, (int, float))}
        except (AttributeError, TypeError, ValueError):
            got = {}
        if (not got or len(got) != len(row) or any(b not in numbers for b in got)
                or not all(np.isfinite(list(got.values())))
                or (first is not None and sorted(got) != first)):
            raise DesimError(f"{side}: fitness.{label}: must map the same behaviour numbers "
                             f"as every other label to finite numbers, got "
                             f"{json.dumps(row)[:60]}")
        first = sorted(got)
        out[label] = got
    return select, out


def expected_choice(proba: np.ndarray, fitness: np.ndarray,
                    tolerance: float = TOLERANCE) -> np.ndarray:
    """(m,) column of ``fitness`` (k labels, B behaviours) each row of ``proba`` (m, k: an
    agent's mean collection) selects: the robust map's rule applied to the expected fitness
    E = proba @ fitness. Of the behaviours within ``tolerance``·|E_max| of the best E, the one
    with the highest mean fitness over the k labels (ties: the lower column). For a collection
    certain of one label this is that label's robust map entry
    (`desim.experiments.training.derive_map`)."""
    expected = proba @ fitness
    top = expected.max(axis=1, keepdims=True)
    near = expected >= top - tolerance * np.abs(top)
    overall = fitness.mean(axis=0)
    return np.argmax(np.where(near, overall, -np.inf), axis=1)
