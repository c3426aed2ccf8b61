"""TDMA with a fixed frame: each device owns one step of every frame."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from radio.mac.base import Contention, Intent, start_together

__all__ = ["Tdma", "tdma_from"]


class Tdma:
    """TDMA with a fixed frame: a frame is ``frame`` steps and device d owns step k of the run
    when ``k mod frame == d mod frame`` (devices are numbered agents first, then nodes in file
    order). Only a step's owners transmit, without carrier sense. With ``frame`` = the number of
    devices (the default) no two devices ever transmit in the same step: no collisions, and each
    device gets one step in ``frame``."""

    name = "tdma"
    slots = 1

    def __init__(self, n_devices: int, frame: int | None = None) -> None:
        self.frame = int(frame) if frame else int(n_devices)
        if self.frame < 1:
            raise ValueError(f"tdma_frame: {frame} must be >= 1")

    def contend(self, channel: Any, intents: list[Intent], step: int) -> Contention:
        slot = step % self.frame
        started = [it for it in intents if it[0] % self.frame == slot]
        return (yield from start_together(channel, started))


def tdma_from(mac: Mapping[str, Any], radio: Mapping[str, Any], *, rng: np.random.Generator,
              n_devices: int) -> Tdma:
    """``mac.kind: tdma``: ``mac.tdma_frame`` steps a frame (default: one per device)."""
    return Tdma(n_devices, mac.get("tdma_frame"))
