"""Liveness (DESIGN §4.6): packets that stop moving while a route to their destination exists,
and runs that have gone idle as a whole.

A packet that has not moved for `STALL_STEPS` steps while its holder has a route to its
destination is flagged; the recording process checks every `STALL_EVERY` steps. A scenario's
``idle_stop`` (`IdleWatch`) ends a run that has gone idle, checked as often.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from desim.core.simulation import Simulation
    from desim.sensing.observation import Observation

__all__ = ["STALL_EVERY", "STALL_STEPS", "IdleWatch", "check_stalls"]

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


class IdleWatch:
    """Whether a run has gone idle (the scenario's ``idle_stop``, `desim.scenario.schema.IdleStop`):
    no packet handed over for ``steps`` steps, or for ``still_steps`` steps in which nothing was
    transmitted and every device stayed within ``still_m`` (each coordinate) of where it stood
    when that window began. Asked after every `STALL_EVERY`-th step: a hand-over (a new stage
    begins with one, the last acknowledgement home) restarts both windows; a device that moved
    further, or a transmission, the still one. Windows count steps simulated: the first starts
    before step 0."""

    def __init__(self, settings, positions: np.ndarray) -> None:
        self.still_steps = int(settings.still_steps)
        self.still_m = float(settings.still_m)
        self.steps = int(settings.steps)
        self._anchor = np.array(positions, float)
        self._progress = self._still_since = 0     # steps simulated when each window began
        self._mark = (-1, 0)          # (last hand-over, stage) when progress was last seen

    def idle(self, step: int, positions: np.ndarray, last_handover: int, stage: int,
             last_transmission: int = -1) -> bool:
        """True when the run, after ``step``, has been idle long enough to end;
        ``last_transmission``: the last step in which anything was transmitted (-1: none)."""
        done = step + 1
        if (last_handover, stage) != self._mark:
            self._mark = (last_handover, stage)
            self._progress = max(last_handover + 1, 0)
            self._still_since = done
            self._anchor = np.array(positions, float)
        elif done - self._progress >= self.steps:
            return True
        elif np.abs(positions - self._anchor).max() > self.still_m:
            self._anchor = np.array(positions, float)
            self._still_since = done
        # A still swarm that still transmits may yet get a packet through a marginal link.
        self._still_since = max(self._still_since, last_transmission + 1)
        return done - self._still_since >= self.still_steps
