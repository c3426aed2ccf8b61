"""MB-1: spacing relay — an evenly spread chain with greedy forwarding and wall repulsion."""

from __future__ import annotations

import numpy as np

from desim.core.behaviour import Decision, parameter_objects
from desim.sensing.observation import Observation

from .spacing import SpacingParams, spacing_velocity, wall_repulsion

__all__ = ["MB1"]


class MB1:
    """Spacing relay (paper §4.3, DESIGN §4.10).

    Agents spread evenly between packet origin, destination and each other; each packet goes to
    the neighbour closest to its destination that is closer than the agent. Walls in LIDAR range
    repel without ever overriding the spacing. No reaction to jamming.
    """

    number = 1
    #: The parameter dataclasses a scenario sets through ``behaviours.mb1.<key>``.
    parameter_classes = (SpacingParams,)

    def __init__(self, n_agents: int, rng: np.random.Generator, dt: float = 0.1,
                 params: SpacingParams | None = None, overrides: dict | None = None) -> None:
        self.dt = dt
        self.params = params or parameter_objects(self.parameter_classes, overrides)[0]

    def decide(self, obs: Observation, agents: np.ndarray) -> Decision:
        v = spacing_velocity(obs, agents, self.params, self.dt)
        v = wall_repulsion(obs, agents, v, self.params)
        target, packet = obs.greedy_forward(agents)
        return Decision(v, target, packet)
