"""The composition's count tables and argument checks: pattern-id x label counts, their
normalisation into probability tuples, part offsets, and the label and part rules."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .hgn import HGNStats, _unique_rows

__all__: list[str] = []   # helpers of rhgn.composition

Label = str


def _count(ids: np.ndarray, labels: np.ndarray, n_ids: int, k: int,
           groups: np.ndarray | None = None, cap: int = 1) -> np.ndarray:
    """Label counts per id: (n_ids, k) int64; with ``groups``, each (group, id, label) at most
    ``cap`` times."""
    key = ids.astype(np.int64) * k + labels
    if groups is None:
        return np.bincount(key, minlength=n_ids * k).reshape(n_ids, k)
    # Distinct (group, key) pairs and how often each occurs, capped.
    pairs, times = np.unique(np.stack([groups.astype(np.int64), key], axis=1), axis=0,
                             return_counts=True)
    return np.bincount(pairs[:, 1], weights=np.minimum(times, cap),
                       minlength=n_ids * k).astype(np.int64).reshape(n_ids, k)


def _distinct(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of an (n, k) array, read-only, in order of first occurrence (compared
    as bytes: `rhgn.hgn._unique_rows`), and an (n,) int32 index: ``a`` equals ``rows[index]``,
    to the bit."""
    rows, inverse, _ = _unique_rows(a)
    rows = rows.view()
    rows.flags.writeable = False
    return rows, inverse.astype(np.int32)


class _CountTable:
    """A part's label counts (n, k) once trained, kept as rows of the distinct count rows of all
    parts and an int32 index (the shipped model's 222,443 ids have 4,971 distinct count rows:
    0.9 MB instead of 5.1 MB). ``np.asarray`` gives the table back; ``len`` and ``nbytes`` are
    the kept form's (the shared rows counted in every part)."""

    def __init__(self, rows: np.ndarray, index: np.ndarray) -> None:
        self.rows, self.index = rows, index

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        table = self.rows[self.index]
        return table if dtype is None else table.astype(dtype)

    def __len__(self) -> int:
        return len(self.index)

    @property
    def nbytes(self) -> int:
        return self.rows.nbytes + self.index.nbytes


def _tuple_tables(counts: Sequence[Any], weights: np.ndarray, ooff: np.ndarray,
                  thresholds: Sequence[float], label_type: type
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[_CountTable]]:
    """The stacked tables of the parts' counts (each (n_i, k), ids in order; part i's rows
    from ooff[i]): the distinct tuples, each id's row among them (int32), each id's upper-HGN
    label (`_part_labels` with the part's threshold), and the counts as `_CountTable`s.

    Every row's tuple and label depend on its counts alone, so they are computed once per
    distinct count row, with the arithmetic `_normalise` and `_part_labels` use on the whole
    table: the values are the same to the bit, without the (ids, k) float64 tables."""
    stacked = np.concatenate([np.asarray(c) for c in counts])
    rows, index = _distinct(stacked)
    del stacked
    weighted = rows * weights
    labels = [_part_labels(weighted, t).astype(label_type) for t in thresholds]
    tuples, of_row = _distinct(_normalise(weighted))
    argmax = np.concatenate([labels[i][index[ooff[i]: ooff[i + 1]]]
                             for i in range(len(thresholds))])
    tables = [_CountTable(rows, index[ooff[i]: ooff[i + 1]]) for i in range(len(thresholds))]
    return tuples, of_row[index], argmax, tables


def _offsets(lengths: Sequence[int]) -> np.ndarray:
    return np.cumsum([0, *lengths]).astype(np.int64)


def _label_type(k: int) -> type:
    """The narrowest integer type of a label index among k labels."""
    return np.int8 if k <= 127 else np.int16 if k <= 32767 else np.int32


def _normalise(counts: np.ndarray, in_place: bool = False) -> np.ndarray:
    """Rows of counts divided by their sums, read-only (n, k) float64 (in_place: counts is
    float64 and becomes the result). The ids are dense 0 .. n-1, so this array is the
    id -> tuple hash table (a perfect hash)."""
    if in_place:
        counts /= counts.sum(axis=1, keepdims=True)
        counts.flags.writeable = False
        return counts
    tuples = counts / counts.sum(axis=1, keepdims=True)
    tuples.flags.writeable = False
    return tuples


def _label_indices(known: Sequence[Label], labels: Sequence[Label] | np.ndarray,
                   n: int) -> np.ndarray:
    """(n,) int64 index into ``known`` of each of the n training ``labels`` (ValueError naming a
    label the model does not have)."""
    names = np.asarray(labels, dtype=object) if not isinstance(labels, np.ndarray) else labels
    if names.shape != (n,):
        raise ValueError(f"labels shape {names.shape} must be ({n},), one per pattern")
    values, inverse = np.unique(names.astype(str), return_inverse=True)
    index = {name: i for i, name in enumerate(known)}
    unknown = [v for v in values.tolist() if v not in index]
    if unknown:
        raise ValueError(f"label {unknown[0]!r} is not one of the model's labels {list(known)}")
    return np.array([index[v] for v in values.tolist()], dtype=np.int64)[inverse.ravel()]


def _check_labels(labels: Sequence[Label]) -> tuple[Label, ...]:
    if isinstance(labels, str):
        raise ValueError(f"labels {labels!r} must be a sequence of label names, not one string")
    out = tuple(labels)
    if not out or not all(isinstance(name, str) and name for name in out):
        raise ValueError(f"labels {list(out)!r} must be one or more non-empty strings")
    if len(set(out)) != len(out):
        raise ValueError(f"labels {list(out)!r} must be distinct")
    return out


def _check_parts(parts: Sequence[Sequence[int]]) -> tuple[tuple[int, ...], ...]:
    out = tuple(tuple(int(i) for i in p) for p in parts)
    if not out:
        raise ValueError("parts must hold at least one part")
    for n, p in enumerate(out):
        if not p or min(p) < 0 or len(set(p)) != len(p):
            raise ValueError(f"parts[{n}] {list(p)} must be distinct component indices >= 0")
        if any(int(i) != i for i in parts[n]):
            raise ValueError(f"parts[{n}] must hold integers")
    return out


def quantum_steps(q: object) -> int:
    """The bin width ``q`` (a positive multiple of 0.1 up to 1e6) in units of 0.1; ValueError
    naming the rule otherwise. The one check of a width, for the model and for ``desim train``."""
    ok = (not isinstance(q, bool) and isinstance(q, (int, float, np.integer, np.floating))
          and bool(np.isfinite(q)) and 0 < q <= 1e6)
    k = round(float(q) / 0.1) if ok else 0
    if k < 1 or abs(k * 0.1 - float(q)) > 1e-9 * max(1.0, float(q)):
        raise ValueError(f"{q!r} must be a positive multiple of 0.1 up to 1e6")
    return k


def _check_quanta(quanta: Sequence[float] | None, width: int) -> np.ndarray:
    """(width,) int64 bin widths in units of 0.1 from ``quanta`` (None: all 1)."""
    if quanta is None:
        return np.ones(width, np.int64)
    if isinstance(quanta, (str, bytes)) or not hasattr(quanta, "__len__") or len(quanta) != width:
        raise ValueError(f"quanta must be {width} numbers, one per component")
    steps = np.ones(width, np.int64)
    for j, q in enumerate(quanta):
        try:
            steps[j] = quantum_steps(q)
        except ValueError as err:
            raise ValueError(f"quanta[{j}]: {err}") from None
    return steps


def _check_uncertain(uncertain: Sequence[float] | None, n_parts: int) -> tuple[float, ...]:
    """Per-part thresholds of the uncertain label: None (all 0), or n_parts numbers in [0, 1)."""
    if uncertain is None:
        return (0.0,) * n_parts
    values = tuple(uncertain)
    if len(values) != n_parts or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < 1
            for v in values):
        raise ValueError(f"uncertain {list(values)!r} must be {n_parts} numbers in [0, 1), "
                         "one per part")
    return tuple(float(v) for v in values)


def _part_labels(weighted: np.ndarray, threshold: float) -> np.ndarray:
    """(n,) label index per row of a part's weighted counts (n, k): the most probable label
    (the first maximum), or k where that label's share of the row is below ``threshold``."""
    labels = np.argmax(weighted, axis=1)
    if threshold > 0:
        top = weighted[np.arange(len(labels)), labels]
        labels = np.where(top >= threshold * weighted.sum(axis=1), labels, weighted.shape[1])
    return labels


@dataclass(frozen=True)
class RHGNStats:
    """Size of a trained R-HGN: each part's HGN (in `parts` order) and the upper HGN; tuples:
    rows of the id -> tuple tables (all parts and the upper HGN); bytes: approximate memory of
    the HGNs and the tables (float64 tuples, integer counts), excluding the recall cache."""

    parts: tuple[HGNStats, ...]
    upper: HGNStats
    tuples: int
    bytes: int


def _model_stats(model: Any) -> RHGNStats:
    """`RHGN.stats`."""
    parts = tuple(h.stats() for h in model._hgns)
    upper = model._upper.stats()
    tables = model._counts + [model._upper_counts]
    rows = sum(len(c) for c in tables)
    size = sum(p.bytes for p in parts) + upper.bytes + sum(c.nbytes for c in tables)
    size += model._flat_tuples.nbytes + model._tuple_index.nbytes + model._upper_tuples.nbytes
    size += model._flat_argmax.nbytes + model._slots.nbytes + model._snap_table.nbytes
    return RHGNStats(parts, upper, rows, size)
