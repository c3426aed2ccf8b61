"""`RHGN.stream`: a stream of batches gives `predict_proba_many`'s results with a memo, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rhgn import RHGN

PARTS = [[0, 1, 2], [3, 4], [5, 6]]


def _model(rows, mode, partial, quanta):
    x = np.array([r for r, _ in rows], dtype=float) / 10.0 * 3
    model = RHGN(list("abc"), parts=PARTS, mode=mode, quanta=quanta, partial=partial)
    return model.fit(x, [lab for _, lab in rows]), x


@given(st.lists(st.tuples(st.lists(st.integers(0, 30), min_size=7, max_size=7),
                          st.sampled_from("abc")), min_size=1, max_size=40),
       st.lists(st.lists(st.integers(-12, 40), min_size=7, max_size=7), min_size=4, max_size=4),
       st.lists(st.integers(0, 3), min_size=1, max_size=12),
       st.sampled_from(["exact", "snap", "fallback", "nearest"]),
       st.sampled_from(["mean", "none", "fallback"]),
       st.lists(st.sampled_from([0.1, 0.5, 1.0]), min_size=7, max_size=7))
@settings(max_examples=60, deadline=None)
def test_a_stream_equals_predict_proba_many_with_a_memo(rows, pool, picks, mode, partial, quanta):
    """Batches of 4 rows drawn from a small pool (so rows repeat from one batch to the next and
    the memo is used), in every mode and partial rule: each call's tuples, failures and
    completeness equal `predict_proba_many`'s with a memo fed the same batches."""
    model, x = _model(rows, mode, partial, quanta)
    pool = np.concatenate([x[:2], np.array(pool, dtype=float) / 10.0 * 3])
    rng = np.random.default_rng(len(picks))
    stream, memo = model.stream(4), {}
    for p in picks:
        batch = np.ascontiguousarray(pool[rng.integers(0, len(pool), 4)])
        batch[p % 4] = pool[p]
        want_c = np.empty(4, np.bool_)
        want_p, want_f = model.predict_proba_many(batch, memo, want_c)
        got_p, got_f, got_c = stream.predict(batch)
        assert got_p.tobytes() == want_p.tobytes()
        assert got_f.tolist() == want_f.tolist() and got_c.tolist() == want_c.tolist()


def test_a_stream_refuses_a_batch_of_another_shape_and_names_a_bad_value() -> None:
    model, x = _model([([1] * 7, "a"), ([2] * 7, "b")], "exact", "mean", None)
    stream = model.stream(2)
    with pytest.raises(ValueError, match=r"\(2, 7\) float64"):
        stream.predict(np.zeros((3, 7)))
    bad = np.zeros((2, 7))
    bad[1, 4] = np.inf
    with pytest.raises(ValueError):
        stream.predict(bad)
    # a failed batch leaves the stream as it was: the next batch is recalled in full
    ok = np.ascontiguousarray(x[:2] / 10.0 * 3)
    got = stream.predict(ok)[0].copy()
    np.testing.assert_array_equal(got, model.predict_proba_many(ok)[0])


@pytest.mark.parametrize("mode", ["exact", "snap"])
def test_an_unchanged_row_keeps_its_tuple_and_the_outputs_are_read_only(mode) -> None:
    """A row equal to its last one keeps its tuple without recall (the stream's kept rows);
    rows that change are recalled again; the returned arrays cannot be written, since the next
    call keeps rows from them."""
    rows = [([1, 2, 3, 4, 5, 6, 7], "a"), ([2, 2, 3, 4, 5, 6, 7], "b"),
            ([9, 9, 9, 1, 1, 1, 1], "c"), ([1, 2, 3, 1, 1, 6, 7], "b")]
    model, x = _model(rows, mode, "fallback", None)
    stream = model.stream(3)
    first = np.ascontiguousarray(x[[0, 1, 2]])
    p1 = stream.predict(first)[0].copy()
    second = first.copy()
    second[1] = x[2]                     # row 1 changes (b to c), row 0 repeats
    second[2, 0] = 40.0                  # row 2 changes into a pattern no part holds whole
    p2, f2, c2 = stream.predict(second)
    want_p, want_f = model.predict_proba_many(second)
    assert p2.tobytes() == want_p.tobytes() and f2.tolist() == want_f.tolist()
    assert p2[0].tobytes() == p1[0].tobytes() and p2[1].tobytes() != p1[1].tobytes()
    for out in (p2, f2, c2):
        with pytest.raises(ValueError):
            out[0] = 0
    third = stream.predict(np.ascontiguousarray(x[[2, 1, 0]]))[0]
    assert third.tobytes() == model.predict_proba_many(x[[2, 1, 0]])[0].tobytes()
