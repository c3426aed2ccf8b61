"""Log-distance path loss and Gaussian shadowing."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Db", "Dbm", "Metres", "Mw", "LogDistance", "Shadowing", "SHADOWING_MODES"]

Dbm = float  # absolute power, dB relative to 1 mW
Db = float  # power ratio or loss, dB
Metres = float
Mw = float  # absolute power, milliwatts

SHADOWING_MODES = ("per_transmission", "per_link")


def _finite(name: str, value: float) -> float:
    """`value` as a float, or ValueError naming it if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} must be a finite number") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: {value!r} must be a finite number")
    return v


class LogDistance:
    """Log-distance path loss: ``PL(d) = PL(d0) + 10 n log10(max(d, d0) / d0)`` in dB.

    Distances below the reference distance ``d0`` are clamped to it, so the loss never falls
    below ``PL(d0)``. Defaults: n 2.5, d0 1 m, PL(d0) 40.05 dB (free space at 1 m, 2.4 GHz).
    All methods are vectorised: O(size of the input) numpy work, no per-element Python.
    """

    __slots__ = ("exponent", "reference_distance_m", "reference_loss_db", "_slope")

    def __init__(self, exponent: float = 2.5, reference_distance_m: Metres = 1.0,
                 reference_loss_db: Db = 40.05) -> None:
        self.exponent = _finite("exponent", exponent)
        if self.exponent <= 0:
            raise ValueError(f"exponent: {exponent} must be > 0")
        self.reference_distance_m = _finite("reference_distance_m", reference_distance_m)
        if self.reference_distance_m <= 0:
            raise ValueError(f"reference_distance_m: {reference_distance_m} must be > 0")
        self.reference_loss_db = _finite("reference_loss_db", reference_loss_db)
        self._slope = 10.0 * self.exponent  # dB per decade of distance

    def __repr__(self) -> str:
        return (f"LogDistance(exponent={self.exponent}, reference_distance_m="
                f"{self.reference_distance_m}, reference_loss_db={self.reference_loss_db})")

    def loss_db(self, distance_m):
        """Path loss in dB at `distance_m` (metres, scalar or array, >= 0); same shape out."""
        d = np.asarray(distance_m, dtype=float)
        if np.isnan(d).any() or (d < 0).any():
            raise ValueError(f"distance_m: {distance_m!r} must be >= 0 metres (no NaN)")
        out = self._loss(d)
        return float(out) if out.ndim == 0 else out

    def _loss(self, d: np.ndarray) -> np.ndarray:
        """`loss_db` without argument checks, for callers that validated positions already."""
        m = np.maximum(d, self.reference_distance_m)
        if self.reference_distance_m != 1.0:  # dividing by 1 is exact: skip the call
            m /= self.reference_distance_m
        return self.reference_loss_db + self._slope * np.log10(m)

    def _rx(self, tx_power_dbm: float, d: np.ndarray) -> np.ndarray:
        """Mean received power ``(tx − PL(d0)) − 10 n log10(max(d, d0)/d0)`` in dBm, unchecked.

        The hot path of every link budget: constants folded and in-place passes (4 numpy calls).
        """
        m = np.maximum(d, self.reference_distance_m)
        if self.reference_distance_m != 1.0:
            m /= self.reference_distance_m
        out = np.log10(m)
        out *= -self._slope
        out += tx_power_dbm - self.reference_loss_db
        return out

    def same_as(self, other: object) -> bool:
        """Whether `other` is a LogDistance with the same three parameters."""
        return isinstance(other, LogDistance) and (
            (self.exponent, self.reference_distance_m, self.reference_loss_db)
            == (other.exponent, other.reference_distance_m, other.reference_loss_db))

    def rx_power_dbm(self, tx_power_dbm, distance_m):
        """Received power in dBm, ``tx_power_dbm − loss_db(distance_m)``; broadcasts the two."""
        out = np.asarray(tx_power_dbm, dtype=float) - np.asarray(self.loss_db(distance_m))
        return float(out) if out.ndim == 0 else out

    def distance_for_loss(self, loss_db):
        """Largest distance in metres whose path loss is at most `loss_db` (the inverse).

        ``d0 · 10^((L − PL(d0)) / (10 n))`` for ``L >= PL(d0)``; 0.0 for ``L < PL(d0)`` (no
        distance loses that little, not even 0 m). ``+inf`` maps to ``+inf``.
        """
        lo = np.asarray(loss_db, dtype=float)
        if np.isnan(lo).any():
            raise ValueError(f"loss_db: {loss_db!r} must not be NaN")
        with np.errstate(over="ignore"):
            d = self.reference_distance_m * np.power(
                10.0, (lo - self.reference_loss_db) / self._slope)
        out = np.where(lo >= self.reference_loss_db, d, 0.0)
        return float(out) if out.ndim == 0 else out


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
        self.sigma_db = _finite("sigma_db", sigma_db)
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
