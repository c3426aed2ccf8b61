"""A stream of batches of one fixed size through one model: `RHGN.predict_proba_many` with its
memo, with the per-call work that does not change from one batch to the next done once.

A simulation asks its model for the same number of agents' tuples every step. `PredictStream`
keeps the output arrays, the last batch, two code/id buffers (this batch's and the last one's,
swapped after each call) and the compiled kernel's constant arguments (the model's small int64
arrays packed into one, `_kernels.pack_ints`), so a call is one compiled call in exact and snap
modes. An agent whose pattern is the same as at the last step keeps its
tuple without being recalled again (most agents at most steps: a pattern changes when the
agent's surroundings do). Results are `predict_proba_many(x, memo, complete)`'s for the same
sequence of batches, to the bit (tests/test_rhgn_stream.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import _kernels
from .hgn import quantise

if TYPE_CHECKING:
    from .composition import RHGN

__all__ = ["PredictStream"]

class PredictStream:
    """Tuples for a stream of (n, n_components) float64 batches through ``model``.

    `predict(x)` returns (proba (n, k), failed (n,), complete (n,)) as
    ``model.predict_proba_many(x, memo, complete)`` does for a memo that has seen the earlier
    batches of this stream. The three arrays are the stream's own and are overwritten by the
    next call: copy what must outlive it. They are read-only, since the next call keeps the
    rows of agents whose pattern did not change from them.
    """

    def __init__(self, model: RHGN, n: int) -> None:
        self.model = model
        self.n = int(n)
        k, width, parts = len(model.labels), model.n_components, len(model.parts)
        self._out = (np.empty((self.n, k)), np.empty(self.n, dtype=np.bool_),
                     np.empty(self.n, dtype=np.bool_))
        self.proba, self.failed, self.complete = (_read_only(a) for a in self._out)
        self._last_x = np.empty((self.n, width))
        self._codes = [np.empty((self.n, width), np.int64) for _ in range(2)]
        self._ids = [np.empty((parts, self.n), np.int64) for _ in range(2)]
        self._memo: dict = {}     # the other modes' memo (`predict_proba_many`)
        self._compiled = model.mode in ("exact", "snap")
        (steps, coarse, snap, cols, vals, voff, sidx, stab, coff, tab, toff, slots, soff, ooff), \
            (tuples, tindex, argmax, upper, utab, uorder, utuples, whole) = model._rows_args()
        ints = _kernels.pack_ints([steps, cols, vals, voff, sidx, stab, coff, toff, soff, ooff,
                                   uorder])
        model_args = (ints, tab, slots, tuples, tindex, argmax, utab, utuples, coarse, snap, upper,
                      whole)
        self._shape = (self.n, width)
        # The compiled call's arguments after the batch: the first batch's (no last batch),
        # then by turns, writing into one pair of code/id buffers with the other as the last.
        c, i = self._codes, self._ids
        self._calls = tuple((self._last_x, *model_args, c[1 - t], i[1 - t], c[t], i[t], *self._out)
                            for t in (0, 1))
        self._turn = 0            # the buffers the next batch writes into
        self._next = (self._last_x, *model_args, _kernels.NO_CODES, _kernels.NO_CODES, c[0], i[0],
                      *self._out)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tuples of batch ``x`` ((n, n_components) float64, C-contiguous)."""
        if not self._compiled:
            proba, failed = self.model.predict_proba_many(x, self._memo, self._out[2])
            self._out[0][:] = proba
            self._out[1][:] = failed
            return self.proba, self.failed, self.complete
        if x.shape != self._shape or x.dtype != np.float64 or not x.flags.c_contiguous:
            raise ValueError(f"a batch must be a C-contiguous {self._shape} float64 array")
        if not _kernels.predict_stream(x, *self._next):
            quantise(x)  # raises, naming the value
        self._turn = t = 1 - self._turn
        self._next = self._calls[t]
        return self.proba, self.failed, self.complete


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.setflags(write=False)
    return view
