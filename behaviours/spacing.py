"""Virtual-force spacing shared by MB-1 and MB-3: a relay chain evenly spread from source to sink."""

from __future__ import annotations

import numpy as np

from desim.sensing import Observation

__all__ = ["SpacingParams", "spacing_velocity", "wall_repulsion", "toward"]


class SpacingParams:
    """Calibrated constants of the spacing force (docs/calibration-constants.md gives reasons).

    separation_m: agents closer than this push each other apart, so a chain never collapses
        onto one point (m).
    wall_gain: wall repulsion at the wall, as a fraction of max speed, falling linearly to 0 at
        the LIDAR range.
    """

    def __init__(self, separation_m: float = 2.0, wall_gain: float = 0.8) -> None:
        self.separation_m = separation_m
        self.wall_gain = wall_gain


def toward(pos: np.ndarray, target: np.ndarray, max_speed: float, dt: float) -> np.ndarray:
    """(k, 2) velocity toward ``target`` at up to ``max_speed``, arriving without overshoot."""
    vec = target - pos
    d = np.hypot(vec[:, 0:1], vec[:, 1:2])
    speed = np.minimum(max_speed, d / dt)
    return np.where(d > 1e-9, vec / np.maximum(d, 1e-12) * speed, 0.0)


def _ward(nb: list, nd: list, d_anchor: list, a: int, anchor_dev: int, A: int) -> int:
    """Index of agent a's closest neighbour that is closer to the anchor than a itself, or -1
    (ties: the lower index). Candidates are swarm neighbours plus the anchor device itself (the
    packet's origin or destination node) when it is a neighbour; other network nodes do not
    relay. ``nb``: a's neighbours, ascending; ``nd``: its distances to every device;
    ``d_anchor``: every device's distance to the anchor."""
    mine = d_anchor[a]
    best, bv = -1, np.inf
    for j in nb:
        if d_anchor[j] < mine and nd[j] < bv and (j < A or j == anchor_dev):
            best, bv = j, nd[j]
    return best


def spacing_velocity(obs: Observation, agents: np.ndarray, params: SpacingParams,
                     dt: float, linked: list | None = None) -> np.ndarray:
    """MB-1's spacing force for ``agents`` ((k,) indices) → (k, 2) m/s.

    Each agent moves to the midpoint of its source-ward and sink-ward neighbours; one that lacks
    a sink-ward neighbour heads for the sink (the chain's front stretches toward it), one that
    lacks a source-ward neighbour heads back for the source. Agents within ``separation_m`` of
    each other are pushed apart. Cost O(k·n).

    ``linked``: a list that, when given, receives the (k,) bool "has both a source-ward and a
    sink-ward neighbour" (MB-2 needs it; passing it back saves a second neighbour search).

    The neighbour choices run as plain Python over the step's lists (a handful of agents);
    distances and the step toward the target use the numpy ufuncs of an array formulation on
    the same operands, so the velocities are the same to the last bit.
    """
    agents = np.asarray(agents)
    k = agents.shape[0]
    pos = obs.positions
    A = obs.n_agents
    L = obs.lists()
    P = L.pos
    snk_pos = obs.sink_pos[agents]
    src_pos = obs.source_pos[agents]
    anchors = np.concatenate([snk_pos, src_pos])                      # (2k, 2)
    d_anchor = np.hypot(pos[None, :, 0] - anchors[:, 0:1],
                        pos[None, :, 1] - anchors[:, 1:2]).tolist()   # (2k, n)
    snk_l, src_l = snk_pos.tolist(), src_pos.tolist()
    sinks, sources = obs.sink[agents].tolist(), obs.source[agents].tolist()
    nbr, nbr_dist = L.nbr, L.nbr_dist
    sep = params.separation_m
    both_l, vx, vy, close = [], [], [], False
    for i, a in enumerate(agents.tolist()):
        nb, nd = nbr[a], nbr_dist[a]
        sw = _ward(nb, nd, d_anchor[i], a, sinks[i], A)
        rw = _ward(nb, nd, d_anchor[k + i], a, sources[i], A)
        both = sw >= 0 and rw >= 0
        both_l.append(both)
        if both:
            (x1, y1), (x2, y2) = P[sw], P[rw]
            tx, ty = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        elif rw >= 0:                                   # lacks sink-ward → go to the sink
            tx, ty = snk_l[i]
        else:
            tx, ty = src_l[i]
        vx.append(tx - P[a][0])
        vy.append(ty - P[a][1])
        close = close or any(nd[j] < sep for j in nb if j < A)
    if linked is not None:
        linked.append(np.array(both_l, bool))
    # toward(): at up to max speed, arriving without overshoot.
    d = np.hypot(np.array(vx), np.array(vy)).tolist()
    vmax = obs.max_speed
    out = []
    for x, y, di in zip(vx, vy, d):
        if di > 1e-9:
            m, speed = max(di, 1e-12), min(vmax, di / dt)
            out.append((x / m * speed, y / m * speed))
        else:
            out.append((0.0, 0.0))
    v = np.array(out, float).reshape(k, 2)
    if close:
        # Separation among swarm neighbours (rare: agents closer than separation_m).
        me = pos[agents]
        dd = obs.nbr_dist[agents, :A]
        c = dd < sep
        diff = me[:, None, :] - pos[None, :A, :]
        with np.errstate(invalid="ignore"):
            w = np.where(c, (1.0 - dd / sep) / np.maximum(dd, 1e-6), 0.0)
        v = v + obs.max_speed * np.sum(diff * w[:, :, None], axis=1)
    return v


def wall_repulsion(obs: Observation, agents: np.ndarray, v: np.ndarray,
                   params: SpacingParams) -> np.ndarray:
    """Add repulsion from the closest wall in LIDAR range, never opposing the spacing velocity
    ``v`` (its component against ``v`` is dropped), so walls bend the path but never stop it."""
    wd = obs.wall_dist[agents]
    near = np.isfinite(wd)
    if not near.any():
        return v
    strength = np.where(near, params.wall_gain * obs.max_speed * (1.0 - wd / obs.lidar_range), 0.0)
    rep = -obs.wall_dir[agents] * strength[:, None]
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    u = np.where(speed > 1e-9, v / np.maximum(speed, 1e-12), 0.0)
    along = np.sum(rep * u, axis=1, keepdims=True)
    rep = rep - np.minimum(along, 0.0) * u
    return v + rep
