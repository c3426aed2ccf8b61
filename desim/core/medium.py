"""Reception of a step's transmissions and what each agent heard (DESIGN §4.3, §4.5)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

import radio
from desim.core import kernels as core_kernels

if TYPE_CHECKING:
    from desim.core.simulation import Simulation

__all__ = ["hear", "receive"]


def receive(sim: Simulation, started: list[tuple[int, int, int]]) -> None:
    """Resolve the step's started transmissions by SNIR: data handed over (or not), belief
    frames to the agents that decoded them; then what each agent heard."""
    ch = sim._step_channel
    sim.transmissions = len(started)
    A = sim.A
    if not started:
        hear(sim, None)
        return
    sim.last_transmission = sim.traffic.now
    rec = ch.resolve()
    taken = rec.taken.tolist()
    for k, (snd, tgt, pkt) in enumerate(started):
        if tgt == radio.BROADCAST:
            payload = sim.controller.belief(snd)
            for r in rec.decoded_by(k):
                if r < A:
                    sim.controller.receive_belief(int(r), payload)
        elif taken[tgt] == k and sim.traffic.has_room(tgt, pkt):
            sim.traffic.sent(pkt, True)
            sim.traffic.transfer(pkt, snd, tgt)
        else:
            sim.traffic.sent(pkt, False)
    hear(sim, rec)


def hear(sim: Simulation, rec: radio.Reception | None) -> None:
    """What each agent heard this step, sensed at the next: total noise (floor + jammers +
    other transmissions, DESIGN §4.3) and the part of it above the floor that it could not
    decode (jammers, collisions, overheard weaker packets) with the direction of the
    strongest undecoded transmission — MB-3's jamming detector and its false positives.

    Per agent compiled (`desim.core.kernels.hearing`): sums run in transmission order as
    numpy's column sum does; the dB conversions stay numpy ufuncs. ``rec`` None: nothing
    was transmitted (the noise is the floor and the jammers'); a silent step after a silent step
    over the same floor and jammers keeps the arrays it made (they depend on nothing else)."""
    A = sim.A
    # With no jammer active the noise is the floor wherever the agents are.
    key = (sim.channel.generation if sim._jamming else None, sim._jam_key)
    if sim._base_key != key:
        noise_dbm = sim.channel.noise_dbm(sim.active_jammers)
        sim._base_mw = 10.0 ** (noise_dbm[:A] / 10.0)
        sim._base_key = key
    if rec is None:
        if sim._silent_key == key:
            return   # silence again over the same floor and jammers: nothing heard changes
        sim._silent_key = key
        rec = sim._silence
    else:
        sim._silent_key = None
    levels, sim.loud_dir, positive = core_kernels.hearing(
        rec.rx_mw, np.asarray(rec.senders, np.int64), np.asarray(rec.captured, np.int64),
        sim._base_mw, sim._floor_mw, np.ascontiguousarray(sim.positions), A)
    if positive:
        db = 10.0 * np.log10(levels)
    else:
        with np.errstate(divide="ignore"):
            db = 10.0 * np.log10(levels)
    sim.noise_dbm, sim.undecoded_dbm = db
