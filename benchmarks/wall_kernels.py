"""Benchmark: the per-step wall work of a run, compiled, beside the array forms it replaced,
measured in this process.

Three calls a run with walls makes every step (or every step something moved):

- **rows**: the dense channel's wall loss of the moved devices' rows (`Walls._rows`, q moved
  devices × every device and folded jammer × k walls). Cases: 8 × 10 × 1 (Env 1.2), 8 × 10 × 5
  (Env 3.1's room), 8 × 41 × 12 (a dense channel of 40 devices with a dozen walls);
- **stop**: the agents' stop and slide at walls (`Walls.stop_moves`): 8 agents, 1 and 5 walls,
  agents driven at them;
- **pairs**: the sparse channel's distances and wall losses of every recomputed pair
  (`Walls._pair_geometry`): 1,000 and 3,000 agents in the scale benchmark's arena and walls.

The baselines are the replaced forms, kept here: a batched matmul of orientations with an exact
element-wise test where a product is 0 (rows); the swept-disc test and slide on gathered arrays
(stop); end gathers, np.hypot and the chunked candidate test with np.bincount (pairs). Each case
checks that both forms give the same values, then prints µs per call (minimum of 5 rounds) and
the ratio. Run: python benchmarks/wall_kernels.py   (prints figures; the equality checks are
the only asserts)
"""

from __future__ import annotations

import time

import numpy as np

from radio import Walls
from radio.walls import _segments_cross

_ROT = np.array([1.0, -1.0])


def rows_array_form(w: Walls, a, b, sb, a_in_b):
    """The replaced `Walls._rows`: one batched matmul of orientations."""
    k = len(w)
    ends = np.concatenate([w.segments[:, 0], w.segments[:, 1]])
    ends_rot = np.stack([ends[:, 1], -ends[:, 0]])
    nw = np.stack([-w._wx, -w._wy])
    u = b[None] - a[:, None]
    rel = ends_rot[None] - (a[:, ::-1] * _ROT)[:, :, None]
    o = u @ rel
    sa = (rel[:, :, :k] * nw).sum(axis=1)
    p12 = o[..., :k] * o[..., k:]
    expected = p12.size
    sb[a_in_b] = sa
    expected -= a.shape[0] * k
    p34 = sa[:, None, :] * sb[None]
    hit = np.maximum(p12, p34) <= 0
    if np.count_nonzero(p12 * p34) != expected:
        zero = (p12 == 0) | (p34 == 0)
        full = w._crossed(a[:, 0, None, None], a[:, 1, None, None], b[None, :, 0, None],
                          b[None, :, 1, None], sa[:, None, :], sb[None])
        hit = np.where(zero, full, hit)
    return hit @ w.attenuation_db


def stop_array_form(w: Walls, pos, new, v, step, wd, wdir, r, dt):
    """The replaced stop and slide of `desim.core.motion.move_agents`."""
    new = new.copy()
    near = (step > 0) & (wd <= r + step + 1e-6)
    if near.any():
        idx = np.flatnonzero(near)
        ok = w.motion_clear_unchecked(pos[idx], new[idx], r)
        blocked = idx[~ok]
        if len(blocked):
            nrm, vb = wdir[blocked], v[blocked]
            into = np.sum(vb * nrm, axis=1, keepdims=True)
            alt = pos[blocked] + (vb - np.maximum(into, 0.0) * nrm) * dt - 1e-3 * nrm
            ok2 = w.motion_clear_unchecked(pos[blocked], np.ascontiguousarray(alt), r)
            new[blocked] = np.where(ok2[:, None], alt, pos[blocked])
    return new


def pairs_array_form(w: Walls, p, i, j, S):
    """The replaced sparse pair update: gathered ends, np.hypot, chunked candidate test."""
    a, b = p[i], p[j]
    d = np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])
    li, wi = np.nonzero(S[i] * S[j] <= 0)
    hit = _segments_cross(a[li, 0], a[li, 1], b[li, 0], b[li, 1], w._cx[wi], w._cy[wi],
                          w._ex[wi], w._ey[wi], S[i][li, wi], S[j][li, wi])
    return d, np.bincount(li[hit], weights=w.attenuation_db[wi[hit]], minlength=i.size)


def best_us(fn, calls: int) -> float:
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t) / calls)
    return best * 1e6


def random_walls(rng, k: int, size: float) -> Walls:
    start = rng.uniform(0, size, (k, 2))
    ang = rng.uniform(0, 2 * np.pi, k)
    seg = np.stack([start, start + 0.4 * size * np.column_stack([np.cos(ang), np.sin(ang)])], 1)
    return Walls(seg, rng.integers(5, 101, k).astype(float))


def main() -> None:
    rng = np.random.default_rng(5)
    print(f"{'case':34} {'compiled us':>12} {'array us':>10} {'array/compiled':>15}")
    for q, n, k in ((8, 10, 1), (8, 10, 5), (8, 41, 12)):
        w = random_walls(rng, k, 60.0)
        P = rng.uniform(0, 60, (n, 2))
        idx = np.arange(q)
        S1, S2 = w._sides(P), w._sides(P)
        a = P[idx]
        assert np.array_equal(w._rows(a, P, S1, idx), rows_array_form(w, a, P, S2, idx))
        new = best_us(lambda: w._rows(P[idx], P, S1, idx), 2000)
        old = best_us(lambda: rows_array_form(w, P[idx], P, S2, idx), 2000)
        print(f"{f'rows {q} x {n} x {k}':34} {new:12.1f} {old:10.1f} {old / new:15.1f}")
    for k in (1, 5):
        w = random_walls(rng, k, 20.0)
        t = rng.uniform(0, 1, 8)[:, None]
        on = w.segments[:, 0][np.arange(8) % k] + t * (w.segments[:, 1] - w.segments[:, 0])[
            np.arange(8) % k]
        pos = np.ascontiguousarray(on + rng.normal(0, 0.25, (8, 2)))
        wd, wdir = w.distance_to_nearest(pos)
        v = np.ascontiguousarray(wdir * 2.0)
        nxt = np.ascontiguousarray(pos + v * 0.1)
        step = np.hypot(*(nxt - pos).T)
        ref = stop_array_form(w, pos, nxt, v, step, wd, wdir, 0.2, 0.1)
        got = nxt.copy()
        w.stop_moves(pos, got, v, step, wd, wdir, 0.2, 0.1)
        assert np.array_equal(got, ref)

        def compiled():
            out = nxt.copy()
            w.stop_moves(pos, out, v, step, wd, wdir, 0.2, 0.1)

        new = best_us(compiled, 2000)
        old = best_us(lambda: stop_array_form(w, pos, nxt, v, step, wd, wdir, 0.2, 0.1), 2000)
        print(f"{f'stop 8 agents x {k} walls':34} {new:12.1f} {old:10.1f} {old / new:15.1f}")
    from scipy.spatial import cKDTree
    walls = Walls([[[100, 0], [100, 180]], [[200, 120], [200, 300]], [[40, 240], [160, 240]]],
                  [100.0, 20.0, 20.0])
    for n in (1000, 3000):
        ang, rad = rng.uniform(0, 2 * np.pi, n), 140 * np.sqrt(rng.uniform(0, 1, n))
        p = np.ascontiguousarray(150 + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
        pairs = cKDTree(p).query_pairs(48.0, output_type="ndarray")
        i, j = (np.ascontiguousarray(pairs[:, c], np.int64) for c in (0, 1))
        S = walls._sides(p)
        d1, l1 = walls._pair_geometry(p, i, j, S)
        d0, l0 = pairs_array_form(walls, p, i, j, S)
        assert np.array_equal(d1, d0) and np.array_equal(l1, l0)
        new = best_us(lambda: walls._pair_geometry(p, i, j, S), 3)
        old = best_us(lambda: pairs_array_form(walls, p, i, j, S), 3)
        print(f"{f'pairs {n} agents ({i.size:,} pairs) x 3':34} {new:12.0f} {old:10.0f} "
              f"{old / new:15.1f}")


if __name__ == "__main__":
    main()
