"""Scenario field types and limits: units, size limits, the scalar validators that give
one-line rules, and the registry checks for named components."""

from __future__ import annotations

import math
import re
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
)
from pydantic_core import PydanticCustomError

from desim.scenario.errors import (
    _did_you_mean,
    _show,
)

__all__ = ['Arena', 'Db', 'Dbm', 'MAX_AGENTS', 'MAX_ARENA_M', 'MAX_BUFFER', 'MAX_JAMMERS', 'MAX_NAME', 'MAX_NODES', 'MAX_PACKETS', 'MAX_STAGES', 'MAX_STEPS', 'MAX_WALL_SEGMENTS', 'MAX_WAYPOINTS', 'Metres', 'NodeId', 'Point', 'TRAFFIC_SUM_TOLERANCE']


# Domain aliases for signatures: units live in the name.
Metres = float

Dbm = float

Db = float

NodeId = str

Point = tuple[float, float]

#: Size limits (docs/scenario-reference.md, "Limits"), checked at validation so that a run
#: never starts what it cannot finish. They are far above the paper's scale (8 agents, 50,000
#: steps, 1,000 packets, a handful of walls); memory for a large swarm is estimated again when
#: a run starts (desim.core.simulation), against the memory this machine has free.
MAX_STEPS = 10_000_000

MAX_AGENTS = 10_000

MAX_BUFFER = 100_000

MAX_PACKETS = 10_000_000      # per run, summed over stages

MAX_WALL_SEGMENTS = 10_000

MAX_NODES = 1_000

MAX_JAMMERS = 1_000

MAX_STAGES = 1_000

MAX_WAYPOINTS = 10_000        # per node and stage

MAX_ARENA_M = 1_000_000.0     # width and height

MAX_NAME = 64                 # characters of a name (it becomes part of directory names)

#: Outs (and ins) of a stage must sum to 100 within this many percentage points, so that
#: 33/33/33 is accepted. The traffic model normalises by the actual sum.
TRAFFIC_SUM_TOLERANCE = 1.0

# PyYAML implements YAML 1.1, which reads 5e4 (no dot) as a string; accept exactly that form.
_SCIENTIFIC = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def _is_number(v: Any) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)) or (
        isinstance(v, str) and bool(_SCIENTIFIC.match(v))
    )


def _number(v: Any) -> Any:
    """Before-validator for floats: numbers only (pydantic's lax mode would take true and '3')."""
    if not _is_number(v):
        raise PydanticCustomError("number_type", "must be a number, got {got}", {"got": _show(v)})
    return float(v) if isinstance(v, str) else v


def _integer(v: Any) -> Any:
    """Before-validator for ints: integral numbers only (50000.0 and 5e4 are fine, true is not)."""
    if _is_number(v):
        f = float(v) if isinstance(v, str) else v
        if isinstance(f, int) or (math.isfinite(f) and f.is_integer()):
            return int(f)
    raise PydanticCustomError("integer_type", "must be an integer, got {got}", {"got": _show(v)})


def _ident(v: Any) -> Any:
    """Before-validator for node/jammer ids: YAML reads `id: 1` as an int; ids are strings."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    if not isinstance(v, str):
        raise PydanticCustomError("ident", "must be an id (a string), got {got}", {"got": _show(v)})
    return v


def _label(v: Any) -> Any:
    """Before-validator for labels: YAML reads `label: 1.1` as a float; labels are strings."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return str(v)
    return v

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def _name(v: Any) -> Any:
    """Before-validator for names that become parts of result directory names."""
    if not isinstance(v, str):
        raise PydanticCustomError("name", "must be a string, got {got}", {"got": _show(v)})
    if len(v) > MAX_NAME:
        raise PydanticCustomError("name", "must be at most {n} characters (it names result "
                                  "directories), got {k}", {"n": MAX_NAME, "k": len(v)})
    if not _NAME_RE.match(v):
        raise PydanticCustomError(
            "name",
            "must start with a letter or digit and contain only letters, digits, '.', '_' and '-'"
            " (it names result directories), got {got}",
            {"got": _show(v)},
        )
    return v


def _point(v: Any) -> Any:
    """Before-validator for points [x, y] in metres."""
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(c) for c in v):
        return tuple(float(c) for c in v)
    raise PydanticCustomError("point", "must be a point [x, y] in metres, got {got}", {"got": _show(v)})


def _corners(v: Any) -> Any:
    """Before-validator for a rectangle [[x0, y0], [x1, y1]]."""
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return tuple(v)
    raise PydanticCustomError(
        "corners", "must be two corners [[x0, y0], [x1, y1]] in metres, got {got}", {"got": _show(v)}
    )

_Num = Annotated[float, BeforeValidator(_number)]

_Int = Annotated[int, BeforeValidator(_integer)]

_Id = Annotated[str, BeforeValidator(_ident), Field(min_length=1)]

_Name = Annotated[str, BeforeValidator(_name)]

_Point = Annotated[tuple[float, float], BeforeValidator(_point)]

_Rect = Annotated[tuple[_Point, _Point], BeforeValidator(_corners)]

_Percent = Annotated[_Num, Field(ge=0, le=100)]


def _known_controller(v: str) -> str:
    """After-validator: a controller desim knows (built in, or registered by the user)."""
    from desim.core.behaviour import check_controller

    problem = check_controller(v)
    if problem is not None:
        raise PydanticCustomError("controller", "{rule}", {"rule": problem})
    return v


class _Frozen(BaseModel):
    """Base of every file model: unknown keys are errors, values are immutable and finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _form_error(rule: str) -> PydanticCustomError:
    return PydanticCustomError("form", "{rule}", {"rule": rule})


class Arena(_Frozen):
    """The rectangle [0, width] × [0, height], metres, origin bottom-left."""

    width: Annotated[_Num, Field(gt=0, le=MAX_ARENA_M)] = 100.0
    height: Annotated[_Num, Field(gt=0, le=MAX_ARENA_M)] = 100.0

    def contains(self, p: Point) -> bool:
        """True if point p (metres) lies in the arena, boundary included."""
        return 0.0 <= p[0] <= self.width and 0.0 <= p[1] <= self.height


def _registered(group: str, what: str):
    """An after-validator: the value names a component of registry ``group`` (built in, or
    from an installed plug-in); the rule reads ``'x' is not a <what> (did you mean ...)``."""
    def check(v: str) -> str:
        from desim.core import registry

        known = registry.names(group)
        if v not in known:
            guess = _did_you_mean(v, known)
            hint = f" (did you mean {guess!r}?)" if guess else ""
            raise PydanticCustomError("controller", "{rule}",
                                      {"rule": f"{v!r} is not a {what}{hint}; known: {', '.join(known)}"})
        return v

    return check

_known_mac = _registered("desim.mac", "MAC")

_known_model = _registered("desim.propagation", "path-loss model")

#: Radio keys that are left out of the canonical form at these values (see Radio).
_MODEL_DEFAULTS = {"model": "log_distance", "frequency_hz": 2.4e9, "antenna_height_m": 0.2}
