"""Study files: a base scenario, controllers, seeds and a grid of dotted-key overrides."""

from __future__ import annotations

import copy
import itertools
import os
import re
import typing
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

# The schema walk and the error wording are shared with the scenario layer on purpose: an override
# key is checked against the same schema and reads the same way as a key in a scenario file.
from desim.core.seeds import SEED_MAX
from desim.scenario.errors import (
    ScenarioError,
    _did_you_mean,
    _first_error,
    _is_model,
    _located,
    _model_keys,
    _schema_child,
    _show,
    _unwrap,
)
from desim.scenario.fields import _form_error, _Frozen, _Name
from desim.scenario.loading import (
    load_scenario,
    parse_scenario,
    read_mapping,
    scenario_to_dict,
)
from desim.scenario.schema import Scenario

__all__ = ["RunSpec", "Study", "StudyError", "apply_overrides", "check_run_inputs", "load_study",
           "parse_study"]


class StudyError(ScenarioError):
    """A study file breaks a rule (``study.yaml: grid.swarm.size: ...``); a ScenarioError too."""


# --------------------------------------------------------------------------------------------
# Dotted keys
# --------------------------------------------------------------------------------------------

_PIECE = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")


def _parse_key(key: str) -> list[str | int] | None:
    """``stages[1].traffic.A.out`` -> ['stages', 1, 'traffic', 'A', 'out']; None if malformed."""
    tokens: list[str | int] = []
    for piece in key.split("."):
        m = _PIECE.fullmatch(piece)
        if m is None:
            return None
        tokens.append(m.group(1))
        tokens.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return tokens


def _key_text(tokens: list[str | int]) -> str:
    return "".join(f"[{t}]" if isinstance(t, int) else f".{t}" for t in tokens).lstrip(".")


def _grid_key(v: str) -> str:
    """After-validator for grid keys: they must parse as dotted key paths."""
    if _parse_key(v) is None:
        raise PydanticCustomError(
            "grid_key", "{got} is not a key path like radio.path_loss_exponent or jammers[0].power_dbm",
            {"got": _show(v)},
        )
    return v


# --------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------


def _set(data: dict[str, Any], key: str, value: Any, source: str) -> None:
    """Set one dotted key in place, walking the scenario schema beside the data.

    Missing mappings on the way are created (a base file may omit ``radio``); unknown keys of the
    schema and indices past a list's end are errors naming ``grid.<key>``.
    """
    tokens = _parse_key(key)
    where = f"grid.{key}"
    if tokens is None:
        raise StudyError(source, where, "not a key path like radio.path_loss_exponent or jammers[0].power_dbm")
    ann: Any = Scenario
    cur: Any = data
    for i, tok in enumerate(tokens):
        last = i == len(tokens) - 1
        here = _key_text(tokens[:i]) or "the scenario"
        if isinstance(tok, int):
            if not isinstance(cur, list):
                kind = "a mapping" if isinstance(cur, dict) else "a single value"
                raise StudyError(source, where, f"{here} is {kind}, not a list")
            if tok >= len(cur):
                name = next((t for t in reversed(tokens[:i]) if isinstance(t, str)), "entries")
                raise StudyError(source, where, f"index {tok} out of range ({len(cur)} {name})")
        else:
            if isinstance(cur, list):
                raise StudyError(source, where, f"{here} is a list: index it, e.g. {here}[0].{tok}")
            if not isinstance(cur, dict):
                raise StudyError(source, where, f"{here} is not a mapping (it is {_show(cur)})")
            if _is_model(ann) and tok not in _model_keys(ann):
                guess = _did_you_mean(tok, _model_keys(ann))
                hint = f"did you mean {guess!r}?" if guess else f"allowed: {', '.join(_model_keys(ann))}"
                raise StudyError(source, where, f"unknown key {tok!r} ({hint})")
        ann, _, _ = _schema_child(ann, tok)
        if last:
            cur[tok] = copy.deepcopy(value)
            return
        nxt = cur[tok] if isinstance(tok, int) else cur.get(tok)
        if nxt is None:
            # A key the base file leaves to its default: start from an empty mapping or list, so a
            # following index reports "0 <things>" rather than "null is not a list" - but only
            # where the schema holds a container there (rhgn.model is a string, not a mapping).
            bare = _unwrap(ann)[0]
            is_list = typing.get_origin(bare) in (tuple, list)
            is_mapping = _is_model(bare) or typing.get_origin(bare) is dict
            there = _key_text(tokens[: i + 1])
            if isinstance(tokens[i + 1], int):
                if not is_list:
                    kind = "a mapping" if is_mapping else "a single value"
                    raise StudyError(source, where, f"{there} is {kind}, not a list")
                nxt = []
            else:
                if is_list:
                    raise StudyError(source, where, f"{there} is a list: index it, e.g. {there}[0].{tokens[i + 1]}")
                if not is_mapping:
                    raise StudyError(source, where, f"{there} holds a single value, not a mapping")
                nxt = {}
            cur[tok] = nxt
        cur = nxt


def _relabel(err: ScenarioError, overrides: dict[str, Any], source: str, note: str) -> StudyError:
    """Re-state an error of the overridden scenario in terms of the study file's grid keys."""
    path = err.path or ""
    keys = {k: _key_text(_parse_key(k) or [k]) for k in overrides}
    for k, canon in keys.items():
        if path == canon or path.startswith(canon + ".") or path.startswith(canon + "["):
            return StudyError(source, f"grid.{path}", err.rule + note)
    # The error lies outside every overridden key (e.g. a smaller arena leaves a node outside):
    # name the override(s) that caused it, then the scenario's own path and rule.
    related = [k for k, c in keys.items() if path and (c.startswith(path + ".") or c.startswith(path + "["))]
    culprits = related or list(overrides)
    which = ", ".join(f"grid.{k}={_show(overrides[k])}" for k in culprits)
    return StudyError(source, which, (f"{path}: {err.rule}" if path else err.rule) + note)


def _apply(
    data: dict[str, Any], overrides: dict[str, Any], source: str, scenario_path: str | None = None
) -> tuple[dict[str, Any], Scenario]:
    out = copy.deepcopy(data)
    note = f" (in scenario {scenario_path})" if scenario_path else ""
    for key, value in overrides.items():
        try:
            _set(out, key, value, source)
        except StudyError as exc:
            if not note:
                raise
            raise StudyError(exc.source, exc.path, exc.rule + note) from None
    try:
        sc = parse_scenario(out, source=source)
    except ScenarioError as exc:
        raise _relabel(exc, overrides, source, note) from None
    return out, sc


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any], source: str) -> dict[str, Any]:
    """Return a copy of scenario ``data`` with dotted-key ``overrides`` set, validated.

    Keys look like ``radio.path_loss_exponent``, ``jammers[0].power_dbm``, ``swarm.size``,
    ``stages[1].traffic.A.out``. ``source`` names the study file: every error is one line
    ``SOURCE: grid.<key>: rule`` (a StudyError). ``data`` is not modified.
    """
    return _apply(data, overrides, source)[0]


# --------------------------------------------------------------------------------------------
# Study model and expansion
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: a validated scenario (overrides applied), controller and run seed."""

    scenario: Scenario
    scenario_path: str  # the scenario file, resolved against the study file's directory
    controller: str
    seed: int
    grid: dict[str, Any] = field(default_factory=dict)  # this run's override values, {} if none


def check_run_inputs(specs: typing.Iterable[RunSpec]) -> None:
    """Raise the one-line DesimError the first of ``specs`` to fail on its controller's inputs
    would raise (`desim.core.behaviour.check_controller_inputs`: for rhgn, a missing model file
    or a bad behaviour map), before anything runs. Each distinct controller, options and
    scenario directory is checked once; runs of one grid point share their scenario's options."""
    import json

    from desim.core.behaviour import check_controller_inputs, controller_options

    options: dict[int, tuple[dict[str, Any], str]] = {}
    seen: set[tuple[str, str, str | None]] = set()
    for spec in specs:
        if id(spec.scenario) not in options:
            opts = controller_options(spec.scenario)
            options[id(spec.scenario)] = (opts, json.dumps(opts, sort_keys=True, default=str))
        opts, text = options[id(spec.scenario)]
        where = os.path.dirname(os.path.abspath(spec.scenario_path)) if spec.scenario_path else None
        if (spec.controller, text, where) not in seen:
            seen.add((spec.controller, text, where))
            check_controller_inputs(spec.controller, opts, where)


#: Limits of a study (docs/experiments.md, "Limits"): seeds per study, grid points, and runs.
MAX_SEEDS = 100_000
MAX_GRID_POINTS = 10_000
MAX_RUNS = 100_000


def _seeds(v: Any) -> Any:
    """Before-validator: a count n (-> 0..n-1) or an explicit list of distinct seeds 0..2**63-1."""
    if isinstance(v, int) and not isinstance(v, bool):
        if v < 1:
            raise PydanticCustomError("seeds", "a seed count must be >= 1, got {got}", {"got": _show(v)})
        if v > MAX_SEEDS:
            raise PydanticCustomError("seeds", "a seed count must be at most {n}, got {got} "
                                      "(limit; docs/experiments.md#limits)", {"n": MAX_SEEDS, "got": _show(v)})
        return tuple(range(v))
    if isinstance(v, list) and v:
        if len(v) > MAX_SEEDS:
            raise PydanticCustomError("seeds", "at most {n} seeds, got {k} (limit; "
                                      "docs/experiments.md#limits)", {"n": MAX_SEEDS, "k": len(v)})
        for i, s in enumerate(v):
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= SEED_MAX:
                raise PydanticCustomError(
                    "seeds", "seeds[{i}] must be an integer 0..2**63-1, got {got}", {"i": i, "got": _show(s)}
                )
        if len(set(v)) != len(v):
            dup = next(s for i, s in enumerate(v) if s in v[:i])
            raise PydanticCustomError("seeds", "seed {got} is listed twice", {"got": _show(dup)})
        return tuple(v)
    raise PydanticCustomError(
        "seeds", "must be a count (e.g. 20 for seeds 0..19) or a non-empty list of seeds, got {got}",
        {"got": _show(v)},
    )


def _distinct(v: tuple[str, ...]) -> tuple[str, ...]:
    for i, s in enumerate(v):
        if s in v[:i]:
            raise PydanticCustomError("unique", "{got} is listed twice", {"got": _show(s)})
    return v


_Str = Annotated[str, Field(min_length=1)]


def _known_controller(v: str) -> str:
    from desim.core.behaviour import check_controller

    problem = check_controller(v)
    if problem is not None:
        raise PydanticCustomError("controller", "{rule}", {"rule": problem})
    return v


class Study(_Frozen):
    """A validated study file. Build with ``load_study`` (paths resolve against its directory)."""

    study: _Name
    description: str = ""
    scenario: _Str | None = None
    scenarios: Annotated[tuple[_Str, ...], Field(min_length=1), AfterValidator(_distinct)] | None = None
    controllers: Annotated[tuple[Annotated[_Str, AfterValidator(_known_controller)], ...],
                           Field(min_length=1), AfterValidator(_distinct)]
    seeds: Annotated[tuple[int, ...], BeforeValidator(_seeds)]
    grid: dict[Annotated[str, AfterValidator(_grid_key)], Annotated[tuple[Any, ...], Field(min_length=1)]] = {}

    _source: str = PrivateAttr("<study>")
    _base_dir: str = PrivateAttr(".")

    @model_validator(mode="after")
    def _one_source(self) -> Study:
        if (self.scenario is None) == (self.scenarios is None):
            raise _form_error("give either scenario (one file) or scenarios (a list of files)")
        points = 1
        for values in self.grid.values():
            points *= len(values)
        if points > MAX_GRID_POINTS:
            raise _form_error(f"grid: {points:,} grid points; at most {MAX_GRID_POINTS:,} are "
                              "allowed (limit; docs/experiments.md#limits)")
        if self.n_runs > MAX_RUNS:
            raise _form_error(f"{self.n_runs:,} runs (grid points x scenarios x controllers x "
                              f"seeds); at most {MAX_RUNS:,} are allowed (limit; "
                              "docs/experiments.md#limits)")
        return self

    @property
    def scenario_files(self) -> tuple[str, ...]:
        """The scenario paths as written in the study file."""
        return (self.scenario,) if self.scenario is not None else tuple(self.scenarios or ())

    @property
    def scenario_paths(self) -> tuple[str, ...]:
        """The scenario paths resolved against the study file's directory."""
        return tuple(os.path.normpath(os.path.join(self._base_dir, p)) for p in self.scenario_files)

    @property
    def n_runs(self) -> int:
        """Number of runs ``expand()`` returns: grid points × scenarios × controllers × seeds."""
        points = 1
        for values in self.grid.values():
            points *= len(values)
        return points * len(self.scenario_files) * len(self.controllers) * len(self.seeds)

    def expand(self) -> list[RunSpec]:
        """Every run of the study, in a fixed order.

        Order: grid points (``itertools.product`` over grid keys in file order, last key fastest),
        then scenarios, then controllers, then seeds (fastest). Each base scenario is loaded and
        validated once (errors name the scenario file); each grid point's overrides are applied
        and validated (errors name the study file and ``grid.<key>``). Runs of one grid point and
        scenario share one Scenario object.
        """
        bases: list[tuple[str, dict[str, Any], Scenario]] = []
        for i, resolved in enumerate(self.scenario_paths):
            key = "scenario" if self.scenario is not None else f"scenarios[{i}]"
            if not os.path.isfile(resolved):
                raise StudyError(self._source, key, f"scenario file not found: {resolved}")
            base = load_scenario(resolved)
            bases.append((resolved, scenario_to_dict(base), base))
        keys = list(self.grid)
        many = len(bases) > 1
        runs: list[RunSpec] = []
        for combo in itertools.product(*(self.grid[k] for k in keys)):
            point = dict(zip(keys, combo))
            for resolved, data, base in bases:
                sc = _apply(data, point, self._source, resolved if many else None)[1] if point else base
                for controller in self.controllers:
                    for seed in self.seeds:
                        runs.append(RunSpec(sc, resolved, controller, seed, dict(point)))
        return runs


def parse_study(data: dict[str, Any], source: str = "<study>", base_dir: str = ".") -> Study:
    """Validate plain data into a Study; scenario paths resolve against ``base_dir``."""
    if not isinstance(data, dict):
        raise StudyError(source, None, "top level must be a mapping of keys")
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        first = _first_error(exc)
        path, rule = _located(first, Study)
        loc = first["loc"]
        if len(loc) >= 2 and loc[0] == "grid" and loc[1] != "[key]":
            # A grid key is itself a dotted path: show it as written, grid.swarm.size.
            path = f"grid.{loc[1]}" + "".join(f"[{t}]" for t in loc[2:] if isinstance(t, int))
        raise StudyError(source, path, rule) from None
    study._source = source
    study._base_dir = base_dir
    return study


def load_study(path: str | os.PathLike[str]) -> Study:
    """Read and validate a study YAML file (the scenario files are read by ``expand``)."""
    source = str(path)
    return parse_study(read_mapping(path), source=source, base_dir=os.path.dirname(source) or ".")
