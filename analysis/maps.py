"""Environment drawings and behaviour maps (agent positions at each behaviour selection)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon, Rectangle

__all__ = ["OTHER_COLOUR", "draw_environment", "jammer_zone_radius", "jammer_zones", "run_selections", "plot_behaviour_map",
           "BEHAVIOUR_COLOURS", "environment_legend"]

#: MB-1 red, MB-2 blue, MB-3 green, as in the paper's Figures 7 and 8.
BEHAVIOUR_COLOURS = {1: "tab:red", 2: "tab:blue", 3: "tab:green"}
OTHER_COLOUR = "0.4"   # agents running a behaviour with no colour of its own
_ZONE_COLOUR = "#e6a100"
#: Radio defaults of DESIGN §4.1/§4.5, used when a scenario dict omits a key.
_RADIO_DEFAULTS = {"path_loss_exponent": 2.5, "reference_distance_m": 1.0,
                   "reference_loss_db": 40.05, "sensitivity_dbm": -65.0,
                   "snir_threshold_db": 10.0}


def jammer_zone_radius(power_dbm: float, radio: dict[str, Any] | None = None) -> float:
    """Radius (metres) where a jammer's power, walls ignored, exceeds `sensitivity − snir_threshold`.

    r = d0·10^((P_j − PL(d0) − (sensitivity − snir_threshold)) / (10·n)); with the defaults a
    5 dBm jammer has r ≈ 39.6 m. This is the closed-form disc of DESIGN §4.2 with no walls in the
    way; walls only shrink the true zone.
    """
    r = {**_RADIO_DEFAULTS, **(radio or {})}
    threshold = r["sensitivity_dbm"] - r["snir_threshold_db"]
    exponent = (power_dbm - r["reference_loss_db"] - threshold) / (10 * r["path_loss_exponent"])
    return r["reference_distance_m"] * 10 ** exponent


def _wall_segments(scenario: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Every wall segment of a scenario: (k, 2, 2) metres and (k,) attenuation dB."""
    segs, att = [], []
    for wall in scenario.get("walls") or []:
        pts = wall["polyline"] if "polyline" in wall else [wall["start"], wall["end"]]
        for a, b in zip(pts[:-1], pts[1:]):
            segs.append([a, b])
            att.append(float(wall.get("attenuation_db", 0.0)))
    return np.asarray(segs, dtype=float).reshape(-1, 2, 2), np.asarray(att, dtype=float)


def jammer_zones(scenario: dict[str, Any]) -> list[np.ndarray]:
    """Each jammer's zone outline(s) as (m, 2) metre arrays, walls included, clipped to the arena.

    The zone is where the jammer's power exceeds `sensitivity − snir_threshold` (DESIGN §4.2),
    from `radio.jammers.Jammers.zone` (exact per ray through the walls). Should `radio` be
    unavailable the disc of `jammer_zone_radius` (no walls) is used instead.
    Returns one list entry per jammer: a list of outlines (several when the clip splits it).
    """
    jams = scenario.get("jammers") or []
    r = {**_RADIO_DEFAULTS, **(scenario.get("radio") or {})}
    arena = scenario.get("arena") or {}
    bounds = (0.0, 0.0, float(arena.get("width", 100)), float(arena.get("height", 100)))
    try:
        from radio.jammers import Jammers
        from radio.propagation import LogDistance
        from radio.walls import Walls
    except ImportError:  # analysis must still draw where the radio package is absent
        out = []
        for jam in jams:
            rad = jammer_zone_radius(float(jam.get("power_dbm", 0.0)), r)
            t = np.linspace(0, 2 * np.pi, 361)
            x, y = jam["position"]
            out.append([np.column_stack([x + rad * np.cos(t), y + rad * np.sin(t)])])
        return out
    segs, att = _wall_segments(scenario)
    model = Jammers([j["position"] for j in jams], [float(j.get("power_dbm", 0.0)) for j in jams],
                    LogDistance(r["path_loss_exponent"], r["reference_distance_m"],
                                r["reference_loss_db"]),
                    Walls(segs, att) if len(segs) else None)
    threshold = r["sensitivity_dbm"] - r["snir_threshold_db"]
    out = []
    for i in range(len(jams)):
        zone = model.zone(i, threshold, bounds=bounds)
        parts = getattr(zone, "geoms", [zone])
        out.append([np.asarray(p.exterior.coords) for p in parts if not p.is_empty])
    return out


def _wall_width(attenuation_db: float) -> float:
    """Line width (points) growing with the log of attenuation: 5 dB ≈ 1.7, 100 dB ≈ 3.4."""
    return 0.6 + 1.4 * math.log10(1 + max(attenuation_db, 0.0))


def _active_jammers(scenario: dict[str, Any], stage: int | None) -> set[str]:
    stages = scenario.get("stages") or []
    chosen = stages if stage is None else stages[stage: stage + 1]
    return {str(j) for s in chosen for j in (s.get("jammers_active") or [])}


def _node_paths(scenario: dict[str, Any], stage: int | None) -> dict[str, np.ndarray]:
    """Per node, its path in the stage (or the whole run): (m, 2) metres, first row the start."""
    stages = scenario.get("stages") or []
    paths = {}
    for node in scenario.get("nodes") or []:
        nid = str(node["id"])
        pts = [tuple(node["position"])]
        last = len(stages) if stage is None else stage + 1
        for i, st in enumerate(stages[:last]):
            way = [tuple(w) for w in (st.get("waypoints") or {}).get(nid, [])]
            if stage is not None and i < stage:
                pts = [way[-1]] if way else pts[-1:]
            else:
                pts.extend(way)
        paths[nid] = np.asarray(pts, dtype=float)
    return paths


def draw_environment(ax: Axes, scenario: dict[str, Any], stage: int | None = None) -> None:
    """Draw a scenario on `ax`: arena, walls, swarm start region, jammer zones and nodes.

    scenario: the plain dict of a scenario file (as in scenario.yaml); missing keys take the
    DESIGN defaults. Walls are lines whose width grows with attenuation_db; jammer zones are the
    regions of `jammer_zones` (walls cast shadows) — shaded when active (in `stage`, or in any stage when stage is None),
    dashed outlines when not; nodes are black dots labelled by id, with their waypoint paths
    as arrows. Draws only; never shows or saves.
    """
    arena = scenario.get("arena") or {}
    width, height = float(arena.get("width", 100)), float(arena.get("height", 100))
    ax.add_patch(Rectangle((0, 0), width, height, fill=False, lw=1, ec="0.3"))
    active = _active_jammers(scenario, stage)
    for jam, outlines in zip(scenario.get("jammers") or [], jammer_zones(scenario)):
        (x, y), on = jam["position"], str(jam["id"]) in active
        for outline in outlines:
            ax.add_patch(Polygon(outline, closed=True, fc=_ZONE_COLOUR if on else "none",
                                 alpha=0.22 if on else 1, ec=_ZONE_COLOUR, ls="-" if on else "--",
                                 lw=1, zorder=1))
        ax.plot([x], [y], marker="X", ms=8, color="k", mec="w", zorder=5)
        ax.annotate(f"{jam['id']}{'' if on else ' (off)'}", (x, y), xytext=(5, -12),
                    textcoords="offset points", fontsize=8, zorder=6)
    for wall in scenario.get("walls") or []:
        pts = np.asarray(wall["polyline"] if "polyline" in wall else [wall["start"], wall["end"]],
                         dtype=float)
        ax.plot(pts[:, 0], pts[:, 1], color="k", solid_capstyle="butt", zorder=3,
                lw=_wall_width(float(wall.get("attenuation_db", 0.0))))
    start = (scenario.get("swarm") or {}).get("start") or {}
    if "center" in start:
        ax.add_patch(Circle(tuple(start["center"]), float(start.get("radius", 0)), fill=False,
                            ls=":", ec="0.2", lw=1, zorder=2))
    elif "rect" in start:
        (x0, y0), (x1, y1) = start["rect"]
        ax.add_patch(Rectangle((min(x0, x1), min(y0, y1)), abs(x1 - x0), abs(y1 - y0),
                               fill=False, ls=":", ec="0.2", lw=1, zorder=2))
    for nid, path in _node_paths(scenario, stage).items():
        if len(path) > 1:
            for a, b in zip(path[:-1], path[1:]):
                ax.annotate("", b, a, arrowprops={"arrowstyle": "->", "color": "0.2", "lw": 1},
                            zorder=4)
        ax.plot(path[:1, 0], path[:1, 1], "o", color="k", mec="w", ms=7, zorder=5)
        ax.annotate(nid, tuple(path[0]), xytext=(5, 5), textcoords="offset points", fontsize=9,
                    zorder=6)
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def environment_legend(ax: Axes, scenario: dict[str, Any]) -> None:
    """A legend for `draw_environment`'s marks: start region, jammer zone on and off, jammer,
    node, and walls at the lightest and heaviest attenuation of the scenario. Outside the axes,
    below them, so it never hides the arena."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], ls=":", color="0.2", label="swarm start"),
               Line2D([], [], marker="o", ls="", color="k", mec="w", ms=7, label="network node")]
    if scenario.get("jammers"):
        handles += [Line2D([], [], marker="X", ls="", color="k", mec="w", ms=8, label="jammer"),
                    Patch(fc=_ZONE_COLOUR, alpha=0.22, ec=_ZONE_COLOUR, label="jamming zone (on)"),
                    Patch(fc="none", ec=_ZONE_COLOUR, ls="--", label="jamming zone (off)")]
    att = sorted({float(w.get("attenuation_db", 0.0)) for w in scenario.get("walls") or []})
    for a in ([att[0], att[-1]] if len(att) > 1 else att):
        handles.append(Line2D([], [], color="k", lw=_wall_width(a), label=f"wall {a:g} dB"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3,
              fontsize=7, frameon=False)


def run_selections(agents: pa.Table) -> pd.DataFrame:
    """The `selected` rows of one run's agents table: columns x, y (metres), behaviour, stage."""
    chosen = agents.filter(pc.fill_null(agents.column("selected"), False))
    cols = {c: chosen.column(c).to_numpy() for c in ("x", "y", "behaviour")}
    cols["stage"] = (chosen.column("stage").to_numpy() if "stage" in chosen.column_names
                     else np.zeros(chosen.num_rows, dtype=np.int8))
    return pd.DataFrame(cols)


def plot_behaviour_map(points: pd.DataFrame, scenario: dict[str, Any], title: str,
                       runs: int, stages: Sequence[int] | None = None) -> Figure:
    """Selections coloured by behaviour over the environment, one panel per stage when several.

    points: concatenated `run_selections` of `runs` runs. stages: the stage indices to draw
    (None: one panel with every stage's selections over the whole-run picture).
    """
    panels: list[int | None] = list(stages) if stages else [None]
    fig = Figure(figsize=(5.2 * len(panels), 5.6), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, stage in zip(axes, panels):
        draw_environment(ax, scenario, stage)
        cur = points if stage is None else points[points["stage"] == stage]
        colours = [BEHAVIOUR_COLOURS.get(int(b), OTHER_COLOUR) for b in cur["behaviour"]]
        ax.scatter(cur["x"], cur["y"], c=colours, s=6, alpha=0.5, lw=0, zorder=4.5,
                   rasterized=True)
        ax.set_title(f"{title}" + ("" if stage is None else f", stage {stage}")
                     + f"\n{len(cur)} selections, {runs} runs", fontsize=10)
    handles = [Line2D([], [], ls="", marker="o", color=c, label=f"MB-{b}")
               for b, c in BEHAVIOUR_COLOURS.items()]
    axes[-1].legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.8)
    return fig
