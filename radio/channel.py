"""The shared radio channel: mean link budget, beacon links, carrier sense and SNIR reception."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from radio._kernels import (
    beacon_rows,
    budget_rows,
    find_sorted,
    moved_rows,
    pair_lists,
    pairs_within,
    row_distances,
    within_reach,
)
from radio._wall_kernels import pair_geometry
from radio.jammers import Jammers
from radio.linkgraph import PairBudget
from radio.propagation import Db, Dbm, LogDistance, Metres, PathLoss, Shadowing, finite
from radio.reception import BROADCAST, StepChannel
from radio.walls import Walls

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

__all__ = ["BROADCAST", "Channel"]

_NO_LOSS = np.zeros((0, 0))  # no walls: the budget kernel subtracts nothing
_NO_WALLS = (np.zeros(0),) * 5  # no walls: pair_geometry's wall arrays (cx, cy, ex, ey, att)


class Channel:
    """The link budget of n devices (indexed 0..n−1) for one run; positions change per step.

    Two ranges keep a step's cost proportional to the links in range, not to n²:

    - ``link_range_m``: beyond it even the mean received power without walls is below
      `sensitivity_dbm`, so the (n, n) mean budget (beacons, link graph) is kept only for pairs
      within it, found with a cKDTree. Exact for every use of the mean budget: walls only add loss.
    - ``interference_range_m``: beyond it a transmission arrives below
      ``noise_floor_dbm − cutoff_margin_db``; a transmission's received-power row (shadowing
      included) is computed for the receivers within it and is -inf beyond.

    For n <= `dense_max_n` a dense (n, n) budget is kept instead (fewer numpy calls per step); the
    results are the same. In both forms :meth:`update` recomputes only pairs with a moved end.
    All power arguments in dBm/dB; shadowing is required (``Shadowing(0)`` for none).
    """

    def __init__(self, path_loss: PathLoss, walls: Walls | None, jammers: Jammers | None, *,
                 tx_power_dbm: Dbm = 12.0, noise_floor_dbm: Dbm = -100.0,
                 sensitivity_dbm: Dbm = -65.0, snir_threshold_db: Db = 10.0,
                 carrier_sense_dbm: Dbm = -68.0, shadowing: Shadowing,
                 cutoff_margin_db: Db = 10.0, dense_max_n: int = 40) -> None:
        for name, value, kind, optional in (("path_loss", path_loss, PathLoss, False),
                                            ("walls", walls, Walls, True),
                                            ("jammers", jammers, Jammers, True),
                                            ("shadowing", shadowing, Shadowing, False)):
            if not (isinstance(value, kind) or (optional and value is None)):
                raise ValueError(f"{name}: {value!r} must be a {kind.__name__}"
                                 + (" or None" if optional else ""))
        self.path_loss = path_loss
        self.walls = walls if walls is not None and len(walls) else None
        self.jammers = jammers if jammers is not None else Jammers(np.zeros((0, 2)), [], path_loss)
        self.shadowing = shadowing
        self.tx_power_dbm = finite("tx_power_dbm", tx_power_dbm)
        self.noise_floor_dbm = finite("noise_floor_dbm", noise_floor_dbm)
        self.sensitivity_dbm = finite("sensitivity_dbm", sensitivity_dbm)
        self.snir_threshold_db = finite("snir_threshold_db", snir_threshold_db)
        self.carrier_sense_dbm = finite("carrier_sense_dbm", carrier_sense_dbm)
        self.cutoff_margin_db = finite("cutoff_margin_db", cutoff_margin_db)
        if self.cutoff_margin_db < 0:
            raise ValueError(f"cutoff_margin_db: {cutoff_margin_db} must be >= 0 dB")
        if int(dense_max_n) < 0:
            raise ValueError(f"dense_max_n: {dense_max_n} must be >= 0")
        self.dense_max_n = int(dense_max_n)
        self.floor_mw = 10.0 ** (self.noise_floor_dbm / 10.0)
        self.link_range_m: Metres = path_loss.distance_for_loss(
            self.tx_power_dbm - self.sensitivity_dbm)
        self.interference_range_m: Metres = path_loss.distance_for_loss(
            self.tx_power_dbm - self.noise_floor_dbm + self.cutoff_margin_db)
        jw = self.jammers.walls
        jw = jw if jw is not None and len(jw) else None
        # Jammers sharing the devices' models ride along as extra columns of the dense block.
        self._fold = bool(len(self.jammers)) and jw is self.walls and \
            self.jammers.path_loss.same_as(path_loss)
        self._jam_delta = self.jammers.power_dbm - self.tx_power_dbm
        self._n = -1
        self._pos: np.ndarray | None = None
        self._gen = 0  # bumped whenever positions change; a StepChannel is valid for one value
        self._tree: cKDTree | None = None  # sparse form: built on the first transmission query
        self._recomputed = 0
        self._noise: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._flags: dict[bytes, np.ndarray] = {}  # active-jammer flags as float64, by key
        self._dense_rx: np.ndarray | None = None
        self._node_rx: tuple | None = None   # ((first, generation), node_rx_dbm's block)
        self._offdiag: dict[int, np.ndarray] = {}  # m -> (1 − I_m), the others-only sum operator

    # --- positions and the mean budget ----------------------------------------------------

    @property
    def n(self) -> int:
        """Number of devices (0 before the first update)."""
        return max(self._n, 0)

    @property
    def recomputed_pairs(self) -> int:
        """How many device pairs the last update recomputed (pairs with a moved end point)."""
        return self._recomputed

    def _need_positions(self) -> None:
        if self._pos is None:  # every query needs one update first
            raise RuntimeError("Channel: call update(positions) before querying the channel")

    def update(self, positions) -> None:
        """Take new device positions, (n, 2) metres; recompute pairs with a moved end point only.

        Cost: O(q·n·k) dense, or a cKDTree rebuild plus O(pairs in link range touching a moved
        device · k) sparse, for q moved devices and k walls; nothing when nothing moved.
        """
        p = np.asarray(positions, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"positions: shape {p.shape} must be (n, 2) metres")
        n = p.shape[0]
        first = n != self._n
        if first:
            # One reduction instead of isfinite().all(): NaN and inf survive a sum.
            if not math.isfinite(p.sum()) and not np.isfinite(p).all():
                raise ValueError("positions: every coordinate must be finite")
            moved = np.ones(n, dtype=bool)
            idx = np.arange(n)
        else:
            # One compiled pass: the finite check and the rows that moved.
            idx, finite = moved_rows(np.ascontiguousarray(p), self._pos)
            if not finite:
                raise ValueError("positions: every coordinate must be finite")
            if idx.size == 0:
                self._recomputed = 0
                return
            moved = None
            if not self._dense:
                moved = np.zeros(n, dtype=bool)
                moved[idx] = True
        self._n = n
        self._gen += 1
        # With no jammer active the noise is the floor everywhere, whatever moved: keep that one.
        quiet = self._noise.get(bytes(len(self.jammers)))
        self._noise.clear()
        if quiet is not None and quiet[0].shape[0] == n:
            self._noise[bytes(len(self.jammers))] = quiet
        self._dense_rx = None
        self._dense = n <= self.dense_max_n
        if self._dense:
            self._update_dense(p, idx, first)
        else:
            self._update_sparse(p, moved, first)

    def _update_dense(self, p: np.ndarray, idx: np.ndarray, first: bool) -> None:
        """Recompute rows/columns `idx` of the dense (n, n) budget and of the jammer powers."""
        n, q = p.shape[0], idx.size
        if first:
            jp = self.jammers.positions if self._fold else np.zeros((0, 2))
            # Devices then folded jammers: one (q, n + j) block serves both.
            self._P = np.concatenate([p, jp])
            self._pos = self._P[:n]
            self._budget = np.full((n, n), -np.inf)
            self._dist = np.zeros((n, n))
            self._S = self.walls._sides(self._P) if self.walls is not None else None
            J = len(self.jammers)
            self._jam_mw = np.zeros((n, J))
            self._jam_exp = np.zeros((n, J if self._fold else 0))  # exponents of _jam_mw
            # Folded and no walls: the jammers' dBm at the devices too (jammer_dbm).
            self._jam_dbm = np.zeros((n, J) if self._fold and self.walls is None else (0, J))
        else:
            self._pos[...] = p  # n is small here: one copy beats gather + scatter
        P = self._P
        pl = self.path_loss
        # (q, n + j) distances and path-loss ratios: to every device, then to folded jammers.
        d, ratio = row_distances(P, idx, pl.reference_distance_m)
        if isinstance(pl, LogDistance):
            # Evaluated inline by the kernel: v = log10(ratio) · (−10 n) + (tx − PL(d0)).
            terms, neg_slope = np.log10(ratio), -pl._slope
            offset, jam_offset = self.tx_power_dbm - pl.reference_loss_db, 0.0 - pl.reference_loss_db
        else:
            # Any other model: its loss, handed over as the term with slope −1 (v = tx − PL(d)).
            terms, neg_slope, offset, jam_offset = pl._loss(d), -1.0, self.tx_power_dbm, 0.0
        loss = _NO_LOSS
        if self.walls is not None:
            # Sides of unmoved points stay valid across steps; the moved ones are refreshed inside.
            loss = self.walls._rows(P[idx], P, self._S, idx)
        # Rows then columns idx of the budget (LogDistance._rx minus the walls; -inf beyond
        # interference range and on the diagonal: a device does not receive itself) and of the
        # distances (kept for mean_rx_dbm's link-range cut, read every step by the core).
        budget_rows(self._budget, self._dist, terms, d, idx, self.interference_range_m,
                    neg_slope, offset, loss, self._jam_delta, self._jam_exp, jam_offset,
                    self.jammers.power_dbm, self._jam_dbm)
        self._recomputed = q * (n - q) + q * (q - 1) // 2
        if self._fold:
            # Every row: the unmoved ones' exponents are unchanged, so are their powers.
            np.power(10.0, self._jam_exp, out=self._jam_mw)
        elif len(self.jammers):
            self._jam_mw[idx] = 10.0 ** (self.jammers._mean_dbm(P[idx]) / 10.0)

    def _update_sparse(self, p: np.ndarray, moved: np.ndarray, first: bool) -> None:
        """Rebuild the pair list within link range; reuse budgets of pairs with both ends still."""
        n = p.shape[0]
        self._pos = p.copy()
        self._tree = None                    # built when a transmission's receivers are asked
        # The pairs in link range, sorted by key i·n + j (a compiled cell-grid search,
        # `radio._kernels.pairs_within`): old values are found by one merge.
        i, j = pairs_within(self._pos, float(self.link_range_m))
        key = i * n + j
        calc = moved[i] | moved[j]
        v = np.empty(key.size)
        dist = np.empty(key.size)
        if not first and self._pkey.size:
            keep = np.flatnonzero(~calc)
            at = find_sorted(self._pkey, key[keep])
            found = at >= 0
            v[keep[found]] = self._pv[at[found]]
            dist[keep[found]] = self._pd[at[found]]
            calc[keep[~found]] = True
        else:
            calc[:] = True
        c = np.flatnonzero(calc)
        ic, jc = i[c], j[c]
        # Distances and wall losses of the pairs to recompute in one compiled pass, the ends
        # read in place (radio._wall_kernels.pair_geometry); sides once per device (n·k).
        if self.walls is not None:
            self._S = self.walls._sides(p)
            d, loss = self.walls._pair_geometry(self._pos, ic, jc, self._S)
            v[c] = self.path_loss._rx(self.tx_power_dbm, d) - loss
        else:
            d, _ = pair_geometry(self._pos, ic, jc, np.zeros((n, 0)), *_NO_WALLS)
            v[c] = self.path_loss._rx(self.tx_power_dbm, d)
        dist[c] = d
        self._pi, self._pj, self._pkey, self._pv, self._pd = i, j, key, v, dist
        self._recomputed = int(c.size)
        lo, hi = p.min(axis=0), p.max(axis=0)
        # When the whole swarm is within interference range, rows skip the tree query.
        self._all_in_range = float(np.hypot(*(hi - lo))) <= self.interference_range_m
        if first:
            self._jam_mw = np.zeros((n, len(self.jammers)))
        if len(self.jammers):
            mv = np.flatnonzero(moved)  # jammers do not move: only moved devices' rows change
            self._jam_mw[mv] = 10.0 ** (self.jammers._mean_dbm(p[mv]) / 10.0)

    def mean_rx_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sparse mean budget: (i (e,), j (e,), dbm (e,)) for pairs i < j within link range,
        sorted by (i, j); mean received power without shadowing, walls included."""
        self._need_positions()
        if self._dense:
            i, j = np.nonzero(np.triu(self._dist <= self.link_range_m, 1))
            return i, j, self._budget[i, j]
        return self._pi.copy(), self._pj.copy(), self._pv.copy()

    @property
    def mean_rx_dbm(self) -> np.ndarray:
        """(n, n) mean received power in dBm (walls, no shadowing); -inf on the diagonal and for
        pairs beyond ``link_range_m``. Read-only; built at most once per update (cached because
        the core reads it several times a step)."""
        self._need_positions()
        if self._dense_rx is None:
            n = self.n
            if self._dense:
                m = within_reach(self._budget, self._dist, self.link_range_m)
            else:
                m = np.full((n, n), -np.inf)
                m[self._pi, self._pj] = self._pv
                m[self._pj, self._pi] = self._pv
            m.setflags(write=False)
            self._dense_rx = m
        return self._dense_rx

    def mean_rx_budget(self) -> np.ndarray | PairBudget:
        """The mean budget in the channel's own form: `mean_rx_dbm` (n, n) when dense, else
        its pairs within link range as a `radio.linkgraph.PairBudget` (read-only views, no
        (n, n) matrix built: what the link statistics of a large swarm read every step)."""
        self._need_positions()
        if self._dense:
            return self.mean_rx_dbm
        views = []
        for a in (self._pi, self._pj, self._pv):
            v = a.view()
            v.setflags(write=False)
            views.append(v)
        return PairBudget(self.n, *views)

    def node_rx_dbm(self, first: int) -> np.ndarray:
        """(m, m) block of `mean_rx_dbm` between devices ``first``..n−1 (the network nodes, for
        the nodes' hand-over), without building the (n, n) matrix in the sparse form (its pairs
        are found by key, `find_sorted`). Cached until the positions change; read-only."""
        self._need_positions()
        cached = self._node_rx
        if cached is not None and cached[0] == (first, self._gen):
            return cached[1]
        n = self.n
        if self._dense:
            block = np.ascontiguousarray(self.mean_rx_dbm[first:, first:])
        else:
            dev = np.arange(first, n)
            i, j = np.meshgrid(dev, dev, indexing="ij")
            upper = i < j
            at = find_sorted(self._pkey, (i * n + j)[upper])      # row-major keys: sorted
            vals = np.where(at >= 0, self._pv[np.maximum(at, 0)] if self._pv.size else -np.inf,
                            -np.inf)
            block = np.full((n - first, n - first), -np.inf)
            block[upper] = vals
            block.T[upper] = vals
        block.setflags(write=False)
        self._node_rx = ((first, self._gen), block)
        return block

    # --- jammers and noise ----------------------------------------------------------------

    def _active(self, active_jammers) -> np.ndarray:
        j = len(self.jammers)
        if active_jammers is None:
            return np.zeros(j, dtype=bool)
        a = np.asarray(active_jammers, dtype=bool)
        if a.shape != (j,):
            raise ValueError(f"active_jammers: {a.size} flags must be one per jammer ({j})")
        return a

    def _noise_mw_dbm(self, active_jammers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(floor + active jammers) at every device in mW and dBm, and the beacon decode level
        max(sensitivity, noise + threshold) in dBm; all (n,), cached per active set."""
        self._need_positions()
        a = self._active(active_jammers)
        key = a.tobytes()
        hit = self._noise.get(key)
        if hit is None:
            # Cached per update: beacons, the step and the caller's noise states share one sum.
            # The flags as float64, as matmul casts them (kept: the set rarely changes).
            flags = self._flags.get(key)
            if flags is None:
                flags = self._flags[key] = a.astype(float)
            mw = self.floor_mw + self._jam_mw @ flags
            dbm = 10.0 * np.log10(mw)
            hit = (mw, dbm, np.maximum(self.sensitivity_dbm, dbm + self.snir_threshold_db))
            self._noise[key] = hit
        return hit

    def jammer_dbm(self, k: int) -> np.ndarray:
        """(k, j) mean power in dBm of every jammer at devices 0..k−1, all taken as active
        (`Jammers.power_dbm_at` with every flag set, to the bit); a new array. Kept with the
        dense budget when the jammers fold into it and there are no walls, else computed."""
        self._need_positions()
        if self._dense and self._jam_dbm.shape[0]:
            return self._jam_dbm[:k].copy()
        return self.jammers._mean_dbm(self._pos[:k])

    @property
    def generation(self) -> int:
        """Bumped whenever positions change: what depends on positions can key its cache on it."""
        return self._gen

    def noise_dbm(self, active_jammers) -> np.ndarray:
        """(n,) thermal floor + active jammers at each device in dBm (no transmissions)."""
        return self._noise_mw_dbm(active_jammers)[1].copy()

    # --- per step --------------------------------------------------------------------------

    def beacon_links(self, active_jammers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Directed pairs (src, dst, rx_dbm) where dst could decode src's beacon alone.

        Condition: ``mean_rx >= sensitivity`` and ``mean_rx − noise_dbm(dst) >= snir_threshold``
        with noise = floor + active jammers (no shadowing, no other transmissions), evaluated as
        ``mean_rx >= max(sensitivity, noise + threshold)``. Sorted by (src, dst). O(pairs in
        range) plus the sort in the sparse form; the kernel reads the same links as lists
        (`beacon_lists`), which need no sort.
        """
        need = self._noise_mw_dbm(active_jammers)[2]
        if self._dense:
            src, dst = np.nonzero(self._budget >= need)
            return src, dst, self._budget[src, dst]
        i, j, v = self._pi, self._pj, self._pv
        fwd = v >= need[j]
        rev = v >= need[i]
        src = np.concatenate([i[fwd], j[rev]])
        dst = np.concatenate([j[fwd], i[rev]])
        rx = np.concatenate([v[fwd], v[rev]])
        order = np.argsort(src * self.n + dst)
        return src[order], dst[order], rx[order]

    def beacon_lists(self, active_jammers) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The links of `beacon_links` as every device's list of senders, sparse form only:
        (ptr (n + 1,), idx, rx_dbm, dist), receiver r's senders in ascending order at
        idx[ptr[r]:ptr[r + 1]] with their mean rx and distance |p_s − p_r| (hypot, either way
        round to the bit). Built in one compiled pass over the sorted pairs
        (`radio._kernels.pair_lists`), without the directed link list. O(pairs + n)."""
        self._need_positions()
        if self._dense:
            raise RuntimeError("Channel.beacon_lists: only for the sparse form (n > dense_max_n)")
        need = self._noise_mw_dbm(active_jammers)[2]
        return pair_lists(self._pi, self._pj, self._pv, self._pd, need, self._n)

    def beacon_matrix(self, active_jammers, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The beacon links received by devices 0..k−1 as (k, n) matrices: (decoded, rx_dbm,
        distance), entry [r, s] for receiver r and sender s; rx_dbm −inf and distance inf where
        r does not decode s. The same links as `beacon_links`; dense form only (n ≤ dense_max_n),
        where it saves building and scattering the link list."""
        self._need_positions()
        if not self._dense:
            raise RuntimeError("Channel.beacon_matrix: only for the dense form (n <= dense_max_n)")
        # _dist is symmetric to the bit (|p_s − p_r| by hypot either way round).
        return beacon_rows(self._budget, self._dist, self._noise_mw_dbm(active_jammers)[2], k)

    def beacon_adjacency(self, active_jammers) -> np.ndarray:
        """(n, n) bool, [s, r]: r decodes s's beacon (the links of `beacon_links`); dense only."""
        self._need_positions()
        if not self._dense:
            raise RuntimeError("Channel.beacon_adjacency: only for the dense form")
        return self._budget >= self._noise_mw_dbm(active_jammers)[2]

    @property
    def dense(self) -> bool:
        """Whether the channel keeps the dense (n, n) form (n ≤ dense_max_n)."""
        self._need_positions()
        return self._dense

    def begin_step(self, rng: np.random.Generator, active_jammers) -> StepChannel:
        """Open one simulation step's channel: carrier sense, transmissions, then resolve().

        `rng` is the run's radio stream; shadowing for each transmission is drawn from it once.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: {rng!r} must be a numpy.random.Generator")
        return StepChannel(self, rng, self._noise_mw_dbm(active_jammers)[0])

    def _tx_row(self, rng: np.random.Generator, s: int) -> np.ndarray:
        """(n,) received power in dBm of a transmission by s, shadowing drawn now; -inf at s and
        beyond interference range. O(n) dense; O(receivers in range · k) sparse."""
        n = self._n
        shadow = self.shadowing.sample_row(rng, s, n)
        if self._dense:
            return self._budget[s] - shadow
        p = self._pos
        if not self._all_in_range and self._tree is None:
            # Imported here: only a sparse channel (a large swarm) needs it, and scipy.spatial
            # adds ~21 MB to every run's peak memory (docs/performance.md, "Memory").
            from scipy.spatial import cKDTree
            self._tree = cKDTree(p)
        idx = np.arange(n) if self._all_in_range else np.asarray(self._tree.query_ball_point(
            p[s], self.interference_range_m, return_sorted=True), dtype=np.intp)
        b = p[idx]
        u = b - p[s]
        v = self.path_loss._rx(self.tx_power_dbm, np.hypot(u[:, 0], u[:, 1]))
        if self.walls is not None:
            me = np.searchsorted(idx, s)  # idx is sorted; s is in it (distance 0)
            v -= self.walls._rows(p[s:s + 1], b, self._S[idx], np.array([me]))[0]
        row = np.full(n, -np.inf)
        row[idx] = v - shadow[idx]
        row[s] = -np.inf
        return row

    def _others(self, m: int) -> np.ndarray:
        """(m, m) matrix 1 − I, cached: (1 − I) @ mw sums the others exactly (no total − own)."""
        op = self._offdiag.get(m)
        if op is None:
            op = self._offdiag[m] = 1.0 - np.eye(m)
        return op
