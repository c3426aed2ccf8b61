"""Compiled per-agent searches of a step (numba, cached on disk after the first compile).

At swarm sizes of ~10 devices a step is dominated by the fixed cost of numpy calls on tiny
arrays; these loops replace dozens of such calls each. They use only IEEE arithmetic,
comparisons, sqrt and hypot (the same libm hypot numpy's np.hypot calls), never fast-math, so
every value and every choice is the same to the last bit as the array formulations they
replace (benchmarks/identity_check.py checks whole runs). Ties go to the lower device index,
as np.argmin's first minimum.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["assumed_positions", "greedy_forward", "handover", "hearing", "hop_counts",
           "lidar_view", "move_agents", "next_hops", "observe_pairs", "room_table",
           "spacing_targets", "strongest_direction"]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _ward(P, nbr_a, nd_a, a, ax, ay, anchor_dev, A, all_sink, all_source):
    """Agent a's closest neighbour closer than a to the anchor (ax, ay), or -1: swarm
    neighbours that serve a's node pair (either orientation: the same chain) and the anchor
    device itself (spacing_velocity)."""
    n = P.shape[0]
    mine = math.hypot(P[a, 0] - ax, P[a, 1] - ay)
    best = -1
    bv = np.inf
    for j in range(n):
        if nbr_a[j] and (j < A or j == anchor_dev) and nd_a[j] < bv:
            if j < A and not (
                    (all_sink[j] == all_sink[a] and all_source[j] == all_source[a])
                    or (all_sink[j] == all_source[a] and all_source[j] == all_sink[a])):
                continue
            if math.hypot(P[j, 0] - ax, P[j, 1] - ay) < mine:
                best = j
                bv = nd_a[j]
    return best


@_jit
def spacing_targets(P, nbr, nbr_dist, agents, sink_pos, src_pos, all_sink, all_source, A,
                    max_speed, dt, separation):
    """MB-1's chain rule for `agents`: velocity (k, 2) toward the midpoint of the source-ward and
    sink-ward neighbours (else the sink, else the source) at up to max_speed without overshoot,
    the wards taken among the agents serving the same pair (``all_sink``, ``all_source``: the
    served pair of every agent, by agent index; ``sink_pos``, ``src_pos``: its ends' assumed
    positions, by row of ``agents``), (k,) "linked both ways", and whether any agent is within ``separation`` of a swarm
    neighbour (the separation push is then the caller's, behaviours.spacing)."""
    k = agents.shape[0]
    v = np.zeros((k, 2))
    both = np.zeros(k, np.bool_)
    close = False
    for i in range(k):
        a = agents[i]
        for j in range(A):
            if nbr_dist[a, j] < separation:
                close = True
        sw = _ward(P, nbr[a], nbr_dist[a], a, sink_pos[i, 0], sink_pos[i, 1], all_sink[a], A,
                   all_sink, all_source)
        rw = _ward(P, nbr[a], nbr_dist[a], a, src_pos[i, 0], src_pos[i, 1], all_source[a], A,
                   all_sink, all_source)
        if sw >= 0 and rw >= 0:
            both[i] = True
            tx = 0.5 * (P[sw, 0] + P[rw, 0])
            ty = 0.5 * (P[sw, 1] + P[rw, 1])
        elif rw >= 0:                             # lacks sink-ward → go to the sink
            tx, ty = sink_pos[i, 0], sink_pos[i, 1]
        else:
            tx, ty = src_pos[i, 0], src_pos[i, 1]
        x = tx - P[a, 0]
        y = ty - P[a, 1]
        d = math.hypot(x, y)
        if d > 1e-9:
            m = max(d, 1e-12)
            speed = min(max_speed, d / dt)
            v[i, 0] = x / m * speed
            v[i, 1] = y / m * speed
    return v, both, close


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
    (desim.sensing.Observation.next_hops)."""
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
    """(target (k,), packet (k,)) of `desim.sensing.Observation.greedy_forward` for agents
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
    target -2: the caller then calls again with the table."""
    k = agents.shape[0]
    A = nbr.shape[0]
    target = np.full(k, -1, np.int64)
    packet = np.full(k, -1, np.int64)
    width = queued.shape[1]
    tried = np.empty(width + 1, np.int64)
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
            t = _route(a, pk, pdest, nbr, P, known, room, hops, gradient, recover, fallback)
            if t == -2:
                need = True
                break
            if t >= 0:
                ls = last[a, d - A]
                if best_t < 0 or ls < best_last:
                    best_t = t
                    best_p = pk
                    best_last = ls
        if need:
            target[i] = -2
            packet[i] = h
        elif best_t >= 0:
            target[i] = best_t
            packet[i] = best_p
    return target, packet


@_jit
def move_agents(v, P, max_speed, dt, r, w, h):
    """The kernel's move of A agents: velocity clipped to max speed (a dead band below 0.1 mm
    per step is no move), step, clip into the arena [r, w − r] × [r, h − r]. Returns (new (A, 2),
    clipped velocity (A, 2), step length (A,), whether any position changed)
    (desim.simulation.Simulation._move)."""
    A = v.shape[0]
    new = np.empty((A, 2))
    vel = np.empty((A, 2))
    step = np.empty(A)
    moved = False
    for a in range(A):
        vx, vy = v[a, 0], v[a, 1]
        sp = math.hypot(vx, vy)
        if sp > max_speed:
            f = max_speed / sp
            vx, vy = vx * f, vy * f
        if min(sp, max_speed) * dt < 1e-4:
            vx, vy = 0.0, 0.0
        px, py = P[a, 0], P[a, 1]
        nx = min(max(px + vx * dt, r), w - r)
        ny = min(max(py + vy * dt, r), h - r)
        new[a, 0], new[a, 1] = nx, ny
        vel[a, 0], vel[a, 1] = vx, vy
        step[a] = math.hypot(nx - px, ny - py)
        if nx != px or ny != py:
            moved = True
    return new, vel, step, moved


@_jit
def hearing(rx_mw, senders, captured, base_mw, floor_mw, P, A):
    """What each of the first A devices heard in one step from m transmissions (rx_mw (m, n),
    m >= 0; ``captured`` (n,) as radio.Reception's). Returns ``levels`` (2, A) mW — row 0 the
    total power (base, plus the transmissions summed in order, a sender not hearing itself),
    row 1 the part above the floor not decoded, negative rounding clipped to 0 as np.maximum
    does —, the unit vector (A, 2) toward the strongest transmission it did not decode (first
    on ties; 0 if none) and whether every undecoded part is positive (then its dB needs no log
    of 0) (desim.simulation.Simulation._hearing)."""
    m = rx_mw.shape[0]
    levels = np.empty((2, A))
    loud = np.zeros((A, 2))
    positive = True
    col = np.empty(m)
    for j in range(A):
        tot = base_mw[j]
        decoded = 0.0
        if m:
            for k in range(m):
                col[k] = 0.0 if senders[k] == j else rx_mw[k, j]
            acc = col[0]
            for k in range(1, m):
                acc += col[k]
            tot += acc
            c = captured[j]
            if c >= 0:
                decoded = col[c]
                col[c] = 0.0
            best = 0
            for k in range(1, m):
                if col[k] > col[best]:
                    best = k
            if col[best] > 0:
                vx = P[senders[best], 0] - P[j, 0]
                vy = P[senders[best], 1] - P[j, 1]
                norm = math.sqrt(vx * vx + vy * vy)
                if norm > 0:
                    d = max(norm, 1e-12)
                    loud[j, 0] = vx / d
                    loud[j, 1] = vy / d
        und = tot - decoded - floor_mw
        if und < 0.0:
            und = 0.0
        if not und > 0.0:
            positive = False
        levels[0, j] = tot
        levels[1, j] = und
    return levels, loud, positive


@_jit
def hop_counts(links, A, N):
    """(n, N) hops from every device to each node A + c over the directed beacon links
    (``links[s, r]``: r decodes s), relayed by agents only; inf where no route. Breadth-first
    from each node over the reversed links (hop counts are exact small integers)."""
    n = links.shape[0]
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
                for u in range(A):                 # network nodes do not forward
                    if links[u, v] and hops[u, c] == np.inf and u != A + c:
                        hops[u, c] = h
                        nxt[nn] = u
                        nn += 1
            for f in range(nn):
                frontier[f] = nxt[f]
            nf = nn
    return hops


@_jit
def handover(heads, pdest, rx, nbr, room, P, sensitivity):
    """Target of each network node's head packet (``heads[c]``, -1 for none; its destination
    ``pdest[heads[c]]``), node c being device A + c: the destination itself when its mean link
    budget ``rx[A + c, dest]`` reaches sensitivity, else the agent in range (``nbr[a, A + c]``)
    with room closest to the destination (ties: the lower index), else -1
    (desim.simulation.Simulation._node_intents)."""
    A = nbr.shape[0]
    N = heads.shape[0]
    out = np.full(N, -1, np.int64)
    for c in range(N):
        if heads[c] < 0:
            continue
        dst = pdest[heads[c]]
        dev = A + c
        if rx[dev, dst] >= sensitivity:           # -inf (out of range) never is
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
def observe_pairs(nbr, P, known, pdest, porigin, by_dest, queued, home_sink, home_source):
    """The per-agent sensing memory of one step (desim.sensing.Sensing.observe): nodes heard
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
    (desim.sensing.Observation.sink_pos_for for agents 0..k−1)."""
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
    (desim.simulation.Simulation._geometry)."""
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
def room_table(fill, by_dest, A, buffer):
    """(A, N) bool: agent j can take a packet bound for node A + c under the buffer reservation
    of desim.traffic.Traffic.room_for (fill + 1 + other destinations held none of ≤ buffer)."""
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
