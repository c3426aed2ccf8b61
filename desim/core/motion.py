"""The agents' and the mobile nodes' move of a step: the speed limit and dead band, the arena,
walls that stop (and slide) an agent, waypoints at node speed."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from desim.core import kernels as core_kernels

if TYPE_CHECKING:
    from desim.core.simulation import Simulation

__all__ = ["move_agents", "move_nodes"]


def move_agents(sim: Simulation) -> None:
    """Clip each commanded velocity to max speed, step, stay in the arena and stop at walls
    (`desim.core.kernels.move_agents`); agents within reach of a wall take the exact swept-disc
    test and slide along it (`radio.Walls.stop_moves`, compiled)."""
    A = sim.A
    w, h = sim.arena
    r = sim.radius
    pos = sim.positions[:A]
    # Dead band (in the kernel): a commanded move under 0.1 mm is no move, so agents at
    # equilibrium keep every position-dependent computation cached.
    new, v, step_len, moved = core_kernels.move_agents(
        np.ascontiguousarray(sim.velocity, float), np.ascontiguousarray(pos),
        sim.max_speed, sim.dt, r, w, h)
    sim.velocity = v                  # as commanded after the speed limit and dead band
    if sim.has_walls:
        # Only agents whose LIDAR wall distance (sensed this step from the same positions) is
        # within reach of this move take the exact swept-disc test; a blocked one slides along
        # the wall (the velocity less its part toward the closest wall, 1 mm off it) or stays.
        blocked, moved_after = sim.walls.stop_moves(pos, new, v, step_len, sim._wall_d,
                                                    sim._wall_dir, r, sim.dt)
        if blocked:
            moved = moved_after
    if moved:
        sim.positions[:A] = new
        sim._pos_version += 1


def move_nodes(sim: Simulation) -> None:
    """One step of every mobile node along its waypoints (at most node_speed × dt)."""
    for dev, pts in sim._waypoints.items():
        budget = sim._node_step
        pos = sim.positions[dev]
        while pts and budget > 0:
            vec = pts[0] - pos
            d = float(np.hypot(*vec))
            if d <= budget:
                pos = pts.pop(0).copy()
                budget -= d
            else:
                pos = pos + vec * (budget / d)
                budget = 0.0
        if np.any(sim.positions[dev] != pos):
            sim.positions[dev] = pos
            sim._pos_version += 1
            sim.node_track.append((sim.traffic.now, dev - sim.A, float(pos[0]), float(pos[1])))
