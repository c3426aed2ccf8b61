"""The medium-access protocol: which of a step's transmission intents start (DESIGN §4.4).

A MAC's ``contend(channel, intents, step)`` is a generator. ``channel`` is the step's
`radio.channel.StepChannel` (carrier sense and `start`), ``intents`` the step's (sender, target,
packet) triples in device order. Before it acts in a mini-slot it yields the slot's number (in
increasing order, one yield per *occupied* slot, none for an empty one); the kernel turns each
yield into a SimPy event at that slot's time within the step (``slots`` mini-slots share the
contention phase), so other processes could act between slots. It returns the intents it
started, in the order they started. Every started transmission of a step interferes with every
other at reception (SNIR, §4.5), so a MAC decides *who* transmits in a step and in which order
they sense. A MAC that needs no slot events may instead return the started list directly.
`contend_now` runs one without a kernel (tests, notebooks).

Factories registered in the entry-point group ``desim.mac`` (``mac.kind`` of a scenario) take the
scenario's ``mac`` and ``radio`` settings and the run's context (its mac random stream and the
number of devices).
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any, Protocol

__all__ = ["Contention", "Intent", "Mac", "contend_now", "start_together"]

Intent = tuple[int, int, int]
#: What ``Mac.contend`` returns: a generator yielding occupied mini-slots, returning the started.
Contention = Generator[int, None, list[Intent]]


class Mac(Protocol):
    """What the kernel asks of a medium-access rule."""

    name: str
    slots: int   # mini-slots of a step's contention phase (1: the rule acts at one instant)

    def contend(self, channel: Any, intents: list[Intent], step: int) -> Contention:
        """Yield each occupied mini-slot before starting its intents (``channel.start``);
        return the started intents."""
        ...


def contend_now(mac: Mac, channel: Any, intents: list[Intent], step: int) -> list[Intent]:
    """Run one step's contention to its end, with nothing between the slots; the started intents."""
    gen = mac.contend(channel, intents, step)
    if not hasattr(gen, "send"):   # a MAC may also return its started list directly
        return list(gen)
    try:
        while True:
            next(gen)
    except StopIteration as done:
        return list(done.value or [])


def start_together(channel: Any, started: list[Intent]) -> Contention:
    """Start ``started`` all in one mini-slot (slot 0, yielded only if there is any), no carrier
    sense: the tail of every MAC that picks its senders without sensing (ALOHA, TDMA)."""
    if started:
        yield 0
    for snd, tgt, _ in started:
        channel.start(snd, tgt)
    return started
