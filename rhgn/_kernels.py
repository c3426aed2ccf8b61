"""Compiled recall loops of the HGN (numba, cached on disk after the first compile).

Integer comparisons and additions only: the results are those of the pure-Python walks they
replace (tests/test_rhgn_kernels.py holds those walks and checks the two agree).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["build_slots", "compose", "exact_ids", "find_rows", "hash_tables",
           "pack_ints", "predict_rows", "predict_stream", "quantise_rows", "slot_sizes",
           "snap_rows", "snap_tables"]

_jit = numba.njit(cache=True, nogil=True)


NO_CODES = np.zeros((0, 0), dtype=np.int64)
"""No last batch: `predict_rows`' last_codes / last_ids when there is no memo to use."""
NO_ROWS = np.zeros((0, 0), dtype=np.float64)
"""Not a stream: `predict_rows`' last_x when no row may keep its last results."""


@_jit
def _compare(table, row, queries, i):
    """-1, 0 or 1 as table[row] is lexicographically below, equal to or above queries[i]."""
    for c in range(table.shape[1]):
        a = table[row, c]
        b = queries[i, c]
        if a != b:
            return -1 if a < b else 1
    return 0


@_jit
def find_rows(table, order, queries, ids, pos):
    """Binary search of each query row among the rows of `table` sorted by `order`.

    table: (n, S) integer codes; order: (n,) row numbers, the rows in lexicographic order;
    queries: (m, S) int64. Writes ids[i]: the row number equal to queries[i], else -1; pos[i]:
    the number of table rows below queries[i] (where it would go in `order`).
    """
    n = order.shape[0]
    for i in range(queries.shape[0]):
        lo = 0
        hi = n
        while lo < hi:
            mid = (lo + hi) >> 1
            if _compare(table, order[mid], queries, i) < 0:
                lo = mid + 1
            else:
                hi = mid
        pos[i] = lo
        ids[i] = order[lo] if lo < n and _compare(table, order[lo], queries, i) == 0 else -1


@_jit
def _find_flat(tab, start, width, order, o0, n, q, cols, c0):
    """find_rows for one query: the row of a flat table (rows of `width` codes from tab[start],
    in lexicographic order order[o0:o0+n]) equal to q[cols[c0:c0+width]], else -1."""
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) >> 1
        base = start + order[o0 + mid] * width
        below = False
        for c in range(width):
            a = tab[base + c]
            b = q[cols[c0 + c]]
            if a != b:
                below = a < b
                break
        if below:
            lo = mid + 1
        else:
            hi = mid
    if lo == n:
        return -1
    row = order[o0 + lo]
    base = start + row * width
    for c in range(width):
        if tab[base + c] != q[cols[c0 + c]]:
            return -1
    return row


@_jit
def _quantise_row(x, r, codes):
    """codes[r] = rint(x[r] * 10) as int64; False if a value is not finite or its code not below
    2**53 in magnitude."""
    for c in range(x.shape[1]):
        q = np.rint(x[r, c] * 10.0)
        if not abs(q) < 9007199254740992.0:
            return False
        codes[r, c] = np.int64(q)
    return True


@_jit
def quantise_rows(x, codes):
    """codes = rint(x * 10) as int64 (half to even, as hgn.quantise); False (codes unfinished)
    if a value is not finite or its code not below 2**53 in magnitude."""
    for r in range(x.shape[0]):
        if not _quantise_row(x, r, codes):
            return False
    return True


@_jit
def _snap_value(vals, a, b, v):
    """The value of vals[a:b] (ascending, not empty) nearest to v; of two equally near, the
    lower (a binary search for the first value >= v)."""
    lo, hi = a, b
    while lo < hi:                 # first index with vals[i] >= v
        mid = (lo + hi) // 2
        if vals[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    if lo == b:
        return vals[b - 1]
    if vals[lo] != v and lo > a and v - vals[lo - 1] <= vals[lo] - v:
        return vals[lo - 1]
    return vals[lo]


@_jit
def _snap_row(codes, r, cols, vals, voff):
    """`snap_rows` of row r."""
    for j in range(cols.shape[0]):
        c = cols[j]
        codes[r, c] = _snap_value(vals, voff[j], voff[j + 1], codes[r, c])


#: The widest span of codes (last − first trained value + 1) a component's snap table covers;
#: a wider component keeps the binary search (`snap_tables`).
SNAP_TABLE_SPAN = 1 << 16


def snap_tables(vals: np.ndarray, voff: np.ndarray,
                max_span: int = SNAP_TABLE_SPAN) -> tuple[np.ndarray, np.ndarray]:
    """(index (C, 3) int64, table (m,) int64): per component j its first and last trained
    value lo, hi and where its entries start in ``table`` (−1: none, the span is wider than
    ``max_span``), whose entry v − lo is `_snap_value` of v for every code lo <= v <= hi.

    Snapping a code then reads one entry instead of searching (`_snap_row_table`); the entries
    are the search's own results, so the snapped codes are the same."""
    C = len(voff) - 1
    index = np.empty((C, 3), np.int64)
    spans = []
    start = 0
    for j in range(C):
        lo, hi = int(vals[voff[j]]), int(vals[voff[j + 1] - 1])
        span = hi - lo + 1
        index[j] = lo, hi, (start if span <= max_span else -1)
        if span <= max_span:
            spans.append((j, lo, span, start))
            start += span
    table = np.empty(start, np.int64)
    for j, lo, span, at in spans:
        _fill_snap(vals, int(voff[j]), int(voff[j + 1]), lo, table[at:at + span])
    return index, table


@_jit
def _fill_snap(vals, a, b, lo, out):
    for i in range(out.shape[0]):
        out[i] = _snap_value(vals, a, b, lo + i)


@_jit
def _snap_row_table(codes, r, cols, vals, voff, index, table):
    """`_snap_row` by the tables of `snap_tables`: a code at or below a component's first
    trained value snaps to it, at or above its last to that, between them to its entry."""
    for j in range(cols.shape[0]):
        c = cols[j]
        v = codes[r, c]
        at = index[j, 2]
        if at < 0:
            codes[r, c] = _snap_value(vals, voff[j], voff[j + 1], v)
        elif v <= index[j, 0]:
            codes[r, c] = index[j, 0]
        elif v >= index[j, 1]:
            codes[r, c] = index[j, 1]
        else:
            codes[r, c] = table[at + v - index[j, 0]]


@_jit
def snap_rows(codes, cols, vals, voff):
    """In place: codes[r, cols[j]] becomes the value of vals[voff[j]:voff[j+1]] (ascending, not
    empty) nearest to it; of two equally near, the lower."""
    for r in range(codes.shape[0]):
        _snap_row(codes, r, cols, vals, voff)


# Exact recall by hashing: each part's stored rows in an open-addressing table (linear probing,
# at most half full), so a lookup reads one or two slots and the one row they name, where a
# binary search over the sorted rows reads about log2(rows) of them (18 for the shipped
# model's network part, each a likely cache miss in a running simulation). The rows of a part
# are distinct, so both find the same row or none: the ids are the binary search's.
_SEED = -7046029254386353131                 # 0x9E3779B97F4A7C15 as int64
_MUL = -49064778989728563                    # 0xFF51AFD7ED558CCD as int64


@_jit
def _mix(h, v):
    """One value into a row's hash (int64 arithmetic, wrapping)."""
    h = (h ^ v) * _MUL
    return h ^ (h >> 29)


def slot_sizes(rows: np.ndarray) -> np.ndarray:
    """Offsets (P + 1,) of the parts' hash tables in one flat slot array: part i's table is the
    smallest power of two at least twice its row count (at least 2 slots)."""
    sizes = [1 << max(1, int(2 * int(n) - 1).bit_length()) for n in rows]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def hash_tables(tab: np.ndarray, toff: np.ndarray, coff: np.ndarray,
                ooff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(soff, slots): every part's hash table (`slot_sizes`, `build_slots`)."""
    soff = slot_sizes(np.diff(ooff))
    slots = np.empty(soff[-1], np.int32)
    build_slots(tab, toff, coff, ooff, soff, slots)
    return soff, slots


@_jit
def build_slots(tab, toff, coff, ooff, soff, slots):
    """Fill ``slots`` (int32, soff[-1] entries) with each part's row ids: row r of part i (its
    codes tab[toff[i] + r * width:][:width]) at the first free slot from its hash."""
    slots[:] = -1
    for i in range(coff.shape[0] - 1):
        width = coff[i + 1] - coff[i]
        mask = soff[i + 1] - soff[i] - 1
        for row in range(ooff[i + 1] - ooff[i]):
            base = toff[i] + row * width
            h = np.int64(_SEED)
            for c in range(width):
                h = _mix(h, np.int64(tab[base + c]))
            j = h & mask
            while slots[soff[i] + j] >= 0:
                j = (j + 1) & mask
            slots[soff[i] + j] = row


@_jit
def _find_hashed(tab, start, width, slots, s0, mask, q, cols, c0):
    """The row of a part's table equal to q[cols[c0:c0+width]], else -1 (`build_slots`)."""
    h = np.int64(_SEED)
    for c in range(width):
        h = _mix(h, q[cols[c0 + c]])
    j = h & mask
    while True:
        row = slots[s0 + j]
        if row < 0:
            return -1
        base = start + row * width
        same = True
        for c in range(width):
            if tab[base + c] != q[cols[c0 + c]]:
                same = False
                break
        if same:
            return row
        j = (j + 1) & mask


@_jit
def _ids_row(codes, r, cols, coff, tab, toff, slots, soff, memo, last_codes, last_ids, ids):
    """`exact_ids` of row r (``memo``: last_codes and last_ids hold a batch of this shape)."""
    for i in range(coff.shape[0] - 1):
        if memo:
            same = True
            for c in range(coff[i], coff[i + 1]):
                if codes[r, cols[c]] != last_codes[r, cols[c]]:
                    same = False
                    break
            if same:
                ids[i, r] = last_ids[i, r]
                continue
        ids[i, r] = _find_hashed(tab, toff[i], coff[i + 1] - coff[i], slots, soff[i],
                                 soff[i + 1] - soff[i] - 1, codes[r], cols, coff[i])


@_jit
def exact_ids(codes, cols, coff, tab, toff, slots, soff, last_codes, last_ids, ids):
    """Exact recall of every part of every row: ids[i, r], the id of row r's part i, else -1.

    Part i: its components codes[:, cols[coff[i]:coff[i+1]]]; its stored patterns the rows of
    tab[toff[i]:toff[i+1]] (id order), found through its hash table slots[soff[i]:soff[i+1]]
    (`build_slots`). last_codes and last_ids: a previous batch's codes and ids, (n, W) and
    (P, n), or (0, 0) arrays: a part equal to the same part of the same row there keeps that id
    without a search.
    """
    memo = last_codes.shape[0] == codes.shape[0] and last_codes.shape[1] == codes.shape[1]
    for r in range(codes.shape[0]):
        _ids_row(codes, r, cols, coff, tab, toff, slots, soff, memo, last_codes, last_ids, ids)


@_jit
def _compose_row(ids, r, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, whole,
                 proba, failed, complete, total, labels, allp):
    """`compose` of row r (total (k,), labels (P,) scratch; allp = arange(P))."""
    n_parts = ids.shape[0]
    k = tuples.shape[1]
    total[:] = 0.0
    found = 0
    for i in range(n_parts):
        pid = ids[i, r]
        if pid >= 0:
            found += 1
            for j in range(k):
                total[j] += tuples[tindex[ooff[i] + pid], j]
            labels[i] = argmax[ooff[i] + pid]
    complete[r] = found == n_parts
    failed[r] = found == 0 or (whole and found < n_parts)
    if failed[r]:
        proba[r, :] = np.nan
        return
    if upper and found == n_parts:
        uid = _find_flat(utab, 0, n_parts, uorder, 0, uorder.shape[0], labels, allp, 0)
        if uid >= 0:
            for j in range(k):
                proba[r, j] = utuples[uid, j]
            return
    for j in range(k):
        proba[r, j] = total[j] / found


@_jit
def compose(ids, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, whole, proba,
            failed, complete):
    """Tuples of rows from their parts' ids (P, n): with `upper`, the upper HGN's tuple where
    every part recalled and the upper HGN holds their labels; else the mean of the found parts'
    tuples, summed in part order from 0.0 and divided by their number (np.mean's arithmetic).
    tuples (distinct tuples, k), tindex (rows of all parts: the row's tuple in tuples) and argmax
    (rows) are the parts' tables stacked, part i's from row ooff[i]; utab the upper HGN's patterns (U * P, flat) sorted by uorder. Rows with no part
    are NaN and failed, and with `whole` (``partial="none"``) so is every row some part of
    which did not recall. complete[r]: every part of row r recalled."""
    n_parts, n = ids.shape
    total = np.empty(tuples.shape[1])
    labels = np.empty(n_parts, np.int64)
    allp = np.arange(n_parts)
    for r in range(n):
        _compose_row(ids, r, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, whole,
                     proba, failed, complete, total, labels, allp)


@_jit
def _same_row(x, y, r):
    for c in range(x.shape[1]):
        if x[r, c] != y[r, c]:
            return False
    return True


@_jit
def predict_rows(x, last_x, steps, coarse, snap, cols, snap_vals, snap_off, snap_index,
                 snap_table, coff, tab, toff, slots, soff, ooff, last_codes, last_ids, codes, ids,
                 tuples, tindex, argmax, upper, utab, uorder, utuples, whole, proba, failed,
                 complete):
    """`quantise_rows`, each component's bin (``codes // steps`` where ``coarse``), `snap_rows`
    (where ``snap``, by the tables of `snap_tables`), `exact_ids` and `compose` in one call:
    RHGN.predict_proba_many in exact and snap modes, the same operations in the same order,
    row by row. False, with nothing recalled, if a value cannot be quantised.

    A stream's call (`rhgn.stream.PredictStream`): ``last_x`` holds the last batch, whose codes
    and ids are last_codes and last_ids and whose results proba, failed and complete still
    hold. A row equal to its last one keeps them (its codes and ids are copied; nothing is
    recalled), and ``last_x`` becomes this batch. Otherwise ``last_x`` is a (0, 0) array.
    """
    n, width = x.shape
    memo = last_codes.shape[0] == n and last_codes.shape[1] == codes.shape[1]
    stream = memo and last_x.shape[0] == n and last_x.shape[1] == width
    keep = np.zeros(n, np.bool_)
    for r in range(n):
        if stream and _same_row(x, last_x, r):
            keep[r] = True
        elif not _quantise_row(x, r, codes):
            return False
    total = np.empty(tuples.shape[1])
    labels = np.empty(ids.shape[0], np.int64)
    allp = np.arange(ids.shape[0])
    for r in range(n):
        if keep[r]:
            codes[r, :] = last_codes[r, :]
            ids[:, r] = last_ids[:, r]
            continue
        if coarse:
            for c in range(codes.shape[1]):
                if steps[c] != 1:                     # v // 1 is v: no division
                    codes[r, c] = codes[r, c] // steps[c]
        if snap:
            _snap_row_table(codes, r, cols, snap_vals, snap_off, snap_index, snap_table)
        _ids_row(codes, r, cols, coff, tab, toff, slots, soff, memo, last_codes, last_ids, ids)
        _compose_row(ids, r, ooff, tuples, tindex, argmax, upper, utab, uorder, utuples, whole,
                     proba, failed, complete, total, labels, allp)
    if last_x.shape[0] == n and last_x.shape[1] == width:
        last_x[:, :] = x
    return True


def pack_ints(arrays) -> np.ndarray:
    """One int64 array of ``arrays`` (int64, any shape, each flattened) after a header of the
    k + 1 offsets where each starts: array i is packed[packed[i]:packed[i + 1]] (`_part`)."""
    sizes = [int(a.size) for a in arrays]
    head = np.cumsum([len(arrays) + 1] + sizes)
    return np.concatenate([head, *[np.asarray(a, np.int64).ravel() for a in arrays]]
                          ).astype(np.int64)


@_jit
def _part(ints, i):
    return ints[ints[i]:ints[i + 1]]


@_jit
def predict_stream(x, last_x, ints, tab, slots, tuples, tindex, argmax, utab, utuples, coarse,
                   snap, upper, whole, last_codes, last_ids, codes, ids, proba, failed, complete):
    """`predict_rows` with the model's eleven small int64 arrays in one (`pack_ints` of steps,
    cols, snap_vals, snap_off, snap_index, snap_table, coff, toff, soff, ooff and the upper
    HGN's order): a stream's per-step call passes 21 arguments instead of 31, and each array
    argument costs its unboxing on every call."""
    cols = _part(ints, 1)
    return predict_rows(x, last_x, _part(ints, 0), coarse, snap, cols, _part(ints, 2),
                        _part(ints, 3), _part(ints, 4).reshape((cols.shape[0], 3)),
                        _part(ints, 5), _part(ints, 6), tab, _part(ints, 7), slots,
                        _part(ints, 8), _part(ints, 9), last_codes, last_ids, codes, ids,
                        tuples, tindex, argmax, upper, utab, _part(ints, 10), utuples, whole,
                        proba, failed, complete)
