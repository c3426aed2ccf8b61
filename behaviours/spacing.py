"""Virtual-force spacing shared by MB-1 and MB-3: a relay chain evenly spread from source to sink."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behaviours._kernels import repel_walls, separation, spacing_targets
from desim.sensing.observation import Observation

__all__ = ["SpacingParams", "spacing_velocity", "wall_repulsion", "toward"]


@dataclass(frozen=True)
class SpacingParams:
    """Calibrated constants of the spacing force (docs/behaviours.md, "Calibrated constants", gives the reasons).

    separation_m: agents closer than this push each other apart, so a chain never collapses
        onto one point (m).
    wall_gain: wall repulsion at the wall, as a fraction of max speed, falling linearly to 0 at
        the LIDAR range.
    lone_carrier: where an agent with neither a source-ward nor a sink-ward neighbour goes
        when it holds packets: 1 (the default) its packet's sink, carrying them on; 0 back to
        the source, as every such agent did before (an empty one still does).
    """

    separation_m: float = 2.0
    wall_gain: float = 0.8
    lone_carrier: int = 1

    def __post_init__(self) -> None:
        if self.lone_carrier not in (0, 1):
            raise ValueError(f"lone_carrier: must be 0 or 1, got {self.lone_carrier!r}")


def toward(pos: np.ndarray, target: np.ndarray, max_speed: float, dt: float) -> np.ndarray:
    """(k, 2) velocity toward ``target`` at up to ``max_speed``, arriving without overshoot."""
    vec = target - pos
    d = np.hypot(vec[:, 0:1], vec[:, 1:2])
    speed = np.minimum(max_speed, d / dt)
    return np.where(d > 1e-9, vec / np.maximum(d, 1e-12) * speed, 0.0)


def spacing_velocity(obs: Observation, agents: np.ndarray, params: SpacingParams,
                     dt: float, linked: list | None = None) -> np.ndarray:
    """MB-1's spacing force for ``agents`` ((k,) indices) → (k, 2) m/s.

    Each agent moves to the midpoint of its source-ward and sink-ward neighbours; one that lacks
    a sink-ward neighbour heads for the sink (the chain's front stretches toward it), one that
    lacks a source-ward neighbour heads back for the source, and one that lacks both heads for
    the sink if it holds packets (``params.lone_carrier``), else for the source. A source- or sink-ward neighbour is
    the closest neighbour (ties: the lower index) closer than the agent to the source or sink;
    candidates are the swarm neighbours that serve the same pair of nodes (either way round:
    one chain per pair, so chains to different nodes do not pull each other off course) plus
    that node itself when it is a neighbour. Agents within
    ``separation_m`` of each other are pushed apart. Cost O(links of the k agents), over the
    observation's neighbour lists (`Observation.neighbour_lists`).

    ``linked``: a list that, when given, receives the (k,) bool "has both a source-ward and a
    sink-ward neighbour" (MB-2 needs it; passing it back saves a second neighbour search).
    The chain rule runs compiled (`behaviours._kernels.spacing_targets`).
    """
    agents = np.ascontiguousarray(agents, np.int64)
    pos = obs.positions
    A = obs.n_agents
    ptr, idx, ndist, _ = obs.neighbour_lists()
    pos = np.ascontiguousarray(pos, float)
    v, both, near = spacing_targets(
        pos, ptr, idx, ndist, agents, obs.sink_pos[agents],
        obs.source_pos[agents], np.ascontiguousarray(obs.sink, np.int64),
        np.ascontiguousarray(obs.source, np.int64), A, float(obs.max_speed), float(dt),
        float(params.separation_m), np.ascontiguousarray(obs.head, np.int64),
        bool(params.lone_carrier))
    if linked is not None:
        linked.append(both)
    # Separation among swarm neighbours (rare: only when some are that close), compiled over
    # the close pairs only (`behaviours._kernels.separation`).
    if near:
        v = separation(v, pos, ptr, idx, ndist, agents, A,
                       float(params.separation_m), float(obs.max_speed))
    return v


def wall_repulsion(obs: Observation, agents: np.ndarray, v: np.ndarray,
                   params: SpacingParams) -> np.ndarray:
    """Add repulsion from the closest wall in LIDAR range, never opposing the spacing velocity
    ``v`` (its component against ``v`` is dropped), so walls bend the path but never stop it.
    Compiled per agent (`behaviours._kernels.repel_walls`)."""
    return repel_walls(np.ascontiguousarray(v, float), np.ascontiguousarray(obs.wall_dist, float),
                       np.ascontiguousarray(obs.wall_dir, float),
                       np.ascontiguousarray(agents, np.int64), float(params.wall_gain),
                       float(obs.max_speed), float(obs.lidar_range))
