"""CSMA backoff slot draws (DESIGN §4.4) at the cost of plain integer arithmetic per draw."""

from __future__ import annotations

import numpy as np

__all__ = ["BackoffSlots"]


class BackoffSlots:
    """Backoff slot draws from the run's mac stream: successive ``draw(windows)`` calls return
    what successive ``rng.integers(0, windows)`` calls would (one slot per sender, in order),
    without a numpy call each.

    numpy bounds a window w < 2³² by Lemire's method on the generator's 32-bit outputs: the
    slot is the top half of u·w for the next output u, redrawn while the low half is below
    2³² mod w (never for a power of two); a window of 1 draws nothing. Here the 32-bit outputs
    are read in blocks (``rng.integers(0, 2**32, dtype=np.uint32)`` yields exactly them) and
    consumed in that same order (the generator itself runs up to a block ahead: the mac stream
    serves nothing else). Windows of 2³² or more
    (``max_window``) take numpy's own call every time."""

    def __init__(self, rng: np.random.Generator, max_window: int, block: int = 1024) -> None:
        self._rng = rng
        self._direct = max_window >= 1 << 32
        self._block = block
        self._buf: list[int] = []
        self._next = 0

    def _u32(self) -> int:
        if self._next == len(self._buf):
            self._buf = self._rng.integers(0, 1 << 32, self._block, np.uint32).tolist()
            self._next = 0
        u = self._buf[self._next]
        self._next += 1
        return u

    def draw(self, windows: list[int]) -> list[int]:
        """A slot in [0, w) for each window w (each >= 1), drawn in order."""
        if self._direct:
            return self._rng.integers(0, np.array(windows, np.int64)).tolist()
        out = []
        for w in windows:
            if w == 1:
                out.append(0)
                continue
            m = self._u32() * w
            if (m & 0xFFFFFFFF) < w:
                threshold = (1 << 32) % w
                while (m & 0xFFFFFFFF) < threshold:
                    m = self._u32() * w
            out.append(m >> 32)
        return out
