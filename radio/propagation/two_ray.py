"""Two-ray ground-reflection path loss (Friis below the crossover distance)."""

from __future__ import annotations

import math

import numpy as np

from radio.propagation.base import SPEED_OF_LIGHT_M_S, Metres, PathLoss, finite

__all__ = ["TwoRayGround", "two_ray_ground_from"]


class TwoRayGround(PathLoss):
    """Two-ray ground reflection: Friis up to the crossover distance ``dc = 4π h_t h_r / λ``,
    then ``PL(d) = 40 log10(d) − 20 log10(h_t h_r)`` (the direct and the ground-reflected ray
    interfering; loss grows 40 dB per decade). The two pieces meet at dc, so the loss is
    continuous. Distances below d0 are clamped to d0. As ns-3's TwoRayGroundPropagationLossModel
    with unit gains and system loss L = 1.
    """

    __slots__ = ("frequency_hz", "tx_height_m", "rx_height_m", "reference_distance_m",
                 "_wavelength", "crossover_m", "_friis", "_far")

    def __init__(self, frequency_hz: float = 2.4e9, tx_height_m: Metres = 0.2,
                 rx_height_m: Metres = 0.2, reference_distance_m: Metres = 1.0) -> None:
        for name, v in (("frequency_hz", frequency_hz), ("tx_height_m", tx_height_m),
                        ("rx_height_m", rx_height_m), ("reference_distance_m", reference_distance_m)):
            if finite(name, v) <= 0:
                raise ValueError(f"{name}: {v} must be > 0")
        self.frequency_hz = float(frequency_hz)
        self.tx_height_m = float(tx_height_m)
        self.rx_height_m = float(rx_height_m)
        self.reference_distance_m = float(reference_distance_m)
        self._wavelength = SPEED_OF_LIGHT_M_S / self.frequency_hz
        self.crossover_m = 4.0 * math.pi * self.tx_height_m * self.rx_height_m / self._wavelength
        self._friis = 20.0 * math.log10(4.0 * math.pi / self._wavelength)  # + 20 log10 d
        self._far = -20.0 * math.log10(self.tx_height_m * self.rx_height_m)  # + 40 log10 d

    def __repr__(self) -> str:
        return (f"TwoRayGround(frequency_hz={self.frequency_hz}, tx_height_m={self.tx_height_m}, "
                f"rx_height_m={self.rx_height_m}, reference_distance_m={self.reference_distance_m})")

    def params(self) -> tuple[float, ...]:
        return (self.frequency_hz, self.tx_height_m, self.rx_height_m, self.reference_distance_m)

    def _loss(self, d: np.ndarray) -> np.ndarray:
        m = np.maximum(d, self.reference_distance_m)
        lg = np.log10(m)
        return np.where(m <= self.crossover_m, self._friis + 20.0 * lg, self._far + 40.0 * lg)

    def distance_for_loss(self, loss_db):
        """Largest distance whose loss is at most `loss_db`: the inverse of each piece; 0.0 below
        the loss at d0, ``+inf`` for ``+inf``."""
        lo = np.asarray(loss_db, dtype=float)
        if np.isnan(lo).any():
            raise ValueError(f"loss_db: {loss_db!r} must not be NaN")
        at_cross = self._friis + 20.0 * math.log10(self.crossover_m)
        with np.errstate(over="ignore"):
            near = np.power(10.0, (lo - self._friis) / 20.0)
            far = np.power(10.0, (lo - self._far) / 40.0)
        d = np.where(lo <= at_cross, near, far)
        out = np.where(lo >= self.min_loss_db, np.maximum(d, self.reference_distance_m), 0.0)
        return float(out) if out.ndim == 0 else out




def two_ray_ground_from(radio) -> TwoRayGround:
    """``radio.model: two_ray_ground``: every device's antenna at ``antenna_height_m``."""
    h = radio["antenna_height_m"]
    return TwoRayGround(radio["frequency_hz"], h, h, radio["reference_distance_m"])
