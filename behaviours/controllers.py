"""Controllers that never change behaviour: a fixed MB for the whole run, and Rand(MB)."""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from desim.core.behaviour import (
    Activity,
    ControllerContext,
    Decision,
    behaviour_numbers,
    make_behaviour,
)
from desim.sensing.observation import Observation

__all__ = ["FixedController", "RandomController", "BEHAVIOUR_NAMES"]

#: Behaviour number → name of the built-in behaviours (`desim.core.behaviour.behaviour_numbers`
#: gives every registered one, plug-ins included).
BEHAVIOUR_NAMES = {1: "mb1", 2: "mb2", 3: "mb3"}


class FixedController:
    """Every agent runs one behaviour for the whole run."""

    def __init__(self, ctx: ControllerContext, behaviour: str, name: str | None = None) -> None:
        self.name = name or behaviour
        self.behaviour = make_behaviour(behaviour, ctx)
        self.n = ctx.n_agents
        self.active = np.full(self.n, self.behaviour.number, np.int8)
        self.selected = np.zeros(self.n, bool)
        self.labels: list[str] = []
        self._agents = np.arange(self.n)
        self._none = np.full(self.n, -1, np.int16)
        self._quiet = np.zeros(self.n, bool)

    def decide(self, obs: Observation) -> Decision:
        return self.behaviour.decide(obs, self._agents)

    def broadcasting(self, step: int) -> np.ndarray:
        return self._quiet

    def belief(self, agent: int) -> Any:
        return None

    def receive_belief(self, agent: int, payload: Any) -> None:
        pass

    def activities(self) -> list[Activity]:
        return []   # nothing periodic: no SimPy process beyond the kernel's own

    def prediction(self) -> np.ndarray:
        return self._none


class RandomController(FixedController):
    """Rand(MB): one MB drawn for the whole swarm at the start, kept.

    The draw is uniform over every registered behaviour, in order of behaviour number (with the
    built-in three, ``integers(0, 3)`` picks MB-1, MB-2 or MB-3; an installed MB-4 joins them).
    It comes from a generator seeded by a word of the run's behaviour stream and the CRC-32 of
    the scenario's name, so scenarios that share their seeds (the generated environments all
    have scenario seed 0, and a study runs them on the same run seeds) still draw independently,
    as the paper's Rand(MB) does per environment; the same scenario and seeds draw the same MB."""

    def __init__(self, ctx: ControllerContext) -> None:
        numbers = behaviour_numbers()
        order = sorted(numbers)
        word = int(ctx.rng.integers(0, 2**63))
        rng = np.random.default_rng([word, zlib.crc32(ctx.scenario_name.encode())])
        choice = order[int(rng.integers(0, len(order)))]
        super().__init__(ctx, numbers[choice], name="rand")
