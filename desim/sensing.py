"""What each agent senses at the start of a step: neighbours, walls, jamming, packets."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Observation", "Sensing"]


@dataclass
class Observation:
    """One step's sensing for every agent (DESIGN §4.8). A = agents, n = devices (agents, then nodes).

    Neighbours are the devices whose beacon the agent could decode without interference
    (mean link budget, no shadowing); their positions are exact (ToF + triangulation).
    """

    step: int
    n_agents: int
    buffer: int
    max_speed: float                 # m/s
    lidar_range: float               # m
    positions: np.ndarray            # (n, 2) m, true positions of all devices
    nbr: np.ndarray                  # (A, n) bool, agent a decoded device j's beacon
    nbr_dist: np.ndarray             # (A, n) m, inf where not a neighbour
    nbr_rx: np.ndarray               # (A, n) dBm, -inf where not a neighbour
    fill: np.ndarray                 # (n,) packets held by every device
    wall_dist: np.ndarray            # (A,) m to the closest wall point within LIDAR range, inf if none
    wall_dir: np.ndarray             # (A, 2) unit vector toward it, (0, 0) if none
    jam_dbm: np.ndarray              # (A,) dBm, summed power of the active jammers
    jam_dir: np.ndarray              # (A, 2) unit vector toward the strongest active jammer, or 0
    noise_dbm: np.ndarray            # (A,) dBm, floor + jammers + transmissions heard last step
    head: np.ndarray                 # (A,) packet at the head of the buffer, -1 if empty
    sink: np.ndarray                 # (A,) device index of the handled packet's destination
    source: np.ndarray               # (A,) device index of the handled packet's origin
    sink_pos: np.ndarray             # (A, 2) assumed position of the sink
    source_pos: np.ndarray           # (A, 2) assumed position of the source
    packet_dest: np.ndarray          # (P,) destination device of every packet so far
    extra: dict = field(default_factory=dict)

    @property
    def agent_pos(self) -> np.ndarray:
        return self.positions[: self.n_agents]

    def hops_to_nodes(self) -> np.ndarray:
        """(n, N) hop count from every device to every network node over the beacon graph
        (inf where no route); network nodes do not relay. Computed on first use and cached by
        the kernel while nothing moves. It stands for the hop-count gradient that beacons carry
        (each device advertising its hops to each node), exact in the steady state."""
        return self.extra["hops"]()

    def next_hops(self, agents: np.ndarray, packets: np.ndarray,
                  rule: str = "geographic") -> np.ndarray:
        """(k,) next hop of packet ``packets[i]`` held by ``agents[i]``, or -1.

        ``geographic`` (MB-1, MB-3): the neighbour closest to the packet's destination that is
        closer to it than the agent itself. ``gradient`` (MB-2): the neighbour with the fewest
        hops to the destination, fewer than the agent's own (ties: the closer to the
        destination), which finds a way around a wall where distance alone does not. Either way
        the hop must have room; network nodes are hops only for packets addressed to them.
        Entries with packet -1 get -1. Cost O(k·n).
        """
        k = len(agents)
        out = np.full(k, -1, np.int64)
        has = packets >= 0
        if not has.any():
            return out
        a = agents[has]
        dest = self.packet_dest[packets[has]]
        A = self.n_agents
        dpos = self.sink_pos_for(a, dest)
        P = self.positions
        d_dev = np.hypot(P[None, :, 0] - dpos[:, 0:1], P[None, :, 1] - dpos[:, 1:2])   # (k, n)
        d_self = d_dev[np.arange(len(a)), a]
        ok = self.nbr[a].copy()
        # Room for this packet under the buffer reservation (Traffic.room_for), per candidate.
        room = self.extra["room_for"]
        kk, jj = np.nonzero(ok[:, :A])
        if len(kk):
            ok[kk, jj] = room(jj, dest[kk])
        node_cols = np.arange(A, self.positions.shape[0])
        ok[:, A:] &= node_cols[None, :] == dest[:, None]
        if rule == "gradient":
            hops = self.hops_to_nodes()[:, dest - A].T          # (k, n)
            mine = hops[np.arange(len(a)), a]
            # Fewest hops first, distance to the destination breaking ties (below one hop).
            score = hops + np.minimum(d_dev, 1e6) * 1e-7
            score = np.where(ok & (hops < mine[:, None]), score, np.inf)
        else:
            score = np.where(ok & (d_dev < d_self[:, None]), d_dev, np.inf)
        best = np.argmin(score, axis=1)
        found = np.isfinite(score[np.arange(len(a)), best])
        out[np.flatnonzero(has)] = np.where(found, best, -1)
        return out

    def greedy_forward(self, agents: np.ndarray, depth: int = 10,
                       rule: str = "geographic") -> tuple[np.ndarray, np.ndarray]:
        """(target (k,), packet (k,)): each agent forwards its head packet to its greedy next hop;
        when the head has none, the first packet of each other destination among its first
        ``depth`` packets is tried in queue order, until one has a next hop (so an
        acknowledgement is not stuck behind data that cannot move). -1 where nothing can go.

        Trying every destination is what keeps relays free of buffer deadlock: under the
        reservation of `Traffic.room_for` an agent always takes a packet for a destination it
        holds none of, so the holder of destination d's packets that is nearest d can always
        pass one on (every hop nearer d holds none, or is d); an agent that gave up after one
        alternative could wait forever on two full neighbours with a movable third class in
        its own buffer. The next hop depends only on the destination, so at most one
        `next_hops` evaluation is made per destination whatever the buffer holds."""
        heads = self.head[agents]
        target = self.next_hops(agents, heads, rule)
        packet = np.where(target >= 0, heads, -1)
        stuck = np.flatnonzero((target < 0) & (heads >= 0))
        if len(stuck):
            queues = self.extra["queues"]
            dests = self.packet_dest
            # alts[i]: agent stuck[i]'s first packet of each destination other than its head's.
            alts = []
            for a_i in stuck:
                q = queues[agents[a_i]]
                seen = {int(dests[q[0]])}
                mine = []
                for j, pk in enumerate(q):
                    if j >= depth:
                        break
                    d = int(dests[pk])
                    if d not in seen:
                        seen.add(d)
                        mine.append(pk)
                alts.append(mine)
            rnd = 0
            while True:
                sel = [i for i, mine in enumerate(alts)
                       if rnd < len(mine) and target[stuck[i]] < 0]
                if not sel:
                    break
                rows = stuck[sel]
                alt = np.array([alts[i][rnd] for i in sel], np.int64)
                hop = self.next_hops(agents[rows], alt, rule)
                target[rows] = hop
                packet[rows] = np.where(hop >= 0, alt, -1)
                rnd += 1
        return target, packet

    def sink_pos_for(self, agents: np.ndarray, dest: np.ndarray) -> np.ndarray:
        """(k, 2) position agent ``agents[i]`` assumes for device ``dest[i]``: a node it hears
        is where it is (the sensing memory was refreshed with it this step), any other node
        where it was last heard; an agent is where it is."""
        known = self.extra["known_pos"]              # (A, N, 2), refreshed by `Sensing.observe`
        A = self.n_agents
        is_node = dest >= A
        if is_node.all():
            return known[agents, dest - A]
        pos = self.positions[dest].copy()
        pos[is_node] = known[agents[is_node], dest[is_node] - A]
        return pos


class Sensing:
    """Per-agent sensing memory that persists between steps (assumed node positions, last
    handled packet) and the construction of each step's `Observation`."""

    def __init__(self, n_agents: int, node_positions: np.ndarray, default_pair: tuple[int, int]):
        self.n_agents = n_agents
        n_nodes = len(node_positions)
        # Agents start knowing where the network nodes were at deployment; a node they hear
        # updates its entry (mobile nodes are otherwise assumed where last heard).
        self.known_pos = np.repeat(node_positions[None, :, :], n_agents, axis=0).astype(float)
        self.sink = np.full(n_agents, n_agents + default_pair[1], np.int64)
        self.source = np.full(n_agents, n_agents + default_pair[0], np.int64)
        self.n_nodes = n_nodes

    def set_default_pair(self, pair: tuple[int, int]) -> None:
        """New stage: agents that hold nothing assume the stage's main origin → destination."""
        self.sink[:] = self.n_agents + pair[1]
        self.source[:] = self.n_agents + pair[0]

    def neighbours(self, positions: np.ndarray, links) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nbr, nbr_rx, nbr_dist), each (A, n), from the channel's directed beacon links
        (src, dst, rx_dbm). Depends on positions and jammers only, so the kernel reuses it on
        steps where nothing moved."""
        A = self.n_agents
        n = positions.shape[0]
        src, dst, rx = links
        mine = dst < A
        src, dst, rx = src[mine], dst[mine], rx[mine]
        nbr = np.zeros((A, n), bool)
        nbr[dst, src] = True
        nbr_rx = np.full((A, n), -np.inf)
        nbr_rx[dst, src] = rx
        nbr_dist = np.full((A, n), np.inf)
        d = positions[src] - positions[dst]
        nbr_dist[dst, src] = np.hypot(d[:, 0], d[:, 1])
        return nbr, nbr_rx, nbr_dist

    def observe(self, step, positions, neighbours, fill, heads, packet_origin, packet_dest,
                walls_sense, jam_sense, noise_dbm, buffer, max_speed, lidar_range,
                queues, room_for, by_dest) -> Observation:
        """Build the step's observation from its neighbour arrays (see `neighbours`)."""
        A = self.n_agents
        nbr, nbr_rx, nbr_dist = neighbours
        node_seen = nbr[:, A:]
        if node_seen.any():
            ai, ni = np.nonzero(node_seen)
            self.known_pos[ai, ni] = positions[A + ni]
        has = heads >= 0
        if has.any():
            hp = heads[has]
            self.sink[has] = packet_dest[hp]
            self.source[has] = packet_origin[hp]
        # The pair an agent serves (spacing): the destination it holds most packets for, so an
        # agent carrying mixed traffic does not swing between chains with every new head.
        serve_sink = self.sink.copy()
        serve_source = self.source.copy()
        bd = by_dest[:A]
        many = bd.max(axis=1) > 0
        if many.any():
            maj = np.argmax(bd, axis=1) + A
            for a in np.flatnonzero(many & (maj != serve_sink)):
                for pk in queues[a]:
                    if packet_dest[pk] == maj[a]:
                        serve_sink[a] = maj[a]
                        serve_source[a] = packet_origin[pk]
                        break
        obs = Observation(
            step=step, n_agents=A, buffer=buffer, max_speed=max_speed, lidar_range=lidar_range,
            positions=positions, nbr=nbr, nbr_dist=nbr_dist, nbr_rx=nbr_rx, fill=fill,
            wall_dist=walls_sense[0], wall_dir=walls_sense[1],
            jam_dbm=jam_sense[0], jam_dir=jam_sense[1], noise_dbm=noise_dbm,
            head=heads, sink=serve_sink, source=serve_source,
            sink_pos=np.zeros((A, 2)), source_pos=np.zeros((A, 2)),
            packet_dest=packet_dest, extra={"known_pos": self.known_pos, "queues": queues,
                                         "room_for": room_for},
        )
        agents = np.arange(A)
        obs.sink_pos = obs.sink_pos_for(agents, obs.sink)
        obs.source_pos = obs.sink_pos_for(agents, obs.source)
        return obs
