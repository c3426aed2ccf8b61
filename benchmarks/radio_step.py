"""Benchmark: one full radio step at 11, 100 and 1,000 devices, beside a plain-Python loop.

A step is what the simulation core does once per 0.1 s: move the agents 2.2 cm (network nodes
stay still), update the channel (link budget + wall loss of moved pairs, jammer power), list the
beacon links (noise: floor + jammer), open the step, carrier-sense and start 4 transmissions
(shadowing σ = 3 dB drawn per transmission), resolve them by SNIR. All 4 start whatever carrier
sense says, so every step resolves the same 4-transmission workload.

Run: python benchmarks/radio_step.py   (prints figures, asserts nothing)
"""

from __future__ import annotations

import math
import os
import random
import time

import numpy as np

from radio import BROADCAST, Channel, Jammers, LogDistance, Shadowing, Walls

TX, FLOOR, SENS, THR, CS, SIGMA = 12.0, -100.0, -65.0, 10.0, -68.0, 3.0
PL0, EXP = 40.05, 2.5
STEP_M = 0.022


def world(n: int, arena: float, n_walls: int, n_nodes: int, seed: int):
    """Random walls (5 or 100 dB, 5–30 m long), one 5 dBm jammer at the centre, n devices."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0, arena, (n_walls, 2))
    ang = rng.uniform(0, 2 * np.pi, n_walls)
    length = rng.uniform(5, 30, n_walls)
    end = start + length[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    walls = Walls(np.stack([start, end], axis=1), rng.choice([5.0, 100.0], n_walls))
    jam_pos = np.array([[arena / 2, arena / 2]])
    pos = rng.uniform(0, arena, (n, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    vel = STEP_M * np.column_stack([np.cos(heading), np.sin(heading)])
    vel[n - n_nodes:] = 0.0  # agents first, then the static network nodes
    return walls, jam_pos, pos, vel, rng


def numpy_step(ch, rng, pos, vel, intents, active):
    pos += vel  # agents turn round every 100 steps (see bench_numpy), so they stay in the arena
    ch.update(pos)
    ch.beacon_links(active)
    st = ch.begin_step(rng, active)
    clear = 0
    for s, t in intents:
        clear += st.clear_to_send(s)
        st.start(s, t)
    return st.resolve(), clear


# --- the same maths in plain Python (lists and math), for the baseline --------------------------

def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def _crosses(a, b, w):
    (cx, cy), (ex, ey) = w
    o1, o2 = _orient(*a, *b, cx, cy), _orient(*a, *b, ex, ey)
    o3, o4 = _orient(cx, cy, ex, ey, *a), _orient(cx, cy, ex, ey, *b)
    if o1 == o2 == o3 == o4 == 0:
        return (max(min(a[0], b[0]), min(cx, ex)) <= min(max(a[0], b[0]), max(cx, ex)) and
                max(min(a[1], b[1]), min(cy, ey)) <= min(max(a[1], b[1]), max(cy, ey)))
    return o1 * o2 <= 0 and o3 * o4 <= 0


def _budget(p_dbm, a, b, walls, att):
    d = max(math.hypot(a[0] - b[0], a[1] - b[1]), 1.0)
    loss = PL0 + 10 * EXP * math.log10(d)
    return p_dbm - loss - sum(att[w] for w in range(len(walls)) if _crosses(a, b, walls[w]))


class PlainPython:
    """The channel of one step in plain Python: dense budget, moved pairs only, same rules."""

    def __init__(self, walls, att, jam_pos, jam_dbm, pos):
        self.walls, self.att, self.jam_pos, self.jam_dbm = walls, att, jam_pos, jam_dbm
        self.n = len(pos)
        self.pos = [None] * self.n
        self.m = [[-math.inf] * self.n for _ in range(self.n)]
        self.jam_mw = [[0.0] * len(jam_pos) for _ in range(self.n)]

    def update(self, pos):
        moved = [i for i in range(self.n) if self.pos[i] != pos[i]]
        for i in moved:
            self.pos[i] = pos[i]
        for i in moved:
            for j in range(self.n):
                if j != i:
                    self.m[i][j] = self.m[j][i] = _budget(TX, pos[i], pos[j], self.walls, self.att)
            self.jam_mw[i] = [10 ** (_budget(p, pos[i], q, self.walls, self.att) / 10)
                              for q, p in zip(self.jam_pos, self.jam_dbm)]

    def noise_mw(self, active):
        return [10 ** (FLOOR / 10) + sum(v for v, a in zip(self.jam_mw[j], active) if a)
                for j in range(self.n)]

    def step(self, gauss, intents, active):
        n, noise = self.n, self.noise_mw(active)
        need = [max(SENS, 10 * math.log10(x) + THR) for x in noise]
        beacons = [(i, j) for i in range(n) for j in range(n) if i != j and self.m[i][j] >= need[j]]
        rows, senders, clear = [], [], 0
        for s, t in intents:
            sensed = noise[s] + sum(10 ** (r[s] / 10) for r in rows)
            clear += 10 * math.log10(sensed) < CS
            rows.append([-math.inf if j == s else self.m[s][j] - gauss(0.0, SIGMA)
                         for j in range(n)])
            senders.append(s)
        mw = [[10 ** (v / 10) for v in r] for r in rows]
        taken = [-1] * n
        for j in range(n):
            if j in senders:
                continue
            best, best_rx = -1, -math.inf
            for k in range(len(rows)):
                other = noise[j] + sum(mw[l][j] for l in range(len(rows)) if l != k)
                if mw[k][j] == 0:
                    continue
                snir = 10 * math.log10(mw[k][j] / other)
                if rows[k][j] >= SENS and snir >= THR and rows[k][j] > best_rx:
                    best, best_rx = k, rows[k][j]
            if best >= 0 and intents[best][1] in (BROADCAST, j):
                taken[j] = best
        return beacons, taken, clear


def _intents(rng, n, steps, m=4):
    out = []
    for _ in range(steps):
        senders = rng.choice(n, m, replace=False)
        targets = [int(rng.integers(0, n - 1)) if rng.random() < 0.75 else BROADCAST
                   for _ in senders]
        # A unicast target drawn among the n − 1 others: skip over the sender itself.
        out.append([(int(s), t + (t >= s) if t != BROADCAST else t)
                    for s, t in zip(senders, targets)])
    return out


def bench_numpy(n, arena, n_walls, n_nodes, steps, seed=1):
    walls, jam_pos, pos, vel, rng = world(n, arena, n_walls, n_nodes, seed)
    jam = Jammers(jam_pos, [5.0], LogDistance(EXP, 1.0, PL0), walls)
    ch = Channel(LogDistance(EXP, 1.0, PL0), walls, jam, shadowing=Shadowing(SIGMA))
    intents = _intents(rng, n, steps)
    active = np.array([True])
    ch.update(pos)
    numpy_step(ch, rng, pos, vel, intents[0], active)  # warm-up
    t0 = time.perf_counter()
    decoded = clear = 0
    for k in range(steps):
        if k % 100 == 99:
            vel *= -1.0
        rec, c = numpy_step(ch, rng, pos, vel, intents[k], active)
        decoded += int((rec.taken >= 0).sum())
        clear += c
    dt = (time.perf_counter() - t0) / steps
    return dt, ch, decoded / steps, clear / steps


def phases(n, arena, n_walls, n_nodes, steps, seed=1):
    """Mean µs per step of each phase: update, beacons, begin + carrier sense + starts, resolve."""
    walls, jam_pos, pos, vel, rng = world(n, arena, n_walls, n_nodes, seed)
    jam = Jammers(jam_pos, [5.0], LogDistance(EXP, 1.0, PL0), walls)
    ch = Channel(LogDistance(EXP, 1.0, PL0), walls, jam, shadowing=Shadowing(SIGMA))
    intents = _intents(rng, n, steps)
    active = np.array([True])
    ch.update(pos)
    acc = np.zeros(4)
    clock = time.perf_counter
    for k in range(steps):
        if k % 100 == 99:
            vel *= -1.0
        pos += vel
        t0 = clock()
        ch.update(pos)
        t1 = clock()
        ch.beacon_links(active)
        t2 = clock()
        st = ch.begin_step(rng, active)
        for s, t in intents[k]:
            st.clear_to_send(s)
            st.start(s, t)
        t3 = clock()
        st.resolve()
        acc += (t1 - t0, t2 - t1, t3 - t2, clock() - t3)
    return acc / steps * 1e6


def bench_python(n, arena, n_walls, n_nodes, steps, seed=1):
    walls, jam_pos, pos, vel, rng = world(n, arena, n_walls, n_nodes, seed)
    seg = [tuple(map(tuple, s)) for s in walls.segments.tolist()]
    pp = PlainPython(seg, walls.attenuation_db.tolist(), [tuple(jam_pos[0])], [5.0], pos)
    intents = _intents(rng, n, steps)
    gauss = random.Random(seed).gauss
    p = [tuple(x) for x in pos.tolist()]
    v = [tuple(x) for x in vel.tolist()]
    pp.update(p)
    t0 = time.perf_counter()
    for k in range(steps):
        if k % 100 == 99:
            v = [(-dx, -dy) for dx, dy in v]
        p = [(a + dx, b + dy) for (a, b), (dx, dy) in zip(p, v)]
        pp.update(p)
        pp.step(gauss, intents[k], [True])
    return (time.perf_counter() - t0) / steps


def cross_check():
    """σ = 0: the numpy channel and the plain-Python loop agree on beacons and reception."""
    walls, jam_pos, pos, _, rng = world(11, 100.0, 20, 3, 7)
    pos = pos * 0.4  # a denser layout so that packets get through
    jam = Jammers(jam_pos, [5.0], LogDistance(EXP, 1.0, PL0), walls)
    ch = Channel(LogDistance(EXP, 1.0, PL0), walls, jam, shadowing=Shadowing(0.0))
    ch.update(pos)
    seg = [tuple(map(tuple, s)) for s in walls.segments.tolist()]
    pp = PlainPython(seg, walls.attenuation_db.tolist(), [tuple(jam_pos[0])], [5.0], pos)
    pp.update([tuple(x) for x in pos.tolist()])
    ok = True
    for intents in _intents(rng, 11, 50):
        src, dst, _ = ch.beacon_links([True])
        st = ch.begin_step(rng, [True])
        for s, t in intents:
            st.start(s, t)
        beacons, taken, _ = pp.step(lambda mu, sigma: 0.0, intents, [True])
        ok &= beacons == list(zip(src.tolist(), dst.tolist()))
        ok &= taken == st.resolve().taken.tolist()
    return ok


def main() -> None:
    print("radio step benchmark (update + beacon links + 4 transmissions with carrier sense + "
          "SNIR resolve; σ = 3 dB, 1 active jammer)")
    print(f"cross-check numpy vs plain Python (σ = 0, 50 steps): agree = {cross_check()}")
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start")
    cases = [(11, 100.0, 20, 3, 20000), (100, 100.0, 20, 10, 2000), (1000, 300.0, 20, 100, 60)]
    results = {}
    for n, arena, k, nodes, steps in cases:
        dt, ch, decoded, clear = bench_numpy(n, arena, k, nodes, steps)
        results[n] = dt
        pairs = ch.mean_rx_pairs()[0].size
        mode = "dense" if n <= ch.dense_max_n else "cKDTree"
        print(f"  n={n:5d}  arena {arena:.0f} m  walls {k}  {mode:7s} pairs in link range "
              f"{pairs:6d}  {dt * 1e6:10.1f} µs/step  (taken/step {decoded:.2f}, "
              f"clear-to-send {clear:.2f}/4)")
    for n, arena, k, nodes, steps in (cases[0], cases[2]):
        u, b, c, r = phases(n, arena, k, nodes, steps)
        print(f"  phases n={n:5d}: update {u:8.1f}  beacons {b:7.1f}  begin+CS+4 starts {c:7.1f}  "
              f"resolve {r:7.1f}  (µs/step)")
    py = bench_python(11, 100.0, 20, 3, 2000)
    print(f"  plain Python, n=11, walls 20: {py * 1e6:10.1f} µs/step  "
          f"-> numpy is {py / results[11]:.1f}x faster")
    print(f"  targets: n=11 <= 60 µs (got {results[11] * 1e6:.1f}); "
          f"n=1000 <= 100 ms (got {results[1000] * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
