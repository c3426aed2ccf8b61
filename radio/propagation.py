"""Path-loss models (log-distance, free space, two-ray ground) and Gaussian shadowing.

A path-loss model is a `PathLoss`: the mean loss in dB as a function of distance, its inverse,
and the smallest loss it can give. `LogDistance` (and `FreeSpace`, which is log-distance with
n = 2 and the Friis loss at d0) is the form the compiled kernels evaluate inline; any other model
is evaluated through its vectorised `_loss` and handed to the same kernels as a ready loss.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Db", "Dbm", "FreeSpace", "LogDistance", "Metres", "Mw", "PathLoss", "SHADOWING_MODES",
           "Shadowing", "TwoRayGround", "SPEED_OF_LIGHT_M_S"]

#: m/s, for wavelengths: λ = c / f.
SPEED_OF_LIGHT_M_S = 299_792_458.0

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


class LogDistance(PathLoss):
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
        f = _finite("frequency_hz", frequency_hz)
        if f <= 0:
            raise ValueError(f"frequency_hz: {frequency_hz} must be > 0")
        d0 = _finite("reference_distance_m", reference_distance_m)
        if d0 <= 0:
            raise ValueError(f"reference_distance_m: {reference_distance_m} must be > 0")
        wavelength = SPEED_OF_LIGHT_M_S / f
        super().__init__(2.0, d0, 20.0 * math.log10(4.0 * math.pi * d0 / wavelength))
        self.frequency_hz = f

    def __repr__(self) -> str:
        return f"FreeSpace(frequency_hz={self.frequency_hz}, reference_distance_m={self.reference_distance_m})"

    def params(self) -> tuple[float, ...]:
        return (self.frequency_hz, self.reference_distance_m)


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
            if _finite(name, v) <= 0:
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


# --------------------------------------------------------------------------------------------
# Factories: a scenario's radio settings (a mapping of the `radio` keys) -> a model. These are
# what the entry-point group ``desim.propagation`` names (pyproject.toml); a plug-in model
# registers a factory of the same signature under its own name.
# --------------------------------------------------------------------------------------------


def log_distance_from(radio) -> LogDistance:
    """``radio.model: log_distance``: exponent, reference distance and reference loss."""
    return LogDistance(radio["path_loss_exponent"], radio["reference_distance_m"],
                       radio["reference_loss_db"])


def free_space_from(radio) -> FreeSpace:
    """``radio.model: free_space``: Friis at ``frequency_hz`` (d clamped to the reference)."""
    return FreeSpace(radio["frequency_hz"], radio["reference_distance_m"])


def two_ray_ground_from(radio) -> TwoRayGround:
    """``radio.model: two_ray_ground``: every device's antenna at ``antenna_height_m``."""
    h = radio["antenna_height_m"]
    return TwoRayGround(radio["frequency_hz"], h, h, radio["reference_distance_m"])
