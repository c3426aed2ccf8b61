"""Hierarchical Graph Neurons: one-shot store and recall of fixed-length numeric patterns.

An HGN over patterns of S components (S odd; an even S gets one dummy component, code 0, at the
end) is a triangle of layers l = 0 .. L-1, L = (S+1)/2; layer l has the columns c = l .. S-1-l.
A graph neuron (GN) is (l, c, v) for a value v of component c. GNs exist only for values seen
by `store`: column c has one *gate*, a hash table from value to GN, and a message for the column
goes through the gate to the one active GN, never to the whole row. `store` creates GN (l, c, v)
at every layer of column c together, so the rows (l, c) of one column share that gate.

Each GN keeps a bias array: its entries in the order first stored; an entry's index is its
position in it. Entries:

- base layer (l = 0): interior (p[c-1], p[c+1]); left edge (p[1]); right edge (p[S-2]);
- layer l >= 1, built on the lower layer's indices i: interior (i[c-1], i[c], i[c+1]); left edge
  (i[c], i[c+1]); right edge (i[c-1], i[c]); the top GN's entry is (i[c*]), c* = (S-1)/2. The
  edge indices of a layer are never passed up (they add nothing the centre does not carry).

An index passed up is the *node* it names: the (GN, bias-array index) pair, numbered densely per
column in the order first stored. In exact recall the centre index already fixes the neighbours'
values, so this is the paper's entry; in nearest recall it keeps an index resolved in one GN from
being read in another. The top node's number is the pattern id: 0, 1, 2, ... in the order the
distinct patterns were first stored.

Values are floats on a 0.1 grid (distances and signal strengths are rounded to 0.1 by the
observation); they are quantised to integer codes round(v * 10) (half to even), so equality is
exact. `quantise` does it.

Recall (exact, the paper's): a value with no GN, or an entry a GN does not hold, is NONE, and NONE
propagates upward, so recall fails. Exact recall succeeds exactly for the stored patterns; it has
no crosstalk. Recall never changes memory.

Recall (nearest): an unseen value of component c maps to the seen value of c nearest to it (the
smallest |difference|; a tie goes to the smaller value). An entry a GN does not hold maps to the
*closest stored entry*: among the GN's entries built on the same centre (base layer: every entry
of the GN; layer l >= 1: the entries whose centre i[c] is the query's), the one whose sub-pattern
(the components the entry covers) agrees with the query on the most components, a tie going to
the entry stored first. The query's own values are compared, so a value replaced by its nearest
seen value counts as a disagreement. Every GN reached holds at least one such entry, so nearest
recall always returns an id. Its match score is the fraction of the S components on which the
query equals the recalled stored pattern: 1.0 only for a stored pattern.
"""

from __future__ import annotations

import bisect
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["HGN", "HGNStats", "QUANTUM", "quantise"]

PatternId = int
Code = int

QUANTUM = 0.1
"""Value resolution: patterns are compared after rounding each value to a multiple of 0.1."""

_SCALE = 10.0  # 1 / QUANTUM, exact as a float
_MAX_CODE = 2**53  # codes beyond this are not exact in float64
_BITS = 21
_MASK = (1 << _BITS) - 1
_LIMIT = 1 << _BITS  # GN slots per column and nodes per column must stay below this
_PAD: Code = 0  # code of the dummy component that makes an even pattern odd


def quantise(values: ArrayLike) -> np.ndarray:
    """Integer codes round(v * 10) of values on the 0.1 grid.

    values: any shape, float (a multiple of 0.1 as the observation gives it; other values are
    rounded to the nearest multiple, half to even). Returns int64 of the same shape. Raises
    ValueError for NaN, infinity or |v| >= 9.007e14 (codes must be exact in float64).
    """
    a = np.asarray(values, dtype=np.float64)
    q = np.rint(a * _SCALE)
    if a.size and not (np.abs(q) < _MAX_CODE).all():
        bad = a.ravel()[~(np.abs(q) < _MAX_CODE).ravel()][0]
        raise ValueError(f"pattern value {bad!r} must be finite and below 9.007e14 in magnitude")
    return q.astype(np.int64)


def _pack(left: np.ndarray | int, centre: np.ndarray | int, right: np.ndarray | int):
    """One int key for an entry (left, centre, right), each < 2**21; absent fields are 0.

    Which fields are absent depends only on the column, so 0 never collides within a column.
    The same formula serves numpy arrays (store) and Python ints (recall).
    """
    return (left << (2 * _BITS)) | (centre << _BITS) | right


@dataclass(frozen=True)
class HGNStats:
    """Size of one HGN's memory.

    size: pattern components S; width: S rounded up to odd; layers: L = (width+1)/2;
    patterns: distinct patterns stored; values[c]: values seen at column c, i.e. GNs per layer
    position of that column (the dummy column of an even S holds one); gns[l] and entries[l]:
    GNs and bias-array entries in layer l; bytes: approximate bytes held by the memory (hash
    tables, their int keys and values, the pattern table; CPython object sizes), excluding the
    recall cache and the nearest-recall index, which are derived from it.
    """

    size: int
    width: int
    layers: int
    patterns: int
    values: tuple[int, ...]
    gns: tuple[int, ...]
    entries: tuple[int, ...]
    bytes: int


class HGN:
    """A Hierarchical Graph Neuron memory over patterns of `size` numeric components.

    `store` inserts a pattern and returns its id; `recall` (exact) returns the id of a stored
    pattern or None; `recall_nearest` returns (id, match score) for any pattern. See the module
    docstring for the structure and the exact definitions. Ids are 0, 1, ... in the order the
    distinct patterns were first stored; storing a pattern again returns its id and changes
    nothing.

    Cost: exact recall visits (S+1)**2/4 GNs with one hash lookup each, O(S**2). Nearest recall
    adds, for each entry not held, a scan of the entries with the same centre. `store_many` on m
    patterns is vectorised: O(m log m) per GN position.
    """

    def __init__(self, size: int) -> None:
        if int(size) != size or size < 1:
            raise ValueError(f"HGN size {size!r} must be an integer >= 1")
        self._size = int(size)
        self._width = self._size + (1 - self._size % 2)
        self._layers = (self._width + 1) // 2
        # The gate of column c: value code -> GN slot (0, 1, ... in first-seen order).
        self._gates: list[dict[int, int]] = [{} for _ in range(self._width)]
        self._values: list[list[int]] = [[] for _ in range(self._width)]  # slot -> code
        # _tables[l][j] holds the bias arrays of all GNs at (l, c = l + j): packed entry key ->
        # node. One table per position rather than per GN: the key's centre field names the GN
        # (base layer: its slot; above: the centre node, which lies in the GN of the same value).
        self._tables: list[list[dict[int, int]]] = [
            [{} for _ in range(self._width - 2 * layer)] for layer in range(self._layers)
        ]
        self._chunks: list[np.ndarray] = []  # stored patterns (codes, unpadded), id order
        self._n_patterns = 0
        self._pattern_table: np.ndarray | None = None
        self._nearest: _NearestIndex | None = None

    # -- properties -------------------------------------------------------------------------

    @property
    def size(self) -> int:
        """Pattern components S."""
        return self._size

    def __len__(self) -> int:
        """Distinct patterns stored."""
        return self._n_patterns

    # -- store ------------------------------------------------------------------------------

    def store(self, pattern: ArrayLike) -> PatternId:
        """Store one pattern (S floats on the 0.1 grid); return its id. O(S**2)."""
        return int(self._store_codes(quantise(self._check_row(pattern))[None, :])[0])

    def store_many(self, patterns: ArrayLike) -> np.ndarray:
        """Store patterns (m, S) floats in row order; return their ids, (m,) int64.

        Identical to calling `store` on each row in turn. Duplicate rows are processed once.
        Raises ValueError (and stores nothing) if a column would hold 2**21 GNs or nodes.
        """
        return self._store_codes(quantise(self._check_rows(patterns)))

    def _store_codes(self, codes: np.ndarray) -> np.ndarray:
        """`store_many` on integer codes (m, S) int64."""
        codes = np.ascontiguousarray(codes, dtype=np.int64)
        m = codes.shape[0]
        if m == 0:
            return np.empty(0, dtype=np.int64)
        rows, inverse, _ = _unique_rows(codes)
        if self._width != self._size:
            rows = np.hstack([rows, np.full((len(rows), 1), _PAD, dtype=np.int64)])
        u = len(rows)
        # Compute everything first and commit at the end, so a capacity error leaves the memory
        # as it was.
        gate_updates = []
        slots = np.empty((u, self._width), dtype=np.int64)
        for c in range(self._width):
            values, vfirst, vinv = np.unique(rows[:, c], return_index=True, return_inverse=True)
            got, new_values, new_slots = _assign(self._gates[c], values, vfirst)
            if new_slots[1] >= _LIMIT:
                raise ValueError(f"HGN capacity exceeded: column {c} would hold {new_slots[1]} "
                                 f"values (the limit is {_LIMIT - 1})")
            slots[:, c] = got[vinv]
            gate_updates.append((new_values, new_slots))
        table_updates = []
        ids = slots
        for layer in range(self._layers):
            keys = _layer_keys(ids, base=(layer == 0))
            ids = np.empty_like(keys)
            for j in range(keys.shape[1]):
                uk, kfirst, kinv = np.unique(keys[:, j], return_index=True, return_inverse=True)
                got, new_keys, new_ids = _assign(self._tables[layer][j], uk, kfirst)
                if new_ids[1] >= _LIMIT:
                    raise ValueError(f"HGN capacity exceeded: layer {layer} column {layer + j} "
                                     f"would hold {new_ids[1]} entries (the limit is "
                                     f"{_LIMIT - 1})")
                ids[:, j] = got[kinv]
                table_updates.append((layer, j, new_keys, new_ids))
        top = ids[:, 0]
        # Commit. Node numbers are drawn from one list of ints so that all tables share the int
        # objects (about 28 bytes saved per entry).
        end = max([b for _, (a, b) in gate_updates if b > a]
                  + [b for *_, (a, b) in table_updates if b > a] + [0])
        pool = list(range(end))
        for c, (new_values, (a, b)) in enumerate(gate_updates):
            self._gates[c].update(zip(new_values, pool[a:b]))
            self._values[c].extend(new_values)
        for layer, j, new_keys, (a, b) in table_updates:
            self._tables[layer][j].update(zip(new_keys, pool[a:b]))
        fresh = top >= self._n_patterns
        if fresh.any():
            order = np.argsort(top[fresh], kind="stable")
            self._chunks.append(rows[fresh][order][:, : self._size].copy())
            self._n_patterns += int(fresh.sum())
            self._pattern_table = None
            self._nearest = None
        return top[inverse]

    # -- recall -----------------------------------------------------------------------------

    def recall(self, pattern: ArrayLike) -> PatternId | None:
        """Exact recall: the id of `pattern` (S floats) if it was stored, else None. O(S**2)."""
        return self._recall_codes(quantise(self._check_row(pattern)).tolist())

    def recall_nearest(self, pattern: ArrayLike) -> tuple[PatternId, float]:
        """Nearest recall: (id, match score in [0, 1]) for any pattern (S floats).

        Raises ValueError if nothing is stored. The first call after a store builds the nearest
        index (a vectorised pass over the stored patterns); it holds nothing new.
        """
        return self._recall_nearest_codes(quantise(self._check_row(pattern)).tolist())

    def recall_many(self, patterns: ArrayLike) -> np.ndarray:
        """Exact recall of (m, S) patterns: ids (m,) int64, -1 where recall fails.

        Duplicate rows are recalled once.
        """
        codes = quantise(self._check_rows(patterns))
        rows, inverse, _ = _unique_rows(codes)
        out = np.array([-1 if (r := self._recall_codes(row)) is None else r
                        for row in rows.tolist()], dtype=np.int64)
        return out[inverse] if len(out) else np.empty(0, dtype=np.int64)

    def recall_nearest_many(self, patterns: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Nearest recall of (m, S) patterns: ids (m,) int64 and scores (m,) float64."""
        codes = quantise(self._check_rows(patterns))
        rows, inverse, _ = _unique_rows(codes)
        got = [self._recall_nearest_codes(row) for row in rows.tolist()]
        ids = np.array([g[0] for g in got], dtype=np.int64)
        scores = np.array([g[1] for g in got], dtype=np.float64)
        return (ids[inverse], scores[inverse]) if got else (ids, scores)

    def pattern(self, pattern_id: PatternId) -> np.ndarray:
        """The stored pattern with this id, (S,) float64 (codes / 10)."""
        if not 0 <= pattern_id < self._n_patterns:
            raise ValueError(f"pattern id {pattern_id} must be in [0, {self._n_patterns})")
        return self._table()[pattern_id] / _SCALE

    def _recall_codes(self, q: list[int]) -> PatternId | None:
        """Exact recall of one pattern given as S integer codes. Pure Python: a numpy call per
        GN costs more than the hash lookup it wraps."""
        if self._width != self._size:
            q = q + [_PAD]
        try:
            s = [gate[v] for gate, v in zip(self._gates, q)]
        except KeyError:
            return None
        tabs = self._tables[0]
        if len(tabs) == 1:
            return tabs[0].get(s[0] << _BITS)
        b2 = 2 * _BITS
        prev = [tabs[0].get((s[0] << _BITS) | s[1])]
        prev += [t.get((a << b2) | (b << _BITS) | c)
                 for t, a, b, c in zip(tabs[1:-1], s, s[1:], s[2:])]
        prev.append(tabs[-1].get((s[-2] << b2) | (s[-1] << _BITS)))
        if None in prev:
            return None
        for tabs in self._tables[1:]:
            if len(tabs) == 1:
                return tabs[0].get(prev[1] << _BITS)
            cur = [tabs[0].get((prev[1] << _BITS) | prev[2])]
            cur += [t.get((a << b2) | (b << _BITS) | c)
                    for t, a, b, c in zip(tabs[1:-1], prev[1:], prev[2:], prev[3:])]
            cur.append(tabs[-1].get((prev[-3] << b2) | (prev[-2] << _BITS)))
            if None in cur:
                return None
            prev = cur
        raise AssertionError("unreachable: the top layer has one column")

    def _recall_nearest_codes(self, q: list[int]) -> tuple[PatternId, float]:
        """Nearest recall of one pattern given as S integer codes."""
        if self._n_patterns == 0:
            raise ValueError("nearest recall needs at least one stored pattern")
        exact = self._recall_codes(q)
        if exact is not None:  # every lookup hits, so nearest recall would walk the same path
            return exact, 1.0
        index = self._nearest_index()
        qp = q + [_PAD] if self._width != self._size else q
        slots = []
        for c, v in enumerate(qp):
            s = self._gates[c].get(v)
            slots.append(index.nearest_slot(c, v) if s is None else s)
        prev = slots
        for layer, tabs in enumerate(self._tables):
            cur = []
            last = len(tabs) - 1
            for j, table in enumerate(tabs):
                if layer == 0:
                    left, centre, right = j - 1, j, j + 1
                else:
                    left, centre, right = j, j + 1, j + 2
                a = prev[left] if j > 0 else 0
                b = prev[centre]
                c = prev[right] if j < last else 0
                node = table.get(_pack(a, b, c))
                cur.append(index.closest(layer, j, b, qp) if node is None else node)
            prev = cur
        pid = prev[0]
        stored = self._table()[pid].tolist()
        agree = sum(1 for x, y in zip(stored, q) if x == y)
        return pid, agree / self._size

    # -- reporting --------------------------------------------------------------------------

    def stats(self) -> HGNStats:
        """Counts and approximate bytes of the memory. O(S**2)."""
        values = tuple(len(g) for g in self._gates)
        gns = tuple(sum(values[layer: self._width - layer]) for layer in range(self._layers))
        entries = tuple(sum(len(t) for t in tabs) for tabs in self._tables)
        n_entries = sum(entries)
        size = sum(sys.getsizeof(t) for tabs in self._tables for t in tabs)
        size += sum(sys.getsizeof(g) + sys.getsizeof(v) for g, v in zip(self._gates, self._values))
        size += 32 * n_entries + 28 * max([self._n_patterns] + list(values))  # keys, shared ints
        size += 36 * sum(values)  # value codes
        size += sum(ch.nbytes for ch in self._chunks)
        return HGNStats(self._size, self._width, self._layers, self._n_patterns, values, gns,
                        entries, size)

    # -- internals --------------------------------------------------------------------------

    def _check_row(self, pattern: ArrayLike) -> np.ndarray:
        a = np.asarray(pattern, dtype=np.float64)
        if a.shape != (self._size,):
            raise ValueError(f"pattern shape {a.shape} must be ({self._size},)")
        return a

    def _check_rows(self, patterns: ArrayLike) -> np.ndarray:
        a = np.asarray(patterns, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != self._size:
            raise ValueError(f"patterns shape {a.shape} must be (m, {self._size})")
        return a

    def _table(self) -> np.ndarray:
        """Stored patterns as codes, (patterns, S) int64, id order."""
        if self._pattern_table is None:
            self._pattern_table = (np.concatenate(self._chunks) if self._chunks
                                   else np.empty((0, self._size), dtype=np.int64))
            self._chunks = [self._pattern_table]
        return self._pattern_table

    def _nearest_index(self) -> _NearestIndex:
        if self._nearest is None:
            self._nearest = _NearestIndex(self)
        return self._nearest


class _NearestIndex:
    """What nearest recall needs beyond the memory, derived from it: each column's seen values
    sorted, and per GN position the nodes grouped by centre with a stored pattern through each.

    Built by one vectorised pass of the stored patterns through the HGN: O(patterns * S**2).
    """

    def __init__(self, hgn: HGN) -> None:
        width = hgn._width
        table = hgn._table()
        if width != hgn._size:
            table = np.hstack([table, np.full((len(table), 1), _PAD, dtype=np.int64)])
        self._patterns = table  # (patterns, width) codes, id order
        self._sorted: list[tuple[list[int], list[int]]] = []
        for c in range(width):
            order = sorted(range(len(hgn._values[c])), key=hgn._values[c].__getitem__)
            self._sorted.append(([hgn._values[c][i] for i in order], order))
        # Walk every stored pattern up the layers (like store, with nothing new).
        ids = np.empty_like(table)
        for c in range(width):
            values, vinv = np.unique(table[:, c], return_inverse=True)
            gate = hgn._gates[c]
            ids[:, c] = np.array([gate[v] for v in values.tolist()], dtype=np.int64)[vinv]
        self._groups: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, int, int]]] = []
        lo = list(range(width))
        hi = list(range(width))
        for layer in range(hgn._layers):
            base = layer == 0
            keys = _layer_keys(ids, base=base)
            centres = ids if base else ids[:, 1:-1]
            nodes = np.empty_like(keys)
            row = []
            new_lo, new_hi = [], []
            m = keys.shape[1]
            for j in range(m):
                uk, kinv = np.unique(keys[:, j], return_inverse=True)
                tab = hgn._tables[layer][j]
                nodes[:, j] = np.array([tab[k] for k in uk.tolist()], dtype=np.int64)[kinv]
                node_ids, rep = np.unique(nodes[:, j], return_index=True)  # rep: first pattern
                centre = centres[rep, j]
                order = np.lexsort((node_ids, centre))
                # Centres are GN slots at the base, else the nodes of the column below.
                n_centres = (len(hgn._gates[j]) if base
                             else len(hgn._tables[layer - 1][j + 1]))
                starts = np.searchsorted(centre[order], np.arange(n_centres + 1))
                # The window (components covered) of this position's entries.
                if base:
                    a, b = max(j - 1, 0), min(j + 1, width - 1)
                else:
                    a = lo[j] if j > 0 else lo[j + 1]
                    b = hi[j + 2] if j < m - 1 else hi[j + 1]
                new_lo.append(a)
                new_hi.append(b)
                row.append((starts.astype(np.int64), node_ids[order].astype(np.int64),
                            rep[order].astype(np.int64), a, b + 1))
            self._groups.append(row)
            lo, hi = new_lo, new_hi
            ids = nodes

    def nearest_slot(self, column: int, code: Code) -> int:
        """Slot of the seen value nearest `code` in `column` (a tie goes to the smaller)."""
        values, slots = self._sorted[column]
        k = bisect.bisect_left(values, code)
        if k == len(values) or (k > 0 and code - values[k - 1] <= values[k] - code):
            k -= 1
        return slots[k]

    def closest(self, layer: int, j: int, centre: int, query: Sequence[int]) -> int:
        """Node of the closest stored entry at (layer, column layer + j) with this centre."""
        starts, nodes, reps, a, b = self._groups[layer][j]
        lo, hi = int(starts[centre]), int(starts[centre + 1])
        if hi - lo == 1:
            return int(nodes[lo])
        agree = (self._patterns[reps[lo:hi], a:b] == np.asarray(query[a:b])).sum(axis=1)
        return int(nodes[lo + int(np.argmax(agree))])  # argmax: first of the best, lowest id


def _unique_rows(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct rows of (m, k) int64 in first-occurrence order.

    Returns (rows (u, k), inverse (m,) with codes == rows[inverse], first (u,) row indices).
    Sorting rows as opaque bytes is about four times faster than numpy's unique(axis=0).
    """
    codes = np.ascontiguousarray(codes, dtype=np.int64)
    m, k = codes.shape
    if m == 0:
        return codes, np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    if k == 0:
        return codes[:1], np.zeros(m, dtype=np.int64), np.zeros(1, dtype=np.int64)
    view = codes.view(np.dtype((np.void, 8 * k))).ravel()
    _, first, inverse = np.unique(view, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    first = first[order]
    return codes[first], rank[inverse.ravel()], first


def _assign(table: dict[int, int], keys: np.ndarray, first: np.ndarray):
    """Numbers for distinct keys (sorted, with their first-occurrence ranks `first`).

    Keys already in `table` keep their number; the others get len(table), len(table)+1, ... in
    order of first occurrence, as one `store` after another would give. Returns (numbers (u,),
    new keys as a list in number order, (first new number, end)). `table` is not changed.
    """
    n_old = len(table)
    if n_old:
        got = np.fromiter((table.get(k, -1) for k in keys.tolist()), dtype=np.int64,
                          count=len(keys))
        miss = np.flatnonzero(got < 0)
    else:
        got = np.empty(len(keys), dtype=np.int64)
        miss = np.arange(len(keys))
    miss = miss[np.argsort(first[miss], kind="stable")]
    got[miss] = np.arange(n_old, n_old + len(miss))
    return got, keys[miss].tolist(), (n_old, n_old + len(miss))


def _layer_keys(ids: np.ndarray, base: bool) -> np.ndarray:
    """Packed entry keys of one layer from the layer below, vectorised over patterns.

    base: ids are GN slots (u, W) and the keys are (u, W) — interior (left, slot, right), edges
    without the missing side. Otherwise ids are the lower layer's nodes (u, m+2) and the keys
    (u, m) — interior (left, centre, right), the edges without the lower layer's edge node.
    """
    if base:
        centre = ids
        left = np.zeros_like(ids)
        right = np.zeros_like(ids)
        left[:, 1:] = ids[:, :-1]
        right[:, :-1] = ids[:, 1:]
    else:
        centre = ids[:, 1:-1]
        left = ids[:, :-2].copy()
        right = ids[:, 2:].copy()
        left[:, 0] = 0
        right[:, -1] = 0
    return _pack(left, centre, right)
