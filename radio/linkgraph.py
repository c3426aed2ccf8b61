"""Link graph: the devices' usable links as a networkx graph, and per-step connectivity metrics."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from radio._kernels import (
    find_sorted,
    link_changes,
    two_way_metrics,
    two_way_metrics_pairs,
)
from radio.propagation import Dbm

if TYPE_CHECKING:
    import networkx as nx

#: compiled per-step metrics of a link matrix and the links made and broken since the last one,
#: and the merge of two sorted key lists (re-exported: desim records them every step)
__all__ = ["PairBudget", "find_sorted", "link_changes", "link_graph", "link_metrics", "two_way_metrics",
           "two_way_metrics_pairs"]


class PairBudget(NamedTuple):
    """A symmetric mean link budget as its pairs within link range (`radio.Channel` beyond its
    dense form): ``rx[e]`` dBm both ways between devices ``i[e] < j[e]``, sorted by (i, j);
    every other pair of the n devices is out of range (-inf). The (n, n) matrix it stands for
    is `Channel.mean_rx_dbm`."""

    n: int
    i: np.ndarray
    j: np.ndarray
    rx: np.ndarray


def link_graph(rx_dbm, sensitivity_dbm: Dbm) -> nx.Graph:
    """Undirected graph of the links usable both ways: edge {i, j} iff rx[i, j] and rx[j, i] are
    both >= `sensitivity_dbm`.

    Both directions are required because a relayed packet needs the link-layer acknowledgement
    to come back; with equal transmit powers the mean matrix is symmetric and the rule changes
    nothing. rx_dbm: (n, n) received power in dBm without interference (e.g.
    ``Channel.mean_rx_dbm``; -inf where no link); the diagonal is ignored. Nodes are 0..n−1, and
    every edge carries ``rx_dbm`` = the weaker direction. O(n²) numpy plus O(edges) networkx.
    """
    import networkx as nx  # imported here: `import radio` (the kernel's path) does not need it

    rx = np.asarray(rx_dbm, dtype=float)
    if rx.ndim != 2 or rx.shape[0] != rx.shape[1]:
        raise ValueError(f"rx_dbm: shape {rx.shape} must be square (n, n)")
    s = float(sensitivity_dbm)
    if not np.isfinite(s):
        raise ValueError(f"sensitivity_dbm: {sensitivity_dbm} must be a finite dBm value")
    n = rx.shape[0]
    weaker = np.minimum(rx, rx.T)
    i, j = np.nonzero(np.triu(weaker >= s, 1))
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(i.tolist(), j.tolist(), ({"rx_dbm": v} for v in weaker[i, j].tolist())))
    return g


def link_metrics(graph: nx.Graph, a, b) -> dict:
    """Connectivity metrics of one step's link graph, for a study's per-step trace.

    Returns ``connected`` (a path joins a and b), ``hops`` (shortest path length in links, 0 when
    a == b, -1 when not connected), ``components`` (number of connected components) and
    ``largest`` (node count of the largest component, 0 for an empty graph). O(n + edges).
    """
    import networkx as nx

    for name, v in (("a", a), ("b", b)):
        if v not in graph:
            raise ValueError(f"{name}: {v!r} must be a node of the graph "
                             f"({graph.number_of_nodes()} nodes)")
    try:
        hops = nx.shortest_path_length(graph, a, b)
    except nx.NetworkXNoPath:
        hops = -1
    sizes = [len(c) for c in nx.connected_components(graph)]
    return {"connected": hops >= 0, "hops": int(hops), "components": len(sizes),
            "largest": max(sizes, default=0)}
