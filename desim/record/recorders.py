"""Recorders: what a run writes beyond its summary, agents and steps traces.

A recorder is an object with a ``name``, an ``on_step(sim, obs)`` called after sensing every
step, and a ``frame()`` returning a DataFrame (or None) at the end of the run; the frame is
written as ``<name>.parquet`` in the run's directory. Give instances to
``desim.run(..., recorders=[...])``, or name registered ones (entry-point group
``desim.recorders``; a factory taking no arguments) with ``desim run --record NAME`` or
``desim sweep --record NAME``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from desim.core.simulation import Simulation
    from desim.sensing.observation import Observation

__all__ = ["DegreeRecorder", "Recorder", "make_recorders"]


class Recorder(Protocol):
    name: str

    def on_step(self, sim: "Simulation", obs: "Observation") -> None: ...

    def frame(self) -> pd.DataFrame | None: ...


class DegreeRecorder:
    """``degree.parquet``: every ``every`` steps, each agent's number of neighbours (devices
    whose beacon it decoded that step, jamming included) — the swarm's connectivity as each
    agent sensed it. Columns step (int32), agent (int16), degree (int16)."""

    name = "degree"

    def __init__(self, every: int = 10) -> None:
        self.every = int(every)
        self._steps: list[int] = []
        self._deg: list[np.ndarray] = []

    def on_step(self, sim: "Simulation", obs: "Observation") -> None:
        step = int(sim.traffic.now)
        if step % self.every == 0:
            self._steps.append(step)
            self._deg.append(obs.nbr.sum(axis=1).astype(np.int16))

    def frame(self) -> pd.DataFrame | None:
        if not self._deg:
            return None
        deg = np.stack(self._deg)
        r, a = deg.shape
        return pd.DataFrame({"step": np.repeat(np.array(self._steps, np.int32), a),
                             "agent": np.tile(np.arange(a, dtype=np.int16), r),
                             "degree": deg.reshape(-1)})


def degree_recorder() -> DegreeRecorder:
    """Entry point ``degree`` of desim.recorders."""
    return DegreeRecorder()


def make_recorders(names: Any) -> list[Any]:
    """Registered recorders by name (desim.core.registry group desim.recorders), fresh instances."""
    from desim.core import registry

    return [registry.load("desim.recorders", n)() for n in names]
