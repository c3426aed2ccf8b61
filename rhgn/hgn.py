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
no crosstalk: by induction up the layers, the node an entry names covers a window of components
on which the query equals the stored pattern that created the node, and the top window is the
whole pattern. Recall never changes memory.

Recall (nearest): an unseen value of component c maps to the seen value of c nearest to it (the
smallest |difference|; a tie goes to the smaller value). An entry a GN does not hold maps to the
*closest stored entry*: among the GN's entries built on the same centre (base layer: every entry
of the GN; layer l >= 1: the entries whose centre i[c] is the query's), the one whose sub-pattern
(the components the entry covers) agrees with the query on the most components, a tie going to
the entry stored first. The query's own values are compared, so a value replaced by its nearest
seen value counts as a disagreement. Every GN reached holds at least one such entry, so nearest
recall always returns an id. Its match score is the fraction of the S components on which the
query equals the recalled stored pattern: 1.0 only for a stored pattern.

Layout. The memory is a deterministic function of the distinct patterns in the order first
stored, so that table (int codes, the smallest integer dtype that holds them) is what an HGN
keeps, with its rows' lexicographic order. Exact recall is a binary search of that order
(compiled, O(S log patterns) per pattern), which by the no-crosstalk property above gives what
the walk up the layers gives. The GNs and their bias arrays are derived from the table by one
vectorised pass when nearest recall or `stats` first needs them: per column the seen values
sorted with their GN slots, per GN position the entry keys sorted with their nodes (numpy
arrays, no per-node objects). Nearest recall walks those arrays in compiled code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import _kernels, _nearest

__all__ = ["HGN", "HGNStats", "QUANTUM", "quantise"]

PatternId = int
Code = int

QUANTUM = 0.1
"""Value resolution: patterns are compared after rounding each value to a multiple of 0.1."""

_SCALE = 10.0  # 1 / QUANTUM, exact as a float
_MAX_CODE = 2**53  # codes beyond this are not exact in float64
_BITS = 21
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
    """
    return (left << (2 * _BITS)) | (centre << _BITS) | right


@dataclass(frozen=True)
class HGNStats:
    """Size of one HGN's memory.

    size: pattern components S; width: S rounded up to odd; layers: L = (width+1)/2;
    patterns: distinct patterns stored; values[c]: values seen at column c, i.e. GNs per layer
    position of that column (the dummy column of an even S holds one); gns[l] and entries[l]:
    GNs and bias-array entries in layer l; bytes: bytes held by the memory (the pattern table
    and its order), excluding the recall caches and the GN arrays of nearest recall, which are
    derived from it.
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

    Cost: exact recall is a binary search of the stored patterns, O(S log patterns); the
    `_many` methods recall a batch in one compiled call. Nearest recall visits (S+1)**2/4 GN
    positions with a binary search each, plus, for each entry not held, a scan of the entries
    with the same centre; the first nearest recall after a store builds the GN arrays,
    O(patterns * S**2). `store_many` on m patterns is O((m + patterns) log) plus a copy of the
    order.
    """

    def __init__(self, size: int) -> None:
        if int(size) != size or size < 1:
            raise ValueError(f"HGN size {size!r} must be an integer >= 1")
        self._size = int(size)
        self._width = self._size + (1 - self._size % 2)
        self._layers = (self._width + 1) // 2
        self._chunks: list[np.ndarray] = []  # stored patterns (codes, unpadded), id order
        self._n_patterns = 0
        self._pattern_table: np.ndarray | None = None
        self._order = np.empty(0, dtype=np.int64)  # ids in lexicographic order of their pattern
        self._graph: _Graph | None = None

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
        """Store one pattern (S floats on the 0.1 grid); return its id."""
        return int(self._store_codes(quantise(self._check_row(pattern))[None, :])[0])

    def store_many(self, patterns: ArrayLike) -> np.ndarray:
        """Store patterns (m, S) floats in row order; return their ids, (m,) int64.

        Identical to calling `store` on each row in turn. Duplicate rows are processed once.
        Raises ValueError (and stores nothing) if a column would hold 2**21 GNs or nodes.
        """
        return self._store_codes(quantise(self._check_rows(patterns)))

    def _store_codes(self, codes: np.ndarray) -> np.ndarray:
        """`store_many` on integer codes (m, S), any signed integer dtype (not kept: the table
        is a copy)."""
        codes = np.ascontiguousarray(codes)
        if codes.dtype.kind != "i":
            codes = codes.astype(np.int64)
        if len(codes) == 0:
            return np.empty(0, dtype=np.int64)
        rows, inverse, _ = _unique_rows(codes)
        ids, pos = self._find(rows)
        new = np.flatnonzero(ids < 0)  # in first-occurrence order
        if len(new):
            n_old = self._n_patterns
            total = n_old + len(new)
            fresh = rows if len(new) == len(rows) else rows[new]
            if total >= _LIMIT:  # below it no column can reach the limit: check (and raise)
                _Graph(self._padded(np.concatenate([self._table(), fresh])))
            ids[new] = np.arange(n_old, total)
            # Merge the new rows into the order: sorted among themselves, each goes before the
            # old rows above it (np.insert keeps equal positions in the order given).
            srt = _lexorder(fresh)
            self._order = np.insert(self._order, pos[new][srt], ids[new][srt])
            self._chunks.append(fresh)
            self._n_patterns = total
            self._pattern_table = None
            self._graph = None
            self._table()  # one compact copy now; the batch's arrays go
        return ids[inverse]

    # -- recall -----------------------------------------------------------------------------

    def recall(self, pattern: ArrayLike) -> PatternId | None:
        """Exact recall: the id of `pattern` (S floats) if it was stored, else None."""
        got = int(self._recall_codes_many(quantise(self._check_row(pattern))[None, :])[0])
        return None if got < 0 else got

    def recall_nearest(self, pattern: ArrayLike) -> tuple[PatternId, float]:
        """Nearest recall: (id, match score in [0, 1]) for any pattern (S floats).

        Raises ValueError if nothing is stored. The first call after a store builds the GN
        arrays (a vectorised pass over the stored patterns); they hold nothing new.
        """
        ids, scores = self._recall_nearest_codes_many(quantise(self._check_row(pattern))[None])
        return int(ids[0]), float(scores[0])

    def recall_many(self, patterns: ArrayLike) -> np.ndarray:
        """Exact recall of (m, S) patterns: ids (m,) int64, -1 where recall fails."""
        return self._recall_codes_many(quantise(self._check_rows(patterns)))

    def recall_nearest_many(self, patterns: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Nearest recall of (m, S) patterns: ids (m,) int64 and scores (m,) float64."""
        return self._recall_nearest_codes_many(quantise(self._check_rows(patterns)))

    def pattern(self, pattern_id: PatternId) -> np.ndarray:
        """The stored pattern with this id, (S,) float64 (codes / 10)."""
        if not 0 <= pattern_id < self._n_patterns:
            raise ValueError(f"pattern id {pattern_id} must be in [0, {self._n_patterns})")
        return self._table()[pattern_id] / _SCALE

    def _recall_codes_many(self, codes: np.ndarray) -> np.ndarray:
        """Exact recall of integer codes (m, S): ids (m,) int64, -1 where recall fails."""
        return self._find(codes)[0]

    def _recall_nearest_codes_many(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest recall of integer codes (m, S): ids (m,) int64, scores (m,) float64."""
        if self._n_patterns == 0:
            raise ValueError("nearest recall needs at least one stored pattern")
        codes = np.asarray(codes, dtype=np.int64)
        m = len(codes)
        ids = np.empty(m, dtype=np.int64)
        agree = np.empty(m, dtype=np.int64)
        if m:
            g = self._graph_arrays()
            _nearest.nearest_walk(self._padded(codes), self._width, g.gvals, g.gslots, g.goff,
                                  g.keys, g.nodes, g.koff, g.starts, g.soff, g.gnodes, g.greps,
                                  g.wlo, g.whi, g.patterns, self._size, ids, agree)
        return ids, agree / self._size

    def _find(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows of codes (m, S) among the stored patterns: (ids, -1 if absent; positions in
        the order)."""
        m = len(codes)
        ids = np.empty(m, dtype=np.int64)
        pos = np.empty(m, dtype=np.int64)
        if self._n_patterns == 0:
            ids.fill(-1)
            pos.fill(0)
        elif m:
            _kernels.find_rows(self._table(), self._order, codes, ids, pos)
        return ids, pos

    # -- reporting --------------------------------------------------------------------------

    def stats(self) -> HGNStats:
        """Counts and bytes of the memory. Builds the GN arrays if nearest recall has not (and
        keeps them only if it has): O(patterns * S**2)."""
        g = self._graph if self._graph is not None else _Graph(self._padded(self._table()))
        values = tuple(int(g.goff[c + 1] - g.goff[c]) for c in range(self._width))
        gns = tuple(sum(values[layer: self._width - layer]) for layer in range(self._layers))
        per = np.diff(g.koff)
        bounds = np.cumsum([0] + [self._width - 2 * layer for layer in range(self._layers)])
        entries = tuple(int(per[a:b].sum()) for a, b in zip(bounds[:-1], bounds[1:]))
        size = self._table().nbytes + self._order.nbytes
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
        """Stored patterns as codes, (patterns, S), id order, in the smallest integer dtype
        that holds them."""
        if self._pattern_table is None:
            table = (np.concatenate(self._chunks) if self._chunks
                     else np.empty((0, self._size), dtype=np.int64))
            self._pattern_table = _smallest(table)
            self._chunks = [self._pattern_table]
        return self._pattern_table

    def _share(self, table: np.ndarray, order: np.ndarray) -> None:
        """Hold `table` and `order`, equal to the own (views of arrays stacked with other
        HGNs'), instead of the own."""
        assert table.shape == (self._n_patterns, self._size) and order.shape == (len(table),)
        self._pattern_table = table
        self._chunks = [table]
        self._order = order

    def _padded(self, codes: np.ndarray) -> np.ndarray:
        """Codes (m, S) with the dummy column of an even S, int64."""
        codes = np.asarray(codes, dtype=np.int64)
        if self._width == self._size:
            return codes
        return np.hstack([codes, np.full((len(codes), 1), _PAD, dtype=np.int64)])

    def _graph_arrays(self) -> _Graph:
        if self._graph is None:
            self._graph = _Graph(self._padded(self._table()))
        return self._graph


class _Graph:
    """The GNs and bias arrays of an HGN as flat numpy arrays, derived from its patterns, with
    what nearest recall needs beyond them (see `_nearest.nearest_walk` for the layout).

    table: (patterns, width) padded codes in id order. One vectorised pass, as storing them one
    after another would number slots and nodes: in order of first occurrence. Raises
    ValueError if a column holds 2**21 GNs or nodes (checked columns first, then layer by
    layer, as `store` reports it). O(patterns * width**2) time.
    """

    def __init__(self, table: np.ndarray) -> None:
        n, width = table.shape
        self.patterns = table
        slots = np.empty((n, width), dtype=np.int64)
        gvals, gslots = [], []
        for c in range(width):
            values, first, inv = np.unique(table[:, c], return_index=True, return_inverse=True)
            if len(values) >= _LIMIT:
                raise ValueError(f"HGN capacity exceeded: column {c} would hold {len(values)} "
                                 f"values (the limit is {_LIMIT - 1})")
            rank = _first_ranks(first)
            slots[:, c] = rank[inv.ravel()]
            gvals.append(values)
            gslots.append(rank)
        keys, nodes, starts, gnodes, greps, wlo, whi = [], [], [], [], [], [], []
        ids = slots
        n_below = [len(v) for v in gvals]  # centres: GN slots at the base, else nodes below
        lo = list(range(width))
        hi = list(range(width))
        for layer in range((width + 1) // 2):
            base = layer == 0
            k = _layer_keys(ids, base=base)
            centres = ids if base else ids[:, 1:-1]
            m = k.shape[1]
            nxt = np.empty_like(k)
            new_lo, new_hi, counts = [], [], []
            for j in range(m):
                uk, first, inv = np.unique(k[:, j], return_index=True, return_inverse=True)
                if len(uk) >= _LIMIT:
                    raise ValueError(f"HGN capacity exceeded: layer {layer} column {layer + j} "
                                     f"would hold {len(uk)} entries (the limit is "
                                     f"{_LIMIT - 1})")
                rank = _first_ranks(first)
                nxt[:, j] = rank[inv.ravel()]
                keys.append(uk)
                nodes.append(rank)
                rep = np.empty_like(first)
                rep[rank] = first  # node -> the first pattern through it
                centre = centres[rep, j]
                order = np.lexsort((np.arange(len(rep)), centre))
                n_centres = n_below[j] if base else n_below[j + 1]
                starts.append(np.searchsorted(centre[order], np.arange(n_centres + 1)))
                gnodes.append(order)
                greps.append(rep[order])
                if base:
                    a, b = max(j - 1, 0), min(j + 1, width - 1)
                else:
                    a = lo[j] if j > 0 else lo[j + 1]
                    b = hi[j + 2] if j < m - 1 else hi[j + 1]
                wlo.append(a)
                whi.append(b + 1)
                new_lo.append(a)
                new_hi.append(b)
                counts.append(len(uk))
            lo, hi, n_below = new_lo, new_hi, counts
            ids = nxt
        self.gvals = np.concatenate(gvals).astype(np.int64)
        self.gslots = np.concatenate(gslots).astype(np.int32)
        self.goff = _offsets(gvals)
        self.keys = np.concatenate(keys).astype(np.int64)
        self.nodes = np.concatenate(nodes).astype(np.int32)
        self.koff = _offsets(keys)
        self.starts = np.concatenate(starts).astype(np.int32)
        self.soff = _offsets(starts)
        self.gnodes = np.concatenate(gnodes).astype(np.int32)
        self.greps = np.concatenate(greps).astype(np.int32)
        self.wlo = np.array(wlo, dtype=np.int64)
        self.whi = np.array(whi, dtype=np.int64)


def _offsets(arrays: list[np.ndarray]) -> np.ndarray:
    return np.cumsum([0] + [len(a) for a in arrays]).astype(np.int64)


def _first_ranks(first: np.ndarray) -> np.ndarray:
    """rank[u]: the number of the u-th sorted distinct key, keys numbered in order of first
    occurrence (`first`: each key's first row)."""
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank


def _lexorder(rows: np.ndarray) -> np.ndarray:
    """Row indices of (m, k) integer rows in lexicographic order (column 0 first)."""
    if rows.shape[1] == 0:
        return np.arange(len(rows))
    return np.lexsort(rows.T[::-1])


def _smallest(a: np.ndarray) -> np.ndarray:
    """Integer array `a` in the smallest of int16, int32, int64 that holds it (C order)."""
    lo, hi = (int(a.min()), int(a.max())) if a.size else (0, 0)
    for dtype in (np.int16, np.int32):
        info = np.iinfo(dtype)
        if info.min <= lo and hi <= info.max:
            return np.ascontiguousarray(a, dtype=dtype)
    return np.ascontiguousarray(a, dtype=np.int64)


def _unique_rows(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct rows of (m, k) integers in first-occurrence order.

    Returns (rows (u, k), inverse (m,) with codes == rows[inverse], first (u,) row indices);
    rows is `codes` itself when its rows are distinct. Sorting rows as opaque bytes is about
    four times faster than numpy's unique(axis=0).
    """
    codes = np.ascontiguousarray(codes)
    m, k = codes.shape
    if m == 0:
        return codes, np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    if k == 0:
        return codes[:1], np.zeros(m, dtype=np.int64), np.zeros(1, dtype=np.int64)
    view = codes.view(np.dtype((np.void, codes.itemsize * k))).ravel()
    _, first, inverse = np.unique(view, return_index=True, return_inverse=True)
    if len(first) == m:  # all distinct: inverse is the rank of each row's bytes
        return codes, np.arange(m), np.arange(m)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    first = first[order]
    return codes[first], rank[inverse.ravel()], first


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
