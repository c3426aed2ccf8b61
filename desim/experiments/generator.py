"""Generated environments (experiment two): mobile nodes, traffic stages, walls and a jammer."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

from desim.errors import DesimError

__all__ = [
    "ARENA_M",
    "ATTENUATION_DB",
    "CONTROLLERS",
    "JAMMER_MARGIN_DB",
    "PATH_CLEARANCE_M",
    "START_CLEARANCE_M",
    "TOTAL_PACKETS",
    "generate",
    "generate_scenario",
    "generated_study",
    "scenario_name",
]

Metres = float
Dbm = float

#: The arena is ARENA_M × ARENA_M metres (the paper's 100 m × 100 m).
ARENA_M: Metres = 100.0
#: Data packets of every generated environment, shared evenly by its stages.
TOTAL_PACKETS = 1000
#: No wall comes within this distance of any node's path (start position and every waypoint).
PATH_CLEARANCE_M: Metres = 3.0
#: No wall comes within this distance of the swarm's start disc.
START_CLEARANCE_M: Metres = 1.0
#: Every node stays this many dB below the jamming threshold (sensitivity − SNIR threshold)
#: along its whole path, so small changes of the calibrated radio defaults keep the rule true.
JAMMER_MARGIN_DB = 2.0
#: Wall attenuation is drawn uniformly from this range, dB (integers).
ATTENUATION_DB = (5, 100)
#: Controllers of the generated study (the paper's experiment two).
CONTROLLERS = ("mb1", "mb2", "mb3", "rand", "rhgn")

_NODE_IDS = ("A", "B", "C", "D")
_NODE_RANGE = (10.0, 90.0)         # node start positions, each coordinate, m
_WAYPOINT_RANGE = (5.0, 95.0)      # waypoints, each coordinate, m
_WALL_RANGE = (1.0, 99.0)          # wall vertices, each coordinate, m
_MIN_NODE_SEPARATION_M = 40.0      # beyond one hop (~30 m nominal range): relays are needed
_MIN_JAMMER_DISTANCE_M = 30.0      # node paths keep this far from the jammer, so it can be on
_LEG_M = (5.0, 20.0)               # length of one waypoint leg, m
_MOVE_PROBABILITY = 0.6            # chance that a node moves in a stage
_WALLS = (3, 8)                    # walls attempted per environment (inclusive)
_WALL_LENGTH_M = (6.0, 30.0)
_WALL_SEPARATION_M = 2.0           # walls keep apart, so each stays a distinct obstacle
_JAMMER_POWER_DBM = (0, 15)        # initial jammer power (integers), lowered until clear
_MIN_JAMMER_POWER_DBM = -5         # below this the layout is redrawn: the jammer would be moot
_START_RADIUS_M = 5.0
_START_OFFSET_M = (6.0, 10.0)      # swarm start disc centre from stage 0's main origin
_SWARM_SIZE = 8
_STEPS = 50000
_ATTEMPTS = 500


def scenario_name(index: int) -> str:
    """``gen-000``, ``gen-001``, ...: the name (and file stem) of generated environment ``index``."""
    return f"gen-{index:03d}"


def _rng(seed: int, index: int) -> np.random.Generator:
    # One independent stream per file: gen-007 of seed 0 is the same whatever --count is.
    return np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=(int(index),)))


def _r(x: float, digits: int = 1) -> float:
    return float(round(float(x), digits))


def _split(rng: np.random.Generator, k: int) -> list[int]:
    """k positive multiples of 5 summing to exactly 100 (k <= 4), in random proportions."""
    cuts = sorted(rng.choice(np.arange(5, 100, 5), size=k - 1, replace=False).tolist())
    edges = [0, *cuts, 100]
    return [int(b - a) for a, b in zip(edges[:-1], edges[1:])]


def _node_positions(rng: np.random.Generator, n: int) -> np.ndarray | None:
    """n start positions, pairwise >= the minimum separation, each away from their centroid."""
    lo, hi = _NODE_RANGE
    for _ in range(200):
        pts: list[tuple[float, float]] = []
        for _ in range(200):
            p = (_r(rng.uniform(lo, hi)), _r(rng.uniform(lo, hi)))
            if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= _MIN_NODE_SEPARATION_M for q in pts):
                pts.append(p)
                if len(pts) == n:
                    break
        if len(pts) < n:
            continue
        arr = np.array(pts)
        c = arr.mean(axis=0)
        if np.hypot(*(arr - c).T).min() >= _MIN_JAMMER_DISTANCE_M:
            return arr
    return None


def _waypoints(rng: np.random.Generator, starts: np.ndarray, stages: int,
               jammer: tuple[float, float]) -> list[dict[int, list[tuple[float, float]]]]:
    """Per stage, node index -> its waypoints; every leg stays clear of the jammer's spot."""
    lo, hi = _WAYPOINT_RANGE
    centre = Point(jammer)
    current = [tuple(p) for p in starts.tolist()]
    plan: list[dict[int, list[tuple[float, float]]]] = []
    for _ in range(stages):
        stage: dict[int, list[tuple[float, float]]] = {}
        for i in range(len(starts)):
            if rng.random() >= _MOVE_PROBABILITY:
                continue
            pts: list[tuple[float, float]] = []
            for _ in range(int(rng.integers(1, 3))):
                for _ in range(50):
                    ang = rng.uniform(0.0, 2 * np.pi)
                    length = rng.uniform(*_LEG_M)
                    q = (_r(current[i][0] + length * np.cos(ang)), _r(current[i][1] + length * np.sin(ang)))
                    if not (lo <= q[0] <= hi and lo <= q[1] <= hi) or q == current[i]:
                        continue
                    if LineString([current[i], q]).distance(centre) >= _MIN_JAMMER_DISTANCE_M:
                        pts.append(q)
                        current[i] = q
                        break
                else:
                    break  # no room for a further leg from here: the node stops early
            if pts:
                stage[i] = pts
        plan.append(stage)
    return plan


def _paths(starts: np.ndarray, plan: list[dict[int, list[tuple[float, float]]]]) -> list[BaseGeometry]:
    """Each node's whole path over all stages: a LineString, or a Point for a node that stays."""
    out: list[BaseGeometry] = []
    for i, p in enumerate(starts.tolist()):
        pts = [tuple(p)] + [q for stage in plan for q in stage.get(i, [])]
        out.append(LineString(pts) if len(pts) > 1 else Point(pts[0]))
    return out


def _roles(rng: np.random.Generator, n: int, stages: int) -> list[tuple[set[int], set[int]]]:
    """Per stage (origins, destinations): every origin has a destination other than itself and
    every destination an origin other than itself; every node is an origin or a destination in at
    least one stage."""
    roles: list[tuple[set[int], set[int]]] = []
    for _ in range(stages):
        while True:
            origins = set(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False).tolist())
            dests = set(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False).tolist())
            # Each origin sends to another node, and each destination hears from another node.
            if all(dests - {o} for o in origins) and all(origins - {d} for d in dests):
                break
        roles.append((origins, dests))
    active = set().union(*(o | d for o, d in roles))
    for node in sorted(set(range(n)) - active):
        # An idle node is no origin anywhere, so as a destination it hears from other nodes and
        # the stage's rules still hold.
        roles[int(rng.integers(stages))][1].add(node)
    return roles


def _traffic(rng: np.random.Generator, roles: tuple[set[int], set[int]]) -> dict[str, dict[str, int]]:
    origins, dests = sorted(roles[0]), sorted(roles[1])
    outs = dict(zip(origins, _split(rng, len(origins))))
    ins = dict(zip(dests, _split(rng, len(dests))))
    traffic: dict[str, dict[str, int]] = {}
    for node in sorted(set(origins) | set(dests)):
        entry = {}
        if node in outs:
            entry["out"] = outs[node]
        if node in ins:
            entry["in"] = ins[node]
        traffic[_NODE_IDS[node]] = entry
    return traffic


def _main_origin(traffic: dict[str, dict[str, int]]) -> str:
    """The stage's origin with the highest out share (first in node order on ties)."""
    return max(traffic, key=lambda nid: (traffic[nid].get("out", 0), -_NODE_IDS.index(nid)))


def _start_disc(rng: np.random.Generator, near: tuple[float, float]) -> tuple[float, float] | None:
    lo, hi = 1.0 + _START_RADIUS_M, ARENA_M - 1.0 - _START_RADIUS_M
    for _ in range(100):
        ang = rng.uniform(0.0, 2 * np.pi)
        d = rng.uniform(*_START_OFFSET_M)
        c = (_r(near[0] + d * np.cos(ang)), _r(near[1] + d * np.sin(ang)))
        if lo <= c[0] <= hi and lo <= c[1] <= hi:
            return c
    return None


def _walls(rng: np.random.Generator, starts: np.ndarray, paths: list[BaseGeometry],
           start: BaseGeometry, jammer: tuple[float, float]) -> list[dict[str, Any]]:
    """Semi-random walls: half near the line between two nodes (where they shape the links),
    half anywhere; each clear of every node path, the start disc, the jammer and other walls."""
    lo, hi = _WALL_RANGE
    placed: list[LineString] = []
    walls: list[dict[str, Any]] = []
    n = len(starts)
    for _ in range(int(rng.integers(_WALLS[0], _WALLS[1] + 1))):
        for _ in range(100):
            if rng.random() < 0.5:
                i, j = rng.choice(n, size=2, replace=False)
                a, b = starts[i], starts[j]
                t = rng.uniform(0.25, 0.75)
                normal = np.array([a[1] - b[1], b[0] - a[0]]) / np.hypot(*(b - a))
                centre = a + t * (b - a) + rng.normal(0.0, 8.0) * normal
            else:
                centre = rng.uniform(10.0, 90.0, size=2)
            ang = rng.uniform(0.0, np.pi)
            length = rng.uniform(*_WALL_LENGTH_M)
            u = np.array([np.cos(ang), np.sin(ang)])
            pts = [centre - 0.5 * length * u, centre + 0.5 * length * u]
            if rng.random() < 0.25:  # an L-shaped wall: a second leg at a right angle
                side = 1.0 if rng.random() < 0.5 else -1.0
                pts.append(pts[1] + side * rng.uniform(5.0, 15.0) * np.array([-u[1], u[0]]))
            pts = [(_r(p[0]), _r(p[1])) for p in pts]
            if any(not (lo <= x <= hi and lo <= y <= hi) for x, y in pts) or len(set(pts)) < len(pts):
                continue
            line = LineString(pts)
            if (any(line.distance(p) < PATH_CLEARANCE_M for p in paths)
                    or line.distance(start) < START_CLEARANCE_M
                    or line.distance(Point(jammer)) < 1.0
                    or any(line.distance(w) < _WALL_SEPARATION_M for w in placed)):
                continue
            placed.append(line)
            att = int(rng.integers(ATTENUATION_DB[0], ATTENUATION_DB[1] + 1))
            if len(pts) == 2:
                walls.append({"start": list(pts[0]), "end": list(pts[1]), "attenuation_db": att})
            else:
                walls.append({"polyline": [list(p) for p in pts], "attenuation_db": att})
            break
    return walls


def _jammer_power(rng: np.random.Generator, jammer: tuple[float, float], walls: list[dict[str, Any]],
                  paths: list[BaseGeometry]) -> int | None:
    """The strongest integer power, from a random start downwards, whose jamming zone (with the
    walls, DESIGN §4.2, widened by JAMMER_MARGIN_DB) touches no node path; None if below the
    minimum."""
    import radio
    from desim.scenario.schema import Radio

    defaults = Radio()
    loss = radio.LogDistance(exponent=defaults.path_loss_exponent,
                             reference_distance_m=defaults.reference_distance_m,
                             reference_loss_db=defaults.reference_loss_db)
    segs = [(p, q) for w in walls for p, q in zip(_points(w)[:-1], _points(w)[1:])]
    att = [w["attenuation_db"] for w in walls for _ in range(len(_points(w)) - 1)]
    wall_model = radio.Walls(np.array(segs, float).reshape(-1, 2, 2), np.array(att, float))
    threshold = defaults.sensitivity_dbm - defaults.snir_threshold_db - JAMMER_MARGIN_DB
    power = int(rng.integers(_JAMMER_POWER_DBM[0], _JAMMER_POWER_DBM[1] + 1))
    while power >= _MIN_JAMMER_POWER_DBM:
        zone = radio.Jammers([jammer], [power], loss, wall_model).zone(0, threshold)
        if not any(zone.intersects(p) for p in paths):
            return power
        power -= 1
    return None


def _points(wall: dict[str, Any]) -> list[list[float]]:
    return wall["polyline"] if "polyline" in wall else [wall["start"], wall["end"]]


def generate_scenario(seed: int, index: int) -> dict[str, Any]:
    """Generated environment ``index`` of generator seed ``seed``, as plain scenario data.

    Deterministic in (seed, index). The rules (docs/experiments.md): 2–4 nodes at least 40 m
    apart, mobile along per-stage waypoints; 1–3 stages sharing TOTAL_PACKETS evenly (remainder
    to the first stages); per stage, integer out/in percentages summing to 100 with every origin
    sending to some other node, every node an origin or destination in some stage; walls of
    ATTENUATION_DB clear of every node path by PATH_CLEARANCE_M and of the start disc; one
    jammer at the nodes' starting centroid whose zone leaves every node path outside, on or off
    per stage. The data is validated by ``parse_scenario`` before it is returned.
    """
    from desim.scenario.loading import parse_scenario

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DesimError(f"--seed: {seed!r} must be an integer >= 0")
    rng = _rng(seed, index)
    for _ in range(_ATTEMPTS):
        n = int(rng.integers(2, 5))
        n_stages = int(rng.integers(1, 4))
        starts = _node_positions(rng, n)
        if starts is None:
            continue
        c = starts.mean(axis=0)
        jammer = (_r(c[0], 2), _r(c[1], 2))
        plan = _waypoints(rng, starts, n_stages, jammer)
        if not any(plan):
            continue  # the paper's nodes are mobile: at least one of them moves
        paths = _paths(starts, plan)
        roles = _roles(rng, n, n_stages)
        traffic = [_traffic(rng, r) for r in roles]
        origin = starts[_NODE_IDS.index(_main_origin(traffic[0]))]
        centre = _start_disc(rng, (float(origin[0]), float(origin[1])))
        if centre is None:
            continue
        disc = Point(centre).buffer(_START_RADIUS_M)
        walls = _walls(rng, starts, paths, disc, jammer)
        if not walls:
            continue
        power = _jammer_power(rng, jammer, walls, paths)
        if power is None:
            continue
        per, extra = divmod(TOTAL_PACKETS, n_stages)
        stages = []
        for s in range(n_stages):
            stage: dict[str, Any] = {
                "packets": per + (1 if s < extra else 0),
                "traffic": traffic[s],
                "jammers_active": ["j1"] if rng.random() < 0.5 else [],
            }
            if plan[s]:
                stage["waypoints"] = {_NODE_IDS[i]: [list(q) for q in pts] for i, pts in sorted(plan[s].items())}
            stages.append(stage)
        name = scenario_name(index)
        data = {
            "name": name,
            "label": "generated",
            "description": (f"{n} mobile nodes, {n_stages} stage{'s' if n_stages > 1 else ''}, "
                            f"{len(walls)} walls, jammer {power} dBm (generator seed {seed})"),
            "steps": _STEPS,
            "arena": {"width": ARENA_M, "height": ARENA_M},
            "swarm": {"size": _SWARM_SIZE, "start": {"center": list(centre), "radius": _START_RADIUS_M}},
            "nodes": [{"id": _NODE_IDS[i], "position": [float(x), float(y)]} for i, (x, y) in enumerate(starts)],
            "walls": walls,
            "jammers": [{"id": "j1", "position": list(jammer), "power_dbm": power}],
            "stages": stages,
        }
        data = _tidy(data)
        parse_scenario(data, source=name)  # a generator bug must never reach a file
        return data
    raise DesimError(f"generator: no valid layout for seed {seed}, index {index} after {_ATTEMPTS} attempts")


def _tidy(value: Any) -> Any:
    """Whole-number floats as ints (``100`` rather than ``100.0``), recursively."""
    if isinstance(value, dict):
        return {k: _tidy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_tidy(v) for v in value]
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def generated_study(names: Sequence[str], study: str = "generated") -> dict[str, Any]:
    """The study over generated files ``<name>.yaml`` beside it: experiment two's controllers,
    one seed per environment (each environment is its own instance)."""
    return {
        "study": study,
        "description": "experiment two: every controller once in each generated environment",
        "scenarios": [f"{name}.yaml" for name in names],
        "controllers": list(CONTROLLERS),
        "seeds": 1,
    }


class _Flow(dict):
    """A mapping written on one line, as hand-written scenario files write nodes and walls."""


class _Dumper(yaml.SafeDumper):
    """yaml.SafeDumper that writes `_Flow` mappings in flow style."""


class _FlowList(list):
    """A list written on one line (a node's waypoints)."""


_Dumper.add_representer(
    _Flow, lambda dumper, data: dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=True))
_Dumper.add_representer(
    _FlowList, lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True))


def _styled(data: dict[str, Any]) -> dict[str, Any]:
    """The scenario with one-line nodes, walls, jammers, start region and waypoint lists, for
    reading by eye."""
    out = dict(data)
    for key in ("nodes", "walls", "jammers"):
        if key in out:
            out[key] = [_Flow(item) for item in out[key]]
    if "swarm" in out:
        out["swarm"] = {**out["swarm"], "start": _Flow(out["swarm"]["start"])}
    if "stages" in out:
        out["stages"] = [
            {**st, "waypoints": {nid: _FlowList(pts) for nid, pts in st["waypoints"].items()}}
            if "waypoints" in st else st
            for st in out["stages"]
        ]
    return out


def _write(path: Path, header: str, data: dict[str, Any]) -> None:
    """YAML with a comment header, block style with flow-style leaves, atomically."""
    text = header + yaml.dump(_styled(data), Dumper=_Dumper, sort_keys=False, default_flow_style=None,
                              width=120, allow_unicode=True)
    from desim.record.results import write_atomic_text

    write_atomic_text(path, text)


def generate(count: int, seed: int, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``count`` generated scenarios ``<out>/gen-000.yaml``... and ``<out>/study.yaml``.

    Returns the scenario paths. Deterministic in ``seed``; each file is written atomically and an
    existing file of the same name is replaced. Cost: a few jammer-zone solves per file (ms).
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise DesimError(f"--count: {count!r} must be an integer >= 1")
    if count > 1000:
        raise DesimError(f"--count: {count} is above 1000 (names run gen-000 to gen-999)")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DesimError(f"--out: {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        data = generate_scenario(seed, index)
        path = out / f"{data['name']}.yaml"
        header = (f"# Generated by `python -m desim generate --seed {seed}` (environment {index}); regenerate\n"
                  f"# rather than edit. The generator's rules are in docs/experiments.md.\n")
        _write(path, header, data)
        paths.append(path)
    names = [p.stem for p in paths]
    _write(out / "study.yaml", f"# Experiment two over the {count} generated environments of seed {seed}.\n",
           generated_study(names))
    return paths
