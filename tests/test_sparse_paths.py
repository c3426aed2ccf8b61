"""The large-swarm paths (more devices than the channel's dense form takes) against the dense
forms they stand for: hop counts and link metrics over link lists, the in-place neighbour
arrays, the link statistics from a budget's pairs, the nodes' budget block, the pair sort and
merge, and the memory estimate's bound on the pairs in range."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from desim.core.compose import _GATHER_MARGIN, links_bound
from desim.net import kernels as net_kernels
from desim.record.linkstats import LinkStats
from desim.scenario.loading import parse_scenario
from desim.sensing.observation import Deferred, Sensing
from radio import Channel, Jammers, LogDistance, Shadowing, Walls
from radio.linkgraph import (
    PairBudget,
    find_sorted,
    link_graph,
    link_metrics,
    two_way_metrics,
    two_way_metrics_pairs,
)


def _random_links(rng: np.random.Generator, n: int, p: float) -> np.ndarray:
    """(n, n) bool directed links without self-links."""
    links = rng.random((n, n)) < p
    np.fill_diagonal(links, False)
    return links


def _bfs_hops(links: np.ndarray, A: int, N: int) -> np.ndarray:
    """Reference: for each node, plain breadth-first search back over the links, agents only."""
    n = links.shape[0]
    hops = np.full((n, N), np.inf)
    for c in range(N):
        hops[A + c, c] = 0
        level, h = [A + c], 0
        while level:
            h += 1
            nxt = [u for u in range(A) if hops[u, c] == np.inf and links[u, level].any()]
            for u in nxt:
                hops[u, c] = h
            level = nxt
    return hops


@pytest.mark.parametrize("seed", range(6))
def test_sparse_hop_counts_equal_breadth_first_search(seed: int) -> None:
    """Hops over senders' lists (each row shuffled, node senders included) equal a plain
    search's and the (n, n) form's, inf included: only agents relay, a node's own hop count to
    itself is 0."""
    rng = np.random.default_rng(seed)
    A, N = int(rng.integers(5, 60)), int(rng.integers(1, 4))
    n = A + N
    links = _random_links(rng, n, float(rng.uniform(0.01, 0.2)))
    dst, src = np.nonzero(links.T)                 # by receiver
    ptr = np.searchsorted(dst, np.arange(n + 1))
    for v in range(n):
        src[ptr[v]:ptr[v + 1]] = rng.permutation(src[ptr[v]:ptr[v + 1]])
    sparse = net_kernels.hop_counts_lists(ptr, src, A, N)
    expected = _bfs_hops(links, A, N)
    np.testing.assert_array_equal(sparse, expected)
    np.testing.assert_array_equal(net_kernels.hop_counts(links, A, N), expected)
    assert (expected[:A] >= 1).all() and np.isfinite(expected[:A]).any()


@pytest.mark.parametrize("seed", range(6))
def test_pair_metrics_equal_networkx(seed: int) -> None:
    """(hops, components, largest) from the usable pairs, and from the matrix, equal networkx's
    metrics of the two-way link graph."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 80))
    rx = rng.uniform(-90, -40, (n, n))
    rx[rng.random((n, n)) < 0.5] = -np.inf
    rx = np.minimum(rx, rx.T)                       # symmetric, as the mean budget is
    np.fill_diagonal(rx, -np.inf)
    i, j = np.nonzero(np.triu(rx >= -65, 1))
    a, b = int(rng.integers(n)), int(rng.integers(n))
    ref = link_metrics(link_graph(rx, -65.0), a, b)
    expected = (ref["hops"], ref["components"], ref["largest"])
    assert two_way_metrics_pairs(n, i, j, a, b) == expected
    assert two_way_metrics(rx, -65.0, a, b) == expected


def test_pairs_within_equal_the_kd_tree_pairs_in_key_order() -> None:
    """The channel's grid search gives cKDTree.query_pairs's pairs, sorted as np.argsort of the
    keys i·n + j: random swarms, lattices with pairs exactly at the range, points stacked on
    one spot, spreads far wider than the range (coarser cells), and fewer than two points."""
    from radio._kernels import pairs_within    # the channel's own helper

    rng = np.random.default_rng(3)
    cases = []
    for trial in range(120):
        n = int(rng.integers(0, 300))
        pts = rng.uniform(0, rng.uniform(1, 300), (n, 2))
        r = float(rng.uniform(0.5, 60))
        if trial % 4 == 0:                     # lattice: distances exactly r (3-4-5 and axes)
            pts, r = np.round(pts), float(rng.integers(1, 30))
        if trial % 7 == 0 and n:
            pts[: n // 2] = pts[0]
        cases.append((pts, r))
    cases.append((np.array([[0.0, 0.0], [1e6, 1e6], [1e6, 1e6 + 0.5]]), 1.0))  # cells capped
    cases.append((np.zeros((1, 2)), 5.0))
    found = 0
    for pts, r in cases:
        n = len(pts)
        pairs = cKDTree(pts).query_pairs(r, output_type="ndarray").reshape(-1, 2)
        order = np.argsort(pairs[:, 0] * n + pairs[:, 1])
        i, j = pairs_within(np.ascontiguousarray(pts, float), r)
        np.testing.assert_array_equal(i, pairs[order, 0])
        np.testing.assert_array_equal(j, pairs[order, 1])
        found += i.size
    assert found > 10_000


def test_find_sorted_equals_numpy() -> None:
    rng = np.random.default_rng(3)
    a = np.unique(rng.integers(0, 1000, 300))
    b = np.unique(rng.integers(0, 1000, 300))
    at = find_sorted(a, b)
    expected = np.array([np.flatnonzero(a == x)[0] if (a == x).any() else -1 for x in b])
    np.testing.assert_array_equal(at, expected)
    assert (at >= 0).any() and (at < 0).any()
    assert find_sorted(np.empty(0, np.int64), b).tolist() == [-1] * b.size


def test_neighbour_arrays_rewritten_in_place_equal_fresh_ones() -> None:
    """Over a sequence of link sets, the arrays kept and rewritten in place equal arrays built
    from scratch for each set: no entry of an earlier step survives, whether or not the
    deferred arrays were read in between."""
    rng = np.random.default_rng(8)
    A, N = 50, 2
    n = A + N
    sensing = Sensing(A, rng.uniform(0, 50, (N, 2)), [(0, 1)])
    kept = None
    for step in range(8):
        pos = rng.uniform(0, 50, (n, 2))
        links = _random_links(rng, n, 0.05 + 0.05 * (step % 3))
        dst, src = np.nonzero(links.T)              # by receiver, senders ascending
        rx = rng.uniform(-65, -30, src.size)
        d = pos[src] - pos[dst]
        ptr = np.searchsorted(dst, np.arange(n + 1))
        lists = (ptr, src, rx, np.hypot(d[:, 0], d[:, 1]))
        nbr, nbr_rx, nbr_dist = sensing.neighbours(pos, lists)
        if kept is not None:
            assert nbr is kept                      # the same array, rewritten
        kept = nbr
        # rx and distance are deferred: written from the lists on first read
        assert isinstance(nbr_rx, Deferred) and isinstance(nbr_dist, Deferred)
        if step % 3 == 2:
            continue                                # a step whose deferred arrays are never read
        nbr_rx, nbr_dist = nbr_rx.array(), nbr_dist.array()
        mine = dst < A
        ref = np.zeros((A, n), bool)
        ref[dst[mine], src[mine]] = True
        ref_rx = np.full((A, n), -np.inf)
        ref_rx[dst[mine], src[mine]] = rx[mine]
        ref_d = np.full((A, n), np.inf)
        d = pos[src[mine]] - pos[dst[mine]]
        ref_d[dst[mine], src[mine]] = np.hypot(d[:, 0], d[:, 1])
        np.testing.assert_array_equal(nbr, ref)
        np.testing.assert_array_equal(nbr_rx, ref_rx)
        np.testing.assert_array_equal(nbr_dist, ref_d)
        # The neighbour lists: each row's neighbours in ascending order, their distances.
        ptr, idx, dist, lrx = sensing._nbr_lists
        for r in range(A):
            row = idx[ptr[r]:ptr[r + 1]]
            np.testing.assert_array_equal(row, np.flatnonzero(ref[r]))
            np.testing.assert_array_equal(dist[ptr[r]:ptr[r + 1]], ref_d[r, row])
            np.testing.assert_array_equal(lrx[ptr[r]:ptr[r + 1]], ref_rx[r, row])


@pytest.mark.parametrize("walls", [False, True])
def test_beacon_lists_hold_the_beacon_links_by_receiver(walls: bool) -> None:
    """Channel.beacon_lists: the links of beacon_links, each receiver's senders ascending, with
    the pair's rx and the hypot distance, over moves that keep some pairs' values; and hop
    counts over the lists equal those over the (n, n) links."""
    rng = np.random.default_rng(5)
    n = 120
    w = Walls([[[30.0, 0.0], [30.0, 50.0]]], [12.0]) if walls else None
    ch = Channel(LogDistance(), w, Jammers([[20.0, 20.0]], [0.0], LogDistance()),
                 shadowing=Shadowing(0.0), dense_max_n=10)
    pos = rng.uniform(0, 60, (n, 2))
    for step in range(4):
        if step:
            pos = pos.copy()
            pos[rng.choice(n, 30, replace=False)] += rng.normal(0, 1.0, (30, 2))
        ch.update(pos)
        jam = [step % 2 == 1]
        src, dst, rx = ch.beacon_links(jam)
        ptr, idx, lrx, dist = ch.beacon_lists(jam)
        order = np.lexsort((src, dst))
        np.testing.assert_array_equal(np.searchsorted(dst[order], np.arange(n + 1)), ptr)
        np.testing.assert_array_equal(idx, src[order])
        np.testing.assert_array_equal(lrx, rx[order])
        d = pos[src[order]] - pos[dst[order]]
        np.testing.assert_array_equal(dist, np.hypot(d[:, 0], d[:, 1]))
        assert src.size > n
        A, N = n - 2, 2
        links = np.zeros((n, n), bool)
        links[src, dst] = True
        np.testing.assert_array_equal(net_kernels.hop_counts_lists(ptr, idx, A, N),
                                      net_kernels.hop_counts(links, A, N))


def test_link_statistics_from_pairs_equal_those_from_the_matrix() -> None:
    """A LinkStats fed a budget's pairs records the same rows and link changes as one fed the
    (n, n) matrix, over steps in which links are made, broken and kept."""
    rng = np.random.default_rng(21)
    n = 60
    dense, pairs = LinkStats(-65.0), LinkStats(-65.0)
    upper = np.triu(np.ones((n, n), bool), 1)
    rx = np.where(upper, rng.uniform(-80, -50, (n, n)), -np.inf)
    for step in range(12):
        flip = upper & (rng.random((n, n)) < 0.1)
        rx = np.where(flip, rng.uniform(-80, -50, (n, n)), rx)
        rx[upper & (rng.random((n, n)) < 0.05)] = -np.inf          # out of range
        m = np.maximum(rx, rx.T)                                    # symmetric, -inf diagonal
        i, j = np.nonzero(upper & np.isfinite(m))
        budget = PairBudget(n, i, j, m[i, j])
        dense.record(step, 0, m, (0, n - 1), step, 1, version=step)
        pairs.record(step, 0, lambda: budget, (0, n - 1), step, 1, version=step)
    assert dense.rows == pairs.rows
    e0, e1 = dense.edge_frame(), pairs.edge_frame()
    assert len(e0) > 100 and e0["added"].any() and (~e0["added"]).any()
    assert e0.equals(e1)


@pytest.mark.parametrize("dense_max_n", [1000, 0])
def test_node_budget_block_and_pairs_equal_the_mean_budget(dense_max_n: int) -> None:
    rng = np.random.default_rng(4)
    walls = Walls(rng.uniform(0, 80, (6, 2, 2)), rng.uniform(1, 20, 6))
    jam = Jammers([[40, 40]], [0.0], LogDistance(), walls)
    ch = Channel(LogDistance(), walls, jam, shadowing=Shadowing(0.0), dense_max_n=dense_max_n)
    pos = rng.uniform(0, 80, (70, 2))
    for step in range(3):
        pos[rng.random(70) < 0.3] += rng.normal(0, 3, (1, 2))
        ch.update(pos)
        m = ch.mean_rx_dbm
        np.testing.assert_array_equal(ch.node_rx_dbm(66), m[66:, 66:])
        budget = ch.mean_rx_budget()
        if dense_max_n:
            assert budget is m
        else:
            assert isinstance(budget, PairBudget) and budget.n == 70
            rebuilt = np.full((70, 70), -np.inf)
            rebuilt[budget.i, budget.j] = budget.rx
            rebuilt[budget.j, budget.i] = budget.rx
            np.testing.assert_array_equal(rebuilt, m)
            assert (budget.i < budget.j).all()
    assert np.isfinite(ch.node_rx_dbm(66)).any()


def _swarm(n: int, radius: float) -> dict:
    return {"name": "s", "steps": 10, "arena": {"width": 300, "height": 300},
            "nodes": [{"id": "source", "position": [20, 150]}, {"id": "sink", "position": [280, 150]}],
            "stages": [{"packets": 10, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}],
            "swarm": {"size": n, "start": {"center": [150, 150], "radius": radius}}}


def test_links_bound_covers_the_pairs_in_range_at_the_start() -> None:
    """Spread over a wide disc, the bound is the margin times a share that the pairs in range
    of a real placement do not exceed; a clump gets every pair."""
    import desim

    sc = parse_scenario(_swarm(2000, 140.0), "s.yaml")
    sim = desim.Simulation(sc, "mb1", 0)
    reach = sim.channel.link_range_m
    in_range = len(cKDTree(sim.positions).query_pairs(reach))
    n = sim.n
    bound = links_bound(sc)
    assert in_range <= bound / _GATHER_MARGIN
    assert bound < n * (n - 1) // 2 / 5         # far from every pair: the point of the bound
    assert links_bound(parse_scenario(_swarm(2000, 5.0), "s.yaml")) == n * (n - 1) // 2
