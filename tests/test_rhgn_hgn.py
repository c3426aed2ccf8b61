"""Tests for rhgn/hgn.py: HGN store, exact and nearest recall, structure and memory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhgn import HGN, quantise


def _patterns(min_size: int = 1, max_size: int = 8, max_value: int = 3):
    """Lists of equal-length patterns of small integer values (many repeats and overlaps)."""
    return st.integers(min_size, max_size).flatmap(
        lambda s: st.lists(st.lists(st.integers(0, max_value), min_size=s, max_size=s),
                           min_size=1, max_size=30))


def test_quantise_rounds_to_the_tenth_grid():
    """Values on the 0.1 grid become exact integer codes round(v * 10)."""
    assert quantise([0.3, 0.1 + 0.2, -1.0, 12.34, 4294967295.0]).tolist() == [
        3, 3, -10, 123, 42949672950]


def test_quantise_refuses_non_finite_values():
    """NaN and infinity cannot be coded."""
    with pytest.raises(ValueError, match="finite"):
        quantise([1.0, float("nan")])
    with pytest.raises(ValueError, match="finite"):
        quantise([float("inf")])


@given(_patterns())
@settings(max_examples=60, deadline=None)
def test_one_shot_every_stored_pattern_recalls_its_own_id(patterns):
    """After one store each, every pattern recalls its id; distinct patterns get distinct ids."""
    h = HGN(len(patterns[0]))
    ids = [h.store(p) for p in patterns]
    assert [h.recall(p) for p in patterns] == ids
    distinct = {tuple(p) for p in patterns}
    assert len(set(ids)) == len(distinct) == len(h)
    for p, i in zip(patterns, ids):  # the same pattern, the same id; another pattern, another id
        assert all((tuple(p) == tuple(q)) == (i == j) for q, j in zip(patterns, ids))


@given(_patterns())
@settings(max_examples=60, deadline=None)
def test_store_many_equals_storing_one_after_another(patterns):
    """A batch store gives the ids, recalls and structure of storing the rows in turn."""
    one, batch = HGN(len(patterns[0])), HGN(len(patterns[0]))
    ids = [one.store(p) for p in patterns]
    assert batch.store_many(np.array(patterns, dtype=float)).tolist() == ids
    a, b = one.stats(), batch.stats()
    assert (a.values, a.gns, a.entries, a.patterns) == (b.values, b.gns, b.entries, b.patterns)
    assert batch.recall_many(np.array(patterns, dtype=float)).tolist() == ids


@given(_patterns(), _patterns())
@settings(max_examples=60, deadline=None)
def test_recall_never_changes_memory(stored, queries):
    """Exact and nearest recall, hits or misses, leave stats() and all ids unchanged."""
    size = len(stored[0])
    queries = [(q * size)[:size] for q in queries]
    h = HGN(size)
    ids = h.store_many(np.array(stored, dtype=float))
    before = h.stats()
    for q in queries:
        h.recall(q)
        h.recall_nearest(q)
    h.recall_many(np.array(queries, dtype=float))
    assert h.stats() == before
    assert h.recall_many(np.array(stored, dtype=float)).tolist() == ids.tolist()


def test_storing_a_pattern_again_changes_nothing():
    """A repeated store returns the first id and adds no GN or entry."""
    h = HGN(5)
    first = h.store([1, 2, 3, 4, 5])
    before = h.stats()
    assert h.store([1, 2, 3, 4, 5]) == first
    assert h.stats() == before


def test_no_crosstalk_on_the_papers_example():
    """After u v w x z and z v w x y, exact recall of u v w x y fails although every one of its
    base-layer entries (pairs of neighbours) was stored."""
    u, v, w, x, y, z = 1.0, 2.0, 3.0, 4.0, 5.0, 6.0
    h = HGN(5)
    h.store([u, v, w, x, z])
    h.store([z, v, w, x, y])
    assert h.recall([u, v, w, x, y]) is None
    # A single-layer graph neuron would accept it: each GN's neighbour pair was seen.
    assert h.recall([u, v, w, x, z]) == 0 and h.recall([z, v, w, x, y]) == 1


def test_edge_components_count_and_sides_do_not_mix():
    """Patterns that differ only at an edge are different; a mirrored pattern is not recalled."""
    h = HGN(5)
    ids = [h.store(p) for p in ([1, 2, 3, 4, 5], [9, 2, 3, 4, 5], [1, 2, 3, 4, 9])]
    assert len(set(ids)) == 3
    assert h.recall([5, 4, 3, 2, 1]) is None
    assert h.recall([9, 2, 3, 4, 9]) is None  # both edges seen, never together


def test_edge_entries_hold_one_neighbour():
    """A base-layer edge GN's entry is its one neighbour: here the left edge GN of value 1 holds
    (2) once for two patterns, so layer 0 has 1 + 2 + 2 = 5 entries and layer 1 has 2."""
    h = HGN(3)
    h.store([1, 2, 3])
    h.store([1, 2, 4])
    st_ = h.stats()
    # layer 0: c0 GN 1: (2); c1 GN 2: (1, 3), (1, 4); c2 GN 3: (2) and GN 4: (2).
    # layer 1 (the top): GN 2 holds one entry per distinct centre index: 2.
    assert st_.entries == (5, 2)
    assert st_.gns == (1 + 1 + 2, 1)


def test_even_patterns_are_padded_with_one_dummy_component():
    """S = 4 and S = 2 work as S + 1 with a constant last component: width, layers, GNs."""
    h = HGN(4)
    ids = [h.store(p) for p in ([1, 2, 3, 4], [1, 2, 3, 0], [0, 2, 3, 4])]
    assert len(set(ids)) == 3 and [h.recall(p) for p in ([1, 2, 3, 4], [1, 2, 3, 0])] == ids[:2]
    assert h.recall([1, 2, 3, 5]) is None
    st_ = h.stats()
    assert (st_.size, st_.width, st_.layers) == (4, 5, 3)
    assert st_.values == (2, 1, 1, 2, 1)  # the dummy column holds one value
    two = HGN(2)
    ids = [two.store(p) for p in ([0, 0], [0, 1], [1, 0])]
    assert ids == [0, 1, 2] and two.recall([1, 1]) is None
    assert two.stats().gns == (2 + 2 + 1, 2)


def test_single_component_patterns():
    """S = 1: one layer, one GN per value; the id follows the value."""
    h = HGN(1)
    assert [h.store([1.0]), h.store([2.0]), h.store([1.0])] == [0, 1, 0]
    assert h.recall([2.0]) == 1 and h.recall([3.0]) is None
    assert h.stats().gns == (2,) and h.stats().layers == 1


def test_three_component_patterns():
    """S = 3: two layers; the top entry is the centre's base index."""
    h = HGN(3)
    ids = [h.store(p) for p in ([1, 2, 3], [3, 2, 1], [1, 2, 1])]
    assert ids == [0, 1, 2]
    assert [h.recall(p) for p in ([1, 2, 3], [3, 2, 1], [1, 2, 1])] == ids
    assert h.recall([3, 2, 3]) is None
    assert h.stats().layers == 2


def test_values_on_the_tenth_grid_compare_exactly():
    """0.1 + 0.2 recalls the pattern stored as 0.3; 0.35 is a different value."""
    h = HGN(3)
    i = h.store([0.3, 12.1, -1.0])
    assert h.recall([0.1 + 0.2, 12.1, -1.0]) == i
    assert h.recall([0.4, 12.1, -1.0]) is None


def test_memory_grows_with_values_seen_not_their_range():
    """Three values of a component spread over [0, 2**32) make three GNs per layer position."""
    h = HGN(5)
    for v in (0.0, 2.0**31 + 7, 2.0**32 - 1):
        h.store([1.0, 1.0, v, 1.0, 1.0])
    st_ = h.stats()
    assert st_.values == (1, 1, 3, 1, 1)
    # column 2 is in every layer: 3 GNs at each of its positions, 1 at every other position
    assert st_.gns == (1 + 1 + 3 + 1 + 1, 1 + 3 + 1, 3)


def test_exact_recall_fails_on_an_unseen_value():
    """One value never seen at its component makes exact recall fail."""
    h = HGN(5)
    h.store([1, 2, 3, 4, 5])
    assert h.recall([1, 2, 3, 4, 5.1]) is None
    assert h.recall([1, 2, 3.1, 4, 5]) is None


def test_nearest_maps_an_unseen_value_to_the_nearest_seen_one():
    """5.3 at the last component is read as 5 (seen values 1 and 5): pattern A, 4 of 5 agree."""
    h = HGN(5)
    a = h.store([1, 2, 3, 4, 5])
    h.store([5, 4, 3, 2, 1])
    assert h.recall([1, 2, 3, 4, 5.3]) is None
    assert h.recall_nearest([1, 2, 3, 4, 5.3]) == (a, 4 / 5)


def test_nearest_value_tie_goes_to_the_smaller_value():
    """With values 1 and 5 seen, 3 is read as 1 and 4 as 5 (S = 1); neither equals the query."""
    h = HGN(1)
    one, five = h.store([1.0]), h.store([5.0])
    assert h.recall_nearest([3.0]) == (one, 0.0)
    assert h.recall_nearest([4.0]) == (five, 0.0)


def test_nearest_resolves_unknown_base_entries_by_agreement():
    """Stored A = 1 2 3, B = 4 2 5, C = 0 8 9; query 4 2 9. Column 1 (GN 2) holds (1, 3) from A
    and (4, 5) from B, not (4, 9): A's sub-pattern 1 2 3 agrees with 4 2 9 on 1 component, B's
    4 2 5 on 2, so B's entry is taken and the top reaches B. Score: 4 2 9 vs 4 2 5 = 2/3."""
    h = HGN(3)
    a, b, _ = h.store([1, 2, 3]), h.store([4, 2, 5]), h.store([0, 8, 9])
    assert h.recall([4, 2, 9]) is None
    assert h.recall_nearest([4, 2, 9]) == (b, 2 / 3)
    # 1 2 5: A's and B's entries at column 1 agree on 2 components each; the first stored wins.
    assert h.recall_nearest([1, 2, 5]) == (a, 2 / 3)


def test_nearest_resolves_unknown_upper_entries_by_agreement():
    """Stored A = 1 2 3 4 5, B = 6 2 3 4 7; query 1.4 2 3 4 7. 1.4 is read as 1, and layer 1,
    column 2 meets (A's, shared, B's) indices, which it does not hold. Both its entries have the
    shared centre; over components 0..4, A agrees with the query on 3 (2 3 4) and B on 4
    (2 3 4 7), so B is recalled with score 4/5. For 1 2 3 4 7 both agree on 4: A, stored first."""
    h = HGN(5)
    a, b = h.store([1, 2, 3, 4, 5]), h.store([6, 2, 3, 4, 7])
    assert h.recall([1.4, 2, 3, 4, 7]) is None and h.recall([1, 2, 3, 4, 7]) is None
    assert h.recall_nearest([1.4, 2, 3, 4, 7]) == (b, 4 / 5)
    assert h.recall_nearest([1, 2, 3, 4, 7]) == (a, 4 / 5)


@given(_patterns(max_size=7))
@settings(max_examples=60, deadline=None)
def test_nearest_recall_of_a_stored_pattern_is_itself_with_score_one(patterns):
    """Nearest recall agrees with exact recall on every stored pattern, with score 1."""
    h = HGN(len(patterns[0]))
    ids = h.store_many(np.array(patterns, dtype=float))
    got, scores = h.recall_nearest_many(np.array(patterns, dtype=float))
    assert got.tolist() == ids.tolist() and (scores == 1.0).all()


@given(_patterns(max_size=7), st.lists(st.integers(-2, 6), min_size=7, max_size=7))
@settings(max_examples=80, deadline=None)
def test_nearest_always_answers_with_a_consistent_score(patterns, query):
    """Nearest recall returns a stored id and the share of components equal to that pattern."""
    size = len(patterns[0])
    query = query[:size]
    h = HGN(size)
    h.store_many(np.array(patterns, dtype=float))
    pid, score = h.recall_nearest(query)
    assert 0 <= pid < len(h)
    assert score == np.mean(h.pattern(pid) == np.array(query, dtype=float))
    assert (score == 1.0) == (h.recall(query) is not None)


def test_nearest_recall_needs_a_stored_pattern():
    """An empty HGN has nothing to be near."""
    with pytest.raises(ValueError, match="at least one stored pattern"):
        HGN(3).recall_nearest([1, 2, 3])
    assert HGN(3).recall([1, 2, 3]) is None


def test_patterns_of_the_wrong_shape_are_refused():
    """store and recall check the pattern length."""
    h = HGN(3)
    with pytest.raises(ValueError, match=r"shape \(4,\) must be \(3,\)"):
        h.store([1, 2, 3, 4])
    with pytest.raises(ValueError, match=r"must be \(m, 3\)"):
        h.recall_many([[1, 2]])
    with pytest.raises(ValueError, match="size"):
        HGN(0)


def test_pattern_returns_the_stored_values():
    """pattern(id) gives back the stored values on the 0.1 grid."""
    h = HGN(3)
    i = h.store([0.3, -1.0, 97.5])
    assert h.pattern(i).tolist() == [0.3, -1.0, 97.5]
    with pytest.raises(ValueError, match="pattern id"):
        h.pattern(1)
