"""Per-step link-graph metrics of a run (source→sink connectivity, hops, components)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from radio._kernels import link_changes
from radio.linkgraph import two_way_metrics

__all__ = ["LinkStats"]


class LinkStats:
    """Records the `radio.link_metrics` of the mean link graph every step.

    The metrics are recomputed (compiled, `radio.linkgraph.two_way_metrics`, no graph built)
    only when a device moved (``version`` changed) or the pair changed; otherwise the previous
    ones are exact.
    """

    def __init__(self, sensitivity_dbm: float) -> None:
        self.sensitivity = sensitivity_dbm
        self._pair: tuple[int, int] | None = None
        self._metrics: tuple[bool, int, int, int] | None = None   # connected, hops, comps, largest
        self._version = -2
        self.rows: list[tuple] = []
        # The usable links' changes (edges.parquet): (step, i, j, added, rx_dbm at the change).
        self._adj: np.ndarray | None = None   # upper triangle of the links last recorded
        self._cap = 1024                       # room for one step's changes (grows as needed)
        # One (step, i, j, added, rx_dbm) block of arrays per batch of changes, in the frame's
        # dtypes: 13 bytes a change instead of a Python tuple's ~170 (a clumped swarm of 2,000
        # starts with some 2,000,000 links).
        self._edge_blocks: list[tuple[np.ndarray, ...]] = []

    def record(self, step: int, stage: int, rx_dbm, pair: tuple[int, int],
               delivered: int, transmissions: int, version: int = -1) -> None:
        """``rx_dbm``: the (n, n) mean link budget, or a callable returning it (called only when
        ``version`` differs from the previous call's)."""
        if version != self._version or pair != self._pair or version < 0:
            self._version = version
            self._pair = pair
            m = rx_dbm() if callable(rx_dbm) else rx_dbm
            hops, components, largest = two_way_metrics(
                np.ascontiguousarray(m, float), float(self.sensitivity), pair[0], pair[1])
            self._metrics = (hops >= 0, hops, components, largest)
            self._edge_changes(step, np.asarray(m, float))
        self.rows.append((step, stage, *self._metrics, delivered, transmissions))

    def _edge_changes(self, step: int, m: np.ndarray) -> None:
        """Record the links (usable both ways, `radio.link_graph`'s rule) made and broken since
        the last recomputation: the upper triangle compared with the previous one, compiled
        (`radio._kernels.link_changes`: one pass in cache-sized tiles, no (n, n) temporaries;
        again only if the changes outgrew the arrays), each block in row-major (i, j) order,
        and O(changes) memory (no per-step set of every link)."""
        m = np.ascontiguousarray(m, float)
        n = m.shape[0]
        if self._adj is None or self._adj.shape != m.shape:
            self._adj = np.zeros((n, n), bool)
        sens = float(self.sensitivity)
        cap = self._cap
        while True:
            add_i, add_j, add_rx = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap)
            cut_i, cut_j = np.empty(cap, np.int64), np.empty(cap, np.int64)
            made, broken = link_changes(m, sens, self._adj, add_i, add_j, add_rx, cut_i, cut_j)
            if made <= cap and broken <= cap:
                break
            cap = max(made, broken)
        self._cap = max(1024, 2 * max(made, broken))
        if made or broken:
            order = np.argsort(add_i[:made] * n + add_j[:made], kind="stable")  # row-major
            add_i, add_j, add_rx = add_i[order], add_j[order], add_rx[order]
            order = np.argsort(cut_i[:broken] * n + cut_j[:broken], kind="stable")
            cut_i, cut_j = cut_i[order], cut_j[order]
            self._adj[add_i, add_j] = True
            self._adj[cut_i, cut_j] = False
            self._edge_block(step, add_i, add_j, True, add_rx)
            self._edge_block(step, cut_i, cut_j, False, np.full(broken, np.nan))

    def _edge_block(self, step: int, i: np.ndarray, j: np.ndarray, added: bool, rx: np.ndarray) -> None:
        if i.size:
            self._edge_blocks.append((np.full(i.size, step, np.int32), i.astype(np.int16),
                                      j.astype(np.int16), np.full(i.size, added),
                                      rx.astype(np.float32)))

    def edge_frame(self) -> pd.DataFrame:
        """edges.parquet: one row per link made (``added``, with its ``rx_dbm`` then, the weaker
        direction) or broken, at the step of the change; the graph at step t is the replay of
        the rows with step <= t."""
        columns = {"step": np.int32, "i": np.int16, "j": np.int16, "added": np.bool_, "rx_dbm": np.float32}
        blocks = self._edge_blocks
        return pd.DataFrame({name: np.concatenate([b[k] for b in blocks]) if blocks else np.empty(0, dtype)
                             for k, (name, dtype) in enumerate(columns.items())})

    def frame(self) -> pd.DataFrame:
        cols = ["step", "stage", "connected", "hops", "components", "largest", "delivered",
                "transmissions"]
        df = pd.DataFrame(self.rows, columns=cols)
        return df.astype({"step": "int32", "stage": "int8", "connected": "bool", "hops": "int16",
                          "components": "int16", "largest": "int16", "delivered": "int32",
                          "transmissions": "int16"})
