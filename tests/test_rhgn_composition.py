"""Tests for rhgn/composition.py: R-HGN training, tuples, the upper HGN and its fallback."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhgn import DEFAULT_PARTS, RHGN

LABELS = ["a", "b", "c"]
PARTS = [[0, 1], [2, 3]]

# Six training rows. By hand, with parts (0, 1) and (2, 3):
#   part 0: (1,1) <- a a b: (2/3, 1/3, 0), argmax a;  (2,2) <- c b c: (0, 1/3, 2/3), argmax c
#   part 1: (1,1) <- a a b: (2/3, 1/3, 0), argmax a;  (2,2) <- c c: (0, 0, 1), argmax c;
#           (3,3) <- b: (0, 1, 0), argmax b
#   upper:  (a,a) <- a a b: (2/3, 1/3, 0);  (c,c) <- c c: (0, 0, 1);  (c,b) <- b: (0, 1, 0)
TRAIN = np.array([[1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1],
                  [2, 2, 2, 2], [2, 2, 3, 3], [2, 2, 2, 2]], dtype=float)
TRAIN_LABELS = ["a", "a", "b", "c", "b", "c"]


@pytest.fixture
def model() -> RHGN:
    return RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)


def test_duplicates_are_stored_once_and_counted(model):
    """Distinct sub-patterns are stored once; one tuple per pattern id and upper pattern."""
    st_ = model.stats()
    assert [p.patterns for p in st_.parts] == [2, 3]
    assert st_.upper.patterns == 3 and st_.tuples == 2 + 3 + 3


def test_upper_hgn_gives_its_own_tuple(model):
    """When the upper HGN recalls, the prediction is its tuple, not the parts' mean."""
    assert np.allclose(model.predict_proba([1, 1, 1, 1]), [2 / 3, 1 / 3, 0])
    # parts' mean would be (0, 1/6, 5/6); the upper tuple of (c, c) is (0, 0, 1)
    assert np.allclose(model.predict_proba([2, 2, 2, 2]), [0, 0, 1])
    # parts' mean would be (0, 2/3, 1/3); the upper tuple of (c, b) is (0, 1, 0)
    assert np.allclose(model.predict_proba([2, 2, 3, 3]), [0, 1, 0])


def test_failed_upper_recall_averages_the_parts(model):
    """Parts recall (a) and (b) but (a, b) was never an upper pattern: mean of the two tuples."""
    assert np.allclose(model.predict_proba([1, 1, 3, 3]), [1 / 3, 2 / 3, 0])


def test_a_failed_part_leaves_the_mean_of_the_others(model):
    """Part 1 never saw (9, 9): the prediction is part 0's tuple for (2, 2)."""
    assert np.allclose(model.predict_proba([2, 2, 9, 9]), [0, 1 / 3, 2 / 3])


def test_no_prediction_when_no_part_recalls(model):
    """Nothing recalls: predict_proba gives None, predict_proba_many marks the row failed."""
    assert model.predict_proba([9, 9, 9, 9]) is None
    proba, failed = model.predict_proba_many([[9, 9, 9, 9], [1, 1, 1, 1]])
    assert failed.tolist() == [True, False]
    assert np.isnan(proba[0]).all() and np.allclose(proba[1], [2 / 3, 1 / 3, 0])


def test_nearest_mode_always_predicts(model):
    """Nearest mode reads 9 9 as the nearest seen 2 2 (part 0) and 3 3 (part 1): upper (c, b)."""
    near = RHGN(LABELS, parts=PARTS, mode="nearest").fit(TRAIN, TRAIN_LABELS)
    assert np.allclose(near.predict_proba([9, 9, 9, 9]), [0, 1, 0])
    assert np.allclose(near.predict_proba([2, 2, 9, 9]), [0, 1, 0])
    assert np.allclose(near.predict_proba([1, 1, 1.4, 1]), [2 / 3, 1 / 3, 0])
    _, failed = near.predict_proba_many(np.array([[9, 9, 9, 9], [0, 5, 7, 1]], dtype=float))
    assert not failed.any()


def test_tuple_ties_go_to_the_first_label():
    """A part whose counts tie feeds the upper HGN the first of the tied labels."""
    m = RHGN(["x", "y"], parts=[[0], [1]]).fit([[1, 1], [1, 1], [2, 2]], ["y", "x", "x"])
    # Both parts: (1) <- y x, a tie read as x; (2) <- x. So every row's upper pattern is (x, x),
    # and its tuple pools y x x: (2/3, 1/3). Were the tie read as y, 1 1 would have the upper
    # pattern (y, y) and the tuple (1/2, 1/2).
    assert np.allclose(m.predict_proba([1, 1]), [2 / 3, 1 / 3])
    assert np.allclose(m.predict_proba([2, 2]), [2 / 3, 1 / 3])
    assert m.stats().upper.patterns == 1


def _reference(train, labels, parts, names):
    """Exact-mode R-HGN computed by counting, independently of the HGN."""
    part_counts = [Counter() for _ in parts]
    for row, lab in zip(train, labels):
        for i, p in enumerate(parts):
            part_counts[i][(tuple(row[p]), lab)] += 1

    def tuple_of(i, sub):
        c = np.array([part_counts[i][(sub, n)] for n in names], dtype=float)
        return c / c.sum() if c.sum() else None

    upper = Counter()
    for row, lab in zip(train, labels):
        key = tuple(int(np.argmax(tuple_of(i, tuple(row[p])))) for i, p in enumerate(parts))
        upper[(key, lab)] += 1

    def predict(row):
        tuples = [tuple_of(i, tuple(row[p])) for i, p in enumerate(parts)]
        found = [t for t in tuples if t is not None]
        if len(found) == len(parts):
            key = tuple(int(np.argmax(t)) for t in found)
            c = np.array([upper[(key, n)] for n in names], dtype=float)
            if c.sum():
                return c / c.sum()
        return np.mean(found, axis=0) if found else None

    return predict


@given(st.lists(st.tuples(st.lists(st.integers(0, 2), min_size=5, max_size=5),
                          st.sampled_from(LABELS)), min_size=1, max_size=40),
       st.lists(st.lists(st.integers(0, 3), min_size=5, max_size=5), max_size=10))
@settings(max_examples=60, deadline=None)
def test_predictions_equal_normalised_label_counts(rows, queries):
    """Every prediction equals the one computed by counting labels directly (training rows and
    unseen ones): tuples are the normalised counts, the upper HGN and the fallback as specified."""
    parts = [[0, 1, 2], [3, 4]]
    train = np.array([r for r, _ in rows], dtype=float)
    labels = [lab for _, lab in rows]
    model = RHGN(LABELS, parts=parts).fit(train, labels)
    reference = _reference(train, labels, parts, LABELS)
    for row in list(train) + [np.array(q, dtype=float) for q in queries]:
        want, got = reference(row), model.predict_proba(row)
        assert (want is None) == (got is None)
        if want is not None:
            assert np.allclose(got, want) and np.isclose(got.sum(), 1.0)


def test_batch_predictions_equal_single_ones(model):
    """predict_proba_many agrees row by row with predict_proba, repeats included."""
    rng = np.random.default_rng(3)
    queries = rng.integers(0, 4, size=(200, 4)).astype(float)
    proba, failed = model.predict_proba_many(queries)
    for row, p, f in zip(queries, proba, failed):
        single = model.predict_proba(row)
        assert f == (single is None)
        if single is not None:
            assert np.array_equal(p, single)


def test_cache_is_exact(model):
    """With and without the cache, predictions are identical; a cached tuple is read-only."""
    plain = RHGN(LABELS, parts=PARTS, cache_size=0).fit(TRAIN, TRAIN_LABELS)
    rng = np.random.default_rng(4)
    queries = rng.integers(0, 4, size=(100, 4)).astype(float)
    for row in np.concatenate([queries, queries]):
        a, b = model.predict_proba(row), plain.predict_proba(row)
        assert (a is None and b is None) or np.array_equal(a, b)
    hit = model.predict_proba([1, 1, 1, 1])
    assert hit is model.predict_proba([1, 1, 1, 1]) and not hit.flags.writeable


def test_tiny_cache_still_gives_the_same_predictions():
    """A cache emptied every other pattern changes no prediction."""
    small = RHGN(LABELS, parts=PARTS, cache_size=2).fit(TRAIN, TRAIN_LABELS)
    plain = RHGN(LABELS, parts=PARTS, cache_size=0).fit(TRAIN, TRAIN_LABELS)
    queries = np.random.default_rng(5).integers(0, 4, size=(60, 4)).astype(float)
    a, fa = small.predict_proba_many(queries)
    b, fb = plain.predict_proba_many(queries)
    assert np.array_equal(a, b, equal_nan=True) and np.array_equal(fa, fb)


def test_default_parts_cover_the_49_component_observation():
    """Default parts: network 0-20, packets 21-33, distance 34-48."""
    assert [(p[0], p[-1], len(p)) for p in DEFAULT_PARTS] == [(0, 20, 21), (21, 33, 13),
                                                              (34, 48, 15)]
    rng = np.random.default_rng(6)
    x = np.round(rng.integers(0, 3, size=(50, 49)) / 10, 1)
    y = rng.choice(LABELS, size=50)
    m = RHGN(LABELS).fit(x, y)
    st_ = m.stats()
    assert m.n_components == 49 and [p.size for p in st_.parts] == [21, 13, 15]
    assert st_.upper.size == 3 and [len(p.gns) for p in st_.parts] == [11, 7, 8]
    assert all(m.predict_proba(row) is not None for row in x)


def test_invalid_arguments_are_refused():
    """Labels, parts, mode, shapes and unknown training labels are checked."""
    with pytest.raises(ValueError, match="distinct"):
        RHGN(["a", "a"])
    with pytest.raises(ValueError, match="mode"):
        RHGN(LABELS, mode="fuzzy")
    with pytest.raises(ValueError, match="parts"):
        RHGN(LABELS, parts=[[0, 0]])
    m = RHGN(LABELS, parts=PARTS)
    with pytest.raises(ValueError, match="not trained"):
        m.predict_proba([1, 1, 1, 1])
    with pytest.raises(ValueError, match=r"must be \(n, 4\)"):
        m.fit(np.zeros((3, 5)), ["a"] * 3)
    with pytest.raises(ValueError, match="'d' is not one of"):
        m.fit(np.zeros((2, 4)), ["a", "d"])
    m.fit(TRAIN, TRAIN_LABELS)
    with pytest.raises(ValueError, match=r"shape \(3,\) must be \(4,\)"):
        m.predict_proba([1, 1, 1])


def test_fit_starts_from_scratch(model):
    """A second fit forgets the first training set."""
    model.fit(np.array([[5, 5, 5, 5]], dtype=float), ["c"])
    assert model.predict_proba([1, 1, 1, 1]) is None
    assert np.allclose(model.predict_proba([5, 5, 5, 5]), [0, 0, 1])


def test_presence_counting_counts_a_pattern_once_per_group():
    """One run of label a shows pattern P 100 times, two runs of label b once each. By
    occurrence the tuple is (100/102, 2/102, 0); by presence (one count per run that produced
    it) it is (1/3, 2/3, 0). A pattern seen only by one label is certain either way."""
    P = [1.0, 1.0, 1.0, 1.0]
    Q = [2.0, 2.0, 2.0, 2.0]
    X = np.array([P] * 100 + [P, P, Q], float)
    y = ["a"] * 100 + ["b", "b", "c"]
    groups = np.array([0] * 100 + [1, 2, 3])
    freq = RHGN(LABELS, parts=PARTS).fit(X, y)
    pres = RHGN(LABELS, parts=PARTS).fit(X, y, groups)
    np.testing.assert_allclose(freq.predict_proba(np.array(P)), [100 / 102, 2 / 102, 0])
    np.testing.assert_allclose(pres.predict_proba(np.array(P)), [1 / 3, 2 / 3, 0])
    np.testing.assert_allclose(pres.predict_proba(np.array(Q)), [0, 0, 1])


def test_groups_must_be_one_integer_per_pattern():
    with pytest.raises(ValueError, match="groups"):
        RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS, np.zeros(5, int))
    with pytest.raises(ValueError, match="groups"):
        RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS, np.zeros(6))


def test_balance_weighs_labels_by_their_number_of_patterns_and_survives_a_file(tmp_path):
    """Label a has 300 training patterns, b 100: P 30 × a and 20 × b, Q 270 × a, R 80 × b.
    Raw counts: P's argmax is a, so the upper pattern (a, a) gathers P and Q: tuple
    (300, 20) / 320. Balanced, counts × (1/3 for a, 1 for b): P is (10, 20), argmax b, and the
    upper pattern (b, b) gathers P and R: (30/3, 100) / 110. The weights survive a file."""
    P, Q, R = [1.0] * 4, [2.0] * 4, [3.0] * 4
    X = np.array([P] * 30 + [Q] * 270 + [P] * 20 + [R] * 80, float)
    y = ["a"] * 300 + ["b"] * 100
    raw = RHGN(LABELS, parts=PARTS).fit(X, y)
    bal = RHGN(LABELS, parts=PARTS).fit(X, y, balance=True)
    np.testing.assert_allclose(raw.predict_proba(np.array(P)), [300 / 320, 20 / 320, 0])
    np.testing.assert_allclose(bal.predict_proba(np.array(P)), [10 / 110, 100 / 110, 0])
    bal.save(tmp_path / "m.npz")
    again = RHGN.load(tmp_path / "m.npz")
    np.testing.assert_allclose(again.predict_proba(np.array(P)), [10 / 110, 100 / 110, 0])
    np.testing.assert_allclose(again.predict_proba(np.array(Q)), [1, 0, 0])


def test_fallback_recalls_nearest_only_the_parts_that_fail_exactly():
    """[1, 1, 2.5, 2.5]: part 0 (1, 1) is stored; part 1 (2.5, 2.5) is not. Exact: the upper
    HGN cannot be asked, so the prediction is part 0's tuple alone. Fallback: part 1 is read as
    its nearest stored sub-pattern, (2, 2) or (3, 3); part 0 keeps its exact tuple."""
    exact = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    fb = RHGN(LABELS, parts=PARTS, mode="fallback").fit(TRAIN, TRAIN_LABELS)
    q = np.array([1.0, 1.0, 2.5, 2.5])
    np.testing.assert_allclose(exact.predict_proba(q), [2 / 3, 1 / 3, 0])
    p = fb.predict_proba(q)
    near = [[0, 0, 1], [0, 1, 0]]                    # part 1's tuples of (2, 2) and (3, 3)
    # the upper HGN over (a, c) or (a, b) holds no such pattern: the mean of the two parts
    assert any(np.allclose(p, (np.array([2 / 3, 1 / 3, 0]) + np.array(t)) / 2) for t in near)


def test_mean_composition_is_the_mean_of_the_parts_even_where_the_upper_recalls(tmp_path):
    up = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    mean = RHGN(LABELS, parts=PARTS, compose="mean").fit(TRAIN, TRAIN_LABELS)
    q = np.array([2.0, 2.0, 3.0, 3.0])               # part 0 (0, 1/3, 2/3), part 1 (0, 1, 0)
    np.testing.assert_allclose(up.predict_proba(q), [0, 1, 0])        # upper (c, b): b
    np.testing.assert_allclose(mean.predict_proba(q), [0, 2 / 3, 1 / 3])
    mean.save(tmp_path / "m.npz")
    again = RHGN.load(tmp_path / "m.npz")
    assert again.compose == "mean"
    np.testing.assert_allclose(again.predict_proba(q), [0, 2 / 3, 1 / 3])
    with pytest.raises(ValueError, match="compose"):
        RHGN(LABELS, parts=PARTS, compose="vote")


def test_partial_none_predicts_nothing_when_a_part_fails(tmp_path):
    """partial="none": a pattern one of whose parts does not recall has no prediction (the
    caller's collection gets nothing from it); with every part recalled it is the default
    model's prediction. Kept in the model file; the default writes no header key."""
    mean = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    none = RHGN(LABELS, parts=PARTS, partial="none").fit(TRAIN, TRAIN_LABELS)
    q = np.array([[1.0, 1.0, 9.0, 9.0], [2.0, 2.0, 3.0, 3.0], [9.0, 9.0, 9.0, 9.0]])
    pm, fm = mean.predict_proba_many(q)
    pn, fn = none.predict_proba_many(q)
    assert fm.tolist() == [False, False, True] and fn.tolist() == [True, False, True]
    np.testing.assert_allclose(pm[0], [2 / 3, 1 / 3, 0])           # part 0 alone
    assert np.isnan(pn[0]).all() and none.predict_proba(q[0]) is None
    np.testing.assert_array_equal(pn[1], pm[1])
    none.save(tmp_path / "n.npz")
    again = RHGN.load(tmp_path / "n.npz")
    assert again.partial == "none" and mean.partial == "mean"
    assert again.predict_proba_many(q)[1].tolist() == [True, False, True]
    with pytest.raises(ValueError, match="partial"):
        RHGN(LABELS, parts=PARTS, partial="vote")


def test_partial_fallback_predicts_the_mean_and_reports_it_incomplete(tmp_path):
    """partial="fallback": every prediction is the "mean" model's, to the bit; ``complete`` is
    False exactly for the rows some part of which did not recall. Kept in the model file."""
    mean = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    fall = RHGN(LABELS, parts=PARTS, partial="fallback").fit(TRAIN, TRAIN_LABELS)
    q = np.array([[1.0, 1.0, 9.0, 9.0], [2.0, 2.0, 3.0, 3.0], [9.0, 9.0, 9.0, 9.0]])
    pm, fm = mean.predict_proba_many(q)
    complete = np.ones(3, np.bool_)
    pf, ff = fall.predict_proba_many(q, complete=complete)
    assert ff.tolist() == fm.tolist() == [False, False, True]
    assert pf.tobytes() == pm.tobytes()
    assert complete.tolist() == [False, True, False]
    fall.save(tmp_path / "f.npz")
    again = RHGN.load(tmp_path / "f.npz")
    assert again.partial == "fallback"
    complete[:] = True
    again.predict_proba_many(q, {}, complete)
    assert complete.tolist() == [False, True, False]
    with pytest.raises(ValueError, match="complete"):
        fall.predict_proba_many(q, complete=np.ones(2, np.bool_))


# -- per-component quanta ---------------------------------------------------------------------

def test_quanta_of_0_1_are_the_default_model() -> None:
    """quanta all 0.1 is the model without quanta: the same tuples for every training row and
    for unseen rows, and no ``quanta`` key in the saved header."""
    plain = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    same = RHGN(LABELS, parts=PARTS, quanta=[0.1] * 4).fit(TRAIN, TRAIN_LABELS)
    probe = np.vstack([TRAIN, [[1, 1, 2, 2], [9, 9, 9, 9]]])
    for a, b in zip(plain.predict_proba_many(probe), same.predict_proba_many(probe)):
        np.testing.assert_array_equal(a, b)


def test_a_coarse_quantum_bins_values_by_floor() -> None:
    """With quantum 1.0 on component 0, values in [12.0, 13.0) are one value and 13.0 is the
    next bin; the sentinel −1 is a bin of its own, apart from [0, 1); component 1 keeps 0.1."""
    x = np.array([[12.0, 5.0], [-1.0, 5.0], [0.0, 5.0]])
    m = RHGN(["near", "none", "zero"], parts=[[0, 1]], quanta=[1.0, 0.1], compose="mean")
    m.fit(x, ["near", "none", "zero"])
    def label(v0: float, v1: float = 5.0) -> str | None:
        p = m.predict_proba(np.array([v0, v1]))
        return None if p is None else m.labels[int(np.argmax(p))]
    assert label(12.9) == "near" and label(12.0) == "near"
    assert label(13.0) is None and label(11.9) is None
    assert label(-1.0) == "none" and label(0.9) == "zero" and label(-0.9) == "none"
    assert label(12.3, 5.1) is None           # component 1 still compares at 0.1


def test_quanta_are_kept_in_the_model_file(tmp_path) -> None:
    """A saved model with quanta loads with them and predicts as before; a header with a bad
    quantum is refused with one line naming it."""
    from rhgn import ModelFileError
    from rhgn.modelfile import read_model, write_model

    m = RHGN(LABELS, parts=PARTS, quanta=[1.0, 0.1, 0.5, 0.1]).fit(TRAIN, TRAIN_LABELS)
    path = tmp_path / "m.npz"
    m.save(path)
    back = RHGN.load(path)
    assert back.quanta == (1.0, 0.1, 0.5, 0.1)
    probe = np.array([[1.5, 1, 1.4, 1], [2.2, 2, 2.9, 3], [1, 1, 3.0, 3]])
    for a, b in zip(m.predict_proba_many(probe), back.predict_proba_many(probe)):
        np.testing.assert_array_equal(a, b)
    header, arrays = read_model(path, widen=False)
    fields = {k: v for k, v in header.items()
              if k not in ("format", "version", "sha256", "arrays")}
    for bad in ([1.0, 0.1, 0.15, 0.1], [1.0, 0.1, -0.5, 0.1], [1.0, 0.1], "0.1"):
        write_model(tmp_path / "bad.npz", {**fields, "quanta": bad}, arrays)
        with pytest.raises(ModelFileError, match="quanta") as err:
            RHGN.load(tmp_path / "bad.npz")
        assert "\n" not in str(err.value)


# -- snap mode ----------------------------------------------------------------------------------

def test_snap_reads_an_unseen_value_as_the_nearest_trained_one() -> None:
    """Component 0 took 60 and 100 in training: 56 and 79.9 read as 60, 80.1 as 100, 80 (as
    near to both) as 60, the lower; a value below or above every trained one reads as the
    extreme. Exact mode fails all of them."""
    x = np.array([[60.0, 1.0], [100.0, 1.0]])
    snap = RHGN(["near", "far"], parts=[[0, 1]], mode="snap", compose="mean").fit(x, ["near", "far"])
    exact = RHGN(["near", "far"], parts=[[0, 1]], compose="mean").fit(x, ["near", "far"])
    probe = np.array([[56.0, 1.0], [79.9, 1.0], [80.0, 1.0], [80.1, 1.0], [3.0, 1.0], [900.0, 1.0]])
    proba, failed = snap.predict_proba_many(probe)
    assert not failed.any()
    assert [snap.labels[i] for i in np.argmax(proba, axis=1)] == \
        ["near", "near", "near", "far", "near", "far"]
    assert exact.predict_proba_many(probe)[1].all()
    for row, got in zip(probe, proba):                # the one-pattern path agrees
        np.testing.assert_array_equal(snap.predict_proba(row), got)


def test_snap_is_exact_on_trained_values_and_still_fails_unseen_combinations() -> None:
    """On patterns whose every value was seen in training, snap gives exact mode's tuples,
    failures included: in (1, 2, 2, 2) every value was seen, but part 0's (1, 2) was never
    stored, so part 0 fails and the prediction is part 1's tuple for (2, 2), (0, 0, 1)."""
    exact = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    snap = RHGN(LABELS, parts=PARTS, mode="snap").fit(TRAIN, TRAIN_LABELS)
    probe = np.vstack([TRAIN, [[1, 2, 2, 2], [2, 1, 3, 3], [1, 1, 3, 2]]])
    pe, fe = exact.predict_proba_many(probe)
    ps, fs = snap.predict_proba_many(probe)
    np.testing.assert_array_equal(fe, fs)
    np.testing.assert_array_equal(pe[~fe], ps[~fs])
    np.testing.assert_array_equal(ps[len(TRAIN)], [0.0, 0.0, 1.0])


def test_an_uncertain_part_gives_the_upper_hgn_the_label_k(tmp_path) -> None:
    """uncertain=(0.7, 0): both of part 0's tuples, (2/3, 1/3, 0) and (0, 1/3, 2/3), hold less
    than 0.7 at their argmax, so the upper HGN learns (k, a), (k, c) and (k, b) (k = 3) from
    the table above. A query whose parts read a and c has no upper pattern (a, c) in the plain
    model (the parts' mean, (1/3, 1/6, 1/2)) but recalls (k, c) in this one: (0, 0, 1)."""
    plain = RHGN(LABELS, parts=PARTS).fit(TRAIN, TRAIN_LABELS)
    model = RHGN(LABELS, parts=PARTS, uncertain=(0.7, 0)).fit(TRAIN, TRAIN_LABELS)
    assert model.uncertain == (0.7, 0.0) and plain.uncertain == (0.0, 0.0)
    query = np.array([1, 1, 2, 2], float)
    np.testing.assert_allclose(plain.predict_proba(query), [1 / 3, 1 / 6, 1 / 2])
    np.testing.assert_array_equal(model.predict_proba(query), [0, 0, 1])
    for row, expected in (([1, 1, 1, 1], [2 / 3, 1 / 3, 0]), ([2, 2, 3, 3], [0, 1, 0])):
        np.testing.assert_allclose(model.predict_proba(np.array(row, float)), expected)
    batch = np.array([[1, 1, 2, 2], [1, 1, 1, 1], [2, 2, 3, 3]], float)
    proba, failed = model.predict_proba_many(batch)
    assert not failed.any()
    np.testing.assert_array_equal(proba, [model.predict_proba(r) for r in batch])
    # Kept in the model file, with the same predictions after loading.
    model.save(tmp_path / "u.npz")
    back = RHGN.load(tmp_path / "u.npz")
    assert back.uncertain == (0.7, 0.0)
    np.testing.assert_array_equal(back.predict_proba_many(batch)[0], proba)
    # A threshold of 0 everywhere is the model without it, to the byte.
    plain.save(tmp_path / "plain.npz")
    RHGN(LABELS, parts=PARTS, uncertain=(0, 0)).fit(TRAIN, TRAIN_LABELS).save(tmp_path / "zero.npz")
    assert (tmp_path / "plain.npz").read_bytes() == (tmp_path / "zero.npz").read_bytes()


@pytest.mark.parametrize("bad", [(0.5,), (0.5, 1.0), (-0.1, 0), (True, 0), ("0.5", 0)])
def test_uncertain_needs_one_share_in_0_1_per_part(bad) -> None:
    with pytest.raises(ValueError, match="uncertain"):
        RHGN(LABELS, parts=PARTS, uncertain=bad)


def test_the_model_file_admits_the_uncertain_label_only_with_uncertain_parts() -> None:
    """An upper pattern holding k (one past the last label) is refused unless the file's
    model has uncertain parts; k + 1 is refused either way."""
    from rhgn.modelfile import ModelFileError, check_table

    counts = np.ones((1, 3), np.int64)
    with pytest.raises(ModelFileError, match=r"indices in \[0, 3\)"):
        check_table("f.npz", "upper", np.array([[3, 0]]), counts, 2, 3)
    check_table("f.npz", "upper", np.array([[3, 0]]), counts, 2, 3, 4)
    with pytest.raises(ModelFileError, match=r"indices in \[0, 4\)"):
        check_table("f.npz", "upper", np.array([[4, 0]]), counts, 2, 3, 4)


def test_tuples_and_counts_are_kept_once_per_distinct_row(tmp_path) -> None:
    """A trained model keeps each distinct tuple once and its counts as distinct rows: through
    the index, every id's tuple is its own normalised label counts, to the bit, the counts read
    back are the ones counted here from the training rows, and a file round trip keeps them."""
    rng = np.random.default_rng(3)
    parts = [[0, 1, 2], [3, 4], [5, 6]]
    x = rng.integers(0, 6, size=(400, 7)).astype(float)   # few rows per id: tuples repeat
    y = rng.integers(0, 2, size=400)
    model = RHGN(["a", "b"], parts=parts).fit(x, np.array(["a", "b"])[y])
    n_ids = sum(len(h) for h in model._hgns)
    assert len(model._flat_tuples) < n_ids / 2
    assert len(np.unique(model._flat_tuples, axis=0)) == len(model._flat_tuples)
    model.save(tmp_path / "m.npz")
    again = RHGN.load(tmp_path / "m.npz")
    for i, part in enumerate(parts):
        ids = model._hgns[i].recall_many(x[:, part])
        want = np.zeros((len(model._hgns[i]), 2), dtype=np.int64)
        np.add.at(want, (ids, y), 1)
        for m in (model, again):
            np.testing.assert_array_equal(np.asarray(m._counts[i]), want)
            rows = m._tuple_index[m._ooff[i] + np.arange(len(want))]
            assert m._flat_tuples[rows].tobytes() == (want / want.sum(axis=1,
                                                                      keepdims=True)).tobytes()
