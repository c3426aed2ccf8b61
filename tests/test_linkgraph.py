"""Tests for radio.linkgraph: the two-way link graph and its per-step metrics."""

import numpy as np
import pytest

from radio import link_graph, link_metrics

NO = -np.inf


def _chain():
    """0–1–2 linked both ways, 3–4 only one way (3 hears 4 but not back), 5 alone."""
    rx = np.full((6, 6), NO)
    rx[0, 1], rx[1, 0] = -60.0, -62.0
    rx[1, 2], rx[2, 1] = -64.0, -65.0
    rx[3, 4], rx[4, 3] = -50.0, -70.0
    rx[0, 2] = rx[2, 0] = -66.0  # below sensitivity both ways: no shortcut
    return rx


def test_edges_need_both_directions_at_or_above_sensitivity():
    """Only pairs with rx >= sensitivity both ways are edges; each carries the weaker rx."""
    g = link_graph(_chain(), -65.0)
    assert sorted(g.nodes) == list(range(6))
    assert sorted(map(sorted, g.edges)) == [[0, 1], [1, 2]]
    assert g.edges[0, 1]["rx_dbm"] == -62.0
    assert g.edges[1, 2]["rx_dbm"] == -65.0  # exactly at sensitivity counts


def test_metrics_on_hand_built_matrix():
    """Connectivity, hop count, components and largest component of the chain graph."""
    g = link_graph(_chain(), -65.0)
    assert link_metrics(g, 0, 2) == {"connected": True, "hops": 2, "components": 4, "largest": 3}
    m = link_metrics(g, 0, 3)
    assert m["connected"] is False and m["hops"] == -1
    assert link_metrics(g, 4, 4)["hops"] == 0


def test_lower_sensitivity_adds_shortcut():
    """At −66 dBm sensitivity the 0–2 link appears and the hop count drops to 1."""
    g = link_graph(_chain(), -66.0)
    assert link_metrics(g, 0, 2)["hops"] == 1


def test_bad_arguments():
    """A non-square matrix and an unknown node are ValueErrors naming the value."""
    with pytest.raises(ValueError, match="square"):
        link_graph(np.zeros((2, 3)), -65.0)
    with pytest.raises(ValueError, match="b: 9 must be a node"):
        link_metrics(link_graph(_chain(), -65.0), 0, 9)


@pytest.mark.parametrize("seed", range(5))
def test_compiled_metrics_equal_the_networkx_graph(seed):
    """radio._kernels.two_way_metrics (the per-step link statistics) gives link_metrics of
    link_graph on random budgets: one-way links, isolated devices, several components, a == b."""
    from radio._kernels import two_way_metrics

    rng = np.random.default_rng(seed)
    for _ in range(40):
        n = int(rng.integers(1, 12))
        rx = rng.uniform(-80.0, -50.0, (n, n))
        rx[rng.random((n, n)) < 0.3] = NO
        if rng.random() < 0.5:
            rx = np.minimum(rx, rx.T)          # symmetric, as the mean budget of equal powers
        a, b = (int(x) for x in rng.integers(0, n, 2))
        hops, components, largest = two_way_metrics(rx, -65.0, a, b)
        assert link_metrics(link_graph(rx, -65.0), a, b) == {
            "connected": hops >= 0, "hops": hops, "components": components, "largest": largest}
