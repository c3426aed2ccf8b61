"""Per-step link-graph metrics of a run (source→sink connectivity, hops, components)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from radio.linkgraph import (
    PairBudget,
    find_sorted,
    link_changes,
    two_way_metrics,
    two_way_metrics_pairs,
)

__all__ = ["LinkStats"]

#: edges.parquet's columns and dtypes.
_EDGE_DTYPES = {"step": np.int32, "i": np.int16, "j": np.int16, "added": np.bool_,
                "rx_dbm": np.float32}


def _scratch(size: int) -> list[np.ndarray]:
    """Arrays for `link_changes`' output: made (i, j, rx) and broken (i, j), ``size`` each."""
    return [np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size),
            np.empty(size, np.int64), np.empty(size, np.int64)]


def _sorted_in(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) bool: a[k] is in b; both sorted, distinct (np.isin without its sort; one
    compiled merge, `radio.linkgraph.find_sorted`)."""
    return find_sorted(b, a) >= 0


#: The per-step rows as recorded; the frame narrows them to steps.parquet's dtypes.
_ROW = np.dtype([("step", np.int32), ("stage", np.int32), ("connected", np.bool_),
                 ("hops", np.int32), ("components", np.int32), ("largest", np.int32),
                 ("delivered", np.int32), ("transmissions", np.int32)])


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
        self._metrics_pair: tuple[int, int] | None = None         # the pair they are of
        self._version = -2
        # One row a step (_ROW: step, stage, connected, hops, components, largest, delivered,
        # transmissions) in a structured array grown by doubling: 29 bytes a step, where a list
        # of tuples held ~140 (7 MB over 50,000 steps: docs/performance.md).
        self._rows = np.empty(1024, _ROW)
        self._n_rows = 0
        # The usable links' changes (edges.parquet): (step, i, j, added, rx_dbm at the change).
        self._adj: np.ndarray | None = None   # upper triangle of the links last recorded
        self._keys: np.ndarray | None = None  # or their sorted keys i·n + j (a PairBudget's)
        self._keys_n = -1
        # Scratch for one step's changes (made i, j, rx; broken i, j), kept between steps: sized
        # to twice the largest recent step, grown when a step outgrows it, shrunk after a burst.
        self._scratch = _scratch(1024)
        # The changes as (step, i, j, added, rx_dbm) columns in the frame's dtypes, grown by
        # doubling: 13 bytes a change (a Python tuple takes ~170, and a block of five one-element
        # arrays per step ~570, which a link flickering every step at a jammer's edge makes
        # 27 MB over 50,000 steps). A clumped swarm of 2,000 starts with some 2,000,000 links.
        self._edges = [np.empty(0, dt) for dt in _EDGE_DTYPES.values()]
        self._n_edges = 0

    def record(self, step: int, stage: int, rx_dbm, pair: tuple[int, int],
               delivered: int, transmissions: int, version: int = -1) -> None:
        """``rx_dbm``: the (n, n) mean link budget or its pairs (`radio.linkgraph.PairBudget`,
        `radio.Channel.mean_rx_budget`), or a callable returning either (called only when
        ``version`` differs from the previous call's)."""
        if version != self._version or pair != self._pair or version < 0:
            self._version = version
            self._pair = pair
            m = rx_dbm() if callable(rx_dbm) else rx_dbm
            if isinstance(m, PairBudget):
                self._pair_changes(step, m, pair)
            else:
                m = np.ascontiguousarray(m, float)
                # The metrics are those of the usable links and the pair: recomputed only when
                # a link was made or broken (or the pair changed), not whenever a device moved.
                if self._edge_changes(step, m) or pair != self._metrics_pair:
                    hops, components, largest = two_way_metrics(
                        m, float(self.sensitivity), pair[0], pair[1])
                    self._metrics = (hops >= 0, hops, components, largest)
                    self._metrics_pair = pair
        i = self._n_rows
        if i == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[i] = (step, stage, *self._metrics, delivered, transmissions)
        self._n_rows = i + 1

    @property
    def rows(self) -> list[tuple]:
        """The recorded rows as tuples (step, stage, connected, hops, components, largest,
        delivered, transmissions) of Python ints and bools."""
        return self._rows[: self._n_rows].tolist()

    def _pair_changes(self, step: int, m: PairBudget, pair: tuple[int, int]) -> None:
        """Metrics and link changes from a budget's pairs: the same figures and rows as the
        (n, n) form (a pair's budget is the same both ways, so it is usable iff rx ≥
        sensitivity), from the usable pairs' sorted keys i·n + j compared with the last ones,
        in O(pairs) time and memory."""
        n = int(m.n)
        usable = np.flatnonzero(np.asarray(m.rx) >= self.sensitivity)
        i = np.asarray(m.i, np.int64)[usable]
        j = np.asarray(m.j, np.int64)[usable]
        hops, components, largest = two_way_metrics_pairs(n, i, j, pair[0], pair[1])
        self._metrics = (hops >= 0, hops, components, largest)
        self._metrics_pair = None            # the (n, n) form's shortcut does not apply
        keys = i * n + j                                   # sorted: the pairs are
        old = self._keys if self._keys is not None and self._keys_n == n else np.empty(0, np.int64)
        made = ~_sorted_in(keys, old)
        broken = ~_sorted_in(old, keys)
        if made.any() or broken.any():
            self._edge_block(step, i[made], j[made], True, np.asarray(m.rx)[usable][made])
            cut = old[broken]
            self._edge_block(step, cut // n, cut % n, False, np.full(cut.size, np.nan))
        self._keys, self._keys_n = keys, n

    def _edge_changes(self, step: int, m: np.ndarray) -> bool:
        """Record the links (usable both ways, `radio.link_graph`'s rule) made and broken since
        the last recomputation; True if there were any (the first call: True). The upper
        triangle compared with the previous one, compiled
        (`radio.linkgraph.link_changes`: one pass in cache-sized tiles, no (n, n) temporaries;
        again only if the changes outgrew its scratch arrays), each block in row-major (i, j) order,
        and O(changes) memory (no per-step set of every link)."""
        m = np.ascontiguousarray(m, float)
        n = m.shape[0]
        fresh = self._adj is None or self._adj.shape != m.shape
        if fresh:
            self._adj = np.zeros((n, n), bool)
        sens = float(self.sensitivity)
        while True:
            add_i, add_j, add_rx, cut_i, cut_j = self._scratch
            made, broken = link_changes(m, sens, self._adj, add_i, add_j, add_rx, cut_i, cut_j)
            most, room = max(made, broken), len(add_i)
            if most > room or (room > 1024 and 4 * most < room):
                self._scratch = _scratch(max(1024, 2 * most))
            if most <= room:
                break
        if made or broken:
            order = np.argsort(add_i[:made] * n + add_j[:made], kind="stable")  # row-major
            add_i, add_j, add_rx = add_i[order], add_j[order], add_rx[order]
            order = np.argsort(cut_i[:broken] * n + cut_j[:broken], kind="stable")
            cut_i, cut_j = cut_i[order], cut_j[order]
            self._adj[add_i, add_j] = True
            self._adj[cut_i, cut_j] = False
            self._edge_block(step, add_i, add_j, True, add_rx)
            self._edge_block(step, cut_i, cut_j, False, np.full(broken, np.nan))
        return bool(fresh or made or broken)

    def _edge_block(self, step: int, i: np.ndarray, j: np.ndarray, added: bool, rx: np.ndarray) -> None:
        k = i.size
        if not k:
            return
        start, end = self._n_edges, self._n_edges + k
        if end > len(self._edges[0]):
            cap = max(end, 2 * len(self._edges[0]), 1024)
            grown = [np.empty(cap, a.dtype) for a in self._edges]
            for old, new in zip(self._edges, grown):
                new[:start] = old[:start]
            self._edges = grown
        for column, values in zip(self._edges, (step, i, j, added, rx)):
            column[start:end] = values            # cast as astype() to the frame's dtypes
        self._n_edges = end

    def edge_frame(self) -> pd.DataFrame:
        """edges.parquet: one row per link made (``added``, with its ``rx_dbm`` then, the weaker
        direction) or broken, at the step of the change; the graph at step t is the replay of
        the rows with step <= t."""
        n = self._n_edges
        return pd.DataFrame({name: column[:n].copy()
                             for name, column in zip(_EDGE_DTYPES, self._edges)})

    def frame(self) -> pd.DataFrame:
        cols = ["step", "stage", "connected", "hops", "components", "largest", "delivered",
                "transmissions"]
        rows = self._rows[: self._n_rows]
        df = pd.DataFrame({name: rows[name].copy() for name in cols})
        return df.astype({"step": "int32", "stage": "int8", "connected": "bool", "hops": "int16",
                          "components": "int16", "largest": "int16", "delivered": "int32",
                          "transmissions": "int16"})
