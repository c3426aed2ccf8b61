"""Per-step link-graph metrics of a run (source→sink connectivity, hops, components)."""

from __future__ import annotations

import numpy as np
import pandas as pd

import radio

__all__ = ["LinkStats"]


class LinkStats:
    """Records `radio.link_metrics` of the mean link graph every step.

    The graph is rebuilt with networkx only when the set of links changed since the previous step
    (agents move 2.2 cm per step, so most steps reuse the previous metrics exactly).
    """

    def __init__(self, sensitivity_dbm: float) -> None:
        self.sensitivity = sensitivity_dbm
        self._key: bytes | None = None
        self._pair: tuple[int, int] | None = None
        self._metrics: dict | None = None
        self.rows: list[tuple] = []

    def record(self, step: int, stage: int, rx_dbm: np.ndarray, pair: tuple[int, int],
               delivered: int, transmissions: int) -> None:
        adj = (rx_dbm >= self.sensitivity)
        key = np.packbits(adj).tobytes()
        if key != self._key or pair != self._pair:
            g = radio.link_graph(rx_dbm, self.sensitivity)
            self._metrics = radio.link_metrics(g, pair[0], pair[1])
            self._key, self._pair = key, pair
        m = self._metrics
        self.rows.append((step, stage, m["connected"], m["hops"], m["components"], m["largest"],
                          delivered, transmissions))

    def frame(self) -> pd.DataFrame:
        cols = ["step", "stage", "connected", "hops", "components", "largest", "delivered",
                "transmissions"]
        df = pd.DataFrame(self.rows, columns=cols)
        return df.astype({"step": "int32", "stage": "int8", "connected": "bool", "hops": "int16",
                          "components": "int16", "largest": "int16", "delivered": "int32",
                          "transmissions": "int16"})
