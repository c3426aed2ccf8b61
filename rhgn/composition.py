"""R-HGN: HGNs over the parts of an observation, probability tuples and an upper HGN (DHGN style).

Training (`fit`) stores each part of every pattern in that part's HGN and counts, per pattern id,
how often each environment label produced it; the counts normalised are the part's probability
tuples. Each training pattern then gives the upper HGN a pattern of one component per part: the
most probable label (argmax of the tuple; a tie goes to the first label) of each part's id. The
upper HGN has its own tuples, counted the same way.

Prediction (`predict_proba`): recall every part. If all parts recall, recall the upper HGN on
their argmax labels; if it recalls, the prediction is its tuple. Otherwise the prediction is the
mean of the tuples of the parts that recalled, and if none did there is no prediction (None).

Modes: "exact" recalls parts the paper's way (any value or entry never stored fails the part);
"nearest" recalls parts with `HGN.recall_nearest`, which always answers, so a prediction always
exists; "fallback" recalls each part exactly and only a part whose exact recall fails nearest (a
stored sub-pattern keeps its exact tuple; an unseen one, such as a source-to-sink distance never
met in training, still gives the closest stored one's); "snap" replaces each component's value
never seen in training by the nearest value that component took in training (of two equally
near, the lower), then recalls every part exactly. The upper HGN is recalled exactly in both modes: its components are labels, for which
"the nearest value" means nothing, and a failed upper recall has a defined fallback.

Recall is a pure function of the pattern once trained. `predict_proba_many` recalls a batch in
exact and snap modes with one compiled call (quantise, bin, snap, recall every part, compose),
in the other modes part by part; `predict_proba` caches its predictions, exactly: the key is the pattern's float64
bytes, so only an identical pattern hits.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from rhgn.tables import (
    RHGNStats,
    _check_labels,
    _check_parts,
    _check_quanta,
    _check_uncertain,
    _count,
    _label_indices,
    _label_type,
    _model_stats,
    _normalise,
    _offsets,
    _part_labels,
    _tuple_tables,
)

from . import _kernels
from .hgn import HGN, QUANTUM, _smallest, quantise
from .persist import load_rhgn, save_rhgn
from .stream import PredictStream

__all__ = ["DEFAULT_PARTS", "MODES", "RHGN", "RHGNStats"]

Label = str

DEFAULT_PARTS: tuple[tuple[int, ...], ...] = (
    tuple(range(0, 21)),   # network: neighbourhood, ids, window counts, jamming, noise state
    tuple(range(21, 34)),  # packets: held, neighbours' has >= 1 / is full
    tuple(range(34, 49)),  # distance: distances and signal strengths (0.1), wall distance
)
"""Parts of the 49-component observation (DESIGN 4.9): network 0-20, packets 21-33, distance
34-48."""

MODES = ("exact", "nearest", "fallback", "snap")
#: How the parts' recalls become one prediction: "upper" (the DHGN upper HGN over the parts'
#: most probable labels, falling back to the mean) or "mean" (the mean of the parts' tuples).
COMPOSE = ("upper", "mean")
#: What a pattern predicts when some of its parts do not recall: the mean of the parts that did
#: ("mean"), or nothing ("none": the paper's exact recall, where NONE propagates upward).
PARTIAL = ("mean", "none", "fallback")

_MISS = object()  # cache sentinel: None is a cached "no prediction"
_NO_CODES = _kernels.NO_CODES  # no last batch (predict_proba_many's memo)


class RHGN:
    """R-HGN classifier over patterns of `n_components` numbers (49 for the observation).

    labels: the environment labels, in the order of the tuples' entries (k of them).
    parts: component indices of each part (each non-empty, no repeats); `n_components` is the
        largest index + 1 and every pattern has exactly that many components.
    mode: "exact", "nearest", "fallback" or "snap" (see the module docstring).
    compose: "upper" (the paper's DHGN: an upper HGN over the parts' most probable labels) or
        "mean" (the mean of the parts' tuples: a part whose tuple is nearly flat, such as one
        that sees the same state in every environment, then weighs in as the near-flat tuple
        it is instead of as its argmax label). Kept in the model file.
    cache_size: predictions `predict_proba` keeps for repeated patterns (0 disables the
        cache; `predict_proba_many` does not use it). The cache is emptied when full: recall is
        exact, so clearing costs time, never correctness.
    quanta: per component, the width of its comparison bins, a positive multiple of 0.1 (None:
        0.1 everywhere). Width q = k·0.1 compares ``floor(round(10·v) / k)``, the bins
        [b·q, (b+1)·q); the sentinel −1 stays its own bin (docs/rhgn.md). Kept in the model file.
    partial: "mean" (a pattern some of whose parts fail predicts the mean of the parts that
        recalled), "none" (it predicts nothing, as when no part recalls: the caller keeps what
        it had) or "fallback" (it predicts the mean, as "mean" does, and `predict_proba_many`
        reports it as not complete: the R-HGN controller then counts it only where it has no
        complete tuple, docs/rhgn.md). Kept in the model file.
    uncertain: per part, a share in [0, 1): where the part's most probable label holds less
        of its tuple, the upper HGN sees the label k ("uncertain") for it instead, in training
        and in recall (None: never; docs/rhgn.md). Kept in the model file.
    """

    def __init__(self, labels: Sequence[Label], parts: Sequence[Sequence[int]] = DEFAULT_PARTS,
                 mode: str = "exact", cache_size: int = 1 << 17, compose: str = "upper",
                 quanta: Sequence[float] | None = None, partial: str = "mean",
                 uncertain: Sequence[float] | None = None) -> None:
        self._labels = _check_labels(labels)
        if partial not in PARTIAL:
            raise ValueError(f"partial {partial!r} must be one of {', '.join(PARTIAL)}")
        self._partial = partial
        self._parts = _check_parts(parts)
        if compose not in COMPOSE:
            raise ValueError(f"compose {compose!r} must be one of {', '.join(COMPOSE)}")
        self._compose = compose
        if mode not in MODES:
            raise ValueError(f"mode {mode!r} must be one of {', '.join(MODES)}")
        if int(cache_size) != cache_size or cache_size < 0:
            raise ValueError(f"cache_size {cache_size!r} must be an integer >= 0")
        self._mode = mode
        self._cache_size = int(cache_size)
        self._width = 1 + max(max(p) for p in self._parts)
        # Contiguous parts are sliced, others gathered: slicing a list is the faster of the two.
        self._slices = [slice(p[0], p[-1] + 1) if p == tuple(range(p[0], p[-1] + 1)) else None
                        for p in self._parts]
        self._steps = _check_quanta(quanta, self._width)
        self._coarse = bool((self._steps > 1).any())
        self._uncertain = _check_uncertain(uncertain, len(self._parts))
        self._reset()

    def _reset(self) -> None:
        k = len(self._labels)
        self._hgns = [HGN(len(p)) for p in self._parts]
        self._upper = HGN(len(self._parts))
        self._counts = [np.zeros((0, k), dtype=np.int64) for _ in self._parts]
        self._upper_counts = np.zeros((0, k), dtype=np.int64)
        self._upper_tuples = np.zeros((0, k))
        self._flat_argmax = np.zeros(0, dtype=_label_type(len(self._labels)))
        self._slots = np.zeros(0, np.int32)     # the parts' hash tables (`_finish`)
        self._flat_tuples = np.zeros((0, k))   # the parts' distinct tuples (`_finish`)
        self._tuple_index = np.zeros(0, np.int32)   # per stacked id: its row in _flat_tuples
        self._weights = np.ones(k)          # label weights of the tuples (fit's ``balance``)
        self._fitted = False
        self._cache: dict[bytes, np.ndarray | None] = {}

    # -- properties -------------------------------------------------------------------------

    @property
    def labels(self) -> tuple[Label, ...]:
        """Environment labels, the order of each tuple's entries."""
        return self._labels

    @property
    def parts(self) -> tuple[tuple[int, ...], ...]:
        """Component indices of each part."""
        return self._parts

    @property
    def compose(self) -> str:
        """How the parts' recalls are combined: "upper" or "mean"."""
        return self._compose

    @property
    def partial(self) -> str:
        """What a pattern with a failed part predicts: "mean" of the others, "none", or
        "fallback" (the mean, reported as not complete)."""
        return self._partial

    @property
    def mode(self) -> str:
        """Recall mode of the parts: "exact" or "nearest"."""
        return self._mode

    @property
    def uncertain(self) -> tuple[float, ...]:
        """Per part, the share below which its most probable label is "uncertain" for the upper
        HGN (label index k, one past the last); 0: always its most probable label."""
        return self._uncertain

    @property
    def n_components(self) -> int:
        """Components per pattern."""
        return self._width

    @property
    def quanta(self) -> tuple[float, ...]:
        """Each component's bin width (0.1: the observation's resolution)."""
        return tuple(round(int(k) * QUANTUM, 10) for k in self._steps)

    def _coarsen(self, codes: np.ndarray, cols: slice | list[int] | None = None) -> np.ndarray:
        """Codes of the columns ``cols`` (all by default) in their quanta's bins, in place."""
        if self._coarse:
            steps = self._steps if cols is None else self._steps[cols]
            np.floor_divide(codes, steps, out=codes)
        return codes

    # -- training ---------------------------------------------------------------------------

    def fit(self, patterns: ArrayLike, labels: Sequence[Label] | np.ndarray,
            groups: ArrayLike | None = None, balance: bool = False, cap: int = 1) -> RHGN:
        """Train from scratch on (n, n_components) patterns and their n labels; return self.

        Values are floats on the 0.1 grid as the observation gives them (quantised to integer
        codes round(v * 10)). Duplicate patterns are stored once and counted by label.

        ``groups`` (n,) integers, optional: the training run (or any unit) each pattern came
        from. Given, a pattern is counted once per group that produced it (*presence*
        counting: a tuple is the share of each label's runs in which the pattern was seen)
        instead of once per occurrence, so a run that sits in one state for tens of thousands
        of steps (a swarm stuck at a wall) weighs no more than one that passed through it.
        ``cap`` (with ``groups``): count a pattern up to ``cap`` times per group (1: presence;
        larger: a pattern's frequency within a run counts, but a run that repeats one state
        for longer than ``cap`` occurrences adds nothing more). The upper HGN is counted the
        same way.

        ``balance``: weigh each label's counts by 1 / (its number of training patterns), scaled
        so the largest weight is 1: the
        tuple is then P(label | pattern) under equal label priors, instead of priors in
        proportion to how many patterns each label's runs happened to produce (an environment
        whose runs fail and last all T steps would otherwise outweigh one whose runs finish).
        The counts stay integers; the weights are kept in the model file (``label_weights``).

        Cost: O(n log n) per GN position, vectorised; the GN memory grows with the distinct
        patterns, O(distinct * S**2) entries per part. If fit raises, the model is untrained.
        """
        x = np.asarray(patterns, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self._width:
            raise ValueError(f"patterns shape {x.shape} must be (n, {self._width})")
        y = _label_indices(self._labels, labels, len(x))
        if len(x) == 0:
            raise ValueError("fit needs at least one pattern")
        g = None
        if int(cap) != cap or cap < 1:
            raise ValueError(f"cap {cap!r} must be an integer >= 1")
        if groups is not None:
            g = np.asarray(groups)
            if g.shape != (len(x),) or not np.issubdtype(g.dtype, np.integer):
                raise ValueError(f"groups shape {g.shape} must be ({len(x)},) integers")
        self._reset()                     # label weights back to 1
        k = len(self._labels)
        if balance:
            totals = np.bincount(y, minlength=k).astype(float)   # training patterns per label
            w = np.where(totals > 0, 1.0 / np.maximum(totals, 1.0), 0.0)
            self._weights = w / w.max()
        part_ids = []
        for i, part in enumerate(self._parts):
            cols = self._slices[i] if self._slices[i] else list(part)
            codes = self._coarsen(quantise(x[:, cols]), cols)
            ids = self._hgns[i]._store_codes(codes)
            part_ids.append(ids)
            self._counts[i] = _smallest(_count(ids, y, len(self._hgns[i]), k, g, cap))
        upper = np.stack([_part_labels(c * self._weights, t)[ids]
                          for c, ids, t in zip(self._counts, part_ids, self._uncertain)], axis=1)
        uid = self._upper._store_codes(upper)
        self._upper_counts = _smallest(_count(uid, y, len(self._upper), k, g, cap))
        self._finish()
        return self

    def _finish(self) -> None:
        """Derive the tuples and argmax tables from the counts and stack the parts' tables for
        the compiled recall; mark trained."""
        w = self._weights
        self._upper_tuples = _normalise(self._upper_counts * w)
        # The parts' pattern tables, orders, tuples and argmax labels, each stacked into one
        # array; the HGNs keep views of them (nothing is copied twice).
        tables = [h._table() for h in self._hgns]
        lengths = [len(t) for t in tables]
        self._coff = _offsets([len(p) for p in self._parts])
        self._cols = np.array([i for p in self._parts for i in p], dtype=np.int64)
        self._toff = _offsets([t.size for t in tables])
        self._ooff = _offsets(lengths)
        flat = np.concatenate([t.ravel() for t in tables])
        flat = flat.astype(np.result_type(*tables), copy=False)
        self._flat_table = flat
        # Row ids and labels in narrow types (docs/performance.md); hash tables for recall.
        self._flat_order = np.concatenate([h._order for h in self._hgns], dtype=np.int32)
        self._soff, self._slots = _kernels.hash_tables(flat, self._toff, self._coff, self._ooff)
        # Each distinct tuple kept once, and the counts as distinct rows (docs/performance.md).
        self._flat_tuples, self._tuple_index, self._flat_argmax, self._counts = _tuple_tables(
            self._counts, w, self._ooff, self._uncertain, _label_type(len(self._labels)))
        for i, h in enumerate(self._hgns):
            a, b = self._ooff[i], self._ooff[i + 1]
            h._share(flat[self._toff[i]: self._toff[i + 1]].reshape(tables[i].shape),
                     self._flat_order[a:b])
        self._upper_flat = np.ascontiguousarray(self._upper._table()).ravel()
        # Per component, the ascending codes it took in training ("snap" mode's values).
        values = [np.unique(t[:, j]) for t in tables for j in range(t.shape[1])]
        self._snap_vals = np.concatenate(values).astype(np.int64)
        self._snap_off = _offsets([len(v) for v in values])
        self._snap_index, self._snap_table = _kernels.snap_tables(self._snap_vals, self._snap_off)
        self._fitted = True
        self._cache = {}

    # -- prediction -------------------------------------------------------------------------

    def predict_proba(self, pattern: ArrayLike) -> np.ndarray | None:
        """The tuple for one pattern ((n_components,) floats): (k,) float64 summing to 1, or
        None if no part recalls. The array is read-only (it may be shared with the cache).

        Cost: a cache hit is one hash of the pattern's bytes; a miss is `predict_proba_many` on
        one row.
        """
        x = np.asarray(pattern, dtype=np.float64)
        if x.shape != (self._width,):
            raise ValueError(f"pattern shape {x.shape} must be ({self._width},)")
        if not self._fitted:
            raise ValueError("RHGN is not trained: call fit() or RHGN.load() first")
        key = x.tobytes()
        hit = self._cache.get(key, _MISS)
        if hit is not _MISS:
            return hit  # type: ignore[return-value]
        proba, failed = self._predict_codes(self._coarsen(quantise(x)[None, :]))
        result = None if failed[0] else proba[0]
        if result is not None:
            result.flags.writeable = False
        self._remember(key, result)
        return result

    def predict_proba_many(self, patterns: ArrayLike, memo: dict | None = None,
                           complete: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Tuples for (n, n_components) patterns: (proba (n, k) float64, failed (n,) bool).

        failed[i] is True where there is no prediction; those rows of proba are NaN. Each part
        HGN recalls the batch in one call (exact: a binary search per row), then the upper HGN
        the rows whose parts all recalled. Equal, row for row, to `predict_proba`.

        memo: a dict the caller keeps for a stream of batches (one per simulation, say; start
        it empty). It holds the last batch's codes and part ids, and a part of row i equal to
        the same part of row i of the last batch is not recalled again: agents whose
        observation barely changes from one step to the next cost a comparison instead of a
        search. Results are the same with or without it.

        complete: an (n,) bool array to fill with whether every part of row i recalled (the
        rows "fallback" composes from some parts only are False there).
        """
        x = np.asarray(patterns, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self._width:
            raise ValueError(f"patterns shape {x.shape} must be (n, {self._width})")
        if not self._fitted:
            raise ValueError("RHGN is not trained: call fit() or RHGN.load() first")
        x = np.ascontiguousarray(x)
        codes = np.empty(x.shape, dtype=np.int64)
        if self._mode not in ("exact", "snap"):
            if not _kernels.quantise_rows(x, codes):
                quantise(x)  # raises, naming the value
            return self._predict_codes(self._coarsen(codes), memo, complete)
        # Exact and snap: quantise, bin, snap, recall and compose in one compiled call.
        n = len(x)
        ids = np.empty((len(self._parts), n), dtype=np.int64)
        last, last_ids = self._memo_arrays(memo, codes, ids)
        proba = np.empty((n, len(self._labels)))
        failed = np.empty(n, dtype=np.bool_)
        pre, post = self._rows_args()
        if not _kernels.predict_rows(x, _kernels.NO_ROWS, *pre, last, last_ids, codes, ids,
                                     *post, proba, failed, self._complete_out(complete, n)):
            quantise(x)  # raises, naming the value
        return self._finish_batch(memo, codes, ids, proba, failed)

    def _rows_args(self) -> tuple[tuple, tuple]:
        """`_kernels.predict_rows`' model arguments: those before the batch's memo and
        buffers, and those between them and the outputs (the model's arrays and flags)."""
        return ((self._steps, self._coarse, self._mode == "snap", self._cols, self._snap_vals,
                 self._snap_off, self._snap_index, self._snap_table, self._coff,
                 self._flat_table, self._toff, self._slots, self._soff, self._ooff),
                (self._flat_tuples, self._tuple_index, self._flat_argmax,
                 self._compose == "upper",
                 self._upper_flat, self._upper._order, self._upper_tuples,
                 self._partial == "none"))

    def stream(self, n: int) -> PredictStream:
        """A `PredictStream` of (n, n_components) batches: `predict_proba_many` with a memo and
        ``complete``, its arrays kept from call to call (a simulation's per-step call)."""
        if not self._fitted:
            raise ValueError("RHGN is not trained: call fit() or RHGN.load() first")
        return PredictStream(self, n)

    @staticmethod
    def _complete_out(complete: np.ndarray | None, n: int) -> np.ndarray:
        """The caller's ``complete`` array, checked, or a scratch one."""
        if complete is None:
            return np.empty(n, dtype=np.bool_)
        if complete.shape != (n,) or complete.dtype != np.bool_:
            raise ValueError(f"complete must be an ({n},) bool array")
        return complete

    @staticmethod
    def _memo_arrays(memo: dict | None, codes: np.ndarray,
                     ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last batch's codes and part ids from ``memo`` if they match this batch's shapes,
        else empty arrays (no part is taken from them)."""
        last = memo.get("codes", _NO_CODES) if memo is not None else _NO_CODES
        last_ids = memo.get("ids", _NO_CODES) if memo is not None else _NO_CODES
        if last.shape != codes.shape or last_ids.shape != ids.shape:
            return _NO_CODES, _NO_CODES
        return last, last_ids

    def _finish_batch(self, memo: dict | None, codes: np.ndarray, ids: np.ndarray,
                      proba: np.ndarray, failed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keep the batch in ``memo`` (`_kernels.compose` has already left a row some part of
        which failed without a prediction where ``partial="none"``)."""
        if memo is not None:
            memo["codes"], memo["ids"] = codes, ids
        return proba, failed

    def _predict_codes(self, codes: np.ndarray, memo: dict | None = None,
                       complete: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """`predict_proba_many` on integer codes (n, n_components) int64 (no cache).

        ``codes`` is the caller's own array (both callers quantise into a fresh one): snap mode
        overwrites it in place with the snapped codes, which the memo then keeps.

        Exact mode recalls every part of every row in one compiled call; the tuples are then
        composed in another (`_kernels.compose`: the mean of the found tuples is what np.mean
        over them gives, to the bit; tests/test_rhgn_kernels.py checks it).
        """
        n, k = len(codes), len(self._labels)
        ids = np.empty((len(self._parts), n), dtype=np.int64)
        last, last_ids = self._memo_arrays(memo, codes, ids)
        if self._mode == "snap":
            _kernels.snap_rows(codes, self._cols, self._snap_vals, self._snap_off)
        if self._mode in ("exact", "snap"):
            _kernels.exact_ids(codes, self._cols, self._coff, self._flat_table, self._toff,
                               self._slots, self._soff, last, last_ids, ids)
        else:
            for i, (hgn, part, sl) in enumerate(zip(self._hgns, self._parts, self._slices)):
                sub = codes[:, sl] if sl is not None else codes[:, list(part)]
                rows = np.arange(n)
                if last is not _NO_CODES:  # parts unchanged since the last batch keep their id
                    ids[i] = last_ids[i]
                    rows = np.flatnonzero((sub != (last[:, sl] if sl is not None
                                                   else last[:, list(part)])).any(axis=1))
                sub = sub[rows]
                if self._mode == "nearest":
                    ids[i, rows] = hgn._recall_nearest_codes_many(sub)[0]
                else:
                    got = hgn._recall_codes_many(sub)
                    miss = np.flatnonzero(got < 0)
                    if len(miss):
                        got[miss] = hgn._recall_nearest_codes_many(sub[miss])[0]
                    ids[i, rows] = got
        proba = np.empty((n, k))
        failed = np.empty(n, dtype=np.bool_)
        _kernels.compose(ids, self._ooff, self._flat_tuples, self._tuple_index,
                         self._flat_argmax, self._compose == "upper", self._upper_flat,
                         self._upper._order, self._upper_tuples, self._partial == "none", proba,
                         failed, self._complete_out(complete, n))
        return self._finish_batch(memo, codes, ids, proba, failed)

    def _remember(self, key: bytes, result: np.ndarray | None) -> None:
        if self._cache_size == 0:
            return
        if len(self._cache) >= self._cache_size:
            self._cache.clear()  # a full clear keeps the bound at O(1) amortised, no bookkeeping
        self._cache[key] = result

    def clear_cache(self) -> None:
        """Forget cached predictions (results do not change; the next recalls are slower)."""
        self._cache = {}

    # -- reporting --------------------------------------------------------------------------

    def stats(self) -> RHGNStats:
        """GNs, entries and bytes per part and layer, and of the upper HGN."""
        return _model_stats(self)

    # -- model files ------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> None:
        """Write the trained model to `path` (npz: integer arrays and a JSON header).

        An HGN's memory is a deterministic function of the distinct patterns it stored, in the
        order first stored, so the file holds those (as integer codes) with their label counts,
        for each part and for the upper HGN; `load` stores them again and gets the same GNs,
        entries and ids. This is a fraction of the size of the bias arrays themselves.
        """
        save_rhgn(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike, mode: str | None = None,
             cache_size: int = 1 << 17) -> RHGN:
        """Read a model written by `save`. mode: None keeps the saved mode.

        Raises ModelFileError (one line naming the file and the problem) for a file that is
        missing, truncated, altered, of another format version, or inconsistent.
        """
        return load_rhgn(cls, path, mode, cache_size)
