"""Log-distance path loss (the default) and free space (Friis), its n = 2 case."""

from __future__ import annotations

import math

import numpy as np

from radio.propagation.base import SPEED_OF_LIGHT_M_S, Db, Metres, PathLoss, finite

__all__ = ["FreeSpace", "LogDistance", "free_space_from", "log_distance_from"]


class LogDistance(PathLoss):
    """Log-distance path loss: ``PL(d) = PL(d0) + 10 n log10(max(d, d0) / d0)`` in dB.

    Distances below the reference distance ``d0`` are clamped to it, so the loss never falls
    below ``PL(d0)``. Defaults: n 2.5, d0 1 m, PL(d0) 40.05 dB (free space at 1 m, 2.4 GHz).
    All methods are vectorised: O(size of the input) numpy work, no per-element Python.
    """

    __slots__ = ("exponent", "reference_distance_m", "reference_loss_db", "_slope")

    def __init__(self, exponent: float = 2.5, reference_distance_m: Metres = 1.0,
                 reference_loss_db: Db = 40.05) -> None:
        self.exponent = finite("exponent", exponent)
        if self.exponent <= 0:
            raise ValueError(f"exponent: {exponent} must be > 0")
        self.reference_distance_m = finite("reference_distance_m", reference_distance_m)
        if self.reference_distance_m <= 0:
            raise ValueError(f"reference_distance_m: {reference_distance_m} must be > 0")
        self.reference_loss_db = finite("reference_loss_db", reference_loss_db)
        self._slope = 10.0 * self.exponent  # dB per decade of distance

    def __repr__(self) -> str:
        return (f"LogDistance(exponent={self.exponent}, reference_distance_m="
                f"{self.reference_distance_m}, reference_loss_db={self.reference_loss_db})")

    def params(self) -> tuple[float, ...]:
        return (self.exponent, self.reference_distance_m, self.reference_loss_db)

    @property
    def min_loss_db(self) -> Db:
        return self.reference_loss_db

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


class FreeSpace(LogDistance):
    """Free-space (Friis) path loss ``PL(d) = 20 log10(4π d / λ)``, λ = c / f, for d >= d0.

    It is log-distance with n = 2 and PL(d0) = 20 log10(4π d0 / λ) (40.05 dB at 1 m and
    2.4 GHz, the log-distance default's reference loss), so the compiled kernels evaluate it as
    they evaluate `LogDistance`. Unit antenna gains and no system loss (ns-3's
    FriisPropagationLossModel with L = 1).
    """

    __slots__ = ("frequency_hz",)

    def __init__(self, frequency_hz: float = 2.4e9, reference_distance_m: Metres = 1.0) -> None:
        f = finite("frequency_hz", frequency_hz)
        if f <= 0:
            raise ValueError(f"frequency_hz: {frequency_hz} must be > 0")
        d0 = finite("reference_distance_m", reference_distance_m)
        if d0 <= 0:
            raise ValueError(f"reference_distance_m: {reference_distance_m} must be > 0")
        wavelength = SPEED_OF_LIGHT_M_S / f
        super().__init__(2.0, d0, 20.0 * math.log10(4.0 * math.pi * d0 / wavelength))
        self.frequency_hz = f

    def __repr__(self) -> str:
        return f"FreeSpace(frequency_hz={self.frequency_hz}, reference_distance_m={self.reference_distance_m})"

    def params(self) -> tuple[float, ...]:
        return (self.frequency_hz, self.reference_distance_m)




# Factories named by the entry-point group desim.propagation (a scenario's radio settings).


def log_distance_from(radio) -> LogDistance:
    """``radio.model: log_distance``: exponent, reference distance and reference loss."""
    return LogDistance(radio["path_loss_exponent"], radio["reference_distance_m"],
                       radio["reference_loss_db"])


def free_space_from(radio) -> FreeSpace:
    """``radio.model: free_space``: Friis at ``frequency_hz`` (d clamped to the reference)."""
    return FreeSpace(radio["frequency_hz"], radio["reference_distance_m"])
