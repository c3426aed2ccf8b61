"""CSMA in mini-slots with binary exponential backoff (the default MAC, DESIGN §4.4)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from radio.mac.backoff import BackoffSlots
from radio.mac.base import Contention, Intent

__all__ = ["Csma", "csma_from"]


class Csma:
    """CSMA in mini-slots, with binary exponential backoff (the default, DESIGN §4.4).

    Each sender draws a backoff slot in [0, cw) from the mac stream; slot by slot, in slot
    order, the slot's senders sense the channel (floor, jammers and the transmissions started in
    earlier slots) and transmit if it is clear, else defer to the next step and double their
    window (up to 4 × ``backoff_slots``, the step's ``slots``); a sender that transmits resets it.
    Same-slot senders sense before any of them starts: they collide, as in CSMA. Each occupied
    slot is yielded (a SimPy event at its time in the step); empty slots cost nothing.
    """

    name = "csma"

    def __init__(self, rng: np.random.Generator, n_devices: int, backoff_slots: int = 16) -> None:
        self.base = int(backoff_slots)
        self.slots = 4 * self.base
        self.cw = [self.base] * int(n_devices)   # contention window of every device
        self._slots = BackoffSlots(rng, self.slots)

    def contend(self, channel: Any, intents: list[Intent], step: int) -> Contention:
        started: list[Intent] = []
        if not intents:
            return started
        cw = self.cw
        slots = self._slots.draw([cw[i[0]] for i in intents])
        groups: dict[int, list[Intent]] = {}
        for s, it in zip(slots, intents):
            groups.setdefault(s, []).append(it)
        for s in sorted(groups):
            yield s
            group = groups[s]
            clear = [channel.clear_to_send(g[0]) for g in group]
            for g, ok in zip(group, clear):
                if ok:
                    channel.start(g[0], g[1])
                    started.append(g)
                    cw[g[0]] = self.base
                else:
                    cw[g[0]] = min(cw[g[0]] * 2, 4 * self.base)
        return started


def csma_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
              n_devices: int) -> Csma:
    """``mac.kind: csma``: backoff window ``radio.backoff_slots``."""
    return Csma(rng, n_devices, int(radio.get("backoff_slots", 16)))
