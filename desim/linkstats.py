"""Per-step link-graph metrics of a run (source→sink connectivity, hops, components)."""

from __future__ import annotations

import numpy as np
import pandas as pd

import radio

__all__ = ["LinkStats"]


class LinkStats:
    """Records `radio.link_metrics` of the mean link graph every step.

    The graph is rebuilt with networkx only when a device moved (``version`` changed) and the
    set of links then differs from the previous one; otherwise the previous metrics are exact.
    """

    def __init__(self, sensitivity_dbm: float) -> None:
        self.sensitivity = sensitivity_dbm
        self._key: bytes | None = None
        self._pair: tuple[int, int] | None = None
        self._metrics: dict | None = None
        self._version = -2
        self.rows: list[tuple] = []

    def record(self, step: int, stage: int, rx_dbm, pair: tuple[int, int],
               delivered: int, transmissions: int, version: int = -1) -> None:
        """``rx_dbm``: the (n, n) mean link budget, or a callable returning it (called only when
        ``version`` differs from the previous call's)."""
        if version != self._version or pair != self._pair or version < 0:
            self._version = version
            m = rx_dbm() if callable(rx_dbm) else rx_dbm
            self._check(m, pair)
        m = self._metrics
        self.rows.append((step, stage, m["connected"], m["hops"], m["components"], m["largest"],
                          delivered, transmissions))

    def _check(self, rx_dbm: np.ndarray, pair: tuple[int, int]) -> None:
        adj = (rx_dbm >= self.sensitivity)
        key = np.packbits(adj).tobytes()
        if key != self._key or pair != self._pair:
            g = radio.link_graph(rx_dbm, self.sensitivity)
            self._metrics = radio.link_metrics(g, pair[0], pair[1])
            self._key, self._pair = key, pair

    def frame(self) -> pd.DataFrame:
        cols = ["step", "stage", "connected", "hops", "components", "largest", "delivered",
                "transmissions"]
        df = pd.DataFrame(self.rows, columns=cols)
        return df.astype({"step": "int32", "stage": "int8", "connected": "bool", "hops": "int16",
                          "components": "int16", "largest": "int16", "delivered": "int32",
                          "transmissions": "int16"})
