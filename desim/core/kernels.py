"""Compiled world update of a step (numba, cached on disk after the first compile): the
agents' move and what each agent heard.

They use only IEEE arithmetic, comparisons, sqrt and hypot (the same libm hypot numpy's
np.hypot calls), never fast-math, so every value and every choice is the same to the last
bit as the array formulations they replace (benchmarks/identity_check.py checks whole runs).
Ties go to the lower device index, as np.argmin's first minimum.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ['hearing', 'move_agents']

_jit = numba.njit(cache=True, nogil=True)


@_jit
def move_agents(v, P, max_speed, dt, r, w, h):
    """The kernel's move of A agents: velocity clipped to max speed (a dead band below 0.1 mm
    per step is no move), step, clip into the arena [r, w − r] × [r, h − r]. Returns (new (A, 2),
    clipped velocity (A, 2), step length (A,), whether any position changed)
    (desim.core.simulation.Simulation._move)."""
    A = v.shape[0]
    new = np.empty((A, 2))
    vel = np.empty((A, 2))
    step = np.empty(A)
    moved = False
    for a in range(A):
        vx, vy = v[a, 0], v[a, 1]
        sp = math.hypot(vx, vy)
        if sp > max_speed:
            f = max_speed / sp
            vx, vy = vx * f, vy * f
        if min(sp, max_speed) * dt < 1e-4:
            vx, vy = 0.0, 0.0
        px, py = P[a, 0], P[a, 1]
        nx = min(max(px + vx * dt, r), w - r)
        ny = min(max(py + vy * dt, r), h - r)
        new[a, 0], new[a, 1] = nx, ny
        vel[a, 0], vel[a, 1] = vx, vy
        step[a] = math.hypot(nx - px, ny - py)
        if nx != px or ny != py:
            moved = True
    return new, vel, step, moved


@_jit
def hearing(rx_mw, senders, captured, base_mw, floor_mw, P, A):
    """What each of the first A devices heard in one step from m transmissions (rx_mw (m, n),
    m >= 0; ``captured`` (n,) as radio.Reception's). Returns ``levels`` (2, A) mW — row 0 the
    total power (base, plus the transmissions summed in order, a sender not hearing itself),
    row 1 the part above the floor not decoded, negative rounding clipped to 0 as np.maximum
    does —, the unit vector (A, 2) toward the strongest transmission it did not decode (first
    on ties; 0 if none) and whether every undecoded part is positive (then its dB needs no log
    of 0) (desim.core.simulation.Simulation._hearing)."""
    m = rx_mw.shape[0]
    levels = np.empty((2, A))
    loud = np.zeros((A, 2))
    positive = True
    col = np.empty(m)
    for j in range(A):
        tot = base_mw[j]
        decoded = 0.0
        if m:
            for k in range(m):
                col[k] = 0.0 if senders[k] == j else rx_mw[k, j]
            acc = col[0]
            for k in range(1, m):
                acc += col[k]
            tot += acc
            c = captured[j]
            if c >= 0:
                decoded = col[c]
                col[c] = 0.0
            best = 0
            for k in range(1, m):
                if col[k] > col[best]:
                    best = k
            if col[best] > 0:
                vx = P[senders[best], 0] - P[j, 0]
                vy = P[senders[best], 1] - P[j, 1]
                norm = math.sqrt(vx * vx + vy * vy)
                if norm > 0:
                    d = max(norm, 1e-12)
                    loud[j, 0] = vx / d
                    loud[j, 1] = vy / d
        und = tot - decoded - floor_mw
        if und < 0.0:
            und = 0.0
        if not und > 0.0:
            positive = False
        levels[0, j] = tot
        levels[1, j] = und
    return levels, loud, positive
