"""A read-only snapshot of a run (`Simulation.state`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from desim.core.simulation import Simulation

__all__ = ["SimState", "snapshot"]


@dataclass(frozen=True)
class SimState:
    """`Simulation.state`: where a run is. Positions in metres; ``behaviour`` the active
    behaviour number of each agent; ``buffer_fill`` packets each agent holds."""

    step: int
    stage: int
    positions: np.ndarray        # (A, 2) agents
    node_positions: np.ndarray   # (N, 2) network nodes
    behaviour: np.ndarray        # (A,) int8
    buffer_fill: np.ndarray      # (A,) int
    delivered: int
    acknowledged: int
    packets: int
    finished: bool
    completed_step: int | None


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


def snapshot(sim: Simulation) -> SimState:
    """`Simulation.state`: the run now, arrays copied and marked read-only."""
    tr = sim.traffic
    return SimState(
        step=int(min(sim.env.now, sim.T)) if not sim.finished else int(sim.end_step or sim.T),
        stage=int(max(sim.stage, 0)),
        positions=_frozen(sim.positions[: sim.A]),
        node_positions=_frozen(sim.positions[sim.A:]),
        behaviour=_frozen(sim.controller.active),
        buffer_fill=_frozen(tr.fill[: sim.A]),
        delivered=int(tr.delivered_data), acknowledged=int(tr.delivered_acks),
        packets=int(sim.total_packets), finished=sim.finished,
        completed_step=sim.completed_step,
    )
