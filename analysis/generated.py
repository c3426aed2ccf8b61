"""The paper's rules for generated environments, checked on the scenario files themselves.

The generator (desim.experiments.generator) is built to follow the rules of the paper's experiment two; this
module checks its output independently, from the written files and the DESIGN formulas, without
the generator's code: a wrong generator cannot vouch for itself.

The rules (rhgn-paper.tex, "Experiment two: Generated Environments"):

- ``nodes``: 2, 3 or 4 network nodes;
- ``mobile``: the nodes move along per-stage waypoints at 0.11 m/s (``node_speed``);
- ``stages``: 1, 2 or 3 network stages;
- ``packets``: 1,000 packets, divided evenly between the stages;
- ``arena``: 100 m × 100 m, every wall at least partly inside;
- ``paths_clear``: no obstacle blocks a node's motion (no wall crosses a node's path);
- ``jammer_centre``: one jammer, at the centre of the network nodes (their starting centroid);
- ``nodes_unjammed``: every node outside the jamming range along its whole path (jammer power,
  DESIGN §4.1 with walls, below ``sensitivity − snir_threshold``, §4.2);
- ``jammer_switched``: the jammer is active or inactive per stage (listed or not).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from shapely.geometry import LineString, box

__all__ = ["RULES", "check_file", "check_files", "node_paths"]

RULES = ("nodes", "mobile", "stages", "packets", "arena", "paths_clear", "jammer_centre",
         "nodes_unjammed", "jammer_switched")

#: Points per metre at which a node's path is sampled for the jamming rule.
_SAMPLES_PER_M = 2.0


def node_paths(data: dict[str, Any]) -> dict[str, list[tuple[float, float]]]:
    """Each node's whole route: its start, then every stage's waypoints in order."""
    paths = {n["id"]: [tuple(n["position"])] for n in data["nodes"]}
    for stage in data["stages"]:
        for nid, pts in (stage.get("waypoints") or {}).items():
            paths[nid].extend(tuple(p) for p in pts)
    return paths


def _walls(data: dict[str, Any]) -> list[tuple[LineString, float]]:
    out = []
    for w in data.get("walls") or []:
        pts = w["polyline"] if "polyline" in w else [w["start"], w["end"]]
        for a, b in zip(pts[:-1], pts[1:]):
            out.append((LineString([a, b]), float(w["attenuation_db"])))
    return out


def _jammer_dbm(data: dict[str, Any], jammer: dict[str, Any], points: np.ndarray,
                walls: list[tuple[LineString, float]]) -> np.ndarray:
    """Jammer power at ``points`` (k, 2) by DESIGN §4.1 (no shadowing), walls included."""
    r = {"path_loss_exponent": 2.5, "reference_distance_m": 1.0, "reference_loss_db": 40.05,
         **(data.get("radio") or {})}
    jx, jy = jammer["position"]
    d = np.maximum(np.hypot(points[:, 0] - jx, points[:, 1] - jy), r["reference_distance_m"])
    loss = r["reference_loss_db"] + 10 * r["path_loss_exponent"] * np.log10(d / r["reference_distance_m"])
    for i, (x, y) in enumerate(points):
        ray = LineString([(jx, jy), (x, y)])
        loss[i] += sum(att for seg, att in walls if ray.crosses(seg) or ray.intersects(seg))
    return float(jammer["power_dbm"]) - loss


def check_file(path: str | Path) -> dict[str, Any]:
    """The rules for one generated scenario file: ``{rule: bool}`` plus facts (counts, the
    smallest margin below the jamming threshold in dB)."""
    data = yaml.safe_load(Path(path).read_text())
    nodes, stages = data["nodes"], data["stages"]
    packets = [int(s.get("packets", 1000)) for s in stages]
    paths = node_paths(data)
    walls = _walls(data)
    moving = {nid for s in stages for nid in (s.get("waypoints") or {})}
    arena = data.get("arena") or {}
    w, h = float(arena.get("width", 100)), float(arena.get("height", 100))
    inside = box(0, 0, w, h)
    routes = {nid: LineString(p) if len(p) > 1 else None for nid, p in paths.items()}
    clear = all(route is None or not route.intersects(seg)
                for route in routes.values() for seg, _ in walls)
    jammers = data.get("jammers") or []
    centre = np.mean([n["position"] for n in nodes], axis=0)
    radio = {"sensitivity_dbm": -65.0, "snir_threshold_db": 10.0, **(data.get("radio") or {})}
    threshold = radio["sensitivity_dbm"] - radio["snir_threshold_db"]
    margin = np.inf
    for nid, pts in paths.items():
        samples = [np.asarray(pts[:1], float)]
        for a, b in zip(pts[:-1], pts[1:]):
            k = max(2, int(np.hypot(b[0] - a[0], b[1] - a[1]) * _SAMPLES_PER_M) + 1)
            samples.append(np.linspace(a, b, k))
        pts_arr = np.vstack(samples)
        for j in jammers:
            margin = min(margin, float(np.min(threshold - _jammer_dbm(data, j, pts_arr, walls))))
    active = [bool(s.get("jammers_active")) for s in stages]
    return {
        "scenario": data["name"],
        "nodes": 2 <= len(nodes) <= 4,
        "mobile": bool(moving) and float(data.get("node_speed", 0.11)) == 0.11,
        "stages": 1 <= len(stages) <= 3,
        "packets": sum(packets) == 1000 and max(packets) - min(packets) <= 1,
        "arena": (w, h) == (100.0, 100.0) and all(seg.intersects(inside) for seg, _ in walls),
        "paths_clear": clear,
        "jammer_centre": len(jammers) == 1 and bool(np.allclose(jammers[0]["position"], centre, atol=0.01)),
        "nodes_unjammed": margin > 0,
        "jammer_switched": all(set(s.get("jammers_active") or []) <= {j["id"] for j in jammers}
                               for s in stages),
        "n_nodes": len(nodes),
        "n_moving": len(moving),
        "n_stages": len(stages),
        "n_walls": len(data.get("walls") or []),
        "stages_jammed": sum(active),
        "jammer_dbm": float(jammers[0]["power_dbm"]) if jammers else None,
        "jam_margin_db": round(margin, 2),
    }


def check_files(paths: Iterable[str | Path]) -> pd.DataFrame:
    """`check_file` of every path, one row each, sorted by scenario name."""
    rows = [check_file(p) for p in paths]
    return pd.DataFrame(rows).sort_values("scenario").reset_index(drop=True)
