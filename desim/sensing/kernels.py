"""Compiled sensing of a step (numba, cached on disk after the first compile): served pairs,
assumed node positions, the LIDAR view and the strongest jammer's direction.

They use only IEEE arithmetic, comparisons, sqrt and hypot (the same libm hypot numpy's
np.hypot calls), never fast-math, so every value and every choice is the same to the last
bit as the array formulations they replace (benchmarks/identity_check.py checks whole runs).
Ties go to the lower device index, as np.argmin's first minimum.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ['assumed_positions', 'lidar_view', 'neighbour_arrays', 'neighbour_lists', 'observe_pairs', 'rewrite_rows', 'strongest_direction']

_jit = numba.njit(cache=True, nogil=True)


@_jit
def observe_pairs(nbr, P, known, pdest, porigin, by_dest, queued, home_sink, home_source):
    """The per-agent sensing memory of one step (desim.sensing.observation.Sensing.observe): nodes heard
    are where they are (``known``, in place). Returns the pair each agent serves (sink and
    source device per agent), from its queue ``queued`` (the whole queue, head first, -1
    padded):

    - holding a packet of its home pair (``home_source`` → ``home_sink`` or back), that pair,
      oriented as most of those packets are (ties: as the first of them in the queue);
    - else, holding packets, the destination it holds most packets for (``by_dest``; first
      maximum) with the origin of its first such packet;
    - else, its home pair."""
    A = nbr.shape[0]
    N = known.shape[1]
    serve_sink = home_sink.copy()
    serve_source = home_source.copy()
    for a in range(A):
        for c in range(N):
            if nbr[a, A + c]:
                known[a, c, 0] = P[A + c, 0]
                known[a, c, 1] = P[A + c, 1]
        if queued.shape[1] == 0 or queued[a, 0] < 0:
            continue
        hs, hk = home_source[a], home_sink[a]
        fwd = 0
        back = 0
        first = 0                                 # 1: a forward packet came first, -1: back
        for j in range(queued.shape[1]):
            pk = queued[a, j]
            if pk < 0:
                break
            if porigin[pk] == hs and pdest[pk] == hk:
                fwd += 1
                if first == 0:
                    first = 1
            elif porigin[pk] == hk and pdest[pk] == hs:
                back += 1
                if first == 0:
                    first = -1
        if fwd + back > 0:
            if back > fwd or (back == fwd and first < 0):
                serve_sink[a] = hs
                serve_source[a] = hk
            continue
        best = 0
        for c in range(N):                        # first maximum, as argmax
            if by_dest[a, c] > by_dest[a, best]:
                best = c
        serve_sink[a] = best + A
        for j in range(queued.shape[1]):
            pk = queued[a, j]
            if pk < 0:
                break
            if pdest[pk] == best + A:
                serve_source[a] = porigin[pk]
                break
    return serve_sink, serve_source


@_jit
def _assumed(known, P, a, d, out):
    """Where agent a assumes device d is, into ``out[a]`` (see `assumed_positions`)."""
    A = known.shape[0]
    if d >= A:
        out[a, 0] = known[a, d - A, 0]
        out[a, 1] = known[a, d - A, 1]
    else:
        out[a, 0] = P[d, 0]
        out[a, 1] = P[d, 1]


@_jit
def assumed_positions(known, P, sinks, sources):
    """(sink_pos (k, 2), source_pos (k, 2)): where agent a assumes devices sinks[a] and
    sources[a] are — a node at its remembered position, an agent where it is
    (desim.sensing.observation.Observation.sink_pos_for for agents 0..k−1)."""
    k = sinks.shape[0]
    sink_pos = np.empty((k, 2))
    source_pos = np.empty((k, 2))
    for a in range(k):
        _assumed(known, P, a, sinks[a], sink_pos)
        _assumed(known, P, a, sources[a], source_pos)
    return sink_pos, source_pos


@_jit
def lidar_view(wd, wdir, lidar_range):
    """Wall distance (A,) and direction (A, 2) as LIDAR senses them: inf and (0, 0) beyond
    ``lidar_range``."""
    A = wd.shape[0]
    d = np.empty(A)
    u = np.empty((A, 2))
    for a in range(A):
        if wd[a] > lidar_range:
            d[a] = np.inf
            u[a, 0] = u[a, 1] = 0.0
        else:
            d[a] = wd[a]
            u[a, 0], u[a, 1] = wdir[a, 0], wdir[a, 1]
    return d, u


@_jit
def strongest_direction(pw, jpos, pos):
    """Unit vector (A, 2) from each agent toward its strongest jammer (``pw`` (A, J) dBm, -inf
    for inactive; ties: the lower index), (0, 0) where none is active or it sits on the agent
    (desim.core.simulation.Simulation._geometry)."""
    A, J = pw.shape
    out = np.zeros((A, 2))
    for a in range(A):
        best = 0
        for j in range(1, J):
            if pw[a, j] > pw[a, best]:
                best = j
        if J == 0 or not np.isfinite(pw[a, best]):
            continue
        vx, vy = jpos[best, 0] - pos[a, 0], jpos[best, 1] - pos[a, 1]
        norm = math.sqrt(vx * vx + vy * vy)
        if norm > 0:
            m = max(norm, 1e-12)
            out[a, 0], out[a, 1] = vx / m, vy / m
    return out


@_jit
def neighbour_arrays(nbr, old_ptr, old_idx, ptr, idx, A):
    """`desim.sensing.observation.Sensing.neighbours` in place: rewrite the (A, n) bool ``nbr``
    from holding the lists (old_ptr, old_idx) to holding the lists (ptr, idx) (row r's senders
    ascending at idx[ptr[r]:ptr[r + 1]]; rows 0..A−1 are read). Each row is one merge of its
    two lists, so only the links that came or went are written. O(links)."""
    for r in range(A):
        p, pe = old_ptr[r], old_ptr[r + 1]
        q, qe = ptr[r], ptr[r + 1]
        while p < pe or q < qe:
            if q >= qe or (p < pe and old_idx[p] < idx[q]):
                nbr[r, old_idx[p]] = False            # a link gone
                p += 1
            elif p >= pe or idx[q] < old_idx[p]:
                nbr[r, idx[q]] = True                 # a link new
                q += 1
            else:
                p += 1
                q += 1


@_jit
def rewrite_rows(arr, old_ptr, old_idx, ptr, idx, vals, blank):
    """Rewrite the (A, n) array ``arr`` in place from holding the lists (old_ptr, old_idx)
    (the other entries ``blank``) to holding ``vals`` at the lists (ptr, idx): the old entries
    are set to ``blank``, then the new ones written. O(links)."""
    for r in range(old_ptr.shape[0] - 1):
        for k in range(old_ptr[r], old_ptr[r + 1]):
            arr[r, old_idx[k]] = blank
    for r in range(ptr.shape[0] - 1):
        for k in range(ptr[r], ptr[r + 1]):
            arr[r, idx[k]] = vals[k]


@_jit
def neighbour_lists(nbr, nbr_dist, nbr_rx):
    """The neighbour lists (ptr (A + 1,), idx, dist, rx) of dense (A, n) neighbour arrays: row
    r's neighbours in ascending order with their distances and rx (what sensing keeps for a
    large swarm), so the behaviours and patterns read one form whatever the channel's."""
    A, n = nbr.shape
    ptr = np.zeros(A + 1, np.int64)
    for r in range(A):
        c = 0
        for s in range(n):
            if nbr[r, s]:
                c += 1
        ptr[r + 1] = ptr[r] + c
    idx = np.empty(ptr[A], np.int64)
    dist = np.empty(ptr[A])
    rx = np.empty(ptr[A])
    for r in range(A):
        k = ptr[r]
        for s in range(n):
            if nbr[r, s]:
                idx[k] = s
                dist[k] = nbr_dist[r, s]
                rx[k] = nbr_rx[r, s]
                k += 1
    return ptr, idx, dist, rx
