"""Per-agent traces of a run: behaviour, prediction, selections and positions per step."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

__all__ = ["Trace"]


class Trace:
    """Preallocated (rows, A) arrays, one row per recorded step.

    A step is recorded when ``step % every == 0`` and also whenever an agent (re)selects its
    behaviour, so behaviour maps are complete whatever the sampling. Memory ≈ 14 bytes per
    agent per recorded step.
    """

    def __init__(self, steps: int, n_agents: int, every: int = 1) -> None:
        self.every = max(1, int(every))
        cap = steps // self.every + 2
        self.n_agents = n_agents
        self.rows = 0
        self.step = np.zeros(cap, np.int32)
        self.stage = np.zeros(cap, np.int8)
        self.behaviour = np.zeros((cap, n_agents), np.int8)
        self.prediction = np.zeros((cap, n_agents), np.int16)
        self.selected = np.zeros((cap, n_agents), bool)
        self.xy = np.zeros((cap, n_agents, 2), np.float32)

    def _grow(self) -> None:
        for name in ("step", "stage", "behaviour", "prediction", "selected", "xy"):
            arr = getattr(self, name)
            setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))

    def record(self, step: int, stage: int, controller: Any, positions: np.ndarray) -> None:
        sel = controller.selected
        if step % self.every and not sel.any():
            return
        if self.rows == len(self.step):
            self._grow()
        i = self.rows
        self.step[i] = step
        self.stage[i] = stage
        self.behaviour[i] = controller.active
        self.prediction[i] = controller.prediction()
        self.selected[i] = sel
        self.xy[i] = positions
        self.rows += 1

    def frame(self, labels: list[str]) -> pd.DataFrame:
        """Long table: one row per agent per recorded step (docs/results.md, agents.parquet)."""
        r, A = self.rows, self.n_agents
        pred = self.prediction[:r].ravel()
        cats = pd.Categorical.from_codes(
            np.where(pred >= 0, pred, -1), categories=list(labels) if labels else []
        ) if labels else pd.Categorical([None] * (r * A), categories=[])
        return pd.DataFrame({
            "step": np.repeat(self.step[:r], A),
            "agent": np.tile(np.arange(A, dtype=np.int16), r),
            "stage": np.repeat(self.stage[:r], A),
            "behaviour": self.behaviour[:r].ravel(),
            "prediction": cats,
            "selected": self.selected[:r].ravel(),
            "x": self.xy[:r, :, 0].ravel(),
            "y": self.xy[:r, :, 1].ravel(),
        }, copy=False)   # the columns above are already this frame's own arrays or views
