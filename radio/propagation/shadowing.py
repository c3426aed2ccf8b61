"""Gaussian shadowing of the mean received power, per transmission or per link."""

from __future__ import annotations

import numpy as np

from radio.propagation.base import Db, finite

__all__ = ["SHADOWING_MODES", "Shadowing"]

SHADOWING_MODES = ("per_transmission", "per_link")


class Shadowing:
    """Gaussian shadowing X ~ N(0, σ²) in dB, subtracted from the mean received power.

    Modes:
      - ``per_transmission`` (default): a fresh draw for every (transmission, receiver) pair.
      - ``per_link``: one draw per unordered device pair, reused in both directions and across
        steps until :meth:`reset` (call it at a stage change); drawn lazily on first use.

    Draws always come from the ``numpy.random.Generator`` passed in; σ = 0 draws nothing.
    """

    __slots__ = ("sigma_db", "mode", "_pairs")

    def __init__(self, sigma_db: Db, mode: str = "per_transmission") -> None:
        self.sigma_db = finite("sigma_db", sigma_db)
        if self.sigma_db < 0:
            raise ValueError(f"sigma_db: {sigma_db} must be >= 0 dB")
        if mode not in SHADOWING_MODES:
            raise ValueError(f"mode: {mode!r} must be one of {', '.join(SHADOWING_MODES)}")
        self.mode = mode
        self._pairs: np.ndarray | None = None  # per_link: symmetric draws, NaN = not yet drawn

    def __repr__(self) -> str:
        return f"Shadowing(sigma_db={self.sigma_db}, mode={self.mode!r})"

    def reset(self) -> None:
        """Forget every per_link draw (a new stage starts with fresh links); no-op otherwise."""
        self._pairs = None

    def sample(self, rng: np.random.Generator, senders, n: int) -> np.ndarray:
        """Shadowing in dB for each sender towards each of `n` devices: (m, n) float64.

        `senders`: (m,) int device indices in [0, n). Entry (k, senders[k]) is 0 (a device does not
        hear itself). Cost O(m·n) draws for per_transmission; per_link draws only unseen pairs.
        """
        s = np.asarray(senders, dtype=np.intp).reshape(-1)
        n = int(n)
        if n < 0 or (s.size and (s.min() < 0 or s.max() >= n)):
            raise ValueError(f"senders: {s.tolist()} must be device indices in [0, {n})")
        if self.sigma_db == 0.0:
            return np.zeros((s.size, n))
        if self.mode == "per_link":
            return np.stack([self._link_row(rng, int(i), n) for i in s]) if s.size else (
                np.zeros((0, n)))
        out = rng.normal(0.0, self.sigma_db, (s.size, n))
        out[np.arange(s.size), s] = 0.0
        return out

    def sample_row(self, rng: np.random.Generator, sender: int, n: int) -> np.ndarray:
        """One row of :meth:`sample` for a single sender: (n,) float64 dB (no argument checks).

        Draws exactly what ``sample(rng, [sender], n)[0]`` draws; the hot path of one transmission.
        """
        if self.sigma_db == 0.0:
            return np.zeros(n)
        if self.mode == "per_link":
            return self._link_row(rng, sender, n)
        row = rng.normal(0.0, self.sigma_db, n)
        row[sender] = 0.0
        return row

    def _link_row(self, rng: np.random.Generator, i: int, n: int) -> np.ndarray:
        """Row i of the symmetric pair table, drawing the missing pairs now (order: ascending j)."""
        t = self._pairs
        if t is None or t.shape[0] < n:
            # Grow, keeping every earlier draw: a pair keeps its value until reset().
            grown = np.full((n, n), np.nan)
            if t is not None:
                grown[:t.shape[0], :t.shape[0]] = t
            np.fill_diagonal(grown, 0.0)
            self._pairs = t = grown
        row = t[i, :n]
        missing = np.flatnonzero(np.isnan(row))
        if missing.size:
            draws = rng.normal(0.0, self.sigma_db, missing.size)
            t[i, missing] = draws
            t[missing, i] = draws
        return t[i, :n].copy()


# --------------------------------------------------------------------------------------------
