"""p-persistent CSMA: each sender senses once at the start of the step; if the channel is clear
it transmits with probability p, else it waits for the next step. No backoff window."""

from __future__ import annotations

import numpy as np


class PPersistent:
    name = "p_persistent"

    def __init__(self, rng: np.random.Generator, p: float) -> None:
        self.rng, self.p = rng, float(p)

    slots = 1   # one mini-slot: every sender senses at the step's contention instant

    def contend(self, channel, intents, step):
        if not intents:
            return []
        yield 0     # the one occupied slot: a SimPy event at its time in the step
        clear = [channel.clear_to_send(s) for s, _, _ in intents]   # all sense before any starts
        draws = self.rng.random(len(intents))
        started = [it for it, ok, u in zip(intents, clear, draws) if ok and u < self.p]
        for snd, tgt, _ in started:
            channel.start(snd, tgt)
        return started


def p_persistent_from(mac, radio, *, rng, n_devices) -> PPersistent:
    """``mac.kind: p_persistent``; it reuses ``mac.transmit_probability`` as its p."""
    return PPersistent(rng, mac["transmit_probability"])
