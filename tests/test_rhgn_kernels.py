"""The compiled HGN recall (rhgn/_kernels.py) and the batched R-HGN prediction against plain-Python
references written from the definitions in rhgn/hgn.py's module docstring: one GN dict per
column, one bias-array dict per GN position, stored and recalled one pattern at a time."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rhgn import HGN, RHGN, quantise
from rhgn.tables import _normalise, _part_labels

BITS = 21


class ReferenceHGN:
    """The HGN walked layer by layer through Python dicts, one pattern at a time."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.width = size + (1 - size % 2)
        self.layers = (self.width + 1) // 2
        self.gates = [{} for _ in range(self.width)]                # value -> GN slot
        self.tables = [[{} for _ in range(self.width - 2 * layer)]  # entry key -> node
                       for layer in range(self.layers)]
        self.reps = [[{} for _ in range(self.width - 2 * layer)]    # node -> first pattern
                     for layer in range(self.layers)]
        self.patterns: list[list[int]] = []                         # padded codes, id order

    def _pad(self, q):
        return list(q) + [0] * (self.width - self.size)

    def _key(self, layer, j, prev, m):
        lo, mid, hi = (j - 1, j, j + 1) if layer == 0 else (j, j + 1, j + 2)
        a = prev[lo] if j > 0 else 0
        c = prev[hi] if j < m - 1 else 0
        return (a << 2 * BITS) | (prev[mid] << BITS) | c

    def window(self, layer, j):
        c = layer + j
        return max(c - layer - 1, 0), min(c + layer + 1, self.width - 1) + 1

    def store(self, q) -> int:
        qp = self._pad(q)
        prev = [gate.setdefault(v, len(gate)) for gate, v in zip(self.gates, qp)]
        pid = len(self.patterns)
        for layer, tabs in enumerate(self.tables):
            cur = []
            for j, table in enumerate(tabs):
                node = table.setdefault(self._key(layer, j, prev, len(tabs)), len(table))
                self.reps[layer][j].setdefault(node, pid)
                cur.append(node)
            prev = cur
        if prev[0] == pid:
            self.patterns.append(qp)
        return prev[0]

    def recall(self, q):
        prev = [gate.get(v) for gate, v in zip(self.gates, self._pad(q))]
        if None in prev:
            return None
        for layer, tabs in enumerate(self.tables):
            prev = [table.get(self._key(layer, j, prev, len(tabs)))
                    for j, table in enumerate(tabs)]
            if None in prev:
                return None
        return prev[0]

    def recall_nearest(self, q):
        qp = self._pad(q)
        prev = []
        for gate, v in zip(self.gates, qp):
            if v in gate:
                prev.append(gate[v])
            else:  # smallest |difference|, a tie to the smaller value
                prev.append(gate[min(gate, key=lambda s: (abs(s - v), s))])
        for layer, tabs in enumerate(self.tables):
            cur = []
            for j, table in enumerate(tabs):
                key = self._key(layer, j, prev, len(tabs))
                if key in table:
                    cur.append(table[key])
                    continue
                centre = prev[j if layer == 0 else j + 1]
                a, b = self.window(layer, j)
                best = None
                for k, node in sorted(table.items(), key=lambda kv: kv[1]):  # stored first
                    if (k >> BITS) & ((1 << BITS) - 1) != centre:
                        continue
                    p = self.patterns[self.reps[layer][j][node]]
                    same = sum(p[x] == qp[x] for x in range(a, b))
                    if best is None or same > best[0]:
                        best = (same, node)
                cur.append(best[1])
            prev = cur
        pid = prev[0]
        return pid, sum(x == y for x, y in zip(self.patterns[pid], q)) / self.size

    def counts(self):
        values = tuple(len(g) for g in self.gates)
        entries = tuple(sum(len(t) for t in tabs) for tabs in self.tables)
        return values, entries


def _rows(size, alphabet, max_rows):
    return st.lists(st.lists(st.integers(-alphabet, alphabet), min_size=size, max_size=size),
                    min_size=1, max_size=max_rows)


@st.composite
def stores_and_queries(draw):
    size = draw(st.integers(1, 8))
    alphabet = draw(st.integers(1, 3))
    batches = draw(st.lists(_rows(size, alphabet, 12), min_size=1, max_size=4))
    queries = draw(_rows(size, alphabet + 1, 20))
    return size, batches, queries


@given(stores_and_queries())
@settings(max_examples=150, deadline=None)
def test_compiled_recall_equals_the_reference_walk(case):
    """Ids of store / store_many, exact recall, nearest recall (id and score) and the GN counts
    equal the dict walk's, for batches stored one after another and random queries."""
    size, batches, queries = case
    h, ref = HGN(size), ReferenceHGN(size)
    for batch in batches:
        if len(batch) == 1:
            assert h.store(np.array(batch[0]) / 10) == ref.store(batch[0])
        else:
            got = h.store_many(np.array(batch) / 10)
            assert got.tolist() == [ref.store(q) for q in batch]
    stored = [q for batch in batches for q in batch]
    for rows in (stored, queries):
        x = np.array(rows) / 10
        want = [ref.recall(q) for q in rows]
        assert h.recall_many(x).tolist() == [-1 if w is None else w for w in want]
        assert [h.recall(r) for r in x] == want
        ids, scores = h.recall_nearest_many(x)
        want_n = [ref.recall_nearest(q) for q in rows]
        assert ids.tolist() == [w[0] for w in want_n]
        assert scores.tolist() == [w[1] for w in want_n]
        assert [h.recall_nearest(r) for r in x] == want_n
    values, entries = ref.counts()
    s = h.stats()
    assert s.values == values and s.entries == entries and s.patterns == len(ref.patterns)


def _reference_predict(model: RHGN, row: np.ndarray):
    """The tuple of one pattern as the part-by-part definition gives it, the mean by np.mean."""
    q = quantise(row)
    found, labels = [], []
    for i, part in enumerate(model.parts):
        hgn = model._hgns[i]
        sub = q[list(part)][None, :]
        pid = int(hgn._recall_codes_many(sub)[0])
        if model.mode == "nearest" or (pid < 0 and model.mode == "fallback"):
            pid = int(hgn._recall_nearest_codes_many(sub)[0][0])
        if pid >= 0:   # the tuple and label from the part's counts, as training defines them
            weighted = np.asarray(model._counts[i]) * model._weights
            found.append(_normalise(weighted)[pid])
            labels.append(int(_part_labels(weighted, model.uncertain[i])[pid]))
    if len(labels) == len(model.parts) and model.compose == "upper":
        uid = int(model._upper._recall_codes_many(np.array([labels]))[0])
        if uid >= 0:
            return model._upper_tuples[uid]
    return np.mean(found, axis=0) if found else None


@given(st.lists(st.tuples(st.lists(st.integers(0, 2), min_size=7, max_size=7),
                          st.sampled_from("abcd")), min_size=1, max_size=60),
       st.lists(st.lists(st.integers(0, 3), min_size=7, max_size=7), min_size=1, max_size=30),
       st.sampled_from(["exact", "nearest", "fallback"]), st.sampled_from(["upper", "mean"]))
@settings(max_examples=80, deadline=None)
def test_batched_prediction_equals_the_part_by_part_one_to_the_bit(rows, queries, mode, compose):
    """predict_proba_many (array composition, one recall call per part) gives, bit for bit, the
    tuples of the definition: the upper HGN's tuple, else np.mean of the parts that recalled."""
    parts = [[0, 1, 2], [3, 4], [5, 6]]
    x = np.array([r for r, _ in rows], dtype=float)
    model = RHGN(list("abcd"), parts=parts, mode=mode, compose=compose)
    model.fit(x, [lab for _, lab in rows])
    tests = np.concatenate([x, np.array(queries, dtype=float)])
    proba, failed = model.predict_proba_many(tests)
    for row, p, f in zip(tests, proba, failed):
        want = _reference_predict(model, row)
        assert f == (want is None)
        if want is not None:
            assert p.tobytes() == np.asarray(want).tobytes()


@given(st.lists(st.lists(st.integers(0, 2), min_size=7, max_size=7), min_size=1, max_size=40),
       st.lists(st.lists(st.lists(st.integers(0, 3), min_size=7, max_size=7), min_size=3,
                         max_size=3), min_size=1, max_size=8),
       st.sampled_from(["exact", "nearest", "fallback"]))
@settings(max_examples=60, deadline=None)
def test_the_memo_of_the_last_batch_changes_no_prediction(rows, batches, mode):
    """A stream of batches through one memo (rows that repeat, change in one part or change
    wholly, a batch of another size) predicts what each batch alone predicts."""
    parts = [[0, 1, 2], [3, 4], [5, 6]]
    x = np.array(rows, dtype=float)
    model = RHGN(list("ab"), parts=parts, mode=mode)
    model.fit(x, [("a", "b")[i % 2] for i in range(len(x))])
    memo: dict = {}
    stream = []
    for batch in batches:
        q = np.array(batch, dtype=float)
        one = q.copy()
        one[0, 3] += 0.1  # part 1 of row 0 changes, the rest repeats
        stream += [q, q, one]
    for q in stream + [x[:2]]:
        a, fa = model.predict_proba_many(q, memo)
        b, fb = model.predict_proba_many(q)
        assert a.tobytes() == b.tobytes() and fa.tolist() == fb.tolist()


@given(st.lists(st.tuples(st.lists(st.integers(0, 30), min_size=7, max_size=7),
                          st.sampled_from("abc")), min_size=1, max_size=50),
       st.lists(st.lists(st.integers(-12, 40), min_size=7, max_size=7), min_size=1, max_size=20),
       st.sampled_from(["exact", "snap"]), st.sampled_from(["mean", "none", "fallback"]),
       st.lists(st.sampled_from([0.1, 0.5, 1.0, 2.0]), min_size=7, max_size=7))
@settings(max_examples=80, deadline=None)
def test_the_one_call_prediction_equals_the_kernels_one_by_one(rows, queries, mode, partial,
                                                               quanta):
    """Exact and snap modes predict a batch in one compiled call (quantise, bins, snap, recall,
    compose); that equals, to the bit, quantising, binning, snapping, recalling and composing
    one kernel at a time (the path `predict_proba` takes), with any quanta and either rule for
    a pattern some of whose parts fail, and with the memo of the last batch."""
    parts = [[0, 1, 2], [3, 4], [5, 6]]
    x = np.array([r for r, _ in rows], dtype=float) / 10.0 * 3
    model = RHGN(list("abc"), parts=parts, mode=mode, quanta=quanta, partial=partial)
    model.fit(x, [lab for _, lab in rows])
    tests = np.concatenate([x, np.array(queries, dtype=float) / 10.0 * 3])
    memo: dict = {}
    for _ in range(2):                       # the second pass takes every part from the memo
        proba, failed = model.predict_proba_many(tests, memo)
        want_p, want_f = model._predict_codes(model._coarsen(quantise(tests)))
        assert proba.tobytes() == want_p.tobytes() and failed.tolist() == want_f.tolist()
    for row, p, f in zip(tests, proba, failed):
        one = model.predict_proba(row)
        assert f == (one is None)
        if one is not None:
            assert p.tobytes() == one.tobytes()


def test_compose_whole_equals_the_mean_rule_then_the_array_form_mask() -> None:
    """`_kernels.compose` with ``whole`` (``partial="none"``) equals composing by the mean rule
    and then masking as the numpy form did (``some = (ids < 0).any(axis=0) & ~failed``, those
    rows NaN and failed), on random part ids (some −1) and tables: every value and flag; and
    ``complete`` is every part's id found."""
    from rhgn import _kernels

    rng = np.random.default_rng(7)
    k = 6
    for _ in range(500):
        n, parts = int(rng.integers(1, 30)), int(rng.integers(1, 5))
        ids = rng.integers(-1, 4, size=(parts, n))
        ooff = np.arange(parts, dtype=np.int64) * 4
        tuples = rng.random((3, k))                       # distinct tuples, shared by ids
        tindex = rng.integers(0, 3, size=parts * 4).astype(np.int32)
        argmax = tuples.argmax(axis=1)[tindex]
        utab, uorder, utuples = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, k))
        upper = bool(rng.integers(2))
        want_p, want_f = np.empty((n, k)), np.empty(n, np.bool_)
        complete = np.empty(n, np.bool_)
        _kernels.compose(ids, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, False,
                         want_p, want_f, complete)
        np.testing.assert_array_equal(complete, (ids >= 0).all(axis=0))
        some = (ids < 0).any(axis=0) & ~want_f
        want_p[some] = np.nan
        want_f |= some
        proba, failed = np.empty((n, k)), np.empty(n, np.bool_)
        _kernels.compose(ids, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, True,
                         proba, failed, complete)
        np.testing.assert_array_equal(failed, want_f)
        assert proba.tobytes() == want_p.tobytes()


@given(st.integers(1, 6), st.lists(st.lists(st.integers(-3, 3), min_size=6, max_size=6),
                                   min_size=1, max_size=300),
       st.lists(st.lists(st.integers(-4, 4), min_size=6, max_size=6), min_size=1, max_size=40))
@settings(max_examples=80, deadline=None)
def test_hashed_exact_recall_finds_the_binary_searchs_row(width, rows, queries):
    """`exact_ids` finds a part's row through its hash table (`build_slots`); the id is the one
    the lexicographic binary search over the same rows (`find_rows`) gives, -1 where that finds
    none. Up to 300 distinct rows in a table twice their number, so probes run into each other."""
    from rhgn import _kernels

    stored = np.unique(np.array([r[:width] for r in rows], np.int16), axis=0)
    rng = np.random.default_rng(len(rows))
    stored = stored[rng.permutation(len(stored))]           # ids in no particular order
    order = np.lexsort(stored.T[::-1]).astype(np.int64)
    n = len(stored)
    coff, ooff = np.array([0, width]), np.array([0, n])
    toff, soff = np.array([0, stored.size]), _kernels.slot_sizes([n])
    assert soff[-1] >= 2 * n and soff[-1] & (soff[-1] - 1) == 0
    slots = np.empty(soff[-1], np.int32)
    _kernels.build_slots(stored.ravel(), toff, coff, ooff, soff, slots)
    assert sorted(slots[slots >= 0].tolist()) == list(range(n))
    q = np.concatenate([stored.astype(np.int64),
                        np.array([r[:width] for r in queries], np.int64)])
    ids = np.empty((1, len(q)), np.int64)
    cols = np.arange(width, dtype=np.int64)
    _kernels.exact_ids(q, cols, coff, stored.ravel(), toff, slots, soff,
                       _kernels.NO_CODES, _kernels.NO_CODES, ids)
    want, pos = np.empty(len(q), np.int64), np.empty(len(q), np.int64)
    _kernels.find_rows(stored, order, q, want, pos)
    assert ids[0].tolist() == want.tolist()
    assert ids[0, :n].tolist() == list(range(n))


@given(st.lists(st.lists(st.integers(-60, 60), min_size=1, max_size=12), min_size=1,
                max_size=6),
       st.lists(st.integers(-90, 90), min_size=1, max_size=60), st.integers(1, 130))
@settings(max_examples=80, deadline=None)
def test_snap_by_tables_equals_the_nearest_value_rule(columns, queries, max_span):
    """`predict_rows` snaps a code by one read of its component's table (`snap_tables`), or by
    the binary search where the span is wider than ``max_span``. Either gives the trained
    value nearest the code, the lower of two equally near, below the first and above the last
    value included: checked against that rule written out, for every query in every column."""
    from rhgn import _kernels

    values = [np.unique(np.array(c, np.int64)) for c in columns]
    voff = np.concatenate([[0], np.cumsum([len(v) for v in values])]).astype(np.int64)
    vals = np.concatenate(values)
    index, table = _kernels.snap_tables(vals, voff, max_span)
    spans = [int(v[-1] - v[0] + 1) for v in values]
    assert (index[:, 2] >= 0).tolist() == [s <= max_span for s in spans]
    assert len(table) == sum(s for s in spans if s <= max_span)
    C = len(values)
    codes = np.array([[q] * C for q in queries], np.int64)
    cols = np.arange(C, dtype=np.int64)
    for r in range(len(codes)):
        _kernels._snap_row_table(codes, r, cols, vals, voff, index, table)
    for j, v in enumerate(values):
        for r, q in enumerate(queries):
            gap = np.abs(v - q)
            assert codes[r, j] == v[np.flatnonzero(gap == gap.min())[0]]
