"""Scenario files: schema, loading, validation, canonical form and hash.

The models mirror the file format (docs/scenario-reference.md); cross-reference and geometric
rules run once the schema holds. Every problem becomes one `ScenarioError` line
``FILE: key.path: rule``, worded by desim.scenario.errors (re-exported here).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_serializer,
    model_validator,
)
from pydantic_core import PydanticCustomError
from shapely import box, union_all
from shapely.geometry import LineString, Polygon
from shapely.geometry import Point as _ShapelyPoint
from shapely.geometry.base import BaseGeometry

from desim.core.seeds import SEED_MAX
from desim.scenario.errors import (
    ScenarioError,
    _did_you_mean,
    _from_validation_error,
    _ids,
    _key_piece,
    _num,
    _pt,
    _show,
    _type_word,
)

__all__ = [
    "Arena",
    "Db",
    "Dbm",
    "Jammer",
    "MacSettings",
    "Metres",
    "Node",
    "NodeId",
    "NodeTraffic",
    "Point",
    "Radio",
    "RhgnSettings",
    "Scenario",
    "ScenarioError",
    "Stage",
    "StartRegion",
    "Swarm",
    "TRAFFIC_SUM_TOLERANCE",
    "Wall",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
    "read_mapping",
    "scenario_hash",
    "scenario_to_dict",
]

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


# --------------------------------------------------------------------------------------------
# Scalar validators
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Models: one per mapping of the file format (docs/scenario-reference.md)
# --------------------------------------------------------------------------------------------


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


class Radio(_Frozen):
    """Radio channel: propagation, shadowing, noise, reception and carrier-sense parameters."""

    tx_power_dbm: _Num = 12.0
    path_loss_exponent: Annotated[_Num, Field(gt=0)] = 2.5
    reference_distance_m: Annotated[_Num, Field(gt=0)] = 1.0
    reference_loss_db: Annotated[_Num, Field(ge=0)] = 40.05
    shadowing_sigma_db: Annotated[_Num, Field(ge=0)] = 3.0
    shadowing: Literal["per_transmission", "per_link"] = "per_transmission"
    noise_floor_dbm: _Num = -100.0
    sensitivity_dbm: _Num = -65.0
    snir_threshold_db: _Num = 10.0
    carrier_sense_dbm: _Num = -68.0
    backoff_slots: Annotated[_Int, Field(ge=1)] = 16
    # The path-loss model (desim.core.registry group desim.propagation) and the parameters the
    # non-default models use. Written out (and so hashed) only when not at their defaults, so
    # every scenario of the default model keeps its content hash and its run ids.
    model: Annotated[str, Field(min_length=1), AfterValidator(_known_model)] = "log_distance"
    frequency_hz: Annotated[_Num, Field(gt=0)] = 2.4e9
    antenna_height_m: Annotated[_Num, Field(gt=0)] = 0.2

    @model_serializer(mode="wrap")
    def _drop_default_model(self, handler: Any) -> dict[str, Any]:
        out = handler(self)
        for key, default in _MODEL_DEFAULTS.items():
            if out.get(key) == default:
                out.pop(key)
        return out


_MAC_DEFAULTS = {"kind": "csma", "transmit_probability": 0.5, "tdma_frame": None}


class MacSettings(_Frozen):
    """Medium access (radio.mac): ``kind`` csma (the default), aloha or tdma, or a plug-in.

    Written out (and hashed) only where a key differs from its default, so scenarios that keep
    CSMA keep their hash and run ids.
    """

    kind: Annotated[str, Field(min_length=1), AfterValidator(_known_mac)] = "csma"
    transmit_probability: Annotated[_Num, Field(gt=0, le=1)] = 0.5   # aloha
    tdma_frame: Annotated[_Int, Field(ge=1, le=100_000)] | None = None  # tdma; None: devices

    @model_serializer(mode="wrap")
    def _drop_defaults(self, handler: Any) -> dict[str, Any]:
        return {k: v for k, v in handler(self).items() if _MAC_DEFAULTS.get(k, object()) != v}


class StartRegion(_Frozen):
    """Where agents start: a disc (``center`` + ``radius``) or a rectangle (``rect``), metres."""

    center: _Point | None = None
    radius: Annotated[_Num, Field(gt=0)] | None = None
    rect: _Rect | None = None

    @model_validator(mode="after")
    def _one_form(self) -> StartRegion:
        if self.rect is not None:
            if self.center is not None or self.radius is not None:
                raise _form_error("give either center and radius, or rect, not both")
            (x0, y0), (x1, y1) = self.rect
            if not (x0 < x1 and y0 < y1):
                raise _form_error(
                    f"rect must be [[x0, y0], [x1, y1]] with x0 < x1 and y0 < y1, got {_show(self.rect)}"
                )
        elif self.center is None or self.radius is None:
            raise _form_error("give center and radius (a disc), or rect (a rectangle)")
        return self

    @model_serializer(mode="wrap")
    def _drop_unused_form(self, handler: Any) -> dict[str, Any]:
        # Only the form in use is written, so a dumped file reads like a hand-written one.
        return {k: v for k, v in handler(self).items() if v is not None}

    @property
    def kind(self) -> Literal["circle", "rect"]:
        """``"circle"`` or ``"rect"``."""
        return "rect" if self.rect is not None else "circle"

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the region, metres."""
        if self.rect is not None:
            (x0, y0), (x1, y1) = self.rect
            return (x0, y0, x1, y1)
        assert self.center is not None and self.radius is not None
        (cx, cy), r = self.center, self.radius
        return (cx - r, cy - r, cx + r, cy + r)

    def geometry(self) -> BaseGeometry:
        """The region as a shapely polygon (a disc is a 64-gon)."""
        if self.rect is not None:
            return box(*self.bounds)
        assert self.center is not None and self.radius is not None
        with np.errstate(all="ignore"):  # see Scenario.free_start_region
            return _ShapelyPoint(self.center).buffer(self.radius, quad_segs=16)


_DEFAULT_START = StartRegion(center=(15.0, 50.0), radius=5.0)


class Swarm(_Frozen):
    """The robot swarm: size, start region and per-agent limits."""

    size: Annotated[_Int, Field(ge=1, le=MAX_AGENTS)] = 8
    start: StartRegion = _DEFAULT_START
    max_speed: Annotated[_Num, Field(gt=0)] = 0.22  # m/s
    buffer: Annotated[_Int, Field(ge=1, le=MAX_BUFFER)] = 10  # packets
    lidar_range: Annotated[_Num, Field(gt=0)] = 4.0  # m
    collision_radius: Annotated[_Num, Field(ge=0)] = 0.2  # m


class Node(_Frozen):
    """A network node (packet origin/destination); mobile along its stage's waypoints."""

    id: _Id
    position: _Point


class Wall(_Frozen):
    """A wall: a segment (``start``, ``end``) or a ``polyline``; each crossing costs attenuation_db."""

    start: _Point | None = None
    end: _Point | None = None
    polyline: Annotated[tuple[_Point, ...], Field(min_length=2, max_length=MAX_WALL_SEGMENTS + 1)] | None = None
    attenuation_db: Annotated[_Num, Field(ge=0)]

    @model_validator(mode="after")
    def _one_form(self) -> Wall:
        if self.polyline is not None:
            if self.start is not None or self.end is not None:
                raise _form_error("give either start and end, or polyline, not both")
        elif self.start is None or self.end is None:
            raise _form_error("give start and end (a segment), or polyline (a list of points)")
        return self

    @model_serializer(mode="wrap")
    def _drop_unused_form(self, handler: Any) -> dict[str, Any]:
        return {k: v for k, v in handler(self).items() if v is not None}

    @property
    def points(self) -> tuple[Point, ...]:
        """The wall's vertices in order (2 for a segment), metres."""
        if self.polyline is not None:
            return self.polyline
        assert self.start is not None and self.end is not None
        return (self.start, self.end)


class Jammer(_Frozen):
    """A continuous point-source jammer, active in the stages that list it."""

    id: _Id
    position: _Point
    power_dbm: _Num


class NodeTraffic(_Frozen):
    """A node's share of a stage's packets: ``out`` as origin, ``in`` as destination, percent.

    The YAML key ``in`` is a Python keyword: the attribute is ``in_``; construct with
    ``NodeTraffic(**{"in": 50})`` or ``NodeTraffic.model_validate({"in": 50})``.
    """

    out: _Percent = 0.0
    in_: Annotated[_Percent, Field(alias="in")] = 0.0


class Stage(_Frozen):
    """One stage: its packets, traffic percentages, active jammers and node waypoints."""

    packets: Annotated[_Int, Field(ge=1, le=MAX_PACKETS)] = 1000
    traffic: dict[_Id, NodeTraffic]
    jammers_active: tuple[_Id, ...] = ()
    waypoints: dict[_Id, Annotated[tuple[_Point, ...], Field(min_length=1, max_length=MAX_WAYPOINTS)]] = {}


class RhgnSettings(_Frozen):
    """R-HGN controller settings (used only by the ``rhgn`` controller).

    ``model`` is a model file path as written; the runner resolves a relative path against the
    scenario file's directory.
    """

    model: Annotated[str, Field(min_length=1)] | None = None
    mode: Literal["exact", "nearest", "fallback"] | None = None   # None: the model file's
    initial_behaviour: Literal["mb1", "mb2", "mb3"] = "mb1"
    share_every: Annotated[_Int, Field(ge=1)] = 10  # steps
    # beacon: the belief rides on the agent's beacon (no data slot, DESIGN §4.12); frame: a
    # dedicated broadcast that replaces that step's data transmission and contends like data
    share: Literal["beacon", "frame"] = "beacon"
    select_every: Annotated[_Int, Field(ge=1)] = 500  # steps


class Scenario(_Frozen):
    """A validated scenario file. Build with ``load_scenario`` or ``parse_scenario``.

    Models are frozen; the mappings inside (``Stage.traffic``, ``Stage.waypoints``) are plain
    dicts and must be treated as read-only.
    """

    name: _Name
    label: Annotated[Annotated[str, Field(min_length=1)] | None, BeforeValidator(_label)] = None
    description: str = ""
    seed: Annotated[_Int, Field(ge=0, le=SEED_MAX)] = 0
    steps: Annotated[_Int, Field(ge=1, le=MAX_STEPS)] = 50000
    step_seconds: Annotated[_Num, Field(gt=0)] = 0.1
    arena: Arena = Arena()
    radio: Radio = Radio()
    swarm: Swarm = Swarm()
    nodes: Annotated[tuple[Node, ...], Field(min_length=2, max_length=MAX_NODES)]
    walls: Annotated[tuple[Wall, ...], Field(max_length=MAX_WALL_SEGMENTS)] = ()
    jammers: Annotated[tuple[Jammer, ...], Field(max_length=MAX_JAMMERS)] = ()
    node_speed: Annotated[_Num, Field(gt=0)] = 0.11  # m/s
    stages: Annotated[tuple[Stage, ...], Field(min_length=1, max_length=MAX_STAGES)]
    controller: Annotated[str, Field(min_length=1), AfterValidator(_known_controller)] = "mb1"
    rhgn: RhgnSettings = RhgnSettings()
    mac: MacSettings = MacSettings()
    # {behaviour name: {parameter: number}}: the behaviours' calibrated constants, checked
    # against each behaviour's parameter dataclasses (desim.core.behaviour.behaviour_parameters)
    behaviours: dict[str, dict[str, _Num]] = {}

    @model_serializer(mode="wrap")
    def _drop_default_mac(self, handler: Any) -> dict[str, Any]:
        # Sections at their defaults stay out of the canonical form (and the hash).
        out = handler(self)
        for key in ("mac", "behaviours"):
            if out.get(key) == {}:
                out.pop(key)
        return out

    @model_validator(mode="after")
    def _sane(self) -> Scenario:
        problem = _first_problem(self)
        if problem is not None:
            path, rule = problem
            raise PydanticCustomError("scenario_rule", "{path}: {rule}", {"path": path, "rule": rule})
        return self

    @property
    def node_ids(self) -> tuple[NodeId, ...]:
        """Node ids in file order."""
        return tuple(n.id for n in self.nodes)

    @property
    def jammer_ids(self) -> tuple[str, ...]:
        """Jammer ids in file order."""
        return tuple(j.id for j in self.jammers)

    @property
    def total_packets(self) -> int:
        """p: data packets of the run, the sum over stages."""
        return sum(s.packets for s in self.stages)

    def wall_segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Every wall as straight segments, polylines expanded.

        Returns ``segments``: (k, 2, 2) float64, metres, ``segments[i] = [[x0, y0], [x1, y1]]``;
        and ``attenuation``: (k,) float64, dB per crossing. O(k); a fresh copy on every call.
        """
        segs: list[tuple[Point, Point]] = []
        att: list[float] = []
        for w in self.walls:
            pts = w.points
            for a, b in zip(pts[:-1], pts[1:]):
                segs.append((a, b))
                att.append(w.attenuation_db)
        segments = np.array(segs, dtype=np.float64).reshape(len(segs), 2, 2)
        return segments, np.array(att, dtype=np.float64)

    def start_region(self) -> BaseGeometry:
        """The swarm's start region as a shapely polygon, metres."""
        return self.swarm.start.geometry()

    def free_start_region(self) -> BaseGeometry:
        """Where agents may start: the start region, at least the collision radius away from every
        wall and from the arena's edge (shapely geometry, metres; possibly empty)."""
        region = self.start_region()
        r = self.swarm.collision_radius
        if r <= 0:
            return region
        w, h = self.arena.width, self.arena.height
        if w <= 2 * r or h <= 2 * r:
            return Polygon()
        # Absurd but finite inputs (1e308 m) overflow inside GEOS; the result is then meaningless
        # but harmless, so the floating-point warning is not shown to the user.
        with np.errstate(all="ignore"):
            region = region.intersection(box(r, r, w - r, h - r))
            if self.walls:
                region = region.difference(union_all([LineString(x.points) for x in self.walls]).buffer(r))
        return region


# --------------------------------------------------------------------------------------------
# Geometric and cross-reference rules (run once the schema holds)
# --------------------------------------------------------------------------------------------


def _behaviours_problem(sc: Scenario) -> tuple[str, str] | None:
    """The first bad ``behaviours.<name>.<key>``: an unknown behaviour or parameter (with a
    did-you-mean), or a fractional value for an integer parameter."""
    if not sc.behaviours:
        return None
    from desim.core.behaviour import behaviour_names, behaviour_parameters

    names = behaviour_names()
    for name, values in sc.behaviours.items():
        where = f"behaviours{_key_piece(name)}"
        if name not in names:
            guess = _did_you_mean(name, names)
            hint = f" (did you mean {guess!r}?)" if guess else ""
            return where, f"{name!r} is not a behaviour{hint}; known: {', '.join(names)}"
        params = behaviour_parameters(name)
        for key, value in values.items():
            if key not in params:
                guess = _did_you_mean(key, list(params))
                hint = f"did you mean {guess!r}?" if guess else f"allowed: {', '.join(params)}"
                return f"{where}{_key_piece(key)}", f"unknown parameter of {name} ({hint})"
            kind = params[key][0]
            if kind is int and not float(value).is_integer():
                return f"{where}{_key_piece(key)}", f"must be an integer, got {_num(value)}"
    return None


def _first_problem(sc: Scenario) -> tuple[str, str] | None:
    """The first broken cross-reference or geometric rule as (key path, rule), or None."""
    a = sc.arena
    where = f"(x 0..{_num(a.width)}, y 0..{_num(a.height)} m)"

    problem = _behaviours_problem(sc)
    if problem is not None:
        return problem

    seen: dict[str, int] = {}
    for i, n in enumerate(sc.nodes):
        if n.id in seen:
            return f"nodes[{i}].id", f"duplicate node id {n.id!r} (also nodes[{seen[n.id]}])"
        seen[n.id] = i
        if not a.contains(n.position):
            return f"nodes[{i}].position", f"{_pt(n.position)} is outside the arena {where}"

    st = sc.swarm.start
    x0, y0, x1, y1 = st.bounds
    if not (a.contains((x0, y0)) and a.contains((x1, y1))):
        shape = (
            f"rect {_show(st.rect)}"
            if st.kind == "rect"
            else f"disc (center {_pt(st.center)}, radius {_num(st.radius)} m)"  # type: ignore[arg-type]
        )
        return "swarm.start", f"the start {shape} reaches outside the arena {where}"

    segments = sum(len(w.points) - 1 for w in sc.walls)
    if segments > MAX_WALL_SEGMENTS:
        return "walls", (f"{segments:,} wall segments; at most {MAX_WALL_SEGMENTS:,} are allowed "
                         "(limit; docs/scenario-reference.md#limits)")
    if sc.total_packets > MAX_PACKETS:
        return "stages", (f"{sc.total_packets:,} packets over all stages; at most {MAX_PACKETS:,} "
                          "are allowed (limit; docs/scenario-reference.md#limits)")
    arena_box = box(0.0, 0.0, a.width, a.height)
    for i, w in enumerate(sc.walls):
        pts = w.points
        if not all(a.contains(p) for p in pts) and not LineString(pts).intersects(arena_box):
            return f"walls[{i}]", f"the wall lies entirely outside the arena {where}"
        for k in range(1, len(pts)):
            if pts[k] == pts[k - 1]:
                if w.polyline is None:
                    return f"walls[{i}]", f"zero-length wall: start and end are both {_pt(pts[0])}"
                return f"walls[{i}].polyline[{k}]", f"zero-length segment: {_pt(pts[k])} repeats polyline[{k - 1}]"

    jseen: dict[str, int] = {}
    for i, j in enumerate(sc.jammers):
        if j.id in jseen:
            return f"jammers[{i}].id", f"duplicate jammer id {j.id!r} (also jammers[{jseen[j.id]}])"
        jseen[j.id] = i
        if not a.contains(j.position):
            return f"jammers[{i}].position", f"{_pt(j.position)} is outside the arena {where}"

    free = sc.free_start_region()
    if free.is_empty or not free.area > 1e-9:
        return "swarm.start", (
            f"no room to start: the start region lies entirely within collision_radius "
            f"{_num(sc.swarm.collision_radius)} m of walls or the arena's edge"
        )

    node_set = set(seen)
    for s, stage in enumerate(sc.stages):
        base = f"stages[{s}]"
        for nid in stage.traffic:
            if nid not in node_set:
                return f"{base}.traffic{_key_piece(nid)}", f"{nid!r} is not a node (nodes: {_ids(seen)})"
        for key, attr in (("out", "out"), ("in", "in_")):
            total = sum(getattr(t, attr) for t in stage.traffic.values())
            if abs(total - 100.0) > TRAFFIC_SUM_TOLERANCE:
                return f"{base}.traffic", (
                    f"{key} percentages sum to {_num(round(total, 6))}; they must sum to 100 "
                    f"(within {_num(TRAFFIC_SUM_TOLERANCE)})"
                )
        for nid, t in stage.traffic.items():
            if t.out > 0 and not any(o != nid and u.in_ > 0 for o, u in stage.traffic.items()):
                return f"{base}.traffic{_key_piece(nid)}", (
                    f"{nid!r} sends packets (out {_num(t.out)}) but no other node receives any (in > 0)"
                )
        for k, jid in enumerate(stage.jammers_active):
            if jid not in jseen:
                known = f"jammers: {_ids(jseen)}" if jseen else "the scenario has no jammers"
                return f"{base}.jammers_active[{k}]", f"{jid!r} is not a jammer ({known})"
        for nid, pts in stage.waypoints.items():
            if nid not in node_set:
                return f"{base}.waypoints{_key_piece(nid)}", f"{nid!r} is not a node (nodes: {_ids(seen)})"
            for k, p in enumerate(pts):
                if not a.contains(p):
                    return f"{base}.waypoints{_key_piece(nid)}[{k}]", f"{_pt(p)} is outside the arena {where}"
    return None


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


#: Limits on a YAML input file (docs/scenario-reference.md, "Limits"): far above any real
#: scenario or study, low enough that a hostile file is refused in milliseconds. An alias bomb
#: (nine anchors of nine aliases each: 9**9 values from 600 bytes) is caught by MAX_YAML_VALUES,
#: which counts values as the aliases expand them, before anything is built.
MAX_YAML_BYTES = 4 * 1024 * 1024
MAX_YAML_DEPTH = 32
MAX_YAML_ALIASES = 1000
MAX_YAML_VALUES = 1_000_000


class _YamlLimit(yaml.YAMLError):
    """A file breaks one of the limits above; the message is the rule."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader (same safety as yaml.safe_load) that rejects duplicate keys, which
    PyYAML would otherwise silently resolve to the last one, and files beyond the limits above
    (nesting depth and alias uses while composing; the expanded size and depth, counted over the
    node graph, before any Python object is constructed)."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        mark = self.peek_event().start_mark
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise _YamlLimit(f"line {mark.line + 1}: more than {MAX_YAML_ALIASES} alias uses (*name)")
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _YamlLimit(f"line {mark.line + 1}: nested more than {MAX_YAML_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node: yaml.Node) -> Any:
        _check_expanded(node)
        return super().construct_document(node)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: the base class reports it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, f"duplicate key {_show(key)}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _check_expanded(root: yaml.Node) -> None:
    """Refuse a node graph whose aliases expand it beyond MAX_YAML_VALUES values or
    MAX_YAML_DEPTH levels, or that refers to itself. Iterative, each distinct node once."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            kids = _children(node)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            open_.discard(key)
            if size[key] > MAX_YAML_VALUES:
                raise _YamlLimit(f"line {node.start_mark.line + 1}: aliases expand this value to more "
                                 f"than {MAX_YAML_VALUES:,} values")
            if depth[key] > MAX_YAML_DEPTH:
                raise _YamlLimit(f"line {node.start_mark.line + 1}: aliases nest this value more "
                                 f"than {MAX_YAML_DEPTH} levels deep")
            continue
        if key in size:
            continue
        if key in open_:
            raise _YamlLimit(f"line {node.start_mark.line + 1}: an alias refers to the value that contains it")
        open_.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if id(k) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def read_mapping(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML file whose top level must be a mapping (a scenario or a study).

    Raises ScenarioError with one line for a missing/unreadable file, a YAML syntax error
    (``FILE: line N: YAML syntax error: ...``), a file beyond the limits (MAX_YAML_*), an empty
    file or a top level that is not a mapping.
    """
    source = str(path)
    try:
        if os.path.getsize(path) > MAX_YAML_BYTES:
            raise ScenarioError(source, None, f"file is larger than {MAX_YAML_BYTES // 2**20} MiB "
                                              "(limit for scenario and study files)")
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, None, "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(source, None, "is a directory, not a file") from None
    except UnicodeDecodeError:
        raise ScenarioError(source, None, "cannot read file: not UTF-8 text") from None
    except OSError as exc:
        raise ScenarioError(source, None, f"cannot read file: {exc.strerror or exc}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except _YamlLimit as exc:
        raise ScenarioError(source, None, f"{exc} (limit; docs/scenario-reference.md#limits)") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise ScenarioError(source, None, f"{where}YAML syntax error: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, None, f"YAML syntax error: {exc}") from None
    except RecursionError:
        raise ScenarioError(source, None, f"nested more than {MAX_YAML_DEPTH} levels deep "
                                          "(limit; docs/scenario-reference.md#limits)") from None
    if data is None:
        raise ScenarioError(source, None, "file is empty (expected a mapping of keys)")
    if not isinstance(data, dict):
        raise ScenarioError(source, None, f"top level must be a mapping of keys, got {_type_word(data)}")
    return data


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate plain data (as read from YAML) into a Scenario.

    ``source`` names the file in error messages. Raises ScenarioError (one line) on the first
    schema, cross-reference or geometric problem.
    """
    if not isinstance(data, dict):
        raise ScenarioError(source, None, f"top level must be a mapping of keys, got {_type_word(data)}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise _from_validation_error(exc, source, Scenario) from None


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario YAML file; errors are one-line ScenarioErrors naming the file."""
    return parse_scenario(read_mapping(path), source=str(path))


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """Plain data (lists, dicts, str, float, int, None) with every default filled in.

    YAML- and JSON-dumpable; ``parse_scenario(scenario_to_dict(sc)) == sc``.
    """
    return sc.model_dump(mode="json", by_alias=True)


def scenario_hash(sc: Scenario) -> str:
    """sha256 hex digest of the canonical JSON (sorted keys, no whitespace) of the scenario."""
    canonical = json.dumps(scenario_to_dict(sc), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def dump_scenario(sc: Scenario, path: str | os.PathLike[str]) -> None:
    """Write the scenario, defaults filled, as YAML; atomically (temporary file, then rename)."""
    text = yaml.safe_dump(scenario_to_dict(sc), sort_keys=False, default_flow_style=None, allow_unicode=True)
    from desim.record.results import write_atomic_text

    write_atomic_text(Path(path), text)
