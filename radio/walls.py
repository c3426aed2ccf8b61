"""Wall segments: radio attenuation of straight links, distance and collision queries."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString

from radio._wall_kernels import (
    motion_distances,
    nearest_wall_points,
    pair_geometry,
    stop_at_walls,
    wall_loss_rows,
)
from radio.propagation import Metres

__all__ = ["Walls"]

_CHUNK = 1 << 20  # max (links × walls) elements per vectorised pass: bounds temporaries to ~8 MB
_NO_INDEX = np.zeros(0, np.int64)  # `_rows` without moved points of b


def _points(name: str, value, allow_empty: bool = True) -> np.ndarray:
    """`value` as a finite (n, 2) float64 array, or ValueError naming it."""
    p = np.asarray(value, dtype=float)
    if p.ndim == 1 and p.size == 0 and allow_empty:
        p = p.reshape(0, 2)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name}: shape {p.shape} must be (n, 2) metres")
    if not np.isfinite(p).all():
        raise ValueError(f"{name}: every coordinate must be finite")
    return p


def _segments_cross(ax, ay, bx, by, cx, cy, ex, ey, sa, sb) -> np.ndarray:
    """Whether closed segments a→b and c→e share a point; all arguments broadcast.

    sa, sb = orient(c, e, a), orient(c, e, b) (the callers keep them per point). Standard
    four-orientation test; when all four orientations are 0 (collinear) the bounding boxes
    decide. Orientations are taken relative to a, so a shared end point gives an exact 0.
    """
    rx, ry = bx - ax, by - ay
    o1 = rx * (cy - ay) - ry * (cx - ax)
    o2 = rx * (ey - ay) - ry * (ex - ax)
    p12 = o1 * o2
    hit = (p12 <= 0) & (sa * sb <= 0)
    # Collinear pairs are rare; the gate keeps the common path to the product test above.
    if (p12 == 0).any():
        col = (o1 == 0) & (o2 == 0) & (sa == 0) & (sb == 0)
        if col.any():
            lo_x = np.maximum(np.minimum(ax, bx), np.minimum(cx, ex))
            hi_x = np.minimum(np.maximum(ax, bx), np.maximum(cx, ex))
            lo_y = np.maximum(np.minimum(ay, by), np.minimum(cy, ey))
            hi_y = np.minimum(np.maximum(ay, by), np.maximum(cy, ey))
            hit = hit & (~col | ((lo_x <= hi_x) & (lo_y <= hi_y)))
    return hit


class Walls:
    """Straight wall segments, each with its own attenuation in dB.

    A link (straight segment between two points) loses the sum of the attenuations of every
    wall it crosses. "Crosses" means the closed link segment and the closed wall segment share at
    least one point — exactly shapely's ``intersects``: a link that merely touches a wall's end
    point, or ends on a wall, counts that wall once; a link collinear with and overlapping a wall
    counts it once; a parallel link that does not touch it loses nothing. Each wall counts at most
    once per link, so a link through the shared corner of two segments of a polyline counts both.

    The test is a vectorised orientation (cross-product sign) test; it is exact for coordinates
    whose products are exact in float64 (e.g. multiples of 1/1024 m below 10⁵ m), exact for end
    points shared with a wall, and agrees with shapely's robust predicates except in
    near-degenerate cases (a link passing within ~1e-12 m of a wall end point).

    segments: (k, 2, 2) float64 metres, ``segments[w] = [[x0, y0], [x1, y1]]``; k may be 0.
    attenuation_db: (k,) float64 dB, each finite and >= 0.
    """

    __slots__ = ("_seg", "_att", "_cx", "_cy", "_ex", "_ey", "_wx", "_wy", "_ww", "_geometry")

    def __init__(self, segments, attenuation_db) -> None:
        seg = np.array(segments, dtype=float)  # a private copy: it is frozen below
        if seg.size == 0:
            seg = seg.reshape(0, 2, 2)
        if seg.ndim != 3 or seg.shape[1:] != (2, 2):
            raise ValueError(f"segments: shape {seg.shape} must be (k, 2, 2) metres")
        if not np.isfinite(seg).all():
            raise ValueError("segments: every coordinate must be finite")
        att = np.array(attenuation_db, dtype=float).reshape(-1)
        if att.shape != (seg.shape[0],):
            raise ValueError(f"attenuation_db: {att.size} values must be one per wall "
                             f"({seg.shape[0]} segments)")
        bad = np.flatnonzero(~np.isfinite(att) | (att < 0))
        if bad.size:
            raise ValueError(f"attenuation_db[{bad[0]}]: {att[bad[0]]} must be finite and >= 0 dB")
        self._seg = seg
        self._seg.setflags(write=False)
        self._att = att
        self._att.setflags(write=False)
        # Coordinates split once into flat arrays: every query broadcasts against these.
        self._cx, self._cy = seg[:, 0, 0].copy(), seg[:, 0, 1].copy()
        self._ex, self._ey = seg[:, 1, 0].copy(), seg[:, 1, 1].copy()
        self._wx, self._wy = self._ex - self._cx, self._ey - self._cy
        self._ww = self._wx ** 2 + self._wy ** 2
        self._geometry = None

    def __len__(self) -> int:
        return self._seg.shape[0]

    def __repr__(self) -> str:
        return f"Walls({len(self)} segments)"

    @property
    def segments(self) -> np.ndarray:
        """(k, 2, 2) float64 metres, read-only."""
        return self._seg

    @property
    def attenuation_db(self) -> np.ndarray:
        """(k,) float64 dB, read-only."""
        return self._att

    @property
    def lines(self) -> list[LineString]:
        """One shapely LineString per wall, in order."""
        return [LineString(s) for s in self._seg]

    @property
    def geometry(self) -> MultiLineString:
        """All walls as one shapely MultiLineString (empty when k = 0); built once, cached."""
        if self._geometry is None:
            self._geometry = MultiLineString([s.tolist() for s in self._seg])
        return self._geometry

    # --- radio -----------------------------------------------------------------------------

    def _sides(self, p: np.ndarray) -> np.ndarray:
        """Orientation of each point against each wall's directed line: (n, k), w × (p − c)."""
        return (self._wx * (p[:, 1:2] - self._cy)) - (self._wy * (p[:, 0:1] - self._cx))

    def _crossed(self, ax, ay, bx, by, sa, sb) -> np.ndarray:
        """Closed-segment intersection of links a→b with every wall: bool (..., k).

        ax..by: broadcastable link end coordinates with a trailing axis of 1; sa, sb: their
        `_sides`, broadcastable to (..., k).
        """
        return _segments_cross(ax, ay, bx, by, self._cx, self._cy, self._ex, self._ey, sa, sb)

    def _rows(self, a: np.ndarray, b: np.ndarray, sb: np.ndarray,
              a_in_b: np.ndarray | None = None) -> np.ndarray:
        """Wall loss (q, p) of links a[i]→b[j] (validated C-contiguous points); the dense
        per-step test, compiled (radio._wall_kernels.wall_loss_rows: the closed-segment test of
        `_segments_cross` link by link and wall by wall, loss summed in wall order).

        sb = `_sides(b)` (p, k) is the caller's, kept across steps. When the points a are
        b[a_in_b] (moved devices), their new sides are written into sb first.
        """
        return wall_loss_rows(a, b, sb, _NO_INDEX if a_in_b is None else a_in_b, self._cx,
                              self._cy, self._ex, self._ey, self._wx, self._wy, self._att)

    def _pair_geometry(self, p: np.ndarray, i: np.ndarray, j: np.ndarray,
                       sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (m,), wall loss (m,) dB) of the links p[i[e]]→p[j[e]] (validated
        C-contiguous points, int64 indices), ``sides`` = `_sides(p)`; compiled, the ends read
        in place (radio._wall_kernels.pair_geometry)."""
        return pair_geometry(p, i, j, sides, self._cx, self._cy, self._ex, self._ey, self._att)

    def _loss_block(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m, p) summed wall loss in dB between validated point sets; O(m·p·k) compiled, no
        temporaries beyond the (m, k) and (p, k) sides."""
        m, p, k = a.shape[0], b.shape[0], len(self)
        if k == 0 or m == 0 or p == 0:
            return np.zeros((m, p))
        b = np.ascontiguousarray(b)
        return self._rows(np.ascontiguousarray(a), b, self._sides(b))

    def _loss_pairs(self, a: np.ndarray, b: np.ndarray, sa: np.ndarray | None = None,
                    sb: np.ndarray | None = None, ia: np.ndarray | None = None,
                    ib: np.ndarray | None = None) -> np.ndarray:
        """(p,) summed wall loss in dB of links a[i]→b[i] (validated, same length).

        sa, sb: the ends' `_sides` (p, k) when the caller has them; or, with ``ia``/``ib``, the
        sides of every device (n, k) and each link end's row in them, gathered one chunk at a
        time, so the links' (p, k) sides are never held whole (a swarm of 1,000 in one clump
        and 200 walls: 0.6 GB). Only link-wall combinations whose ends are not strictly on one
        side of the wall's line get the full test: for short links that is a few percent of
        them. O(p·k) time + O(candidates); memory bounded by the chunk (_CHUNK elements).
        """
        p, k = a.shape[0], len(self)
        if k == 0 or p == 0:
            return np.zeros(p)
        out = np.empty(p)
        step = max(1, _CHUNK // k)
        for s in range(0, p, step):
            aa, bb = a[s:s + step], b[s:s + step]
            s_a = self._sides(aa) if sa is None else sa[s:s + step] if ia is None else sa[ia[s:s + step]]
            s_b = self._sides(bb) if sb is None else sb[s:s + step] if ib is None else sb[ib[s:s + step]]
            # Both ends strictly on one side of a wall's line: that wall is not crossed.
            li, wi = np.nonzero(s_a * s_b <= 0)
            hit = _segments_cross(aa[li, 0], aa[li, 1], bb[li, 0], bb[li, 1],
                                  self._cx[wi], self._cy[wi], self._ex[wi], self._ey[wi],
                                  s_a[li, wi], s_b[li, wi])
            out[s:s + step] = np.bincount(li[hit], weights=self._att[wi[hit]],
                                          minlength=aa.shape[0])
        return out

    def crossed(self, a, b) -> np.ndarray:
        """Which walls each link a[i]→b[i] crosses: (p, k) bool. a, b: (p, 2) metres."""
        a, b = _points("a", a), _points("b", b)
        if a.shape != b.shape:
            raise ValueError(f"a, b: shapes {a.shape} and {b.shape} must match (one link per row)")
        if len(self) == 0:
            return np.zeros((a.shape[0], 0), dtype=bool)
        return self._crossed(a[:, 0:1], a[:, 1:2], b[:, 0:1], b[:, 1:2],
                             self._sides(a), self._sides(b))

    def loss_pairs(self, a, b) -> np.ndarray:
        """Wall loss in dB of each link a[i]→b[i]: (p,). a, b: (p, 2) metres. O(p·k)."""
        a, b = _points("a", a), _points("b", b)
        if a.shape != b.shape:
            raise ValueError(f"a, b: shapes {a.shape} and {b.shape} must match (one link per row)")
        return self._loss_pairs(a, b)

    def loss_between(self, a, b) -> np.ndarray:
        """Wall loss in dB of every link a[i]→b[j]: (m, p). a: (m, 2), b: (p, 2) metres.

        O(m·p·k) vectorised, processed in chunks of about 10⁶ link-wall tests.
        """
        return self._loss_block(_points("a", a), _points("b", b))

    def loss_db(self, positions) -> np.ndarray:
        """Symmetric (n, n) wall loss in dB between all devices; diagonal 0. O(n²·k / 2)."""
        p = _points("positions", positions)
        n = p.shape[0]
        out = np.zeros((n, n))
        if n < 2 or len(self) == 0:
            return out
        # Only the upper triangle is tested: a link and its reverse cross the same walls.
        i, j = np.triu_indices(n, 1)
        v = self._loss_pairs(p[i], p[j])
        out[i, j] = v
        out[j, i] = v
        return out

    # --- geometry queries ---------------------------------------------------------------

    def distance_to_nearest(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Distance (n,) metres from each point to its nearest wall point, and the direction.

        direction: (n, 2) unit vector from the point toward that nearest wall point; (0, 0) when
        the point lies on a wall. With no walls: distance inf and direction (0, 0). O(n·k).
        """
        p = _points("points", points)
        n = p.shape[0]
        if len(self) == 0:
            return np.full(n, np.inf), np.zeros((n, 2))
        return self.nearest_unchecked(p)

    def nearest_unchecked(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`distance_to_nearest` of validated points, k >= 1 walls: per point, compiled
        (radio._wall_kernels.nearest_wall_points), the projection onto each wall clipped to the
        segment, the closest (ties: lower wall index)."""
        return nearest_wall_points(np.ascontiguousarray(p, float), self._cx, self._cy, self._wx,
                                   self._wy, self._ww)

    def motion_clear(self, start, end, radius: Metres) -> np.ndarray:
        """Whether a disc of `radius` swept from start[i] to end[i] touches no wall: (n,) bool.

        True iff the distance from the motion segment to every wall is > radius (a disc that
        just touches a wall is not clear). start, end: (n, 2) metres. O(n·k), compiled
        (radio._wall_kernels.motion_distances).
        """
        s, e = _points("start", start), _points("end", end)
        if s.shape != e.shape:
            raise ValueError(f"start, end: shapes {s.shape} and {e.shape} must match")
        r = float(radius)
        if not np.isfinite(r) or r < 0:
            raise ValueError(f"radius: {radius} must be finite and >= 0 metres")
        if len(self) == 0:
            return np.ones(s.shape[0], dtype=bool)
        return self.motion_clear_unchecked(np.ascontiguousarray(s), np.ascontiguousarray(e), r)

    def motion_clear_unchecked(self, s: np.ndarray, e: np.ndarray, r: float) -> np.ndarray:
        """`motion_clear` of validated C-contiguous (n, 2) float64 points, k >= 1 walls and a
        valid radius (the agents' move, every step an agent is at a wall, skips the checks)."""
        return motion_distances(s, e, self._cx, self._cy, self._ex, self._ey, self._wx,
                                self._wy, self._ww) > r

    def stop_moves(self, start: np.ndarray, new: np.ndarray, velocity: np.ndarray,
                   step: np.ndarray, wall_d: np.ndarray, wall_dir: np.ndarray, radius: float,
                   dt: float) -> tuple[int, bool]:
        """Walls stop a step of discs, in place in ``new`` (A, 2) (validated C-contiguous
        float64 arrays, k >= 1 walls). A disc whose distance to the nearest wall ``wall_d`` is
        within reach of its step (``step`` > 0, wall_d <= radius + step + 1e-6) and whose
        swept disc start → new touches a wall slides instead: ``velocity`` less its part toward
        the wall (unit ``wall_dir``), 1 mm off it, if that move is clear; else it stays at
        start. Returns (discs blocked, whether any disc moved at all). O(A·k), compiled."""
        return stop_at_walls(start, new, velocity, step, wall_d, wall_dir, float(radius),
                             float(dt), self._cx, self._cy, self._ex, self._ey, self._wx,
                             self._wy, self._ww)

    def buffered(self, radius: Metres):
        """The walls grown by `radius` as one shapely geometry (e.g. to draw collision zones)."""
        return shapely.buffer(self.geometry, float(radius))
