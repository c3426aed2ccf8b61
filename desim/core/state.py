"""A read-only snapshot of a run (`Simulation.state`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimState"]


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
