"""Drawing a replay's frames (`Painter`: environment, agents in behaviour colours, links, the
clock line) and writing them as a GIF, an MP4 or a self-contained HTML player."""

from __future__ import annotations

import base64
import io
import json
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from analysis.replay import (
    DPI,
    FPS,
    Frame,
)
from desim.errors import DesimError
from desim.record.results import (
    RunResult,
    write_atomic_bytes,
    write_atomic_text,
)

__all__ = ['Painter', 'write_replay']


class Painter:
    """Draws `Frame`s of one run on one matplotlib figure, frame after frame.

    The environment (`analysis.draw_environment`: arena, walls, jammer zones shaded when active
    in the frame's stage, nodes and their waypoints) is drawn again only when the stage changes;
    links, agents, node positions and the clock line are updated in place. The layout is fixed,
    so every frame has the same size and nothing jumps between frames.
    """

    def __init__(self, run: RunResult):
        from matplotlib.figure import (
            Figure,  # not pyplot: no backend, no global figure list
        )

        self.scenario = run.scenario
        self.A = int(run.summary["n_agents"])
        self.node_ids = [str(n["id"]) for n in self.scenario.get("nodes") or []]
        arena = self.scenario.get("arena") or {}
        ratio = float(arena.get("height", 100)) / float(arena.get("width", 100))
        self.equal = 0.25 <= ratio <= 4.0
        # As `desim render`: 6 inches wide, the height from the arena's aspect (capped at 4:1
        # either way); margins in inches for the clock and title above, the axis labels and
        # the legend below. The axes are placed once, so no frame moves anything.
        left, right, top, bottom = 0.6, 0.2, 0.7, 0.9
        box_w = 6 - left - right
        box_h = box_w * min(4.0, max(0.25, ratio))
        # An even number of pixels: H.264's yuv420p frames (MP4) need even sizes.
        height = 2 * math.ceil((box_h + top + bottom) * DPI / 2) / DPI
        self.fig = Figure(figsize=(6, height), dpi=DPI)
        self.ax = self.fig.add_axes((left / 6, bottom / height, box_w / 6, box_h / height))
        s = run.summary
        self.title = f"{s.get('scenario', '?')}  {s.get('controller', '?')}  seed {s.get('seed', '?')}"
        self.clock = self.fig.text(left / 6, 1 - 0.22 / height, "", ha="left", va="center",
                                   fontsize=9, family="monospace")
        self.stage: int | None = None

    def _environment(self, stage: int) -> None:
        from matplotlib.collections import LineCollection
        from matplotlib.lines import Line2D

        from analysis.maps import BEHAVIOUR_COLOURS, draw_environment

        ax = self.ax
        ax.clear()
        draw_environment(ax, self.scenario, stage=stage)
        ax.set_aspect("equal" if self.equal else "auto")
        ax.set_title(self.title, fontsize=9)
        self.links = LineCollection([], colors="0.35", linewidths=0.7, alpha=0.8, zorder=4.2)
        ax.add_collection(self.links)
        self.node_marks = ax.scatter([], [], s=30, c="k", edgecolors="w", zorder=5.5)
        self.agents = ax.scatter([], [], s=28, edgecolors="k", linewidths=0.4, zorder=7)
        handles = [Line2D([], [], ls="", marker="o", color=c, mec="k", mew=0.4, label=f"MB-{b}")
                   for b, c in BEHAVIOUR_COLOURS.items()]
        handles.append(Line2D([], [], color="0.35", lw=0.7, label="usable link"))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4,
                  fontsize=7, frameon=False)
        self.stage = stage

    def paint(self, frame: Frame) -> None:
        """Draw ``frame`` (the figure is then ready to be saved or grabbed)."""
        from analysis.maps import BEHAVIOUR_COLOURS, OTHER_COLOUR

        if frame.stage != self.stage:
            self._environment(frame.stage)
        devices = np.vstack([frame.positions,
                             np.array([frame.nodes[n] for n in self.node_ids], dtype=float).reshape(-1, 2)])
        self.links.set_segments([devices[[i, j]] for i, j in frame.links
                                 if np.isfinite(devices[[i, j]]).all()])
        self.node_marks.set_offsets(devices[self.A:])
        self.agents.set_offsets(frame.positions)
        self.agents.set_facecolors([BEHAVIOUR_COLOURS.get(int(b), OTHER_COLOUR)
                                    for b in frame.behaviours])
        # Stage indices from 0, as in the result files and `desim render --stage`.
        stage = f"stage {frame.stage} (of {frame.stages})"
        self.clock.set_text(f"t = {frame.seconds:.1f} s (step {frame.step})  {stage}  "
                            f"delivered {frame.delivered}/{frame.packets}  "
                            f"acked {frame.acknowledged}")

    def png(self) -> bytes:
        buf = io.BytesIO()
        self.fig.savefig(buf, format="png", dpi=DPI)
        return buf.getvalue()

    def painted(self, frame_list: Sequence[Frame]) -> Iterator[Frame]:
        """Paint each frame in turn, yielding it once the figure shows it."""
        for frame in frame_list:
            self.paint(frame)
            yield frame

def _flat(im):
    """``im`` (a Pillow image of a frame) as a 256-colour palette image, for a GIF frame or a
    small PNG. The palette is adaptive (median cut) with exact entries reserved for the
    behaviour colours, black and white, and every pixel takes its nearest entry (no
    dithering): a colour few pixels show, like one agent's, is never merged into another."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    from analysis.maps import BEHAVIOUR_COLOURS, OTHER_COLOUR

    behaviours = [np.array(to_rgb(c)) for c in BEHAVIOUR_COLOURS.values()]
    # and their blends toward the markers' black edge and the white ground (antialiasing)
    keys = [tuple(c * (1 - t) + end * t) for c in behaviours for end in (0.0, 1.0)
            for t in (0.0, 1 / 3, 2 / 3) if t or end == 0.0]
    keys += [to_rgb(c) for c in (OTHER_COLOUR, "k", "w")]
    rgb = im.convert("RGB")
    adaptive = rgb.quantize(256 - len(keys), dither=Image.Dither.NONE)
    palette = np.asarray(adaptive.getpalette()[: 3 * (256 - len(keys))], dtype=np.int64).reshape(-1, 3)
    palette = np.vstack([palette, np.rint(255 * np.asarray(keys)).astype(np.int64)])
    # Nearest entry of each distinct colour, exactly (Pillow's own mapping to a given palette
    # works on 5-bit boxes, which turns white into the nearest grey).
    pixels = np.asarray(rgb, dtype=np.int64)
    code = (pixels[..., 0] << 16) | (pixels[..., 1] << 8) | pixels[..., 2]
    colours, inverse = np.unique(code.ravel(), return_inverse=True)
    distinct = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1)
    nearest = ((distinct[:, None, :] - palette[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
    out = Image.fromarray(nearest[inverse].reshape(code.shape).astype(np.uint8), mode="P")
    out.putpalette(palette.astype(np.uint8).ravel().tolist())
    return out

def _pillow_writer(fps: int):
    """matplotlib's PillowWriter, keeping each frame as a `_flat` palette image instead of RGB:
    a GIF stores palette images anyway, this one keeps the behaviour colours exact, and it
    cuts the memory the frames take until the file is written by three."""
    from matplotlib.animation import PillowWriter

    class PaletteWriter(PillowWriter):
        def grab_frame(self, **savefig_kwargs):
            super().grab_frame(**savefig_kwargs)
            self._frames[-1] = _flat(self._frames[-1])

    return PaletteWriter(fps=fps)

def _movie(painter: Painter, frame_list: Sequence[Frame], out: str | os.PathLike, fps: int) -> bytes:
    """The GIF or MP4 of the frames, made in a scratch directory (both writers need a file name
    with the right suffix) and returned as bytes for the atomic write. ffmpeg failing (it
    closes its pipe, or exits non-zero) is a one-line DesimError."""
    import subprocess

    from matplotlib.animation import FFMpegWriter

    suffix = Path(out).suffix.lower()
    writer = _pillow_writer(fps) if suffix == ".gif" else FFMpegWriter(
        fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    with tempfile.TemporaryDirectory(prefix="desim-replay-") as scratch:
        path = os.path.join(scratch, "replay" + suffix)
        try:
            with writer.saving(painter.fig, path, DPI):
                for _ in painter.painted(frame_list):
                    writer.grab_frame()
        except (BrokenPipeError, subprocess.CalledProcessError) as exc:
            code = getattr(exc, "returncode", None)
            raise DesimError(f"--out: {out}: ffmpeg failed"
                             + (f" (exit status {code})" if code is not None else "")) from None
        return Path(path).read_bytes()

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>desim replay: __TITLE__</title>
<style>
body { font-family: sans-serif; margin: 1em; }
#replay-controls { display: flex; gap: 0.8em; align-items: center; max-width: __WIDTH__px; }
#replay-slider { flex: 1; }
#replay-label { font-family: monospace; white-space: nowrap; }
</style>
</head>
<body>
<main id="replay" data-frames="__N__" data-ready="0" data-frame="0">
<canvas id="replay-canvas" width="__WIDTH__" height="__HEIGHT__"></canvas>
<div id="replay-controls">
<button id="replay-play" type="button">Play</button>
<input id="replay-slider" type="range" min="0" max="__LAST__" step="1" value="0" aria-label="frame">
<span id="replay-label"></span>
</div>
<p><small>desim replay of __TITLE__: __N__ frames, steps __FIRST__..__END__. Space plays or
pauses; the arrow keys move the slider.</small></p>
</main>
<script id="replay-data" type="application/json">__DATA__</script>
<script>
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("replay-data").textContent);
  var n = data.frames.length, root = document.getElementById("replay");
  var canvas = document.getElementById("replay-canvas"), ctx = canvas.getContext("2d");
  var slider = document.getElementById("replay-slider");
  var button = document.getElementById("replay-play");
  var label = document.getElementById("replay-label");
  var images = [], loaded = 0, current = 0, timer = null;
  function show(k) {
    current = Math.max(0, Math.min(n - 1, k | 0));
    slider.value = current;
    var im = images[current];
    if (im && im.complete && im.naturalWidth) { ctx.drawImage(im, 0, 0); }
    label.textContent = "frame " + (current + 1) + "/" + n + "  step " + data.steps[current];
    root.dataset.frame = current;
  }
  function stop() { clearInterval(timer); timer = null; button.textContent = "Play"; }
  function play() {
    if (current >= n - 1) { show(0); }
    button.textContent = "Pause";
    timer = setInterval(function () {
      if (current >= n - 1) { stop(); } else { show(current + 1); }
    }, 1000 / data.fps);
  }
  button.addEventListener("click", function () { if (timer) { stop(); } else { play(); } });
  slider.addEventListener("input", function () { if (timer) { stop(); } show(+slider.value); });
  document.addEventListener("keydown", function (e) {
    if (e.key === " " && e.target !== button) { e.preventDefault(); button.click(); }
  });
  data.frames.forEach(function (src, k) {
    var im = new Image();
    im.onload = function () {
      loaded += 1;
      if (k === current) { show(k); }
      if (loaded === n) { root.dataset.ready = "1"; }
    };
    im.onerror = function () { root.dataset.ready = "error"; };
    im.src = "data:image/png;base64," + src;
    images.push(im);
  });
  show(0);
}());
</script>
</body>
</html>
"""

def _page(painter: Painter, frame_list: Sequence[Frame], fps: int) -> str:
    """The self-contained HTML player: every frame a base64 PNG, a canvas, a play/pause button
    and a slider; no external resource."""
    import html

    from PIL import Image

    pngs = []
    for _ in painter.painted(frame_list):
        # A 256-colour palette PNG: the frames are flat colours, and it is under half the size.
        buf = io.BytesIO()
        _flat(Image.open(io.BytesIO(painter.png()))).save(buf, format="PNG", optimize=True)
        pngs.append(base64.b64encode(buf.getvalue()).decode("ascii"))
    width, height = painter.fig.canvas.get_width_height()
    data = json.dumps({"fps": fps, "steps": [f.step for f in frame_list], "frames": pngs},
                      separators=(",", ":"))
    fields = {"__TITLE__": html.escape(painter.title), "__WIDTH__": str(width),
              "__HEIGHT__": str(height), "__N__": str(len(frame_list)),
              "__LAST__": str(len(frame_list) - 1), "__FIRST__": str(frame_list[0].step),
              "__END__": str(frame_list[-1].step)}
    page = _PAGE
    for key, value in fields.items():
        page = page.replace(key, value)
    return page.replace("__DATA__", data)

def write_replay(run: RunResult, frame_list: Sequence[Frame], out: str | os.PathLike,
                 fps: int = FPS) -> None:
    """Draw ``frame_list`` into ``out`` (.gif, .mp4 or .html by its suffix), atomically: the
    file appears whole or not at all."""
    suffix = Path(out).suffix.lower()
    painter = Painter(run)
    if suffix == ".html":
        write_atomic_text(Path(out), _page(painter, frame_list, fps))
    else:
        write_atomic_bytes(out, _movie(painter, frame_list, out, fps))
