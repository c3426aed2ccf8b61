"""Compiled routing of a step (numba, cached on disk after the first compile): next hops,
greedy forwarding, hop counts, the nodes' hand-over and the room table.

They use only IEEE arithmetic, comparisons, sqrt and hypot (the same libm hypot numpy's
np.hypot calls), never fast-math, so every value and every choice is the same to the last
bit as the array formulations they replace (benchmarks/identity_check.py checks whole runs).
Ties go to the lower device index, as np.argmin's first minimum.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ['greedy_forward', 'handover', 'hop_counts', 'hop_counts_lists', 'next_hops', 'room_table']

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _hop(a, dest, nbr, P, known, room, hops, gradient):
    """Next hop of agent a for a packet bound for node ``dest``, or -1 (see `next_hops`)."""
    A = nbr.shape[0]
    n = P.shape[0]
    c = dest - A
    kx, ky = known[a, c, 0], known[a, c, 1]
    best = -1
    if gradient:
        mine = hops[a, c]
        bv = np.inf
        for j in range(n):
            if not nbr[a, j] or not hops[j, c] < mine:
                continue
            if (room[j, c] if j < A else j == dest):
                v = hops[j, c] + min(math.hypot(P[j, 0] - kx, P[j, 1] - ky), 1e6) * 1e-7
                if v < bv:
                    best = j
                    bv = v
    else:
        bv = math.hypot(P[a, 0] - kx, P[a, 1] - ky)       # a hop must be closer than the agent
        for j in range(n):
            if nbr[a, j] and (room[j, c] if j < A else j == dest):
                d = math.hypot(P[j, 0] - kx, P[j, 1] - ky)
                if d < bv:
                    best = j
                    bv = d
    return best


@_jit
def next_hops(agents, dests, nbr, P, known, room, hops, gradient):
    """(k,) next hop of a packet bound for node ``dests[i]`` held by ``agents[i]``, or -1
    (``dests[i]`` < 0: no packet). Candidates: neighbouring agents with room (``room[j, c]``
    for node A + c) and the destination node itself. Geographic: the closest to where the
    agent assumes the destination is (``known[a, c]``), closer than the agent. Gradient: fewest
    hops (``hops[j, c]``) below the agent's own, the distance breaking ties at 1e-7 per metre
    (desim.sensing.observation.Observation.next_hops)."""
    k = agents.shape[0]
    out = np.full(k, -1, np.int64)
    for i in range(k):
        if dests[i] >= 0:
            out[i] = _hop(agents[i], dests[i], nbr, P, known, room, hops, gradient)
    return out


@_jit
def _route(a, pk, pdest, nbr, P, known, room, hops, gradient, recover, fallback):
    """Next hop of packet ``pk`` held by agent a (see `greedy_forward`): the gradient rule, or
    the geographic rule with recovery. -1: no hop; -2: the packet needs the hop table (in
    recovery, or no geographic hop) and ``fallback`` is off."""
    d = pdest[pk]
    if gradient:
        return _hop(a, d, nbr, P, known, room, hops, True)
    A = nbr.shape[0]
    c = d - A
    if not fallback:
        if recover[pk] < np.inf:
            return -2
        t = _hop(a, d, nbr, P, known, room, hops, False)
        return t if t >= 0 else -2
    da = math.hypot(P[a, 0] - known[a, c, 0], P[a, 1] - known[a, c, 1])
    if recover[pk] < np.inf and da < recover[pk]:
        recover[pk] = np.inf                 # closer than where recovery began: greedy again
    if recover[pk] == np.inf:
        t = _hop(a, d, nbr, P, known, room, hops, False)
        if t >= 0 or not hops[a, c] < np.inf:
            return t
        t = _hop(a, d, nbr, P, known, room, hops, True)
        if t >= 0:
            recover[pk] = da                 # no greedy progress but a route: recovery
        return t
    return _hop(a, d, nbr, P, known, room, hops, True)


@_jit
def greedy_forward(agents, heads, queued, pdest, nbr, P, known, room, hops, gradient,
                   recover, fallback, last):
    """(target (k,), packet (k,)) of `desim.sensing.observation.Observation.greedy_forward` for agents
    ``agents[i]``: of the destinations of the head (``heads[a]``, -1 for an empty buffer) and
    of the agent's first packets (``queued[a]``, -1 padded), each represented by its first
    packet in queue order, the one with a next hop that the agent last chose longest ago
    (``last[a, c]``, the step it last chose a packet for node A + c; ties: queue order, so the
    head when it can go); -1 where nothing can go. ``heads``, ``queued`` and ``last`` are
    indexed by agent. Choosing by destination in turn keeps a packet for a rarely served
    destination from waiting for ever behind a stream toward a node that always has room.

    The geographic rule recovers as GPSR does, with the beacons' hop gradient in place of face
    routing: a packet with no greedy hop whose holder has a route (``hops[a, c]`` finite) goes
    by the gradient, and stays in recovery (``recover[pk]``, the holder's distance to the
    destination when it began; inf: greedy) until it is held closer than that. With
    ``fallback`` off (``hops`` empty) an agent with a packet that would need the gradient gets
    target -2: the caller then calls again with the table. The third value says whether some
    packet needed the table (in recovery, or no greedy hop): with ``fallback`` off, whether some
    target is -2; with it on, whether the search without the table would have given one."""
    k = agents.shape[0]
    A = nbr.shape[0]
    target = np.full(k, -1, np.int64)
    packet = np.full(k, -1, np.int64)
    width = queued.shape[1]
    tried = np.empty(width + 1, np.int64)
    needed = False
    for i in range(k):
        a = agents[i]
        h = heads[a]
        if h < 0:
            continue
        best_t = -1
        best_p = -1
        best_last = 0
        n_tried = 0
        need = False
        for j in range(-1, width):
            pk = h if j < 0 else queued[a, j]
            if pk < 0:
                break
            d = pdest[pk]
            seen = False
            for q in range(n_tried):
                if tried[q] == d:
                    seen = True
                    break
            if seen:
                continue
            tried[n_tried] = d
            n_tried += 1
            before = recover[pk]
            t = _route(a, pk, pdest, nbr, P, known, room, hops, gradient, recover, fallback)
            if t == -2:
                need = True
                break
            if fallback and not gradient and (before < np.inf or t < 0 or recover[pk] < np.inf):
                needed = True
            if t >= 0:
                ls = last[a, d - A]
                if best_t < 0 or ls < best_last:
                    best_t = t
                    best_p = pk
                    best_last = ls
        if need:
            target[i] = -2
            packet[i] = h
            needed = True
        elif best_t >= 0:
            target[i] = best_t
            packet[i] = best_p
    return target, packet, needed


@_jit
def hop_counts(links, A, N):
    """(n, N) hops from every device to each node A + c over the directed beacon links
    (``links[s, r]``: r decodes s), relayed by agents only; inf where no route. Each device's
    agent senders are listed by receiver, then `hop_counts_lists`."""
    n = links.shape[0]
    ptr = np.zeros(n + 1, np.int64)
    for v in range(n):
        c = 0
        for u in range(A):                         # network nodes do not forward
            if links[u, v]:
                c += 1
        ptr[v + 1] = ptr[v] + c
    senders = np.empty(ptr[n], np.int64)
    for v in range(n):
        k = ptr[v]
        for u in range(A):
            if links[u, v]:
                senders[k] = u
                k += 1
    return hop_counts_lists(ptr, senders, A, N)


@_jit
def hop_counts_lists(ptr, senders, A, N):
    """`hop_counts` over every device's senders as lists (receiver v's at
    senders[ptr[v]:ptr[v + 1]], any order; n = len(ptr) − 1; `radio.Channel.beacon_lists`):
    breadth-first from each node, relayed by agents only (senders ≥ A are skipped). The
    levels are shortest path lengths whatever order a level is visited in. O(n·N + links)."""
    n = ptr.shape[0] - 1
    hops = np.full((n, N), np.inf)
    frontier = np.empty(n, np.int64)
    nxt = np.empty(n, np.int64)
    for c in range(N):
        hops[A + c, c] = 0.0
        frontier[0] = A + c
        nf = 1
        h = 0.0
        while nf:
            h += 1.0
            nn = 0
            for f in range(nf):
                v = frontier[f]
                for e in range(ptr[v], ptr[v + 1]):
                    u = senders[e]
                    if u < A and hops[u, c] == np.inf:
                        hops[u, c] = h
                        nxt[nn] = u
                        nn += 1
            for f in range(nn):
                frontier[f] = nxt[f]
            nf = nn
    return hops


@_jit
def handover(heads, pdest, node_rx, nbr, room, P, sensitivity):
    """Target of each network node's head packet (``heads[c]``, -1 for none; its destination
    ``pdest[heads[c]]``), node c being device A + c: the destination itself when its mean link
    budget ``node_rx[c, dest − A]`` (the nodes' (N, N) block of the channel's mean budget,
    `radio.Channel.node_rx_dbm`) reaches sensitivity, else the agent in range (``nbr[a, A + c]``)
    with room closest to the destination (ties: the lower index), else -1
    (desim.core.simulation.Simulation._node_intents)."""
    A = nbr.shape[0]
    N = heads.shape[0]
    out = np.full(N, -1, np.int64)
    for c in range(N):
        if heads[c] < 0:
            continue
        dst = pdest[heads[c]]
        dev = A + c
        if node_rx[c, dst - A] >= sensitivity:    # -inf (out of range) never is
            out[c] = dst
            continue
        tx, ty = P[dst, 0], P[dst, 1]
        bd = np.inf
        for a in range(A):
            if nbr[a, dev] and room[a, dst - A]:
                # |p_a − p_dst| as np.linalg.norm computes it: sqrt(dx² + dy²) in that order.
                dx, dy = P[a, 0] - tx, P[a, 1] - ty
                d = math.sqrt(dx * dx + dy * dy)
                if d < bd:
                    out[c] = a
                    bd = d
    return out


@_jit
def room_table(fill, by_dest, A, buffer):
    """(A, N) bool: agent j can take a packet bound for node A + c under the buffer reservation
    of desim.net.traffic.Traffic.room_for (fill + 1 + other destinations held none of ≤ buffer)."""
    N = by_dest.shape[1]
    out = np.empty((A, N), np.bool_)
    for j in range(A):
        empty = 0
        for c in range(N):
            if by_dest[j, c] <= 0:
                empty += 1
        for c in range(N):
            others = empty - (1 if by_dest[j, c] <= 0 else 0)
            out[j, c] = fill[j] + 1 + others <= buffer
    return out
