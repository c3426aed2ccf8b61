"""MB-3: spacing relay with jammer avoidance and a 500-step avoidance memory."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from desim.core.behaviour import Decision, parameter_objects
from desim.sensing.observation import Observation

from ._kernels import mb3_step
from .spacing import SpacingParams, spacing_velocity, wall_repulsion

__all__ = ["MB3", "MB3Params"]


@dataclass(frozen=True)
class MB3Params:
    """Calibrated constants of MB-3 (docs/behaviours.md, "Calibrated constants", gives the reasons).

    detect_margin_db: jamming is detected when the energy an agent heard last step that it
        could not decode (jammers plus undecodable or overheard transmissions, above the floor)
        reaches the radio's noise limit (``obs.noise_limit_dbm``: sensitivity − SNIR threshold,
        the noise at which links at the edge of range fail) minus this margin, so detection
        starts just outside the zone where the noise would spoil links (−78 dBm with the default
        radio, −83 dBm with Env 2.x's). Collisions and busy channels also produce undecodable
        energy: those are MB-3's false positives.
    memory_steps: the agent avoids the noise source until this many steps pass with no
        detection (paper: 500).
    retreat: speed of the retreat away from the source while detecting, fraction of max speed.
    persist_steps: the energy must be heard on this many consecutive steps: a jammer is on every
        step, a collision is not, so only runs of busy steps give false positives.
    """

    detect_margin_db: float = 3.0
    memory_steps: int = 500
    retreat: float = 1.0
    persist_steps: int = 50


class MB3:
    """Jammer avoidance (paper §4.3, DESIGN §4.10).

    MB-1's spacing and forwarding, plus: on detection the agent records the direction of the noise
    source (the strongest active jammer it senses, else the strongest transmission it could not
    decode) and retreats from it at full speed; until ``memory_steps`` pass with no detection it
    never moves toward that source (the velocity component toward it is removed).
    """

    number = 3
    #: The parameter dataclasses a scenario sets through ``behaviours.mb3.<key>``.
    parameter_classes = (MB3Params, SpacingParams)

    def __init__(self, n_agents: int, rng: np.random.Generator, dt: float = 0.1,
                 params: MB3Params | None = None, spacing: SpacingParams | None = None,
                 overrides: dict | None = None) -> None:
        self.dt = dt
        mine, space = parameter_objects(self.parameter_classes, overrides)
        self.p = params or mine
        self.spacing = spacing or space
        self.last_detect = np.full(n_agents, -10**9, np.int64)
        self.streak = np.zeros(n_agents, np.int64)
        self.avoid_dir = np.zeros((n_agents, 2))

    def detect_dbm(self, obs: Observation) -> float:
        """The detection threshold: the radio's noise limit minus ``detect_margin_db``. Jamming
        is detected when the undecodable energy heard reaches it on ``persist_steps``
        consecutive steps."""
        return float(obs.noise_limit_dbm - self.p.detect_margin_db)

    def decide(self, obs: Observation, agents: np.ndarray) -> Decision:
        v = spacing_velocity(obs, agents, self.spacing, self.dt)
        v = wall_repulsion(obs, agents, v, self.spacing)
        # Detection (see `detect_dbm`), its memory and the avoidance rules, per agent
        # (`behaviours._kernels.mb3_step`).
        v = np.ascontiguousarray(v, float)
        mb3_step(v, np.ascontiguousarray(agents, np.int64),
                 np.ascontiguousarray(obs.undecoded_dbm, float), self.streak,
                 np.ascontiguousarray(obs.jam_dir, float),
                 np.ascontiguousarray(obs.loud_dir, float), self.last_detect,
                 self.avoid_dir, int(obs.step), self.detect_dbm(obs),
                 int(self.p.persist_steps), int(self.p.memory_steps),
                 float(self.p.retreat * obs.max_speed))
        target, packet = obs.greedy_forward(agents)
        return Decision(v, target, packet)

    def avoiding(self, step: int) -> np.ndarray:
        """(A,) bool: agents still inside their avoidance memory at ``step``."""
        return step - self.last_detect < self.p.memory_steps
