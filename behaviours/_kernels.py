"""Compiled per-agent rules of MB-2 (orbit around walls) and MB-3 (detection, memory and
avoidance). Also MB-1's spacing targets. Same rules as desim's kernels: IEEE arithmetic only, never fast-math, so the
velocities are the ones the array formulation gives."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ['mb2_steer', 'mb3_avoid', 'mb3_step', 'repel_walls', 'separation', 'spacing_targets']

_jit = numba.njit(cache=True, nogil=True)


@_jit
def mb2_steer(v, pos, last_pos, last_speed, wd, n, orbit, odist, goal_in_range, linked,
              on_route, max_speed, keep_m, radial_gain, release_cos):
    """MB-2's wall circumvention applied to the chain-rule velocity v (k, 2), in place: orbit
    state updates and the orbit, repulsion and hold-still rules of behaviours.mb2.MB2.decide
    (an agent linked both ways holds near a wall, or anywhere once it is on a route to both
    ends, ``on_route``).
    ``orbit`` (int64) and ``odist`` are updated in place; returns the speeds (k,)."""
    k = v.shape[0]
    speeds = np.empty(k)
    for i in range(k):
        vx, vy = v[i, 0], v[i, 1]
        speed = math.sqrt(vx * vx + vy * vy)
        gx = gy = 0.0
        if speed > 1e-9:
            m = max(speed, 1e-12)
            gx, gy = vx / m, vy / m
        nx, ny = n[i, 0], n[i, 1]
        w = wd[i]
        seen = np.isfinite(w)
        o = orbit[i]
        od = odist[i]
        dx, dy = pos[i, 0] - last_pos[i, 0], pos[i, 1] - last_pos[i, 1]
        moved = math.sqrt(dx * dx + dy * dy)
        blocked = last_speed[i] > 0.2 * max_speed and moved < 1e-6
        facing = gx * nx + gy * ny
        # The orbit direction whose tangent (−ny, nx)·sign points closer to the goal.
        t = -ny * gx + nx * gy
        ccw = 1 if t >= 0 else -1                  # sign, 0 counted as counter-clockwise
        start = seen and o == 0 and facing > release_cos
        closer = seen and o != 0 and w < od - keep_m
        if start or closer:
            o = ccw
        if blocked and o != 0:
            o = -o
        if (not seen) or goal_in_range[i] or facing < release_cos:
            o = 0
        if o != 0:
            od = w if (start or closer) else min(od, w)
        else:
            od = np.inf
        orbit[i] = o
        odist[i] = od
        if o != 0:
            tx, ty = -ny * o, nx * o
            radial = min(max(radial_gain * (w - keep_m), -1.0), 1.0)
            ox, oy = tx + radial * nx, ty + radial * ny
            norm = max(math.sqrt(ox * ox + oy * oy), 1e-12)
            vx, vy = ox / norm * max_speed, oy / norm * max_speed
        elif seen:
            # Plain repulsion from a wall seen but not orbited (it does not lie toward the goal).
            push = min(max(radial_gain * (keep_m - w), 0.0), 1.0)
            vx, vy = vx - push * nx * max_speed, vy - push * ny * max_speed
        if linked[i] and (seen or on_route[i]):
            vx, vy = 0.0, 0.0
        v[i, 0], v[i, 1] = vx, vy
        speeds[i] = math.sqrt(vx * vx + vy * vy)
    return speeds


@_jit
def mb3_avoid(v, det, jam_dir, loud_dir, last_detect, avoid_dir, step, memory_steps,
              retreat_speed):
    """MB-3's jammer avoidance applied to v (k, 2) in place (behaviours.mb3.MB3.decide): a
    detecting agent records the step and the source direction (the strongest jammer's, else the
    loudest undecoded transmission's, if any); while within memory it drops the velocity
    component toward the source, and a detecting one retreats from it. ``last_detect`` and
    ``avoid_dir`` (the agents' rows) are updated in place."""
    k = v.shape[0]
    for i in range(k):
        if det[i]:
            last_detect[i] = step
            sx, sy = jam_dir[i, 0], jam_dir[i, 1]
            if sx == 0 and sy == 0:
                sx, sy = loud_dir[i, 0], loud_dir[i, 1]
            if sx != 0 or sy != 0:
                avoid_dir[i, 0], avoid_dir[i, 1] = sx, sy
    any_avoiding = False
    for i in range(k):
        if step - last_detect[i] < memory_steps:
            any_avoiding = True
    if not any_avoiding:
        return
    for i in range(k):
        ux, uy = avoid_dir[i, 0], avoid_dir[i, 1]
        vx, vy = v[i, 0], v[i, 1]
        if step - last_detect[i] < memory_steps:
            toward = max(vx * ux + vy * uy, 0.0)
            vx, vy = vx - toward * ux, vy - toward * uy
        if det[i]:
            vx, vy = vx - retreat_speed * ux, vy - retreat_speed * uy
        v[i, 0], v[i, 1] = vx, vy


@_jit
def mb3_step(v, agents, undecoded, streak, jam_dir, loud_dir, last_detect, avoid_dir, step,
             detect_dbm, persist_steps, memory_steps, retreat_speed):
    """MB-3's detection and avoidance for ``agents`` on their velocities v (k, 2), in place,
    reading and updating the swarm-wide memory arrays (streak, last_detect, avoid_dir) by agent
    index: the detection rule of behaviours.mb3.MB3.detect_dbm, then `mb3_avoid`."""
    k = agents.shape[0]
    det = np.zeros(k, np.bool_)
    for i in range(k):
        a = agents[i]
        streak[a] = streak[a] + 1 if undecoded[a] >= detect_dbm else 0
        det[i] = streak[a] >= persist_steps
    last = np.empty(k, np.int64)
    avoid = np.empty((k, 2))
    jd = np.empty((k, 2))
    ld = np.empty((k, 2))
    for i in range(k):
        a = agents[i]
        last[i] = last_detect[a]
        avoid[i, 0], avoid[i, 1] = avoid_dir[a, 0], avoid_dir[a, 1]
        jd[i, 0], jd[i, 1] = jam_dir[a, 0], jam_dir[a, 1]
        ld[i, 0], ld[i, 1] = loud_dir[a, 0], loud_dir[a, 1]
    mb3_avoid(v, det, jd, ld, last, avoid, step, memory_steps, retreat_speed)
    for i in range(k):
        a = agents[i]
        last_detect[a] = last[i]
        avoid_dir[a, 0], avoid_dir[a, 1] = avoid[i, 0], avoid[i, 1]


@_jit
def _ward(P, idx, ndist, lo, hi, a, ax, ay, anchor_dev, A, all_sink, all_source):
    """Agent a's closest neighbour closer than a to the anchor (ax, ay), or -1: among its
    neighbours idx[lo:hi] (ascending, distances ndist[lo:hi]), the swarm neighbours that serve
    a's node pair (either orientation: the same chain) and the anchor device itself
    (spacing_velocity)."""
    mine = math.hypot(P[a, 0] - ax, P[a, 1] - ay)
    best = -1
    bv = np.inf
    for k in range(lo, hi):
        j = idx[k]
        if (j < A or j == anchor_dev) and ndist[k] < bv:
            if j < A and not (
                    (all_sink[j] == all_sink[a] and all_source[j] == all_source[a])
                    or (all_sink[j] == all_source[a] and all_source[j] == all_sink[a])):
                continue
            if math.hypot(P[j, 0] - ax, P[j, 1] - ay) < mine:
                best = j
                bv = ndist[k]
    return best


@_jit
def spacing_targets(P, ptr, idx, ndist, agents, sink_pos, src_pos, all_sink, all_source, A,
                    max_speed, dt, separation, head, lone_carrier):
    """MB-1's chain rule for `agents`: velocity (k, 2) toward the midpoint of the source-ward and
    sink-ward neighbours (else the sink, else the source; an agent with neither that holds a
    packet, ``head[a] >= 0``, heads for the sink when ``lone_carrier`` is true, so it carries
    its packets on) at up to max_speed without overshoot,
    the wards taken among the agents serving the same pair (``all_sink``, ``all_source``: the
    served pair of every agent, by agent index; ``sink_pos``, ``src_pos``: its ends' assumed
    positions, by row of ``agents``), (k,) "linked both ways", and whether any agent is within
    ``separation`` of a swarm neighbour (the separation push is then the caller's,
    behaviours.spacing). Neighbours as lists (ptr, idx, ndist:
    `desim.sensing.observation.Observation.neighbour_lists`), so the cost is O(links)."""
    k = agents.shape[0]
    v = np.zeros((k, 2))
    both = np.zeros(k, np.bool_)
    close = False
    for i in range(k):
        a = agents[i]
        lo, hi = ptr[a], ptr[a + 1]
        for e in range(lo, hi):
            if idx[e] < A and ndist[e] < separation:
                close = True
        sw = _ward(P, idx, ndist, lo, hi, a, sink_pos[i, 0], sink_pos[i, 1], all_sink[a], A,
                   all_sink, all_source)
        rw = _ward(P, idx, ndist, lo, hi, a, src_pos[i, 0], src_pos[i, 1], all_source[a], A,
                   all_sink, all_source)
        if sw >= 0 and rw >= 0:
            both[i] = True
            tx = 0.5 * (P[sw, 0] + P[rw, 0])
            ty = 0.5 * (P[sw, 1] + P[rw, 1])
        elif rw >= 0 or (lone_carrier and sw < 0 and head[a] >= 0):
            # lacks sink-ward → go to the sink; so does a lone agent carrying packets
            tx, ty = sink_pos[i, 0], sink_pos[i, 1]
        else:
            tx, ty = src_pos[i, 0], src_pos[i, 1]
        x = tx - P[a, 0]
        y = ty - P[a, 1]
        d = math.hypot(x, y)
        if d > 1e-9:
            m = max(d, 1e-12)
            speed = min(max_speed, d / dt)
            v[i, 0] = x / m * speed
            v[i, 1] = y / m * speed
    return v, both, close


@_jit
def separation(v, pos, ptr, idx, ndist, agents, A, separation_m, max_speed):
    """MB-1's separation push added to the spacing velocity v (k, 2): for each agent, the sum
    over swarm neighbours closer than ``separation_m``, in neighbour order, of its offset from
    them weighted by (1 − d / separation) / max(d, 1e-6). Only the neighbour lists are visited
    (ptr, idx, ndist, as `spacing_targets`), so the cost follows the links."""
    k = agents.shape[0]
    out = v.copy()
    for i in range(k):
        a = agents[i]
        sx = 0.0
        sy = 0.0
        for e in range(ptr[a], ptr[a + 1]):
            j = idx[e]
            d = ndist[e]
            if j < A and d < separation_m:
                w = (1.0 - d / separation_m) / max(d, 1e-6)
                sx += (pos[a, 0] - pos[j, 0]) * w
                sy += (pos[a, 1] - pos[j, 1]) * w
        out[i, 0] = v[i, 0] + max_speed * sx
        out[i, 1] = v[i, 1] + max_speed * sy
    return out


@_jit
def repel_walls(v, wall_dist, wall_dir, agents, wall_gain, max_speed, lidar_range):
    """MB-1's (and MB-3's) wall repulsion added to v (k, 2): push away from the closest wall in
    LIDAR range with strength gain · max_speed · (1 − d / range), minus any component of the
    push against v's direction, so walls bend a path but never stop it. Agents with no wall in
    range keep v exactly."""
    k = agents.shape[0]
    out = v.copy()
    g = wall_gain * max_speed
    for i in range(k):
        a = agents[i]
        wd = wall_dist[a]
        if not math.isfinite(wd):
            continue
        s = g * (1.0 - wd / lidar_range)
        rx = -wall_dir[a, 0] * s
        ry = -wall_dir[a, 1] * s
        speed = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
        if speed > 1e-9:
            m = max(speed, 1e-12)
            ux = v[i, 0] / m
            uy = v[i, 1] / m
        else:
            ux = 0.0
            uy = 0.0
        along = rx * ux + ry * uy
        back = min(along, 0.0)
        out[i, 0] = v[i, 0] + (rx - back * ux)
        out[i, 1] = v[i, 1] + (ry - back * uy)
    return out
