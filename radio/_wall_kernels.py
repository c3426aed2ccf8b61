"""Compiled wall geometry of the radio package (numba, cached on disk after the first
compile): nearest wall points, swept-disc clearance, the agents' stop and slide at walls and
the wall loss of link rows.

Same contract as radio/_kernels.py: IEEE arithmetic, comparisons and sqrt only, no fast-math,
element by element in the order of the array formulations they replace (benchmarks/
identity_check.py checks whole runs). Ties go to the lower wall index.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["motion_distances", "nearest_wall_points", "pair_geometry", "stop_at_walls",
           "wall_loss_rows"]


@numba.njit(cache=True, nogil=True)
def nearest_wall_points(p, cx, cy, wx, wy, ww):
    """Distance (n,) from each point to its nearest wall point and the unit vector (n, 2)
    toward it ((0, 0) on a wall); walls are segments c + t·w, t in [0, 1], ww = |w|² (a
    zero-length wall is a point). Ties go to the lower wall index (radio.walls.Walls
    .distance_to_nearest)."""
    n = p.shape[0]
    k = cx.shape[0]
    dist = np.empty(n)
    unit = np.zeros((n, 2))
    for i in range(n):
        px, py = p[i, 0], p[i, 1]
        best = np.inf
        bx = by = 0.0
        for w in range(k):
            num = (px - cx[w]) * wx[w] + (py - cy[w]) * wy[w]
            t = num / ww[w] if ww[w] != 0 else 0.0
            if not np.isfinite(t):
                t = 0.0                              # nan_to_num
            t = t if t > 0.0 else 0.0                # clip to [0, 1] as np.clip does
            t = t if t < 1.0 else 1.0
            qx = cx[w] + t * wx[w]
            qy = cy[w] + t * wy[w]
            d2 = (qx - px) * (qx - px) + (qy - py) * (qy - py)
            if d2 < best or w == 0:
                best = d2
                bx, by = qx, qy
        d = math.sqrt(best)
        dist[i] = d
        if d > 0:
            unit[i, 0] = (bx - px) / d
            unit[i, 1] = (by - py) / d
    return dist, unit


@numba.njit(cache=True, nogil=True, inline="always")
def _point_segment_sq(px, py, cx, cy, wx, wy, ww):
    """Squared distance from a point to the segment c + t·w, t in [0, 1] (a zero-length segment
    is a point). Plain-Python-valid, so ``.py_func`` is the benchmark's uncompiled baseline."""
    num = (px - cx) * wx + (py - cy) * wy
    t = num / ww if ww != 0 else 0.0
    if not math.isfinite(t):
        t = 0.0
    t = min(max(t, 0.0), 1.0)
    dx = (cx + t * wx) - px
    dy = (cy + t * wy) - py
    return dx * dx + dy * dy


@numba.njit(cache=True, nogil=True, inline="always")
def _motion_distance(sx, sy, qx, qy, cx, cy, ex, ey, wx, wy, ww):
    """Distance from the motion segment s→q to the nearest wall (0 where it crosses or touches
    one): radio.walls.Walls._segment_distance_py, the same operations in the same order."""
    mx, my = qx - sx, qy - sy
    mm = mx * mx + my * my
    best = np.inf
    for w in range(cx.shape[0]):
        sa = (wx[w] * (sy - cy[w])) - (wy[w] * (sx - cx[w]))
        sb = (wx[w] * (qy - cy[w])) - (wy[w] * (qx - cx[w]))
        o1 = mx * (cy[w] - sy) - my * (cx[w] - sx)
        o2 = mx * (ey[w] - sy) - my * (ex[w] - sx)
        if o1 * o2 <= 0 and sa * sb <= 0:
            if not (o1 == 0 and o2 == 0 and sa == 0 and sb == 0):
                return 0.0
            # Collinear: the bounding boxes decide.
            lo_x = max(min(sx, qx), min(cx[w], ex[w]))
            hi_x = min(max(sx, qx), max(cx[w], ex[w]))
            lo_y = max(min(sy, qy), min(cy[w], ey[w]))
            hi_y = min(max(sy, qy), max(cy[w], ey[w]))
            if lo_x <= hi_x and lo_y <= hi_y:
                return 0.0
        d2 = min(_point_segment_sq(sx, sy, cx[w], cy[w], wx[w], wy[w], ww[w]),
                 _point_segment_sq(qx, qy, cx[w], cy[w], wx[w], wy[w], ww[w]))
        d2 = min(d2, _point_segment_sq(cx[w], cy[w], sx, sy, mx, my, mm))
        d2 = min(d2, _point_segment_sq(ex[w], ey[w], sx, sy, mx, my, mm))
        best = min(best, math.sqrt(d2))
    return best


@numba.njit(cache=True, nogil=True)
def motion_distances(s, e, cx, cy, ex, ey, wx, wy, ww):
    """Distance (n,) from each motion segment s[i]→e[i] to the nearest wall (0 where it
    crosses or touches one), `_motion_distance` per segment."""
    n = s.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = _motion_distance(s[i, 0], s[i, 1], e[i, 0], e[i, 1], cx, cy, ex, ey, wx, wy, ww)
    return out


@numba.njit(cache=True, nogil=True)
def stop_at_walls(P, new, v, step, wall_d, wall_dir, r, dt, cx, cy, ex, ey, wx, wy, ww):
    """Walls stop the agents' move of a step, in place in ``new`` (A, 2): an agent whose sensed
    wall distance ``wall_d`` is within reach of its step (``step`` > 0 and wall_d <= r + step
    + 1e-6) takes the exact swept-disc test; a blocked one slides along the wall (its velocity
    ``v`` less the part toward the closest wall, direction ``wall_dir``, and 1 mm off it) if the
    slide is clear, else stays. Returns (agents blocked, whether any position differs from P)
    (desim.core.motion.move_agents: the array form's operations in its order)."""
    blocked = 0
    for a in range(P.shape[0]):
        if not (step[a] > 0 and wall_d[a] <= r + step[a] + 1e-6):
            continue
        px, py = P[a, 0], P[a, 1]
        if _motion_distance(px, py, new[a, 0], new[a, 1], cx, cy, ex, ey, wx, wy, ww) > r:
            continue
        blocked += 1
        nx, ny = wall_dir[a, 0], wall_dir[a, 1]
        vx, vy = v[a, 0], v[a, 1]
        into = max(vx * nx + vy * ny, 0.0)
        ax = (px + (vx - into * nx) * dt) - 1e-3 * nx
        ay = (py + (vy - into * ny) * dt) - 1e-3 * ny
        if _motion_distance(px, py, ax, ay, cx, cy, ex, ey, wx, wy, ww) > r:
            new[a, 0], new[a, 1] = ax, ay
        else:
            new[a, 0], new[a, 1] = px, py
    moved = False
    if blocked:
        for a in range(P.shape[0]):
            if new[a, 0] != P[a, 0] or new[a, 1] != P[a, 1]:
                moved = True
                break
    return blocked, moved


@numba.njit(cache=True, nogil=True, inline="always")
def _link_loss(ax, ay, bx, by, SA, ia, SB, ib, cx, cy, ex, ey, att):
    """Summed loss in dB of the walls the closed link a→b crosses, walls in index order;
    SA[ia, w], SB[ib, w]: the ends' orientations against wall w's line (radio.walls.Walls
    ._sides). Both orientation products <= 0; where all four orientations are exactly 0
    (collinear) the bounding boxes decide (radio.walls._segments_cross, element by element)."""
    rx, ry = bx - ax, by - ay
    acc = 0.0
    for w in range(cx.shape[0]):
        s1, s2 = SA[ia, w], SB[ib, w]
        if s1 * s2 > 0:
            continue                      # both ends strictly on one side
        o1 = rx * (cy[w] - ay) - ry * (cx[w] - ax)
        o2 = rx * (ey[w] - ay) - ry * (ex[w] - ax)
        if o1 * o2 > 0:
            continue
        if o1 == 0 and o2 == 0 and s1 == 0 and s2 == 0:
            if not (max(min(ax, bx), min(cx[w], ex[w])) <= min(max(ax, bx), max(cx[w], ex[w]))
                    and max(min(ay, by), min(cy[w], ey[w]))
                    <= min(max(ay, by), max(cy[w], ey[w]))):
                continue
        acc += att[w]
    return acc


@numba.njit(cache=True, nogil=True)
def wall_loss_rows(a, b, sb, a_in_b, cx, cy, ex, ey, wx, wy, att):
    """(q, p) summed wall loss in dB of the links a[i]→b[j], walls in index order.

    ``sb`` (p, k): each point b's orientation against each wall's line (radio.walls.Walls
    ._sides), kept by the caller; when the points a are b[a_in_b] (moved devices, ``a_in_b``
    (q,), else empty) their new sides are written into sb first. A link crosses a wall when the
    closed segments share a point (`_link_loss`)."""
    q, p, k = a.shape[0], b.shape[0], cx.shape[0]
    sa = np.empty((q, k))
    for i in range(q):
        ax, ay = a[i, 0], a[i, 1]
        for w in range(k):
            sa[i, w] = (wx[w] * (ay - cy[w])) - (wy[w] * (ax - cx[w]))
    for i in range(a_in_b.shape[0]):
        for w in range(k):
            sb[a_in_b[i], w] = sa[i, w]
    out = np.zeros((q, p))
    for i in range(q):
        ax, ay = a[i, 0], a[i, 1]
        for j in range(p):
            out[i, j] = _link_loss(ax, ay, b[j, 0], b[j, 1], sa, i, sb, j, cx, cy, ex, ey, att)
    return out


@numba.njit(cache=True, nogil=True)
def pair_geometry(P, i, j, S, cx, cy, ex, ey, att):
    """Distance (m,) |P[i[e]] − P[j[e]]| (hypot, as np.hypot) and summed wall loss (m,) in dB
    of each link P[i[e]]→P[j[e]], walls in index order; ``S`` (n, k): every point's orientation
    against every wall's line (radio.walls.Walls._sides). The sparse channel's per-pair update
    without gathering the ends (radio.walls.Walls._loss_pairs, link by link)."""
    m = i.shape[0]
    d = np.empty(m)
    loss = np.zeros(m)
    for e in range(m):
        a, b = i[e], j[e]
        ax, ay, bx, by = P[a, 0], P[a, 1], P[b, 0], P[b, 1]
        d[e] = math.hypot(ax - bx, ay - by)
        loss[e] = _link_loss(ax, ay, bx, by, S, a, S, b, cx, cy, ex, ey, att)
    return d, loss
