"""Jammers: continuous point sources of noise, their power anywhere and their zones."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from radio._kernels import point_ratios, rx_from_log
from radio.propagation import Dbm, LogDistance, PathLoss
from radio.walls import Walls, _points

__all__ = ["Jammers"]

_EDGE_RAY_OFFSET_RAD = 1e-6  # extra rays this close either side of each wall end: sharp shadows


class Jammers:
    """Fixed jammers, each transmitting continuously at `power_dbm` while active.

    Power at a point follows the devices' propagation model (DESIGN §4.1): log-distance path
    loss plus the attenuation of every wall on the straight line, without shadowing unless the
    caller passes a shadowing draw.

    positions: (j, 2) float64 metres; power_dbm: (j,) dBm; j may be 0.
    path_loss: the path-loss model (a PathLoss); walls: Walls or None (no walls).
    """

    __slots__ = ("_pos", "_power", "path_loss", "walls")

    def __init__(self, positions, power_dbm, path_loss: PathLoss,
                 walls: Walls | None = None) -> None:
        self._pos = _points("positions", positions).copy()  # private: frozen below
        self._pos.setflags(write=False)
        p = np.array(power_dbm, dtype=float).reshape(-1)
        if p.shape != (self._pos.shape[0],):
            raise ValueError(f"power_dbm: {p.size} values must be one per jammer "
                             f"({self._pos.shape[0]} positions)")
        bad = np.flatnonzero(~np.isfinite(p))
        if bad.size:
            raise ValueError(f"power_dbm[{bad[0]}]: {p[bad[0]]} must be a finite dBm value")
        self._power = p
        self._power.setflags(write=False)
        if not isinstance(path_loss, PathLoss):
            raise ValueError(f"path_loss: {path_loss!r} must be a PathLoss")
        if walls is not None and not isinstance(walls, Walls):
            raise ValueError(f"walls: {walls!r} must be a Walls or None")
        self.path_loss = path_loss
        self.walls = walls

    def __len__(self) -> int:
        return self._pos.shape[0]

    def __repr__(self) -> str:
        return f"Jammers({len(self)} jammers)"

    @property
    def positions(self) -> np.ndarray:
        """(j, 2) float64 metres, read-only."""
        return self._pos

    @property
    def power_dbm(self) -> np.ndarray:
        """(j,) transmit power in dBm, read-only."""
        return self._power

    def _active(self, active) -> np.ndarray:
        a = np.asarray(active, dtype=bool).reshape(-1)
        if a.shape != (len(self),):
            raise ValueError(f"active: {a.size} flags must be one per jammer ({len(self)})")
        return a

    def _mean_dbm(self, points: np.ndarray) -> np.ndarray:
        """(n, j) power in dBm of every jammer, all taken as active (validated points)."""
        pl = self.path_loss
        if isinstance(pl, LogDistance):
            # LogDistance._rx(0, d) + power: compiled but for the logarithm (a numpy ufunc).
            ratio = point_ratios(np.ascontiguousarray(points), self._pos, pl.reference_distance_m)
            out = rx_from_log(np.log10(ratio), -pl._slope, 0.0 - pl.reference_loss_db, self._power)
        else:
            d = np.hypot(points[:, None, 0] - self._pos[None, :, 0],
                         points[:, None, 1] - self._pos[None, :, 1])
            out = self._power[None, :] - pl._loss(d)
        if self.walls is not None and len(self.walls):
            out -= self.walls._loss_block(points, self._pos)
        return out

    def power_dbm_at(self, points, active, shadow_db=None) -> np.ndarray:
        """Power in dBm of each jammer at each point: (n, j); -inf for inactive jammers.

        points: (n, 2) metres; active: (j,) bool. shadow_db: optional (n, j) dB draw subtracted
        (e.g. ``Shadowing.sample(rng, range(j), n).T``); none by default. O(n·j·k) for k walls.
        """
        p = _points("points", points)
        a = self._active(active)
        out = self._mean_dbm(p)
        if shadow_db is not None:
            sh = np.asarray(shadow_db, dtype=float)
            if sh.shape != out.shape:
                raise ValueError(f"shadow_db: shape {sh.shape} must be {out.shape} (n, j)")
            out = out - sh
        out[:, ~a] = -np.inf
        return out

    def total_mw_at(self, points, active) -> np.ndarray:
        """Summed power of the active jammers at each point in mW: (n,). O(n·j·k)."""
        return np.power(10.0, self.power_dbm_at(points, active) / 10.0).sum(axis=1)

    def strongest(self, points, active) -> tuple[np.ndarray, np.ndarray]:
        """The strongest active jammer at each point and its power.

        Returns index (n,) int (-1 where no jammer is active; ties go to the lower index) and
        power_dbm (n,) (-inf where none is active).
        """
        pw = self.power_dbm_at(points, active)
        n = pw.shape[0]
        if pw.shape[1] == 0:
            return np.full(n, -1, dtype=np.intp), np.full(n, -np.inf)
        idx = np.argmax(pw, axis=1)
        best = pw[np.arange(n), idx]
        return np.where(np.isfinite(best), idx, -1), best

    def zone(self, i: int, threshold_dbm: Dbm, bounds=None, rays: int = 720):
        """Jammer i's zone: the region where its power is >= `threshold_dbm`, a shapely Polygon.

        DESIGN §4.2 uses ``threshold = sensitivity − snir_threshold`` (−75 dBm by default). The
        flag "active" is ignored: this is where the jammer reaches when it is on.

        Method: along any ray from the jammer the loss only grows (path loss with distance, and
        the segment keeps every wall it already crosses), so the zone is star-shaped around the
        jammer and each ray's boundary radius is solved exactly, wall by wall. `rays` rays are
        spaced evenly (0.5° by default) plus one ray 1e-6 rad either side of every wall end point,
        so wall shadows have sharp edges; between rays the boundary is a chord (at 40 m and 0.5°
        the chord lies within 0.4 mm of the arc). The polygon is clipped to
        ``bounds = (xmin, ymin, xmax, ymax)`` when given (a jammer outside the bounds may give a
        MultiPolygon); an empty Polygon when even at the jammer the power is below the threshold.
        Cost O(R·k log k) for R rays and k walls.
        """
        if not 0 <= int(i) < len(self):
            raise ValueError(f"i: {i} must be a jammer index in [0, {len(self)})")
        i = int(i)
        t = float(threshold_dbm)
        if not np.isfinite(t):
            raise ValueError(f"threshold_dbm: {threshold_dbm} must be a finite dBm value")
        if int(rays) < 8:
            raise ValueError(f"rays: {rays} must be >= 8")
        box = None
        if bounds is not None:
            x0, y0, x1, y1 = (float(v) for v in bounds)
            if not (x0 < x1 and y0 < y1):
                raise ValueError(f"bounds: {bounds} must be (xmin, ymin, xmax, ymax), min < max")
            box = shapely.box(x0, y0, x1, y1)
        budget = self._power[i] - t  # dB of loss the jammer can afford before dropping below t
        pl = self.path_loss
        if budget < pl.min_loss_db:
            return Polygon()
        jx, jy = self._pos[i]
        theta = np.linspace(0.0, 2 * np.pi, int(rays), endpoint=False)
        walls = self.walls if self.walls is not None and len(self.walls) else None
        if walls is not None:
            ends = walls.segments.reshape(-1, 2)
            ang = np.arctan2(ends[:, 1] - jy, ends[:, 0] - jx)
            theta = np.concatenate([theta, ang - _EDGE_RAY_OFFSET_RAD, ang + _EDGE_RAY_OFFSET_RAD])
            theta = np.unique(np.mod(theta, 2 * np.pi))
        ux, uy = np.cos(theta), np.sin(theta)
        if walls is None:
            r = np.full(theta.size, pl.distance_for_loss(budget))
        else:
            r = self._ray_radii(walls, jx, jy, ux, uy, budget)
        if not (r > 0).any():
            return Polygon()
        poly = Polygon(np.column_stack([jx + r * ux, jy + r * uy]))
        if not poly.is_valid:
            # Rays with radius 0 (jammer against a thick wall) leave zero-area spikes.
            poly = poly.buffer(0)
        return poly if box is None else poly.intersection(box)

    def _ray_radii(self, walls: Walls, jx, jy, ux, uy, budget) -> np.ndarray:
        """Boundary radius (R,) metres along each ray (ux, uy) for a loss budget in dB."""
        ux, uy = ux[:, None], uy[:, None]
        qx, qy = walls._cx - jx, walls._cy - jy
        wx, wy = walls._wx, walls._wy
        den = ux * wy - uy * wx
        qu = qx * uy - qy * ux
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qx * wy - qy * wx) / den
            s = qu / den
        hit = (den != 0) & (t >= 0) & (s >= 0) & (s <= 1)
        # A ray running along a wall meets it at the wall's nearer end (or at once if inside it).
        col = (den == 0) & (qu == 0)
        if col.any():
            tc = qx * ux + qy * uy
            te = (walls._ex - jx) * ux + (walls._ey - jy) * uy
            near = np.maximum(0.0, np.minimum(tc, te))
            ok = col & (np.maximum(tc, te) >= 0)
            t = np.where(ok, near, t)
            hit = hit | ok
        t = np.where(hit, t, np.inf)
        order = np.argsort(t, axis=1)
        ts = np.take_along_axis(t, order, axis=1)
        cum = np.concatenate([np.zeros((ts.shape[0], 1)),
                              np.cumsum(walls.attenuation_db[order], axis=1)], axis=1)
        # Between the (i−1)th and ith crossing the walls cost cum[i]; the radius is in the first
        # interval whose free-space candidate ends before the next crossing.
        cand = self.path_loss.distance_for_loss(budget - cum)
        nxt = np.concatenate([ts, np.full((ts.shape[0], 1), np.inf)], axis=1)
        prev = np.concatenate([np.zeros((ts.shape[0], 1)), ts], axis=1)
        first = np.argmax(cand < nxt, axis=1)
        rows = np.arange(ts.shape[0])
        return np.maximum(cand[rows, first], prev[rows, first])
