"""Replay a run directory as an animation: a GIF, an MP4 or a self-contained HTML page
(``desim replay RUN_DIR --out run.gif``; docs/replay.md).

Three layers, so that each can be tested alone:

- `load_run` and `frame_steps` check the inputs (run directory, ``--every/--start/--end``)
  before anything is drawn, raising one-line DesimErrors;
- `frames` computes what to draw at each frame as plain data (`Frame`): positions, behaviours,
  usable links, stage, active jammers, counters. Nothing in it touches matplotlib;
- `Painter` draws a `Frame` on a matplotlib figure, the environment through
  `analysis.draw_environment` (walls, jammer zones shaded when active in the frame's stage,
  nodes), and `write_replay` turns the painted frames into the output file, written
  atomically.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from desim.errors import DesimError
from desim.record.results import (
    RunResult,
    check_out_file,
    read_run,
)

__all__ = ["Frame", "SUFFIXES", "MAX_FRAMES", "AUTO_FRAMES", "check_out", "load_run",
           "frame_steps", "frames", "replay"]

#: The output kinds, by file name suffix.
SUFFIXES = (".gif", ".mp4", ".html")
#: At most this many frames: a GIF's frames are held in memory until it is written (~0.25 MB
#: each), an HTML page carries every frame (8-16 kB each).
MAX_FRAMES = 1000
#: Without --every, the smallest step count per frame that gives at most this many frames.
AUTO_FRAMES = 200
#: Frames per second of a GIF or MP4, and of the HTML player's play button.
FPS = 10
#: Pixels per inch of the frames: a 6-inch-wide figure gives 480-pixel-wide frames.
DPI = 80
#: Files a run directory must have for a replay (nodes.parquet is optional: nodes that never
#: moved are drawn at their scenario positions).
REQUIRED = ("summary.json", "scenario.yaml", "agents.parquet", "steps.parquet", "edges.parquet",
            "packets.parquet")
_COLUMNS = {"agents": ("step", "agent", "behaviour", "x", "y"),
            "steps": ("step", "stage", "delivered"),
            "edges": ("step", "i", "j", "added"),
            "packets": ("kind", "acknowledged"),
            "nodes": ("step", "node", "x", "y")}


# ------------------------------------------------------------------------------------ checks


def check_out(out: str | os.PathLike) -> str:
    """The output kind (``.gif``, ``.mp4`` or ``.html``) of ``out``; a one-line DesimError when
    the suffix is none of them, or for ``.mp4`` when ffmpeg is not on the PATH. Whether the file
    can be written is checked by `desim.results.check_out_file`."""
    suffix = Path(out).suffix.lower()
    if suffix not in SUFFIXES:
        raise DesimError(f"--out: {out}: replay writes .gif, .mp4 or .html; give a name ending "
                         "in one of them")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise DesimError(f"--out: {out}: ffmpeg not found; use .gif or .html")
    return suffix


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def load_run(run_dir: str | os.PathLike) -> RunResult:
    """Read a run directory for a replay, or raise a one-line DesimError saying what is wrong
    with it: not a directory, a failed run (error.json), a file missing, unreadable or without
    the columns a replay needs."""
    import pyarrow as pa
    import yaml

    d = Path(run_dir)
    if not d.is_dir():
        raise DesimError(f"{run_dir}: " + ("not a directory" if d.exists() else "no such directory"))
    if (d / "error.json").exists() and not (d / "summary.json").exists():
        try:
            why = json.loads((d / "error.json").read_text()).get("error")
        except (OSError, ValueError, AttributeError):
            why = None
        raise DesimError(f"{run_dir}: a failed run (error.json)" + (f": {_first_line(why)}" if why else ""))
    missing = [f for f in REQUIRED if not (d / f).is_file()]
    if missing:
        raise DesimError(f"{run_dir}: not a complete run directory (no {', '.join(missing)})")
    try:
        run = read_run(d)
    except (OSError, ValueError, yaml.YAMLError, pa.ArrowException) as exc:
        raise DesimError(f"{run_dir}: damaged run directory ({_first_line(exc)})") from None
    if not isinstance(run.summary, dict) or not isinstance(run.scenario, dict):
        raise DesimError(f"{run_dir}: damaged run directory (summary.json or scenario.yaml is not a mapping)")
    for name, cols in _COLUMNS.items():
        df = run.traces.get(name)
        if df is None:
            continue
        lacking = [c for c in cols if c not in df.columns]
        if lacking:
            raise DesimError(f"{run_dir}: damaged run directory ({name}.parquet has no column "
                             f"{', '.join(lacking)})")
    if "n_agents" not in run.summary or not len(run.traces["steps"]):
        raise DesimError(f"{run_dir}: damaged run directory (no n_agents in summary.json, or no steps)")
    return run


def _count(start: int, end: int, every: int) -> int:
    """Frames of `frame_steps`: start, start + every, … up to end, and end itself."""
    return (end - start) // every + 1 + (1 if (end - start) % every else 0)


def frame_steps(run: RunResult, every: int | None = None, start: int | None = None,
                end: int | None = None) -> list[int]:
    """The steps drawn, one per frame: ``start``, ``start + every``, … up to ``end``, and ``end``
    itself last (so a replay always shows how the run ended). ``start`` and ``end`` default to
    the run's first and last steps; ``every`` to the smallest step count that gives at most
    `AUTO_FRAMES` frames. A one-line DesimError (naming the option) when they are outside the
    run, ``start >= end``, ``every < 1`` or the replay would have more than `MAX_FRAMES` frames."""
    recorded = run.traces["steps"]["step"]
    first, last = int(recorded.min()), int(recorded.max())
    span = f"steps {first}..{last}"
    for name, value in (("--start", start), ("--end", end)):
        if value is not None and not first <= value <= last:
            raise DesimError(f"{name}: {value} is outside the run ({span})")
    s = first if start is None else int(start)
    e = last if end is None else int(end)
    if s >= e:
        raise DesimError(f"--start: {s} must be below --end {e}" if start is not None or end is not None
                         else f"the run has a single step ({span}): nothing to replay")
    if every is None:
        every = max(1, math.ceil((e - s) / AUTO_FRAMES))
        while _count(s, e, every) > AUTO_FRAMES:
            every += 1
    elif every < 1:
        raise DesimError(f"--every: {every} must be >= 1")
    n = _count(s, e, every)
    if n > MAX_FRAMES:
        need = every
        while _count(s, e, need) > MAX_FRAMES:
            need += 1
        raise DesimError(f"--every: {every} gives {n:,} frames for steps {s}..{e}; at most "
                         f"{MAX_FRAMES:,} (use --every {need} or more, or a shorter --start/--end)")
    out = list(range(s, e + 1, every))
    if out[-1] != e:
        out.append(e)
    return out


# ------------------------------------------------------------------------------ what to draw


@dataclass(frozen=True)
class Frame:
    """What one frame shows (plain data; `Painter` draws it).

    positions: (A, 2) agent positions in metres (NaN for an agent not yet recorded);
    behaviours: (A,) active behaviour (1, 2, 3); nodes: node id -> (x, y); links: usable links
    as device pairs (i, j), agents 0..A−1 then nodes A.. in scenario order; jammers_active: ids
    of the jammers on in ``stage``; delivered and acknowledged: data packets delivered and
    acknowledged home by ``step``, of ``packets``.
    """

    step: int
    seconds: float
    stage: int
    stages: int
    jammers_active: tuple[str, ...]
    positions: np.ndarray
    behaviours: np.ndarray
    nodes: dict[str, tuple[float, float]]
    links: tuple[tuple[int, int], ...]
    delivered: int
    acknowledged: int
    packets: int


def _last_at(steps: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Per wanted step, the index of the last entry of sorted ``steps`` at or before it (−1 if
    none): the recorded value in force at that step."""
    return np.searchsorted(steps, wanted, side="right") - 1


def frames(run: RunResult, steps: Sequence[int]) -> list[Frame]:
    """The `Frame` of each of ``steps`` (ascending). Agent positions and behaviours are the last
    recorded at or before each step (a run with ``--trace-every N`` records them every N
    steps), node positions likewise from nodes.parquet (the scenario position before any)."""
    wanted = np.asarray(list(steps), dtype=np.int64)
    scenario = run.scenario
    A = int(run.summary["n_agents"])
    dt = float(scenario.get("step_seconds", 0.1))
    stage_list = scenario.get("stages") or []

    st = run.traces["steps"].sort_values("step", kind="stable")
    idx = np.clip(_last_at(st["step"].to_numpy(), wanted), 0, None)
    stage = st["stage"].to_numpy()[idx].astype(int)
    delivered = st["delivered"].to_numpy()[idx].astype(int)

    packets = run.traces["packets"]
    acked = packets.loc[packets["kind"].astype(str) == "data", "acknowledged"].dropna()
    acked = np.sort(acked.to_numpy(dtype=np.int64))
    acknowledged = np.searchsorted(acked, wanted, side="right")
    total = int(run.summary.get("p", sum(int(s.get("packets", 0)) for s in stage_list)))

    ag = run.traces["agents"].sort_values(["agent", "step"], kind="stable")
    positions = np.full((len(wanted), A, 2), np.nan)
    behaviours = np.zeros((len(wanted), A), dtype=int)
    for a, rows in ag.groupby("agent", sort=True):
        if not 0 <= int(a) < A:
            continue
        k = _last_at(rows["step"].to_numpy(), wanted)
        ok = k >= 0
        xy = rows[["x", "y"]].to_numpy(dtype=float)
        positions[ok, int(a)] = xy[k[ok]]
        behaviours[ok, int(a)] = rows["behaviour"].to_numpy()[k[ok]]

    node_ids = [str(n["id"]) for n in scenario.get("nodes") or []]
    node_pos = np.array([[n["position"] for n in scenario.get("nodes") or []]], dtype=float)
    node_pos = np.repeat(node_pos.reshape(1, len(node_ids), 2), len(wanted), axis=0)
    moves = run.traces.get("nodes")
    if moves is not None and len(moves):
        moves = moves.sort_values("step", kind="stable")
        for nid, rows in moves.groupby(moves["node"].astype(str), sort=False):
            if nid not in node_ids:
                continue
            k = _last_at(rows["step"].to_numpy(), wanted)
            ok = k >= 0
            node_pos[ok, node_ids.index(nid)] = rows[["x", "y"]].to_numpy(dtype=float)[k[ok]]

    graphs = run.link_graphs(wanted.tolist())
    out = []
    for f, t in enumerate(wanted.tolist()):
        s = int(stage[f])
        active = (stage_list[s].get("jammers_active") or []) if 0 <= s < len(stage_list) else []
        out.append(Frame(step=t, seconds=t * dt, stage=s, stages=len(stage_list),
                         jammers_active=tuple(str(j) for j in active),
                         positions=positions[f], behaviours=behaviours[f],
                         nodes={nid: (float(x), float(y)) for nid, (x, y) in zip(node_ids, node_pos[f])},
                         links=tuple(sorted((min(i, j), max(i, j)) for i, j in graphs[t].edges())),
                         delivered=int(delivered[f]), acknowledged=int(acknowledged[f]),
                         packets=total))
    return out


# ----------------------------------------------------------------------------------- drawing


# ------------------------------------------------------------------------------------ output


def replay(run_dir: str | os.PathLike, out: str | os.PathLike, every: int | None = None,
           start: int | None = None, end: int | None = None, fps: int = FPS) -> list[int]:
    """`desim replay`: check everything (output suffix and ffmpeg, run directory, steps, a
    writable output), then draw and write the replay. Returns the steps drawn."""
    check_out(out)
    run = load_run(run_dir)
    steps = frame_steps(run, every, start, end)
    check_out_file(out)
    from analysis.replay_draw import (
        write_replay,  # matplotlib only once inputs are checked
    )

    write_replay(run, frames(run, steps), out, fps)
    return steps
