"""MB-4: a static relay. Agents spread out as MB-1 does for ``settle_steps`` steps, then stop
where they are and only forward packets (greedy, as MB-1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behaviours.spacing import SpacingParams, spacing_velocity
from desim.core.behaviour import Decision, parameter_objects


@dataclass(frozen=True)
class MB4Params:
    """settle_steps: steps of MB-1 spacing before the agents freeze in place."""

    settle_steps: int = 2000


class MB4:
    number = 4                                   # the behaviour column of agents.parquet
    parameter_classes = (MB4Params, SpacingParams)   # behaviours.mb4.settle_steps, ...

    def __init__(self, n_agents: int, rng: np.random.Generator, dt: float = 0.1,
                 overrides: dict | None = None) -> None:
        self.dt = dt
        self.p, self.spacing = parameter_objects(self.parameter_classes, overrides)
        self.steps = 0

    def decide(self, obs, agents: np.ndarray) -> Decision:
        if self.steps < self.p.settle_steps:
            v = spacing_velocity(obs, agents, self.spacing, self.dt)
        else:
            v = np.zeros((len(agents), 2))
        self.steps += 1
        target, packet = obs.greedy_forward(agents)
        return Decision(v, target, packet)
