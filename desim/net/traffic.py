"""Packets, buffers and stage traffic: who holds which packet, and conservation."""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from desim.errors import DesimError
from desim.net import kernels as net_kernels

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ACK", "DATA", "Traffic", "draw_pairs"]

DATA = 0
ACK = 1


def draw_pairs(
    rng: np.random.Generator, count: int, out_pct: np.ndarray, in_pct: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``count`` (origin, destination) node-index pairs.

    Origins follow the ``out`` percentages; each destination follows the ``in`` percentages
    renormalised over the nodes other than its origin (a packet never targets its own origin).
    Both arrays are over the network nodes, in scenario order.
    """
    out_p = np.asarray(out_pct, dtype=float)
    in_p = np.asarray(in_pct, dtype=float)
    origins = rng.choice(len(out_p), size=count, p=out_p / out_p.sum())
    dests = np.empty(count, dtype=np.int64)
    # One vectorised draw per origin value: the renormalised in-distribution depends only on it.
    uniform = rng.random(count)
    for o in np.unique(origins):
        weights = in_p.copy()
        weights[o] = 0.0
        total = weights.sum()
        if total <= 0:
            raise DesimError(f"traffic: node {o} sends packets but no other node receives any")
        cdf = np.cumsum(weights / total)
        sel = origins == o
        dests[sel] = np.minimum(np.searchsorted(cdf, uniform[sel], side="right"), len(cdf) - 1)
    return origins.astype(np.int64), dests


class Traffic:
    """The packet table and every device's queue.

    Devices are indexed as in the simulation: agents ``0..A−1``, then network nodes. Agents hold
    at most ``buffer`` packets; nodes hold any number (their outgoing packets wait there).
    A packet is always in exactly one queue until it is delivered, so
    ``created = delivered + in agent buffers + waiting at nodes`` holds at every step.
    """

    def __init__(self, n_agents: int, n_nodes: int, buffer: int) -> None:
        self.n_agents = n_agents
        self.n_nodes = n_nodes
        self.buffer = buffer
        n = n_agents + n_nodes
        self.queues: list[deque[int]] = [deque() for _ in range(n)]
        #: (n,) int: packets held by each device, kept in step with ``queues``.
        self.fill = np.zeros(n, dtype=np.int64)
        #: (n, N) int: packets held by each device per destination node.
        self.by_dest = np.zeros((n, n_nodes), dtype=np.int64)
        # Packet table as growable numpy arrays: sensing reads origins/destinations of every
        # buffer head each step, and slicing an array is cheaper than converting a list.
        self.count = 0
        self._kind = np.zeros(64, np.int8)
        self._origin = np.zeros(64, np.int64)
        self._dest = np.zeros(64, np.int64)
        # Forwarding's recovery state (inf: greedy; `desim.sensing.observation.Observation.recovery`) and
        # the step each packet last moved (created or handed over), for the stall check.
        self._recover = np.full(64, np.inf)
        self._moved = np.zeros(64, np.int64)
        self._routed = np.full(64, -1, np.int64)   # first check since which it had a route
        # Flow records (packets.parquet): creation and delivery steps, the stage, the hand-overs
        # it took, transmissions of it that were sent and that failed, and for a data packet the
        # acknowledgement it caused (for an acknowledgement, its data packet). Bookkeeping only.
        self._created = np.zeros(64, np.int64)
        self._done = np.full(64, -1, np.int64)
        self._pstage = np.zeros(64, np.int64)
        self._hops = np.zeros(64, np.int64)
        self._attempts = np.zeros(64, np.int64)
        self._failures = np.zeros(64, np.int64)
        self._pair = np.full(64, -1, np.int64)
        #: (step, packet, from, to) of every hand-over when a list (``--trace-hops``), else None
        self.hop_log: list[tuple[int, int, int, int]] | None = None
        self.last_handover = -1     # the step of the last transfer of any packet (-1: none yet)
        #: (n,) int: the step at which each device last handed a packet on (-1: never).
        self.last_send = np.full(n, -1, np.int64)
        # (n, N): the step at which each device last chose to send a packet for each node
        self._tried = np.full((n, n_nodes), -1, np.int64)
        #: the current step, set by the simulation before each step's hand-overs.
        self.now = 0
        self.created_data = 0
        self.created_acks = 0
        self.delivered_data = 0
        self.delivered_acks = 0
        self.stage_data_left = 0
        self.stage_acks_left = 0
        self.stage = -1
        self._room: np.ndarray | None = None         # room_table, until the next queue change
        self._queued: dict[int, np.ndarray] = {}     # queued(depth), until the next queue change
        # The agents' queues as rows, head first, -1 padded (widened for an overfull queue);
        # kept in step with ``queues`` row by row, so `queued` converts no packet lists.
        self._held = np.full((n_agents, buffer), -1, np.int64)

    # -- packet table ---------------------------------------------------------------------------
    @property
    def origins(self) -> np.ndarray:
        """(P,) origin device of every packet created so far (a view)."""
        return self._origin[: self.count]

    @property
    def dests(self) -> np.ndarray:
        """(P,) destination device of every packet created so far (a view)."""
        return self._dest[: self.count]

    @property
    def recover(self) -> np.ndarray:
        """(P,) float64 recovery state of every packet (a view, written by forwarding)."""
        return self._recover[: self.count]

    @property
    def moved(self) -> np.ndarray:
        """(P,) int64 step at which every packet was created or last handed over (a view)."""
        return self._moved[: self.count]

    @property
    def last_tried(self) -> np.ndarray:
        """(n, N) int64: the step at which each device last chose a packet for each node (-1:
        never); the forwarding rule serves destinations in turn by it."""
        return self._tried

    def tried(self, senders: list[int], packets: list[int]) -> None:
        """``senders[i]`` chose ``packets[i]`` for a transmission this step (sent or not)."""
        if packets:
            self._tried[senders, self._dest[packets] - self.n_agents] = self.now

    def kind(self, pkt: int) -> int:
        return int(self._kind[pkt])

    def _new(self, kind: int, origin: int, dest: int, first: bool = False) -> int:
        pkt = self.count
        if pkt == len(self._kind):
            # Amortised doubling keeps creation O(1).
            for name in ("_kind", "_origin", "_dest", "_moved", "_created", "_pstage", "_hops",
                         "_attempts", "_failures"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
            for name in ("_routed", "_done", "_pair"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.full(len(arr), -1)]))

            self._recover = np.concatenate([self._recover, np.full(len(self._recover), np.inf)])
        self._kind[pkt] = kind
        self._moved[pkt] = self.now
        self._created[pkt] = self.now
        self._pstage[pkt] = self.stage
        self._origin[pkt] = origin
        self._dest[pkt] = dest
        self.count += 1
        if first:
            self.queues[origin].appendleft(pkt)
        else:
            self.queues[origin].append(pkt)
        self.fill[origin] += 1
        self.by_dest[origin, dest - self.n_agents] += 1
        self._changed(origin)
        return pkt

    # -- stages ---------------------------------------------------------------------------------
    def start_stage(
        self, stage: int, packets: int, out_pct: np.ndarray, in_pct: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        """Create the stage's data packets at their origin nodes."""
        self.stage = stage
        origins, dests = draw_pairs(rng, packets, out_pct, in_pct)
        base = self.n_agents
        for o, d in zip(origins.tolist(), dests.tolist()):
            self._new(DATA, base + o, base + d)
        self.created_data += packets
        self.stage_data_left = packets
        self.stage_acks_left = packets

    @property
    def stage_done(self) -> bool:
        """Every data packet of the stage delivered and every acknowledgement back at its origin."""
        return self.stage_data_left == 0 and self.stage_acks_left == 0

    # -- queues ---------------------------------------------------------------------------------
    def has_room(self, device: int, pkt: int) -> bool:
        """Whether ``device`` can take ``pkt``: nodes always can; an agent keeps one free slot for
        every other destination of which it holds no packet (`room_for`)."""
        if device >= self.n_agents:
            return True
        # `room_for` of one pair, in plain Python.
        held = [x > 0 for x in self.by_dest[device].tolist()]
        empty = self.n_nodes - sum(held)
        col = int(self._dest[pkt]) - self.n_agents
        return int(self.fill[device]) + 1 + empty - (not held[col]) <= self.buffer

    def room_for(self, agents: np.ndarray, dests: np.ndarray) -> np.ndarray:
        """(k,) bool: agent ``agents[i]`` can take a packet bound for device ``dests[i]``.

        Rule: ``fill + 1 + R ≤ buffer``, R = the number of other destinations (network nodes) of
        which the agent holds no packet. Traffic toward one destination can therefore never take
        the last slot another destination needs: two full neighbours each waiting for the other
        (data one way, acknowledgements the other) would otherwise deadlock a relay for good.
        With two nodes this is "at most buffer − 1 packets for one destination".
        """
        held = self.by_dest[agents] > 0                             # (k, N)
        col = dests - self.n_agents
        others_empty = (~held).sum(axis=1) - (~held[np.arange(len(agents)), col]).astype(int)
        return self.fill[agents] + 1 + others_empty <= self.buffer

    def room_table(self) -> np.ndarray:
        """(A, N) bool: ``[j, c]`` agent j can take a packet bound for node ``n_agents + c``
        (`room_for` of every agent and node at once, compiled); kept until a queue changes.
        Read-only."""
        if self._room is None:
            self._room = net_kernels.room_table(self.fill, self.by_dest, self.n_agents, self.buffer)
            self._room.setflags(write=False)
        return self._room

    def queued(self, depth: int) -> np.ndarray:
        """(A, depth) int64: the first ``depth`` packets in every agent's queue, head first,
        -1 padded; kept until a queue changes. Read-only."""
        arr = self._queued.get(depth)
        if arr is None:
            held = self._held
            if depth <= held.shape[1]:
                arr = held[:, :depth].copy()
            else:
                arr = np.full((self.n_agents, depth), -1, np.int64)
                arr[:, :held.shape[1]] = held
            arr.setflags(write=False)
            self._queued[depth] = arr
        return arr

    def _changed(self, device: int) -> None:
        """``device``'s queue changed: drop the cached tables, rewrite its row of the held
        table if it is an agent."""
        self._room = None
        self._queued.clear()
        if device >= self.n_agents:
            return
        q = self.queues[device]
        k = len(q)
        if k > self._held.shape[1]:
            wide = np.full((self.n_agents, max(k, 2 * self._held.shape[1])), -1, np.int64)
            wide[:, :self._held.shape[1]] = self._held
            self._held = wide
        row = self._held[device]
        row[:k] = list(q)
        row[k:] = -1

    def head(self, device: int) -> int:
        """The packet at the head of ``device``'s queue, or −1."""
        q = self.queues[device]
        return q[0] if q else -1

    def transfer(self, pkt: int, src: int, dst: int) -> bool:
        """Move ``pkt`` from ``src`` to ``dst`` (a decoded, acknowledged transmission).

        Returns True when ``dst`` is the packet's destination; a delivered data packet makes its
        destination emit an acknowledgement addressed to the packet's origin.
        """
        self.queues[src].remove(pkt)
        self._changed(src)
        self._moved[pkt] = self.last_handover = self.now
        self._hops[pkt] += 1
        if self.hop_log is not None:
            self.hop_log.append((self.now, pkt, src, dst))
        self._routed[pkt] = -1
        self.last_send[src] = self.now
        self.fill[src] -= 1
        col = self._dest[pkt] - self.n_agents
        self.by_dest[src, col] -= 1
        if dst != self._dest[pkt]:
            self.queues[dst].append(pkt)
            self._changed(dst)
            self.fill[dst] += 1
            self.by_dest[dst, col] += 1
            return False
        self._done[pkt] = self.now
        if self._kind[pkt] == DATA:
            self.delivered_data += 1
            self.stage_data_left -= 1
            # The acknowledgement goes ahead of the node's own waiting data: a node with hundreds
            # of packets to send would otherwise hold every acknowledgement until it is done.
            ack = self._new(ACK, dst, self._origin[pkt], first=True)
            self._pair[pkt], self._pair[ack] = ack, pkt
            self.created_acks += 1
        else:
            self.delivered_acks += 1
            self.stage_acks_left -= 1
        return True

    # -- flow records ---------------------------------------------------------------------------
    def sent(self, pkt: int, ok: bool) -> None:
        """A transmission of ``pkt`` was sent this step; ``ok``: its next hop took it."""
        self._attempts[pkt] += 1
        if not ok:
            self._failures[pkt] += 1

    def packet_frame(self, node_ids: list[str]) -> "pd.DataFrame":
        """One row per packet created (packets.parquet, docs/results.md): id, kind, origin,
        destination (node ids), stage, created, delivered, acknowledged (steps; null if never),
        hops (hand-overs), attempts and failures (transmissions of it sent, and not taken by
        their next hop), held_by (the device holding an undelivered packet at the end: agent
        index, or A + node index; null once delivered). O(packets)."""
        import pandas as pd

        P, A = self.count, self.n_agents
        kind = self._kind[:P]
        done = self._done[:P]
        pair = self._pair[:P]
        acked = np.full(P, -1, np.int64)
        data = (kind == DATA) & (pair >= 0)
        acked[data] = done[pair[data]]
        holder = np.full(P, -1, np.int64)
        for device, q in enumerate(self.queues):
            if q:
                holder[np.fromiter(q, np.int64, len(q))] = device
        names = np.array(list(node_ids), dtype=object)

        def steps(a: np.ndarray) -> "pd.arrays.IntegerArray":
            out = pd.array(a, dtype="Int64")   # -1 (never) becomes a null
            out[a < 0] = pd.NA
            return out

        return pd.DataFrame({
            "id": np.arange(P, dtype=np.int64),
            "kind": pd.Categorical(np.where(kind == DATA, "data", "ack"), categories=["data", "ack"]),
            "origin": pd.Categorical(names[self._origin[:P] - A]),
            "destination": pd.Categorical(names[self._dest[:P] - A]),
            "stage": self._pstage[:P].astype(np.int16),
            "created": self._created[:P].astype(np.int64),
            "delivered": steps(done),
            "acknowledged": steps(acked),
            "hops": self._hops[:P].astype(np.int32),
            "attempts": self._attempts[:P].astype(np.int32),
            "failures": self._failures[:P].astype(np.int32),
            "held_by": steps(holder),
        })

    def hop_frame(self) -> "pd.DataFrame":
        """hops.parquet: one row per hand-over, in order: step, packet, from, to (devices:
        agent index, or A + node index). Empty unless ``hop_log`` was set before the run."""
        import pandas as pd

        rows = np.array(self.hop_log or [], np.int64).reshape(-1, 4)
        return pd.DataFrame({"step": rows[:, 0].astype(np.int32), "packet": rows[:, 1],
                             "from": rows[:, 2].astype(np.int16), "to": rows[:, 3].astype(np.int16)})

    # -- liveness -------------------------------------------------------------------------------
    def stalled(self, step: int, hops: np.ndarray, node_reach: np.ndarray,
                limit: int = 2000, progress: np.ndarray | None = None,
                ) -> tuple[list[tuple[int, int]], list[tuple[int, int]], list[tuple[int, int]]]:
        """Packets that have not moved for ``limit`` steps while the link graph connected their
        holder to their destination all that time (DESIGN §4.6), as three lists of (packet,
        holder):

        - *stalled*: the holder did not choose to send any packet for that destination in that
          time although, now, a neighbour on a route has room for it (``progress``): the
          forwarding rule is stuck, a livelock;
        - *blocked*: likewise not chosen, but every neighbour on a route is full: back-pressure
          of a congested or jammed chain, which clears when the chain drains or moves;
        - *starved*: chosen but never got through (contention or a marginal link: the MAC's
          fairness, not the forwarding rule).

        Called periodically; "all that time" is every call since: a packet's route is taken
        to exist from the first call that saw one, and a call that sees none (or a hand-over)
        starts it again. ``hops``: (n, N) hop counts of the agents over the beacon graph, inf
        where no route; ``node_reach[c, c2]``: node A + c reaches node A + c2, directly or
        through an agent; ``progress``: (n, N) bool, device d has a neighbour with room and
        fewer hops to node A + c (None: every holder has). A packet waiting at a node is
        checked only at the head of the queue and counts from the later of its creation and
        the node's last hand-over: a long queue behind a working hand-over is not stalled."""
        A = self.n_agents
        pk_list: list[int] = []
        who_list: list[int] = []
        reach_list: list[bool] = []
        held = self._held
        mask = held >= 0
        if mask.any():
            pk = held[mask]
            who = np.nonzero(mask)[0]
            pk_list += pk.tolist()
            who_list += who.tolist()
            reach_list += np.isfinite(hops[who, self._dest[pk] - A]).tolist()
        since = {}
        for c in range(self.n_nodes):
            q = self.queues[A + c]
            if q:
                pk0 = q[0]
                pk_list.append(pk0)
                who_list.append(A + c)
                reach_list.append(bool(node_reach[c, self._dest[pk0] - A]))
                since[pk0] = max(int(self._moved[pk0]), int(self.last_send[A + c]))
        stalled: list[tuple[int, int]] = []
        blocked: list[tuple[int, int]] = []
        starved: list[tuple[int, int]] = []
        for pk0, w, r in zip(pk_list, who_list, reach_list):
            if not r:
                self._routed[pk0] = -1
                continue
            if self._routed[pk0] < 0:
                self._routed[pk0] = step
            still = since.get(pk0, int(self._moved[pk0]))
            if step - still >= limit and step - self._routed[pk0] >= limit:
                c = int(self._dest[pk0]) - A
                if step - max(still, int(self._tried[w, c])) < limit:
                    starved.append((pk0, w))
                elif progress is None or progress[w, c]:
                    stalled.append((pk0, w))
                else:
                    blocked.append((pk0, w))
        return stalled, blocked, starved

    # -- invariant ------------------------------------------------------------------------------
    def check_conservation(self, step: int) -> None:
        """Raise if a packet was lost or duplicated (the debug-mode invariant)."""
        held = [p for q in self.queues for p in q]
        in_agents = int(self.fill[: self.n_agents].sum())
        at_nodes = int(self.fill[self.n_agents:].sum())
        live = self.created_data + self.created_acks - self.delivered_data - self.delivered_acks
        if len(held) != len(set(held)):
            raise AssertionError(f"step {step}: a packet is held twice")
        if in_agents + at_nodes != live or len(held) != live:
            raise AssertionError(
                f"step {step}: conservation broken: created {self.created_data}+{self.created_acks}"
                f" delivered {self.delivered_data}+{self.delivered_acks},"
                f" held {in_agents} in buffers + {at_nodes} at nodes"
            )
        if any(self.fill[a] > self.buffer for a in range(self.n_agents)):
            raise AssertionError(f"step {step}: an agent buffer is over capacity")
