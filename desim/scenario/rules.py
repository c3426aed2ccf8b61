"""Scenario rules that span fields: cross-references (ids, stages, jammers), geometry (nodes
and start regions clear of walls, inside the arena) and behaviour parameters, checked once the
schema holds; the first problem found is reported."""

from __future__ import annotations

from typing import TYPE_CHECKING

from shapely import box
from shapely.geometry import LineString

from desim.scenario.errors import (
    _did_you_mean,
    _ids,
    _key_piece,
    _num,
    _pt,
    _show,
)
from desim.scenario.fields import (
    MAX_PACKETS,
    MAX_WALL_SEGMENTS,
    TRAFFIC_SUM_TOLERANCE,
)

if TYPE_CHECKING:
    from desim.scenario.schema import Scenario

__all__ = ['first_problem']


def _behaviours_problem(sc: Scenario) -> tuple[str, str] | None:
    """The first bad ``behaviours.<name>.<key>``: an unknown behaviour or parameter (with a
    did-you-mean), a fractional value for an integer parameter, or a value its parameter
    class refuses."""
    if not sc.behaviours:
        return None
    from desim.core.behaviour import (
        behaviour_class,
        behaviour_names,
        behaviour_parameters,
        parameter_objects,
    )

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
        # A parameter class may check its values (a ValueError "key: rule").
        try:
            parameter_objects(getattr(behaviour_class(name), "parameter_classes", ()), values)
        except ValueError as e:
            key, _, rule = str(e).partition(": ")
            return f"{where}{_key_piece(key)}", rule or str(e)
    return None


def first_problem(sc: Scenario) -> tuple[str, str] | None:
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
