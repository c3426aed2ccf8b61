"""Slotted ALOHA: no carrier sense, each sender transmits with a fixed probability."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from radio.mac.base import Contention, Intent, start_together

__all__ = ["SlottedAloha", "aloha_from"]


class SlottedAloha:
    """Slotted ALOHA: a step is a slot; each device with something to send transmits in it with
    probability ``p`` (one uniform draw per intent from the mac stream, in intent order), with
    no carrier sense. A collision is found only at reception, by SNIR. ``p = 1`` is "send
    whenever there is something to send"."""

    name = "aloha"
    slots = 1

    def __init__(self, rng: np.random.Generator, p: float = 0.5) -> None:
        if not 0.0 < float(p) <= 1.0:
            raise ValueError(f"transmit_probability: {p} must be in (0, 1]")
        self.p = float(p)
        self._rng = rng

    def contend(self, channel: Any, intents: list[Intent], step: int) -> Contention:
        if not intents:
            return []
        go = self._rng.random(len(intents)) < self.p if self.p < 1.0 else np.ones(len(intents), bool)
        started = [it for it, ok in zip(intents, go) if ok]
        return (yield from start_together(channel, started))


def aloha_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
               n_devices: int) -> SlottedAloha:
    """``mac.kind: aloha``: ``mac.transmit_probability`` (default 0.5)."""
    return SlottedAloha(rng, float(mac.get("transmit_probability", 0.5)))
