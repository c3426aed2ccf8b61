"""The path-loss protocol: a model's mean loss, its inverse and its smallest loss; units."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Db", "Dbm", "Metres", "Mw", "PathLoss", "SPEED_OF_LIGHT_M_S", "finite"]

#: m/s, for wavelengths: λ = c / f.
SPEED_OF_LIGHT_M_S = 299_792_458.0

Dbm = float  # absolute power, dB relative to 1 mW
Db = float  # power ratio or loss, dB
Metres = float
Mw = float  # absolute power, milliwatts

SHADOWING_MODES = ("per_transmission", "per_link")


def finite(name: str, value: float) -> float:
    """`value` as a float, or ValueError naming it if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} must be a finite number") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: {value!r} must be a finite number")
    return v


class PathLoss:
    """A path-loss model: mean loss ``PL(d)`` in dB, non-decreasing in distance, with distances
    below ``reference_distance_m`` clamped to it (so the loss never falls below
    ``min_loss_db``). Subclasses give `_loss` (vectorised, unchecked) and `distance_for_loss`
    (its inverse) and list their parameters in `params`; the rest follows.
    """

    __slots__ = ()
    reference_distance_m: Metres

    def params(self) -> tuple[float, ...]:
        """The model's parameters: two models with the same type and params are the same."""
        raise NotImplementedError

    def _loss(self, d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def distance_for_loss(self, loss_db):
        raise NotImplementedError

    @property
    def min_loss_db(self) -> Db:
        """The loss at (and below) the reference distance: the least the model gives."""
        return float(self._loss(np.array(self.reference_distance_m)))

    def loss_db(self, distance_m):
        """Path loss in dB at `distance_m` (metres, scalar or array, >= 0); same shape out."""
        d = np.asarray(distance_m, dtype=float)
        if np.isnan(d).any() or (d < 0).any():
            raise ValueError(f"distance_m: {distance_m!r} must be >= 0 metres (no NaN)")
        out = self._loss(d)
        return float(out) if out.ndim == 0 else out

    def _rx(self, tx_power_dbm: float, d: np.ndarray) -> np.ndarray:
        """Mean received power ``tx − PL(d)`` in dBm, unchecked."""
        return tx_power_dbm - self._loss(d)

    def rx_power_dbm(self, tx_power_dbm, distance_m):
        """Received power in dBm, ``tx_power_dbm − loss_db(distance_m)``; broadcasts the two."""
        out = np.asarray(tx_power_dbm, dtype=float) - np.asarray(self.loss_db(distance_m))
        return float(out) if out.ndim == 0 else out

    def same_as(self, other: object) -> bool:
        """Whether `other` is a model of the same type with the same parameters."""
        return type(other) is type(self) and other.params() == self.params()  # type: ignore[attr-defined]
