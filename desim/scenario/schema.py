"""Scenario files: schema, loading, validation, canonical form and hash.

The models mirror the file format (docs/scenario-reference.md); cross-reference and geometric
rules run once the schema holds. Every problem becomes one `ScenarioError` line
``FILE: key.path: rule``, worded by desim.scenario.errors (re-exported here).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
import shapely
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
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
    _show,
)
from desim.scenario.fields import (
    _MODEL_DEFAULTS,
    MAX_AGENTS,
    MAX_BUFFER,
    MAX_JAMMERS,
    MAX_NODES,
    MAX_PACKETS,
    MAX_STAGES,
    MAX_STEPS,
    MAX_WALL_SEGMENTS,
    MAX_WAYPOINTS,
    TRAFFIC_SUM_TOLERANCE,
    Arena,
    Db,
    Dbm,
    Metres,
    NodeId,
    Point,
    _form_error,
    _Frozen,
    _Id,
    _Int,
    _known_controller,
    _known_mac,
    _known_model,
    _label,
    _Name,
    _Num,
    _Percent,
    _Point,
    _Rect,
)

__all__ = [
    "Arena",
    "Db",
    "Dbm",
    "Jammer",
    "IdleStop",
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
]


# --------------------------------------------------------------------------------------------
# Scalar validators
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Models: one per mapping of the file format (docs/scenario-reference.md)
# --------------------------------------------------------------------------------------------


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
    mode: Literal["exact", "nearest", "fallback", "snap"] | None = None   # None: the model file's
    initial_behaviour: Literal["mb1", "mb2", "mb3"] = "mb1"
    share_every: Annotated[_Int, Field(ge=1)] = 10  # steps
    # beacon: the belief rides on the agent's beacon (no data slot, DESIGN §4.12); frame: a
    # dedicated broadcast that replaces that step's data transmission and contends like data
    share: Literal["beacon", "frame"] = "beacon"
    select_every: Annotated[_Int, Field(ge=1)] = 500  # steps
    # The fraction of its collection an agent keeps at a selection: 0 clears it (the paper's);
    # c > 0 multiplies its sums and count by c, so earlier periods weigh c, c², ... of the last.
    # None: the one the model's behaviour map declares (0 if it declares none).
    carry: Annotated[_Num, Field(ge=0, lt=1)] | None = None
    # How an agent turns its collection into a behaviour: "label" maps its most probable
    # environment (the paper's); "expected" takes the best expected fitness under the
    # collection (docs/rhgn.md). None: the rule the model's behaviour map declares.
    select: Literal["label", "expected"] | None = None

    @model_serializer(mode="wrap")
    def _drop_unset_carry(self, handler: Any) -> dict[str, Any]:
        # Left out of the canonical form when unset, so scenarios without them keep their hash.
        out = handler(self)
        for key in ("carry", "select"):
            if key in out and out[key] is None:
                out.pop(key)
        return out


class IdleStop(_Frozen):
    """End a run early once it has gone idle (docs/scenario-reference.md, "Ending idle runs"): no packet
    handed over for ``steps`` steps, or for ``still_steps`` steps in which nothing was sent and
    no device (agent or node) moved more than ``still_m`` from where it stood. A run not completed scores
    ``p_s/p − 1`` whatever its length (DESIGN §4.7), so an idle run that would have stayed idle
    scores the same; the stop is a bet on that, measured in docs/performance.md. Absent (the
    default): every run goes on to completion or T."""

    still_steps: Annotated[_Int, Field(ge=100, le=MAX_STEPS)] = 5000
    still_m: Annotated[_Num, Field(gt=0)] = 1.0
    steps: Annotated[_Int, Field(ge=100, le=MAX_STEPS)] = 20000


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
    # None: no idle stop (every run goes on to completion or T)
    idle_stop: IdleStop | None = None

    @model_serializer(mode="wrap")
    def _drop_default_mac(self, handler: Any) -> dict[str, Any]:
        # Sections at their defaults stay out of the canonical form (and the hash).
        out = handler(self)
        for key in ("mac", "behaviours"):
            if out.get(key) == {}:
                out.pop(key)
        if out.get("idle_stop", 0) is None:
            out.pop("idle_stop")
        return out

    @model_validator(mode="after")
    def _sane(self) -> Scenario:
        from desim.scenario.rules import (
            first_problem,  # the rules read the finished model
        )

        problem = first_problem(self)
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
            if self.walls and not region.is_empty:
                # Only walls within 2r of the region can reach it once grown by r; the rest are
                # skipped before any overlay, so crossing walls far from the start cost nothing.
                # Each wall is grown on its own and the discs unioned (the same set as growing
                # their union, without noding every crossing of every pair of walls).
                lines = np.array([LineString(x.points) for x in self.walls], dtype=object)
                near = lines[shapely.dwithin(lines, region, 2 * r)]
                if len(near):
                    region = region.difference(union_all(shapely.buffer(near, r)))
        return region


# --------------------------------------------------------------------------------------------
# Geometric and cross-reference rules (run once the schema holds)
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


