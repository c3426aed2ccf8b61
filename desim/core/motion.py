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
    (`desim.core.kernels.move_agents`); the rare agents near a wall take the exact swept-disc
    test on arrays."""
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
    # Only agents whose LIDAR wall distance (sensed this step from the same positions) is
    # within reach of this move need the exact swept-disc test; most steps none do.
    if sim.has_walls:
        near = (step_len > 0) & (sim._wall_d <= r + step_len + 1e-6)
        if near.any():
            idx = np.flatnonzero(near)
            ok = sim.walls.motion_clear_unchecked(pos[idx], new[idx], r)
            blocked = idx[~ok]
            if len(blocked):
                # Slide along the wall: drop the velocity component toward the closest wall.
                nrm = sim._wall_dir[blocked]
                vb = v[blocked]
                into = np.sum(vb * nrm, axis=1, keepdims=True)
                vt = vb - np.maximum(into, 0.0) * nrm
                # ... and step 1 mm off it, so a slide at exactly the collision radius is
                # not refused by the strict clearance test.
                alt = pos[blocked] + vt * sim.dt - 1e-3 * nrm
                ok2 = sim.walls.motion_clear_unchecked(pos[blocked], np.ascontiguousarray(alt), r)
                new[blocked] = np.where(ok2[:, None], alt, pos[blocked])
                moved = bool((new != pos).any())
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
