"""The composition root's parts: the registered path-loss model and MAC a scenario names, the
served traffic pairs of a stage, and the memory a run needs (refused before anything is
allocated when the machine has less)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import radio
from desim.errors import DesimError

__all__ = ['available_bytes', 'check_memory', 'links_bound', 'make_mac', 'make_path_loss',
           'memory_estimate', 'place_agents', 'primary_pair', 'served_pairs']


def primary_pair(out_pct: np.ndarray, in_pct: np.ndarray) -> tuple[int, int]:
    """The stage's main origin → destination (highest out %, highest in % among the others;
    first in file order on ties). Traces report its connectivity."""
    o = int(np.argmax(out_pct))
    w = in_pct.astype(float).copy()
    w[o] = -1.0
    return o, int(np.argmax(w))


def served_pairs(out_pct: np.ndarray, in_pct: np.ndarray) -> list[tuple[int, int]]:
    """The stage's traffic pairs, dealt out to the agents as home pairs (`Sensing`): every node
    with ``out`` > 0 to every other node with ``in`` > 0, heaviest first (out % × in %, file
    order on ties), one orientation per pair of nodes (A→B and B→A are the same chain). The
    first is `primary_pair`'s when the main origin's heaviest destination is unique."""
    cand = []
    for o in np.flatnonzero(out_pct > 0):
        for d in np.flatnonzero(in_pct > 0):
            if d != o:
                cand.append((-float(out_pct[o] * in_pct[d]), int(o), int(d)))
    cand.sort()
    pairs: list[tuple[int, int]] = []
    seen: set[frozenset] = set()
    for _, o, d in cand:
        if frozenset((o, d)) not in seen:
            seen.add(frozenset((o, d)))
            pairs.append((o, d))
    return pairs or [primary_pair(out_pct, in_pct)]

# What a run holds at its peak beyond the interpreter and libraries, as bytes per unit, each an
# upper bound on what was measured (peak RSS of the run less the process's RSS before it; 300 to
# 2,000 agents, all in link range of each other, the worst case for the pairwise terms).

#: Per (agent, device) cell, A·n: the observation's (A, n) neighbour, received-power and
#: distance arrays (17 bytes), kept and rewritten in place from step to step.
_BYTES_PER_AGENT_DEVICE = 24

#: Per pair of devices within link range (unordered): the sparse channel's pair lists (i, j,
#: key, budget) and their rebuild each step, the directed beacon links both ways, the link
#: statistics' keys, per-link shadowing draws and the link log (edges.parquet: 13 bytes a link
#: made or broken, then its frame and file). Measured 260 bytes (3,000 agents in one clump,
#: every pair in range: 147 bytes per (n, n) cell in all).
_BYTES_PER_LINK = 320

#: How much denser than at its start (uniform over its start region) a swarm is assumed to get
#: when the pairs in link range are bounded from the start region (`links_bound`).
_GATHER_MARGIN = 2.0

#: Per device and wall segment: the devices' sides of every wall and a transmission's (n, k)
#: wall-crossing test. Measured 65-110 bytes.
_BYTES_PER_DEVICE_WALL = 160

#: Per (link, wall) combination of one chunk of the links' wall test, at most
#: radio.walls._CHUNK (2**20) of them: their gathered sides and the candidates' crossing test,
#: counted from the code (~176 MB at most; 20 MB measured for 500 agents and 20 walls).
_BYTES_PER_WALL_TEST = 176
_WALL_TEST_CHUNK = 1 << 20

#: Per device and jammer: the jammers' power at every device and its noise sums. Measured 64.
_BYTES_PER_DEVICE_JAMMER = 96

#: Per agent per recorded trace step (behaviour, prediction, selected, x, y: 12 bytes), with
#: the frame and the Parquet file built from them at the end. Measured 54.
_BYTES_PER_TRACE_CELL = 64

#: Per packet: the packet table's columns as they grow, and packets.parquet. Measured 257.
_BYTES_PER_PACKET = 400

#: Per step: the link-statistics row (steps.parquet) and its frame.
_BYTES_PER_STEP = 200

#: Whatever a run holds that grows with none of the above (small arrays, allocator slack).
_BYTES_FIXED = 32 * 2**20


def make_path_loss(settings: Any) -> "radio.PathLoss":
    """The path-loss model a scenario's ``radio`` settings name (``model``, default
    log_distance), built by its registered factory (desim.core.registry, group desim.propagation)."""
    from desim.core import registry

    data = {**_RADIO_MODEL_DEFAULTS, **dict(settings)}   # fields, defaults included
    try:
        return registry.load("desim.propagation", data["model"])(data)
    except (ValueError, KeyError) as exc:
        raise DesimError(f"radio.model: {data['model']}: {exc}") from None

_RADIO_MODEL_DEFAULTS = {"model": "log_distance", "frequency_hz": 2.4e9, "antenna_height_m": 0.2,
                         "path_loss_exponent": 2.5, "reference_distance_m": 1.0,
                         "reference_loss_db": 40.05}


def make_mac(sc: Any, rng: np.random.Generator, n_devices: int) -> Any:
    """The medium-access rule a scenario's ``mac.kind`` names (default csma), built by its
    registered factory (desim.core.registry, group desim.mac) with the run's mac stream."""
    from desim.core import registry

    mac = dict(sc.mac)   # the fields themselves: the canonical form leaves defaults out
    try:
        return registry.load("desim.mac", mac["kind"])(mac, dict(sc.radio), rng=rng,
                                                       n_devices=n_devices)
    except ValueError as exc:
        raise DesimError(f"mac: {exc}") from None


def memory_estimate(sc: Any, steps: int, trace_every: int = 1) -> int:
    """Bytes a run of scenario ``sc`` for ``steps`` steps may hold at its peak, beyond the
    interpreter and libraries (~300 MB; an R-HGN model adds its own, ~40 MB for the shipped
    one): the observation's (A, n) arrays, the pairs in link range (`links_bound`), the walls
    and jammers seen by every device, the traces, the buffers and the packet table. An upper
    bound on what a run holds at the start, whatever the controller (the terms above;
    tests/test_reliability.py measures it), for a swarm that stays within `links_bound`. Early stop
    usually ends a run sooner; links made and broken later add 40 bytes each to the link log."""
    A = sc.swarm.size
    n = A + len(sc.nodes)
    segments = sum(len(w.points) - 1 for w in sc.walls)
    pairs = _BYTES_PER_AGENT_DEVICE * A * n + _BYTES_PER_LINK * links_bound(sc)
    walls = _BYTES_PER_DEVICE_WALL * n * segments + \
        _BYTES_PER_WALL_TEST * min(n * (n - 1) // 2 * segments, _WALL_TEST_CHUNK)
    jammers = _BYTES_PER_DEVICE_JAMMER * n * len(sc.jammers)
    traces = _BYTES_PER_TRACE_CELL * sc.swarm.size * (steps // max(1, trace_every) + 1)
    buffers = 16 * n * sc.swarm.buffer
    packets = _BYTES_PER_PACKET * sc.total_packets
    return int(_BYTES_FIXED + pairs + walls + jammers + traces + buffers + packets + _BYTES_PER_STEP * steps)


def links_bound(sc: Any) -> int:
    """Device pairs within link range that the estimate allows for: every pair (n(n−1)/2)
    when the start region is small against the link range, else ``_GATHER_MARGIN`` times the
    bound for agents spread uniformly over it. A point's share of a region of area S within
    distance r of it is at most πr²/S, so at most that share of all pairs is in range at the
    start; the margin allows for the swarm gathering twice as densely later (MB swarms spread
    out into chains; a scenario that packs thousands of agents into one spot later can hold
    more than the estimate). Nodes are counted as agents."""
    n = sc.swarm.size + len(sc.nodes)
    every = n * (n - 1) // 2
    start = sc.swarm.start
    if getattr(start, "rect", None) is not None:
        (x0, y0), (x1, y1) = start.rect
        area = abs(x1 - x0) * abs(y1 - y0)
    else:
        area = math.pi * float(start.radius) ** 2
    r = sc.radio
    reach = make_path_loss(r).distance_for_loss(float(r.tx_power_dbm) - float(r.sensitivity_dbm))
    share = min(1.0, _GATHER_MARGIN * math.pi * float(reach) ** 2 / max(area, 1e-9))
    return int(math.ceil(share * every))


def available_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (Linux), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(sc: Any, steps: int, trace_every: int = 1) -> None:
    """Refuse (DesimError, before anything is allocated) a run whose `memory_estimate` exceeds
    the memory this machine has available, rather than fail part-way with a numpy traceback."""
    need = memory_estimate(sc, steps, trace_every)
    have = available_bytes()
    if have is not None and need > have:
        raise DesimError(
            f"swarm.size: a run of {sc.swarm.size:,} agents for {steps:,} steps needs about "
            f"{need / 2**30:.1f} GiB and this machine has {have / 2**30:.1f} GiB available "
            "(estimate; fewer agents or steps, or --trace-every N, use less; "
            "docs/scenario-reference.md#limits)")


def place_agents(scenario: Any, walls: Any, rng: np.random.Generator) -> np.ndarray:
    """Agents placed uniformly in the swarm's start region, inside the arena and clear of walls by
    the collision radius (rejection sampling from the placement stream)."""
    sw = scenario.swarm
    n, radius = int(sw.size), float(sw.collision_radius)
    start = sw.start
    out = np.zeros((n, 2))
    filled = 0
    for _ in range(1000):
        k = max(4 * (n - filled), 16)
        if getattr(start, "rect", None) is not None:
            (x0, y0), (x1, y1) = start.rect
            pts = np.column_stack([rng.uniform(min(x0, x1), max(x0, x1), k),
                                   rng.uniform(min(y0, y1), max(y0, y1), k)])
        else:
            c = np.asarray(start.center, float)
            rad = float(start.radius) * np.sqrt(rng.random(k))
            ang = rng.uniform(0, 2 * np.pi, k)
            pts = c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        w, h = float(scenario.arena.width), float(scenario.arena.height)
        inside = ((pts[:, 0] >= radius) & (pts[:, 0] <= w - radius)
                  & (pts[:, 1] >= radius) & (pts[:, 1] <= h - radius))
        dist, _ = walls.distance_to_nearest(pts)
        good = pts[inside & (dist > radius)]
        take = min(len(good), n - filled)
        out[filled:filled + take] = good[:take]
        filled += take
        if filled == n:
            return out
    raise DesimError("swarm.start: no room for the agents clear of walls in the start region")
