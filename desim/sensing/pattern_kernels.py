"""Compiled parts of the 49-component observation (desim.sensing.patterns): neighbour selections,
sliding-window counts, noise states and the 0.1 rounding. Same rules as desim._kernels:
IEEE arithmetic only, never fast-math, ties to the lower index, so every pattern value is
the one the array formulation gives."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ['noise_states', 'pattern_network', 'pattern_selections', 'pattern_step', 'push_windows',
           'round_columns']

_jit = numba.njit(cache=True, nogil=True)


@_jit
def pattern_selections(res, cols, more, P, ptr, idx, ndist, nrx, fill, buffer, sink, src,
                       wall, A, rtol):
    """Into ``res[:, cols]`` (25 columns): for each agent, the closest neighbour (ties: lower
    device) of the seven pattern selections (swarm closest / sink-ward / source-ward, node
    closest / sink-ward / source-ward, swarm roughly sink-ward) as has-packet (6), full (6),
    distance (7) and rx (6) columns; -1 flags and inf values where a selection is empty; and
    into ``res[:, more]`` packets held, source–sink distance and wall distance
    (desim.sensing.patterns). Neighbours as lists (ptr, idx, ndist, nrx: agent a's ascending
    at idx[ptr[a]:ptr[a + 1]], `desim.sensing.observation.Observation.neighbour_lists`)."""
    out = np.empty((A, 25))
    best = np.empty(7, np.int64)
    at = np.empty(7, np.int64)
    bd = np.empty(7)
    for a in range(A):
        ax, ay = P[a, 0], P[a, 1]
        skx, sky = sink[a, 0], sink[a, 1]
        sox, soy = src[a, 0], src[a, 1]
        self_sink = (ax - skx) * (ax - skx) + (ay - sky) * (ay - sky)
        self_src = (ax - sox) * (ax - sox) + (ay - soy) * (ay - soy)
        vx, vy = skx - ax, sky - ay
        vv = vx * vx + vy * vy
        for c in range(7):
            best[c] = -1
            bd[c] = np.inf
        for k in range(ptr[a], ptr[a + 1]):
            j = idx[k]
            if j == a:                            # an agent is never its own neighbour
                continue
            d = ndist[k]
            jx, jy = P[j, 0], P[j, 1]
            sinkward = (jx - skx) * (jx - skx) + (jy - sky) * (jy - sky) < self_sink
            sourceward = (jx - sox) * (jx - sox) + (jy - soy) * (jy - soy) < self_src
            # The first candidate is taken even at an infinite distance, as a minimum is.
            base = 3 if j >= A else 0             # swarm selections 0-2, node 3-5
            if d < bd[base] or best[base] < 0:
                best[base] = j
                at[base] = k
                bd[base] = d
            if sinkward and (d < bd[base + 1] or best[base + 1] < 0):
                best[base + 1] = j
                at[base + 1] = k
                bd[base + 1] = d
            if sourceward and (d < bd[base + 2] or best[base + 2] < 0):
                best[base + 2] = j
                at[base + 2] = k
                bd[base + 2] = d
            if j < A and (d < bd[6] or best[6] < 0):
                # Roughly sink-ward: angle between u = neighbour − agent and v = sink − agent
                # at most 45°, as dot ≥ 0 and 2·dot² ≥ |u|²|v|²; not rough when u or v is 0.
                ux, uy = jx - ax, jy - ay
                dot = ux * vx + uy * vy
                uu = ux * ux + uy * uy
                if dot >= 0 and 2 * dot * dot >= uu * vv * rtol and uu > 0 and vv > 0:
                    best[6] = j
                    bd[6] = d
        for c in range(6):
            j = best[c]
            if j < 0:
                out[a, c] = -1.0
                out[a, 6 + c] = -1.0
                out[a, 19 + c] = np.inf
            else:
                out[a, c] = 1.0 if fill[j] >= 1 else 0.0
                out[a, 6 + c] = 1.0 if (fill[j] >= buffer and j < A) else 0.0   # nodes never
                out[a, 19 + c] = nrx[at[c]]
        for c in range(7):
            out[a, 12 + c] = bd[c]
        for c in range(25):
            res[a, cols[c]] = out[a, c]
        res[a, more[0]] = fill[a]
        res[a, more[1]] = math.hypot(skx - sox, sky - soy)
        res[a, more[2]] = wall[a]


@_jit
def push_windows(ids, t, ring_id, ring_chg, last, counts, unique, changes, windows):
    """One step of desim.sensing.patterns.PatternBuilder's window statistics, in place: add this step's
    (2A,) node indices (first the sinks then the sources of the A agents) to every window's
    counts, distinct-index and change tallies, remove the step leaving each full window, and
    store the step in the ring. Returns the (A, 4·W) block of the pattern's window columns:
    per window unique sinks, sink changes, unique sources, source changes. Integer work only."""
    R = ring_id.shape[0]
    W = windows.shape[0]
    r2 = ids.shape[0]
    A = r2 // 2
    chg = np.zeros(r2, np.int32)
    if t:
        for r in range(r2):
            chg[r] = 1 if ids[r] != last[r] else 0
    # Add first, remove after: an index that both enters and leaves never touches zero.
    for w in range(W):
        for r in range(r2):
            counts[w, r, ids[r]] += 1
            if counts[w, r, ids[r]] == 1:
                unique[w, r] += 1
            changes[w, r] += chg[r]
    for w in range(W):
        if windows[w] > t:                        # not full yet: nothing leaves
            continue
        slot = (t - windows[w]) % R               # read before the slot is reused
        for r in range(r2):
            old = ring_id[slot, r]
            counts[w, r, old] -= 1
            if counts[w, r, old] == 0:
                unique[w, r] -= 1
            changes[w, r] -= ring_chg[slot, r]
    slot = t % R
    for r in range(r2):
        ring_id[slot, r] = ids[r]
        ring_chg[slot, r] = chg[r]
        last[r] = ids[r]
    block = np.empty((A, 4 * W))
    for w in range(W):
        for a in range(A):
            block[a, 4 * w] = unique[w, a]
            block[a, 4 * w + 1] = changes[w, a]
            block[a, 4 * w + 2] = unique[w, A + a]
            block[a, 4 * w + 3] = changes[w, A + a]
    return block


@_jit
def noise_states(x, edges, top):
    """(A,) float64 noise state of each sensed power (radio.noise.noise_state: the number of
    edges at or below it, plus one above ``top``); -1 for NaN (the caller raises)."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        v = x[i]
        if np.isnan(v):
            out[i] = -1.0
            continue
        s = 0
        for e in edges:
            if e <= v:
                s += 1
        out[i] = s + (1 if v > top else 0)
    return out


@_jit
def round_columns(out, cols, sentinel):
    """In place: the columns ``cols`` of ``out`` rounded to 0.1 as ndarray.round(1) does
    (rint(x · 10) / 10), non-finite values (no referent) replaced by ``sentinel``."""
    for r in range(out.shape[0]):
        for c in cols:
            x = out[r, c]
            out[r, c] = np.rint(x * 10.0) / 10.0 if np.isfinite(x) else sentinel


@_jit
def pattern_network(out, cols, wcols, ptr, idx, sink, source, jam, noise, edges, top, t,
                    ring_id, ring_chg, last, counts, unique, changes, windows):
    """The network part of desim.sensing.patterns.PatternBuilder.update written into ``out`` (A, 49):
    neighbourhood size (an agent never counts itself), sink and source node ids, the window
    statistics (`push_windows`), jamming strength and noise state; ``cols`` = the columns of
    the first five in that order, ``wcols`` those of the windows. Returns 0, or 1 without
    touching anything when an id is not a counted node index (the caller grows the counts or
    raises), or 2 after the update when a noise power is NaN (the caller raises). Neighbours
    as lists (ptr, idx), as `pattern_selections`."""
    A = out.shape[0]
    K = counts.shape[2]
    ids = np.empty(2 * A, np.int64)
    for a in range(A):
        ids[a] = sink[a] - A
        ids[A + a] = source[a] - A
    for r in range(2 * A):
        if ids[r] < 0 or ids[r] >= K:
            return 1
    for a in range(A):
        cnt = ptr[a + 1] - ptr[a]
        for k in range(ptr[a], ptr[a + 1]):
            if idx[k] == a:
                cnt -= 1
        out[a, cols[0]] = cnt
        out[a, cols[1]] = ids[a]
        out[a, cols[2]] = ids[A + a]
        out[a, cols[3]] = jam[a]
    block = push_windows(ids, t, ring_id, ring_chg, last, counts, unique, changes, windows)
    for a in range(A):
        for w in range(wcols.shape[0]):
            out[a, wcols[w]] = block[a, w]
    states = noise_states(noise, edges, top)
    status = 0
    for a in range(A):
        out[a, cols[4]] = states[a]
        if states[a] < 0:
            status = 2
    return status


@_jit
def pattern_step(out, net_cols, wcols, nbr_cols, more_cols, round_cols, sentinel, P, ptr,
                 idx, ndist, nrx, fill, buffer, sink, source, sink_pos, src_pos, wall, jam,
                 noise, edges, top, t, ring_id, ring_chg, last, counts, unique, changes,
                 windows, rtol):
    """One step's whole (A, 49) pattern into ``out`` in one call: `pattern_network` (network
    part and window statistics), then `pattern_selections` (packets and distance parts) and
    `round_columns` (``round_cols`` to 0.1, no referent → ``sentinel``). Returns the status
    of `pattern_network`; on 1 nothing was written (the caller takes the array path)."""
    status = pattern_network(out, net_cols, wcols, ptr, idx, sink, source, jam, noise, edges,
                             top, t, ring_id, ring_chg, last, counts, unique, changes, windows)
    if status == 1:
        return 1
    pattern_selections(out, nbr_cols, more_cols, P, ptr, idx, ndist, nrx, fill, buffer,
                       sink_pos, src_pos, wall, out.shape[0], rtol)
    round_columns(out, round_cols, sentinel)
    return status
