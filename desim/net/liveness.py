"""Liveness (DESIGN §4.6): packets that stop moving while a route to their destination exists.

A packet that has not moved for `STALL_STEPS` steps while its holder has a route to its
destination is flagged; the recording process checks every `STALL_EVERY` steps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from desim.core.simulation import Simulation
    from desim.sensing.observation import Observation

__all__ = ["STALL_EVERY", "STALL_STEPS", "check_stalls"]

STALL_STEPS = 2000
STALL_EVERY = 100


def check_stalls(sim: Simulation, step: int, obs: Observation) -> None:
    """Flag packets that have not moved for `STALL_STEPS` steps while the beacon graph
    connects their holder to their destination (`Traffic.stalled`). Livelocked ones (the
    holder never chose to send them although a neighbour on a route had room) are recorded
    in ``sim.stalls`` (packet → holder, step first flagged; the summary's ``stalled_packets``)
    and in debug mode are an error; ``sim.blocked`` (every neighbour on a route full) and
    ``sim.starved`` (sent, never through) are recorded for the summary."""
    if not sim.traffic.count:
        return
    A, N = sim.A, sim.N
    hops = sim.hop_matrix()
    reach = np.isfinite(hops[:A])                              # (A, N)
    nbr_nodes = np.asarray(obs.nbr[:, A:], bool)                 # (A, N): a hears node c
    room = np.asarray(obs.room_array(), bool)                    # (A, N)
    # A node reaches another directly (the hand-over rule's mean budget) or through an
    # agent that hears it and has a route on.
    direct = sim.channel.node_rx_dbm(A) >= sim.sensitivity
    via = (nbr_nodes.T.astype(np.int64) @ reach.astype(np.int64)) > 0
    # Progress: a neighbour with room and fewer hops (a node: an agent in range with room
    # and a route, or the destination itself in range).
    nbr = np.asarray(obs.nbr, bool)                              # (A, n)
    progress = np.zeros((sim.n, N), bool)
    for c in range(N):
        fewer = hops[:, c][None, :] < hops[:A, c][:, None]       # (A, n): j nearer than a
        ok = np.zeros(sim.n, bool)
        ok[:A] = room[:, c]
        ok[A + c] = True
        progress[:A, c] = (nbr & fewer & ok[None, :]).any(axis=1)
        progress[A:, c] = ((nbr_nodes & (room[:, c] & reach[:, c])[:, None]).any(axis=0)
                           | direct[:, c])
    found, blocked, starved = sim.traffic.stalled(step + 1, hops, direct | via,
                                                   STALL_STEPS, progress)
    for pkt, holder in blocked:
        sim.blocked.setdefault(pkt, (holder, step + 1))
    for pkt, holder in starved:
        sim.starved.setdefault(pkt, (holder, step + 1))
    for pkt, holder in found:
        if pkt not in sim.stalls:
            sim.stalls[pkt] = (holder, step + 1)
            if sim.debug:
                raise AssertionError(
                    f"step {step + 1}: packet {pkt} has not been sent for {STALL_STEPS} "
                    f"steps at device {holder} while a neighbour on a route to its "
                    f"destination has room (livelock, DESIGN §4.6)")

# -- running --------------------------------------------------------------------------------
