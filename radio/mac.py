"""Medium access: which of a step's transmission intents start (DESIGN §4.4).

A MAC is anything with ``contend(channel, intents, step) -> started``: ``channel`` is the step's
`radio.channel.StepChannel` (carrier sense and `start`), ``intents`` the step's (sender, target,
packet) triples in device order, and ``started`` the intents it started, in the order they
started. Every started transmission of a step interferes with every other at reception (SNIR,
§4.5), so a MAC decides *who* transmits in a step; CSMA also decides in which mini-slot order
they sense. Three are built in and registered in the entry-point group ``desim.mac``
(``mac.kind`` of a scenario); factories take the scenario's ``mac`` and ``radio`` settings and
the run's context (its mac random stream and the number of devices).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from radio.backoff import BackoffSlots

__all__ = ["Csma", "Mac", "SlottedAloha", "Tdma", "aloha_from", "csma_from", "tdma_from"]

Intent = tuple[int, int, int]


class Mac(Protocol):
    """What the kernel asks of a medium-access rule."""

    name: str

    def contend(self, channel: Any, intents: list[Intent], step: int) -> list[Intent]:
        """Start the intents this rule lets transmit this step (``channel.start``); return them."""
        ...


class Csma:
    """CSMA in mini-slots, with binary exponential backoff (the default, DESIGN §4.4).

    Each sender draws a backoff slot in [0, cw) from the mac stream; slot by slot, in slot
    order, the slot's senders sense the channel (floor, jammers and the transmissions started in
    earlier slots) and transmit if it is clear, else defer to the next step and double their
    window (up to 4 × ``backoff_slots``); a sender that transmits resets it. Same-slot senders
    sense before any of them starts: they collide, as in CSMA. The slots are resolved in one
    call: no other process acts between them, so no SimPy event is needed per slot.
    """

    name = "csma"

    def __init__(self, rng: np.random.Generator, n_devices: int, backoff_slots: int = 16) -> None:
        self.base = int(backoff_slots)
        self.cw = [self.base] * int(n_devices)   # contention window of every device
        self._slots = BackoffSlots(rng, 4 * self.base)

    def contend(self, channel: Any, intents: list[Intent], step: int) -> list[Intent]:
        started: list[Intent] = []
        if not intents:
            return started
        cw = self.cw
        slots = self._slots.draw([cw[i[0]] for i in intents])
        groups: dict[int, list[Intent]] = {}
        for s, it in zip(slots, intents):
            groups.setdefault(s, []).append(it)
        for s in sorted(groups):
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


class SlottedAloha:
    """Slotted ALOHA: a step is a slot; each device with something to send transmits in it with
    probability ``p`` (one uniform draw per intent from the mac stream, in intent order), with
    no carrier sense. A collision is found only at reception, by SNIR. ``p = 1`` is "send
    whenever there is something to send"."""

    name = "aloha"

    def __init__(self, rng: np.random.Generator, p: float = 0.5) -> None:
        if not 0.0 < float(p) <= 1.0:
            raise ValueError(f"transmit_probability: {p} must be in (0, 1]")
        self.p = float(p)
        self._rng = rng

    def contend(self, channel: Any, intents: list[Intent], step: int) -> list[Intent]:
        if not intents:
            return []
        go = self._rng.random(len(intents)) < self.p if self.p < 1.0 else np.ones(len(intents), bool)
        started = [it for it, ok in zip(intents, go) if ok]
        for snd, tgt, _ in started:
            channel.start(snd, tgt)
        return started


class Tdma:
    """TDMA with a fixed frame: a frame is ``frame`` steps and device d owns step k of the run
    when ``k mod frame == d mod frame`` (devices are numbered agents first, then nodes in file
    order). Only a step's owners transmit, without carrier sense. With ``frame`` = the number of
    devices (the default) no two devices ever transmit in the same step: no collisions, and each
    device gets one step in ``frame``."""

    name = "tdma"

    def __init__(self, n_devices: int, frame: int | None = None) -> None:
        self.frame = int(frame) if frame else int(n_devices)
        if self.frame < 1:
            raise ValueError(f"tdma_frame: {frame} must be >= 1")

    def contend(self, channel: Any, intents: list[Intent], step: int) -> list[Intent]:
        slot = step % self.frame
        started = [it for it in intents if it[0] % self.frame == slot]
        for snd, tgt, _ in started:
            channel.start(snd, tgt)
        return started


# Factories named by the entry-point group desim.mac: (mac settings, radio settings, context).


def csma_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
              n_devices: int) -> Csma:
    return Csma(rng, n_devices, int(radio.get("backoff_slots", 16)))


def aloha_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
               n_devices: int) -> SlottedAloha:
    return SlottedAloha(rng, float(mac.get("transmit_probability", 0.5)))


def tdma_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
              n_devices: int) -> Tdma:
    return Tdma(n_devices, mac.get("tdma_frame"))
