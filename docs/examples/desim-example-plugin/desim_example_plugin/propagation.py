"""Dual-slope log-distance path loss: exponent n1 up to the breakpoint d_b, n2 beyond it
(a common indoor and urban-canyon fit). Continuous at d_b."""

from __future__ import annotations

import numpy as np

from radio.propagation import PathLoss


class DualSlope(PathLoss):
    __slots__ = ("n1", "n2", "breakpoint_m", "reference_distance_m", "reference_loss_db")

    def __init__(self, n1: float = 2.0, n2: float = 3.5, breakpoint_m: float = 10.0,
                 reference_distance_m: float = 1.0, reference_loss_db: float = 40.05) -> None:
        if not (n1 > 0 and n2 > 0 and breakpoint_m > reference_distance_m > 0):
            raise ValueError("need n1, n2 > 0 and breakpoint_m > reference_distance_m > 0")
        self.n1, self.n2, self.breakpoint_m = float(n1), float(n2), float(breakpoint_m)
        self.reference_distance_m = float(reference_distance_m)
        self.reference_loss_db = float(reference_loss_db)

    def params(self):
        return (self.n1, self.n2, self.breakpoint_m, self.reference_distance_m, self.reference_loss_db)

    def _at_break(self) -> float:
        return self.reference_loss_db + 10 * self.n1 * np.log10(self.breakpoint_m / self.reference_distance_m)

    def _loss(self, d):
        m = np.maximum(d, self.reference_distance_m)
        near = self.reference_loss_db + 10 * self.n1 * np.log10(m / self.reference_distance_m)
        far = self._at_break() + 10 * self.n2 * np.log10(np.maximum(m, self.breakpoint_m) / self.breakpoint_m)
        return np.where(m <= self.breakpoint_m, near, far)

    def distance_for_loss(self, loss_db):
        lo = np.asarray(loss_db, dtype=float)
        with np.errstate(over="ignore"):
            near = self.reference_distance_m * 10 ** ((lo - self.reference_loss_db) / (10 * self.n1))
            far = self.breakpoint_m * 10 ** ((lo - self._at_break()) / (10 * self.n2))
        d = np.where(lo <= self._at_break(), near, far)
        out = np.where(lo >= self.reference_loss_db, d, 0.0)
        return float(out) if out.ndim == 0 else out


def dual_slope_from(radio) -> DualSlope:
    """``radio.model: dual_slope``. Its own parameters come from ``radio`` keys desim knows
    (the reference distance and loss); the slopes and breakpoint use the defaults above."""
    return DualSlope(reference_distance_m=radio["reference_distance_m"],
                     reference_loss_db=radio["reference_loss_db"])
