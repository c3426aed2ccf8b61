"""One step on the channel: transmissions start one by one (`StepChannel`: carrier sense, start),
then SNIR reception resolves them all (`Reception`: who decoded what, the captured sender)."""

from __future__ import annotations

import math
import operator
from typing import TYPE_CHECKING

import numpy as np

from radio._kernels import (
    capture,
)
from radio.propagation import Db, Dbm

if TYPE_CHECKING:
    from radio.channel import Channel

BROADCAST = -1  # target of a transmission addressed to every device

__all__ = ["BROADCAST", 'Reception', 'StepChannel']


class StepChannel:
    """One step's channel: transmissions start one by one (CSMA), then :meth:`resolve`.

    Valid until the channel's positions next change (then every method raises RuntimeError).
    """

    __slots__ = ("_ch", "_gen", "_rng", "_base", "_n", "_senders", "_targets", "_rows",
                 "_reception")

    def __init__(self, channel: Channel, rng: np.random.Generator, base_mw: np.ndarray) -> None:
        self._ch = channel
        self._gen = channel._gen
        self._rng = rng
        self._base = base_mw  # (n,) floor + active jammers, mW (shared cache: never written)
        self._n = base_mw.shape[0]
        self._senders: list[int] = []
        self._targets: list[int] = []
        self._rows: list[np.ndarray] = []
        self._reception: Reception | None = None

    def _check(self, name: str, device) -> int:
        if self._gen != self._ch._gen:
            raise RuntimeError("StepChannel: positions changed since begin_step(); open a new step")
        try:
            d = operator.index(device)
        except TypeError:
            d = -1
        if not 0 <= d < self._n:
            raise ValueError(f"{name}: {device!r} must be a device index in [0, {self._n})")
        return d

    def sensed_dbm(self, device: int) -> Dbm:
        """Power sensed at `device` in dBm: floor + active jammers + every transmission started so
        far this step (with its shadowing), summed in mW. O(transmissions started)."""
        d = self._check("device", device)
        # Scalar math: a handful of transmissions, cheaper than building arrays per call.
        total = self._base.item(d)
        for row in self._rows:
            total += 10.0 ** (row.item(d) / 10.0)
        return 10.0 * math.log10(total)

    def sensed_all_dbm(self) -> np.ndarray:
        """(n,) sensed power at every device in dBm, as :meth:`sensed_dbm`. O(m·n)."""
        if self._gen != self._ch._gen:
            raise RuntimeError("StepChannel: positions changed since begin_step(); open a new step")
        total = self._base.copy()
        for row in self._rows:
            total += 10.0 ** (row / 10.0)
        return 10.0 * np.log10(total)

    def clear_to_send(self, device: int) -> bool:
        """Whether `device` senses the channel free: ``sensed_dbm(device) < carrier_sense_dbm``."""
        return self.sensed_dbm(device) < self._ch.carrier_sense_dbm

    def start(self, sender: int, target: int) -> None:
        """Start a transmission by `sender` to `target` (a device, or BROADCAST).

        Draws its shadowing row once (used for later carrier sense and for reception). A device
        sends at most one packet per step; it cannot address itself. O(n) (sparse: O(in range·k)).
        """
        s = self._check("sender", sender)
        if self._reception is not None:
            raise RuntimeError("StepChannel: start() after resolve(); open a new step")
        if s in self._senders:
            raise ValueError(f"sender: device {s} already transmits this step (one per step)")
        if target == BROADCAST:
            t = BROADCAST
        else:
            t = self._check("target", target)
            if t == s:
                raise ValueError(f"target: {t} must differ from the sender (or be BROADCAST = -1)")
        self._rows.append(self._ch._tx_row(self._rng, s))
        self._senders.append(s)
        self._targets.append(t)

    def resolve(self) -> Reception:
        """Resolve this step's transmissions by SNIR (DESIGN §4.5); repeated calls return the same.

        Cost O(m²·n) for m transmissions (the exact others-only interference sum is an (m, m)
        by (m, n) product), all n receivers.
        """
        if self._gen != self._ch._gen:
            raise RuntimeError("StepChannel: positions changed since begin_step(); open a new step")
        if self._reception is None:
            ch = self._ch
            m = len(self._rows)
            self._reception = Reception(
                self._senders, self._targets,
                np.array(self._rows) if m else np.empty((0, self._n)), self._base,
                ch._others(m) if m > 1 else None, ch.sensitivity_dbm, ch.snir_threshold_db)
        return self._reception


class Reception:
    """The outcome of one step's transmissions.

    Attributes (m transmissions, n devices):
      senders, targets: (m,) int (targets: a device or BROADCAST)
      rx_dbm: (m, n) received power of transmission k at device j, shadowing included
      snir_db: (m, n) SNIR of k at j; interference = the step's other transmissions + active
               jammers + floor, summed in mW (-inf where k does not reach j)
      captured: (n,) int, the strongest transmission decodable at j (ties: lower k), -1 if none;
                it may be a unicast addressed to another device (overheard)
      taken: (n,) int, captured if broadcast or addressed to j, else -1 (an overheard unicast
             is not taken). Buffer room is the caller's check.
      success: (m,) bool, unicast: its target took it; broadcast: at least one device took it.

    Decodable at j: j does not transmit this step (half duplex), rx >= sensitivity and
    SNIR >= threshold."""

    __slots__ = ("senders", "targets", "rx_dbm", "snir_db", "captured", "taken", "_success",
                 "_rx_mw")

    def __init__(self, senders: list[int], targets: list[int], rx_dbm: np.ndarray,
                 base_mw: np.ndarray, others: np.ndarray | None, sensitivity_dbm: Dbm,
                 snir_threshold_db: Db) -> None:
        m, n = rx_dbm.shape
        self.senders = np.array(senders, dtype=np.intp)
        self.targets = np.array(targets, dtype=np.intp)
        self.rx_dbm = rx_dbm
        self._success = None
        self._rx_mw = None
        if m == 0:
            self.snir_db = np.empty((0, n))
            self.captured = np.full(n, -1, dtype=np.intp)
            self.taken = self.captured.copy()
            return
        interference = base_mw if others is None else base_mw + others @ self.rx_mw
        # rx − 10·log10(I) is 10·log10(P / I) without a log of 0 where k does not reach j.
        self.snir_db = rx_dbm - 10.0 * np.log10(interference)
        # Per device (compiled, radio._kernels.capture): decodable = not transmitting (half
        # duplex), rx >= sensitivity and SNIR >= threshold; the strongest such is captured.
        self.captured, self.taken = capture(rx_dbm, self.snir_db, self.senders, self.targets,
                                            sensitivity_dbm, snir_threshold_db, BROADCAST)

    @property
    def rx_mw(self) -> np.ndarray:
        """(m, n) received power in mW, ``10^(rx_dbm/10)`` (0 where k does not reach j); computed
        once (the interference sum and the receivers' noise both need it). Read-only."""
        if self._rx_mw is None:
            self._rx_mw = 10.0 ** (self.rx_dbm / 10.0)
            self._rx_mw.setflags(write=False)
        return self._rx_mw

    @property
    def success(self) -> np.ndarray:
        """(m,) bool: unicast — its target took it; broadcast — at least one device took it."""
        if self._success is None:
            taken = self.taken.tolist()
            self._success = np.array(
                [taken[t] == k if t != BROADCAST else k in taken
                 for k, t in enumerate(self.targets.tolist())], dtype=bool)
        return self._success

    def decoded_by(self, k: int) -> np.ndarray:
        """Devices that took transmission k: (r,) int; for a unicast its target or nothing."""
        m = self.senders.shape[0]
        if not 0 <= int(k) < m:
            raise ValueError(f"k: {k} must be a transmission index in [0, {m})")
        t = int(self.targets[k])
        if t == BROADCAST:
            return np.flatnonzero(self.taken == k)
        return np.array([t] if self.taken[t] == k else [], dtype=np.intp)
