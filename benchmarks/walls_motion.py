"""Benchmark: the agents' swept-disc wall test (`Walls.motion_clear`), compiled, beside the two
forms it replaced, measured in this process.

A swarm stuck at a wall (Env 1.2 under MB-1 or MB-3, every generated environment's failing runs)
calls the test once or twice a step for the one or two agents pressed against the wall, for the
whole 50,000 steps. Cases: (segments × walls) = 1 × 1 (one agent at Env 1.2's wall), 2 × 8 (a
generated environment), 100 × 50 (a large swarm in a walled arena). Baselines:

- "python": the plain-Python float loop that served small cases (≤ 24 segment-wall pairs);
- "numpy": the (n, k) array form that served larger ones.

The compiled form gives the array form's bits (tests/test_walls.py checks it). The Python
baseline here leaves out the collinear branch, which random floats never take. Run: python benchmarks/walls_motion.py   (prints figures, asserts nothing)
"""

from __future__ import annotations

import math
import time

import numpy as np

from radio import Walls
from radio._wall_kernels import _point_segment_sq as _kernel_point_segment_sq
from radio._wall_kernels import motion_distances

#: The kernels' own point-to-segment helper, uncompiled: the plain-Python loop it replaced.
_point_segment_sq = _kernel_point_segment_sq.py_func


def python_form(w: Walls, s: np.ndarray, e: np.ndarray, r: float) -> np.ndarray:
    """The plain-Python loop over walls, per segment (the replaced small-case path)."""
    flat = list(zip(w._cx.tolist(), w._cy.tolist(), w._ex.tolist(), w._ey.tolist(),
                    w._wx.tolist(), w._wy.tolist(), w._ww.tolist()))
    out = []
    for (sx, sy), (ex, ey) in zip(s.tolist(), e.tolist()):
        mx, my = ex - sx, ey - sy
        mm = mx * mx + my * my
        best = math.inf
        for cx, cy, wex, wey, wx, wy, ww in flat:
            sa = (wx * (sy - cy)) - (wy * (sx - cx))
            sb = (wx * (ey - cy)) - (wy * (ex - cx))
            o1 = mx * (cy - sy) - my * (cx - sx)
            o2 = mx * (wey - sy) - my * (wex - sx)
            if o1 * o2 <= 0 and sa * sb <= 0:
                best = 0.0
                break
            d2 = min(_point_segment_sq(sx, sy, cx, cy, wx, wy, ww),
                     _point_segment_sq(ex, ey, cx, cy, wx, wy, ww))
            d2 = min(d2, _point_segment_sq(cx, cy, sx, sy, mx, my, mm))
            d2 = min(d2, _point_segment_sq(wex, wey, sx, sy, mx, my, mm))
            best = min(best, math.sqrt(d2))
        out.append(best > r)
    return np.array(out, dtype=bool)


def numpy_form(w: Walls, s: np.ndarray, e: np.ndarray, r: float) -> np.ndarray:
    """The (n, k) array form (the replaced large-case path)."""
    def seg_sq(px, py, cx, cy, wx, wy, ww):
        with np.errstate(invalid="ignore", divide="ignore"):
            t = ((px - cx) * wx + (py - cy) * wy) / ww
        t = np.clip(np.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)
        return (cx + t * wx - px) ** 2 + (cy + t * wy - py) ** 2

    sx, sy, ex, ey = s[:, 0:1], s[:, 1:2], e[:, 0:1], e[:, 1:2]
    hit = w._crossed(sx, sy, ex, ey, w._sides(s), w._sides(e))
    d2 = np.minimum(seg_sq(sx, sy, w._cx, w._cy, w._wx, w._wy, w._ww),
                    seg_sq(ex, ey, w._cx, w._cy, w._wx, w._wy, w._ww))
    mx, my = ex - sx, ey - sy
    mm = mx ** 2 + my ** 2
    d2 = np.minimum(d2, seg_sq(w._cx, w._cy, sx, sy, mx, my, mm))
    d2 = np.minimum(d2, seg_sq(w._ex, w._ey, sx, sy, mx, my, mm))
    return np.sqrt(np.where(hit, 0.0, d2)).min(axis=1) > r


def per_call_us(fn, *args, repeat: int = 5) -> float:
    best = math.inf
    calls = 2000
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        best = min(best, (time.perf_counter() - t) / calls)
    return best * 1e6


def main() -> None:
    rng = np.random.default_rng(3)
    motion_distances(np.zeros((1, 2)), np.ones((1, 2)), *[np.zeros(1)] * 7)  # compile / load
    print(f"{'segments x walls':>17} {'compiled us':>12} {'python us':>10} {'numpy us':>9} "
          f"{'python/compiled':>16} {'numpy/compiled':>15}")
    for n, k in ((1, 1), (2, 8), (100, 50)):
        start = rng.uniform(0, 100, (k, 2))
        ang = rng.uniform(0, 2 * np.pi, k)
        seg = np.stack([start, start + 20 * np.column_stack([np.cos(ang), np.sin(ang)])], axis=1)
        w = Walls(seg, np.full(k, 100.0))
        s = rng.uniform(0, 100, (n, 2))
        e = s + rng.normal(0, 0.02, (n, 2))
        assert np.array_equal(w.motion_clear(s, e, 0.2), numpy_form(w, s, e, 0.2))
        assert np.array_equal(python_form(w, s, e, 0.2), numpy_form(w, s, e, 0.2))
        c = per_call_us(w.motion_clear_unchecked, s, e, 0.2)  # what the agents' move calls
        p = per_call_us(python_form, w, s, e, 0.2)
        a = per_call_us(numpy_form, w, s, e, 0.2)
        print(f"{f'{n} x {k}':>17} {c:12.1f} {p:10.1f} {a:9.1f} {p / c:16.1f} {a / c:15.1f}")


if __name__ == "__main__":
    main()
