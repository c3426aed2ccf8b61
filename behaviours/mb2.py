"""MB-2: ferrying with wall circumvention — carry packets toward their destination, orbit walls."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from desim.core.behaviour import Decision, parameter_objects
from desim.sensing.observation import Observation

from ._kernels import mb2_steer
from .spacing import SpacingParams, spacing_velocity

__all__ = ["MB2", "MB2Params"]


@dataclass(frozen=True)
class MB2Params:
    """Calibrated constants of MB-2 (docs/behaviours.md, "Calibrated constants", gives the reasons).

    keep_m: distance the orbit holds from the wall it circles (m). An opening narrower than
        twice this cannot be passed: the repulsion from both jambs wins (paper: MB-2 "cannot
        pass narrow openings").
    radial_gain: how hard the orbit corrects toward ``keep_m`` (1/m, fraction of max speed).
    release_cos: the orbit ends when the goal direction points away from the wall by more than
        this (cosine of the angle between goal direction and the wall normal); a bug-algorithm
        rule so an agent leaves a wall once the wall is no longer between it and its goal.
    """

    keep_m: float = 2.0
    radial_gain: float = 1.0
    release_cos: float = -0.3


class MB2:
    """Ferrying with wall circumvention (paper §4.3, DESIGN §4.10).

    Agents follow the swarm's chain rule (toward the neighbours that lead to the packet's origin
    and destination, the front toward the destination) until they lie on a route between the
    two, then hold where they are (no even spacing), and forward each packet along the
    hop-count gradient, carrying it while no route exists. When a wall
    is within LIDAR range the motion is dominated by an orbit around it at ``keep_m``: the orbit
    direction is chosen toward the goal when the wall is first seen or when a closer wall
    appears, reversed when the agent cannot move without collision, and ended when the goal
    comes into range or the wall no longer lies toward the goal.

    Per-agent memory: orbit direction (+1 counter-clockwise, −1 clockwise, 0 not orbiting), the
    distance of the wall being orbited, and the last position (to notice being blocked).
    """

    number = 2
    #: The parameter dataclasses a scenario sets through ``behaviours.mb2.<key>``.
    parameter_classes = (MB2Params, SpacingParams)

    def __init__(self, n_agents: int, rng: np.random.Generator, dt: float = 0.1,
                 params: MB2Params | None = None, spacing: SpacingParams | None = None,
                 overrides: dict | None = None) -> None:
        self.dt = dt
        mine, space = parameter_objects(self.parameter_classes, overrides)
        self.p = params or mine
        self.spacing = spacing or space
        self.orbit = np.zeros(n_agents, np.int8)
        self.orbit_dist = np.full(n_agents, np.inf)
        self.last_pos = np.full((n_agents, 2), np.nan)
        self.last_speed = np.zeros(n_agents)

    def decide(self, obs: Observation, agents: np.ndarray) -> Decision:
        p = self.p
        agents = np.ascontiguousarray(agents, np.int64)
        pos = obs.positions[agents]
        target, packet = obs.greedy_forward(agents, rule="gradient")
        # The chain rule of MB-1 (toward the midpoint of source-ward and sink-ward neighbours,
        # the front toward the sink) sets where the agent wants to go; walls then take over:
        # the orbit rules run compiled (`behaviours._kernels.mb2_steer`), per agent:
        #  - blocked: it wanted to move last step but did not (the kernel stopped it at a wall);
        #  - the orbit starts (direction whose tangent points closer to the goal) when a wall is
        #    seen that the goal direction faces, restarts when a closer wall appears, reverses
        #    when blocked and ends when the goal comes into range or the wall is no longer
        #    toward the goal;
        #  - orbiting, it moves along the wall at full speed, correcting toward ``keep_m``;
        #  - a wall seen but not orbited (not toward the goal) only repels;
        #  - near a wall, an agent linked both ways stays put: the chain's straightening pull
        #    would drag it into the wall's radio shadow and break the arc around the wall;
        #  - anywhere, an agent linked both ways that has a route (finite hop count) to both
        #    its source and its sink stays put: MB-2 moves until the data has a way through,
        #    then holds where it is, without evening out the chain (DESIGN §4.10).
        linked: list = []
        v = spacing_velocity(obs, agents, self.spacing, self.dt, linked)
        hops = obs.hops_to_nodes()
        A = obs.n_agents
        on_route = (np.isfinite(hops[agents, obs.sink[agents] - A])
                    & np.isfinite(hops[agents, obs.source[agents] - A]))
        orbit = self.orbit[agents].astype(np.int64)
        odist = self.orbit_dist[agents]
        speeds = mb2_steer(
            v, pos, self.last_pos[agents], self.last_speed[agents],
            np.ascontiguousarray(obs.wall_dist[agents], float),
            np.ascontiguousarray(obs.wall_dir[agents], float), orbit, odist,
            np.ascontiguousarray(obs.nbr[agents, obs.sink[agents]], bool), linked[0], on_route,
            float(obs.max_speed), float(p.keep_m), float(p.radial_gain), float(p.release_cos))
        self.orbit[agents] = orbit
        self.orbit_dist[agents] = odist
        self.last_pos[agents] = pos
        self.last_speed[agents] = speeds
        return Decision(v, target, packet)
