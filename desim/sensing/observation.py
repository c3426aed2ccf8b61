"""What each agent senses at the start of a step: neighbours, walls, jamming, packets."""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import islice
from typing import Callable

import numpy as np

from desim.net import kernels as net_kernels
from desim.sensing import kernels as sensing_kernels

__all__ = ["Observation", "Sensing"]

_NO_HOPS = np.zeros((0, 0))   # the geographic rule's hop table: none (empty, never written)


@dataclass
class Observation:
    """One step's sensing for every agent (DESIGN §4.8). A = agents, n = devices (agents, then nodes).

    Neighbours are the devices whose beacon the agent could decode without interference
    (mean link budget, no shadowing); their positions are exact (ToF + triangulation).
    The arrays are the step's: for a large swarm the neighbour arrays are rewritten in place
    when the next step senses (`Sensing.neighbours`), so a caller that keeps them copies them.
    There ``nbr_rx`` and ``nbr_dist`` are written from the neighbour lists on first read;
    rules that visit neighbours read `neighbour_lists` (O(links)) instead.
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
    sink: np.ndarray                 # (A,) device index of the served pair's destination
    source: np.ndarray               # (A,) device index of the served pair's origin
    sink_pos: np.ndarray             # (A, 2) assumed position of the sink
    source_pos: np.ndarray           # (A, 2) assumed position of the source
    packet_dest: np.ndarray          # (P,) destination device of every packet so far
    # dBm: the noise at which a signal at the sensitivity no longer decodes (sensitivity − SNIR
    # threshold): the edge of a jammer's zone for links at the edge of range
    noise_limit_dbm: float = -75.0
    # -- the run's state behind the sensing (set by `Sensing.observe` and the kernel; an
    #    observation built by hand may leave them out, and the methods below then assume none)
    stage: int = 0                                   # the current stage's index
    known_pos: np.ndarray | None = None              # (A, N, 2) where each agent assumes each node is
    queues: list | None = None                       # (n,) deques of packet ids (`Traffic.queues`)
    room_for: Callable | None = None                 # `Traffic.room_for(devices, dests)`
    room_table: Callable | None = None               # `Traffic.room_table()`: (A, N) bool at once
    queued: Callable | None = None                   # `Traffic.queued(depth)`: (A, depth) packet ids
    recover: np.ndarray | None = None                # (P,) `Traffic.recover`, written by forwarding
    last_tried: np.ndarray | None = None             # (n, N) `Traffic.last_tried`
    hops: Callable[[], np.ndarray] | None = None     # the kernel's hop matrix, built on first call
    undecoded_dbm: np.ndarray | None = None          # (A,) dBm heard last step and not decoded
    loud_dir: np.ndarray | None = None               # (A, 2) toward the loudest undecoded sender
    # Forwarding's memory across steps, kept by `Sensing` (whether the last step's greedy search
    # needed the hop table); None for an observation built by hand.
    forwarding: dict | None = None
    # The neighbours as lists (ptr (A + 1,), idx, dist, rx), when sensing built them with the
    # arrays (a large swarm); `neighbour_lists` derives them from the arrays otherwise.
    nbr_lists: tuple | None = None
    _cache: dict = field(default_factory=dict, repr=False)   # arrays derived once per step

    @property
    def agent_pos(self) -> np.ndarray:
        return self.positions[: self.n_agents]

    def hops_to_nodes(self) -> np.ndarray:
        """(n, N) hop count from every device to every network node over the beacon graph
        (inf where no route); network nodes do not relay. Computed on first use and cached by
        the kernel while nothing moves. It stands for the hop-count gradient that beacons carry
        (each device advertising its hops to each node), exact in the steady state."""
        return self.hops()

    def neighbour_lists(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The neighbours of every agent as lists: (ptr (A + 1,), idx, dist, rx), agent a's
        neighbours (devices, ascending) at idx[ptr[a]:ptr[a + 1]] with their distances and
        beacon rx in dBm; the same links as ``nbr``, ``nbr_dist`` and ``nbr_rx``. Per-agent
        rules that visit neighbours cost O(links) this way instead of O(A·n)
        (`desim.sensing.kernels.neighbour_lists` in the dense form)."""
        lists = self.nbr_lists
        if lists is None:
            lists = self._cache.get("nbr_lists")
            if lists is None:
                lists = sensing_kernels.neighbour_lists(np.ascontiguousarray(self.nbr, bool),
                                                        np.ascontiguousarray(self.nbr_dist, float),
                                                        np.ascontiguousarray(self.nbr_rx, float))
                self._cache["nbr_lists"] = lists
        return lists

    # -- forwarding ----------------------------------------------------------------------------

    def room_array(self) -> np.ndarray:
        """(A, N) bool: ``[j, c]`` agent j can take a packet bound for node A + c
        (`Traffic.room_for` of every pair; the kernel's `Traffic.room_table` when given)."""
        arr = self._cache.get("room_array")
        if arr is None:
            table = self.room_table
            if table is not None:
                arr = table()
            else:
                A, N = self.n_agents, self.known_pos.shape[1]
                arr = np.asarray(self.room_for(
                    np.repeat(np.arange(A), N), np.tile(np.arange(A, A + N), A)),
                    bool).reshape(A, N)
            self._cache["room_array"] = arr
        return arr

    def _hop_args(self, rule: str) -> tuple:
        """Arrays of this step for `desim.net.kernels.next_hops` (built once per observation)."""
        key = "hop_args_" + rule
        args = self._cache.get(key)
        if args is None:
            if rule == "recovery" and self.hops is None:
                # An observation without the beacons' hop table knows no route: no recovery.
                hops = np.full((len(self.positions), self.known_pos.shape[1]), np.inf)
            elif rule in ("gradient", "recovery"):
                hops = np.ascontiguousarray(self.hops_to_nodes(), float)
            else:
                hops = _NO_HOPS
            args = (np.ascontiguousarray(self.nbr, bool),
                    np.ascontiguousarray(self.positions, float),
                    np.ascontiguousarray(self.known_pos, float),
                    self.room_array(), hops,
                    rule == "gradient")
            self._cache[key] = args
        return args

    def next_hops(self, agents: np.ndarray, packets: np.ndarray,
                  rule: str = "geographic") -> np.ndarray:
        """(k,) next hop of packet ``packets[i]`` held by ``agents[i]``, or -1.

        ``geographic`` (MB-1, MB-3): the neighbour closest to the packet's destination that is
        closer to it than the agent itself. ``gradient`` (MB-2): the neighbour with the fewest
        hops to the destination, fewer than the agent's own (ties: the closer to the
        destination), which finds a way around a wall where distance alone does not. Either way
        the hop must have room; network nodes are hops only for packets addressed to them.
        Ties go to the lower device index. Entries with packet -1 get -1. Cost O(k·n), compiled
        (`desim.net.kernels.next_hops`).
        """
        packets = np.asarray(packets, np.int64)
        dests = np.where(packets >= 0, self.packet_dest[np.maximum(packets, 0)], -1) \
            if packets.size and self.packet_dest.size else np.full(packets.shape, -1, np.int64)
        return net_kernels.next_hops(np.ascontiguousarray(agents, np.int64),
                                  np.ascontiguousarray(dests, np.int64), *self._hop_args(rule))

    def greedy_forward(self, agents: np.ndarray, depth: int = 10,
                       rule: str = "geographic") -> tuple[np.ndarray, np.ndarray]:
        """(target (k,), packet (k,)): each agent forwards one packet to its next hop. Each
        destination among its head and first ``depth`` packets is represented by its first
        packet in queue order; of those with a next hop, the agent sends toward the destination
        it last chose longest ago (``last_tried``, `Traffic.last_tried`; ties: queue
        order, so the head first when it can go). So an acknowledgement is not stuck behind
        data that cannot move, and a packet for one destination is not stuck behind another
        destination's packet whose link keeps failing (a relay beside a jammed node, trying
        the same packet every step). -1 where nothing can go.

        The geographic rule recovers where greedy forwarding has no hop but the beacons' hop
        gradient shows a route (a relay at a wall whose chain turns around the wall's end): the
        packet then goes by the gradient until it is held closer to its destination than where
        recovery began, as GPSR's perimeter mode does (DESIGN §4.6 liveness; `recovery`).

        Trying every destination is what keeps relays free of buffer deadlock: under the
        reservation of `Traffic.room_for` an agent always takes a packet for a destination it
        holds none of, so the holder of destination d's packets that is nearest d can always
        pass one on (every hop nearer d holds none, or is d); an agent that gave up after one
        alternative could wait forever on two full neighbours with a movable third class in
        its own buffer. The next hop depends only on the destination, so at most one next-hop
        search is made per destination whatever the buffer holds (compiled,
        `desim.net.kernels.greedy_forward`)."""
        agents = np.ascontiguousarray(agents, np.int64)
        if not (np.asarray(self.head)[agents] >= 0).any():   # nobody holds a packet: -1 for all
            return np.full(len(agents), -1, np.int64), np.full(len(agents), -1, np.int64)
        table = self.queued                       # the kernel's Traffic.queued
        queued = (table(depth) if table is not None
                  else _queued_table(self.queues, self.n_agents, depth))
        recover = self.recovery()
        last = self.last_tried
        if last is None:                          # no history: every destination alike
            last = np.full((len(self.positions), self.known_pos.shape[1]), -1, np.int64)
        call = (np.ascontiguousarray(agents, np.int64),
                np.ascontiguousarray(self.head, np.int64), queued,
                np.ascontiguousarray(self.packet_dest, np.int64))
        if rule == "gradient":
            return net_kernels.greedy_forward(*call, *self._hop_args(rule), recover, True,
                                              last)[:2]
        # Greedy first without the hop table; only when some packet has no greedy hop (or is
        # in recovery) is the table built (cached while nothing moves) and the search redone.
        # The search with the table gives the same hops as the one without wherever that one
        # found a greedy hop for every packet (the table is read only where it found none), so
        # after a step that needed the table the next one goes straight to it, and learns from
        # the kernel whether it still does (``forwarding``: kept across steps by `Sensing`).
        memory = self.forwarding
        if memory is not None and memory.get("hops"):
            target, packet, needed = net_kernels.greedy_forward(
                *call, *self._hop_args("recovery"), recover, True, last)
            memory["hops"] = needed
            return target, packet
        target, packet, needed = net_kernels.greedy_forward(*call, *self._hop_args(rule), recover,
                                                         False, last)
        if needed:
            target, packet, _ = net_kernels.greedy_forward(*call, *self._hop_args("recovery"),
                                                        recover, True, last)
        if memory is not None:
            memory["hops"] = needed
        return target, packet

    def recovery(self) -> np.ndarray:
        """(P,) float64, per packet: inf while it is routed greedily; in recovery, the distance
        to its destination of the holder where recovery began (`desim.net.kernels.greedy_forward`).
        The kernel's `Traffic.recover` (written in place by forwarding); for observations built
        without a Traffic, an array kept on the observation."""
        rec = self.recover
        if rec is None or len(rec) < len(self.packet_dest):
            rec = np.full(len(self.packet_dest), np.inf)
            self.recover = rec
        return rec

    def sink_pos_for(self, agents: np.ndarray, dest: np.ndarray) -> np.ndarray:
        """(k, 2) position agent ``agents[i]`` assumes for device ``dest[i]``: a node it hears
        is where it is (the sensing memory was refreshed with it this step), any other node
        where it was last heard; an agent is where it is."""
        known = self.known_pos              # (A, N, 2), refreshed by `Sensing.observe`
        A = self.n_agents
        is_node = dest >= A
        if is_node.all():
            return known[agents, dest - A]
        pos = self.positions[dest].copy()
        pos[is_node] = known[agents[is_node], dest[is_node] - A]
        return pos


class Deferred:
    """An (A, n) neighbour array (``nbr_rx`` or ``nbr_dist``) of one step, written from the
    step's neighbour lists when an `Observation` field holding it is first read
    (`Sensing.neighbours`)."""

    __slots__ = ("_sensing", "_kind", "_ptr", "_idx", "_vals")

    def __init__(self, sensing: "Sensing", kind: str, ptr, idx, vals) -> None:
        self._sensing, self._kind = sensing, kind
        self._ptr, self._idx, self._vals = ptr, idx, vals

    def array(self) -> np.ndarray:
        return self._sensing._rows(self._kind, self._ptr, self._idx, self._vals)


def _deferred_field(name: str) -> property:
    key = "_" + name

    def get(self: Observation) -> np.ndarray:
        value = self.__dict__[key]
        if isinstance(value, Deferred):
            value = self.__dict__[key] = value.array()
        return value

    def put(self: Observation, value) -> None:
        self.__dict__[key] = value

    return property(get, put, doc=f"(A, n) ``{name}``, written on first read when deferred.")


# The dataclass's __init__ assigns through these, so a Deferred is resolved on first read.
Observation.nbr_dist = _deferred_field("nbr_dist")
Observation.nbr_rx = _deferred_field("nbr_rx")


def _queued_table(queues, n_agents: int, depth: int) -> np.ndarray:
    """(n_agents, depth) int64: each agent's first ``depth`` packets, head first, -1 padded, as
    `Traffic.queued` gives them (for observations built without a Traffic)."""
    pad = [-1] * depth
    return np.array([(list(islice(queues[a], depth)) + pad)[:depth] for a in range(n_agents)],
                    np.int64).reshape(-1, depth)


class Sensing:
    """Per-agent sensing memory that persists between steps (assumed node positions, the
    stage's home pair) and the construction of each step's `Observation`."""

    def __init__(self, n_agents: int, node_positions: np.ndarray,
                 default_pairs: list[tuple[int, int]], noise_limit_dbm: float = -75.0):
        self.n_agents = n_agents
        self.noise_limit_dbm = float(noise_limit_dbm)
        n_nodes = len(node_positions)
        # Agents start knowing where the network nodes were at deployment; a node they hear
        # updates its entry (mobile nodes are otherwise assumed where last heard).
        self.known_pos = np.repeat(node_positions[None, :, :], n_agents, axis=0).astype(float)
        self.n_nodes = n_nodes
        self.set_default_pairs(default_pairs)
        self._nbr: np.ndarray | None = None          # see `neighbours`
        self._nbr_lists: tuple | None = None
        self._deferred: dict = {}                    # kind → (kept array, the lists it holds)
        self._forwarding: dict = {}        # Observation.forwarding, across this run's steps

    def set_default_pairs(self, pairs: list[tuple[int, int]]) -> None:
        """New stage: agent ``i``'s home pair is ``pairs[i mod len(pairs)]`` (origin,
        destination; node indices from 0). It serves that pair while it holds nothing or any
        packet of the pair, so a stage with several traffic pairs keeps agents in reach of
        every node (with every idle agent on one pair, the other pairs' chains drain and a
        node off that pair can wait for ever for its acknowledgements to leave)."""
        idx = np.arange(self.n_agents) % len(pairs)
        p = np.asarray(pairs, np.int64)
        self.home_source = self.n_agents + p[idx, 0]
        self.home_sink = self.n_agents + p[idx, 1]

    def neighbours(self, positions: np.ndarray, lists) -> tuple:
        """(nbr, nbr_rx, nbr_dist), each (A, n), from the channel's beacon links as lists
        (`radio.Channel.beacon_lists`: (ptr, idx, rx_dbm, dist), each receiver's senders
        ascending; rows beyond the agents' are not read). Depends on positions and jammers
        only, so the kernel reuses it on steps where nothing moved.

        The lists are the agents' `Observation.neighbour_lists`. The bool ``nbr`` is kept and
        rewritten in place by the next call, only where a link came or went (O(links)).
        ``nbr_rx`` and ``nbr_dist`` are deferred (`Deferred`): an (A, n) array is written from
        the lists only when an observation's field is first read (the spacing and forwarding
        rules read the lists, so a large MB swarm never writes them; R-HGN's patterns do).
        The arrays are valid until the next call (a caller that keeps a step's neighbours
        copies them); the kernel calls it only for swarms beyond the channel's dense form
        (`radio.Channel.beacon_matrix` serves the rest). ``positions`` gives n."""
        A = self.n_agents
        n = positions.shape[0]
        ptr, idx, rxv, dist = lists
        ptr = np.ascontiguousarray(ptr[: A + 1], np.int64)
        idx = np.ascontiguousarray(idx, np.int64)
        if self._nbr is None or self._nbr.shape != (A, n):
            self._nbr = np.zeros((A, n), bool)
            self._nbr_lists = (np.zeros(A + 1, np.int64), np.empty(0, np.int64), np.empty(0),
                               np.empty(0))
            self._deferred = {}
        # One compiled pass (`desim.sensing.kernels.neighbour_arrays`): per row, a merge of the
        # last lists and the new ones.
        sensing_kernels.neighbour_arrays(self._nbr, *self._nbr_lists[:2], ptr, idx, A)
        dist = np.ascontiguousarray(dist, float)
        rxv = np.ascontiguousarray(rxv, float)
        self._nbr_lists = (ptr, idx, dist, rxv)
        return (self._nbr, Deferred(self, "rx", ptr, idx, rxv), Deferred(self, "dist", ptr, idx, dist))

    def _rows(self, kind: str, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray) -> np.ndarray:
        """The kept (A, n) array of ``kind`` ("rx": -inf off the links, "dist": inf) rewritten
        to hold ``vals`` at the lists (ptr, idx) (`desim.sensing.kernels.rewrite_rows`)."""
        blank = -np.inf if kind == "rx" else np.inf
        arr, held = self._deferred.get(kind, (None, None))
        if arr is None:
            arr = np.full(self._nbr.shape, blank)
            held = (np.zeros(1, np.int64), np.empty(0, np.int64), None)
        if held[2] is not vals:
            sensing_kernels.rewrite_rows(arr, held[0], held[1], ptr, idx, vals, blank)
            self._deferred[kind] = (arr, (ptr, idx, vals))
        return arr

    def observe(self, step, positions, neighbours, fill, heads, packet_origin, packet_dest,
                walls_sense, jam_sense, noise_dbm, buffer, max_speed, lidar_range,
                queues, room_for, by_dest, room_table=None, queued=None) -> Observation:
        """Build the step's observation from its neighbour arrays (see `neighbours`).

        ``room_for``: `Traffic.room_for`; ``room_table``: optionally `Traffic.room_table`, the
        same answers for every (agent, node) at once (the next-hop searches read it);
        ``queued``: optionally `Traffic.queued`, the agents' first packets as an array (an
        agent holds at most ``buffer``)."""
        A = self.n_agents
        nbr, nbr_rx, nbr_dist = neighbours
        # Nodes heard refresh the memory. The pair an agent serves is its home pair while it
        # holds any packet of that pair (or nothing), else the destination it holds most
        # packets for, so an agent carrying mixed traffic does not swing between chains with
        # every new head, and each chain keeps its agents (`desim.sensing.kernels.observe_pairs`).
        held = queued(buffer) if queued is not None else _queued_table(queues, A, buffer)
        serve_sink, serve_source = sensing_kernels.observe_pairs(
            np.ascontiguousarray(nbr, bool), np.ascontiguousarray(positions, float),
            self.known_pos, np.ascontiguousarray(packet_dest, np.int64),
            np.ascontiguousarray(packet_origin, np.int64),
            np.ascontiguousarray(by_dest, np.int64), held, self.home_sink, self.home_source)
        sink_pos, source_pos = sensing_kernels.assumed_positions(
            self.known_pos, np.ascontiguousarray(positions, float), serve_sink, serve_source)
        obs = Observation(
            step=step, n_agents=A, buffer=buffer, max_speed=max_speed, lidar_range=lidar_range,
            positions=positions, nbr=nbr, nbr_dist=nbr_dist, nbr_rx=nbr_rx, fill=fill,
            wall_dist=walls_sense[0], wall_dir=walls_sense[1],
            jam_dbm=jam_sense[0], jam_dir=jam_sense[1], noise_dbm=noise_dbm,
            head=heads, sink=serve_sink, source=serve_source,
            sink_pos=sink_pos, source_pos=source_pos,
            packet_dest=packet_dest, known_pos=self.known_pos, queues=queues,
            room_for=room_for, room_table=room_table, queued=queued,
            noise_limit_dbm=self.noise_limit_dbm, forwarding=self._forwarding,
        )
        if nbr is self._nbr:
            obs.nbr_lists = self._nbr_lists      # the lists `neighbours` wrote with the arrays
        return obs
