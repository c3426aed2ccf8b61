"""The defining moves of MB-1, MB-2 and MB-3 on small hand-made worlds, and the designed
environments running with each of them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString

import desim
from behaviours._kernels import mb2_steer, mb3_step
from desim.scenario.loading import parse_scenario
from desim.core.simulation import Simulation
from desim.core.compose import served_pairs

ROOT = Path(__file__).resolve().parents[1]
MAX_STEP_M = 0.022                              # 0.22 m/s × 0.1 s


def _world(**over):
    d = {"name": "hand", "label": "hand", "steps": 8000, "arena": {"width": 80, "height": 40},
         "swarm": {"size": 3, "start": {"center": [12, 20], "radius": 2}},
         "nodes": [{"id": "source", "position": [10, 20]}, {"id": "sink", "position": [70, 20]}],
         "stages": [{"packets": 5000, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}]}
    d.update(over)
    return parse_scenario(d, "hand.yaml")


# -- MB-1 ------------------------------------------------------------------------------------


def test_mb1_spreads_a_chain_evenly_between_source_and_sink():
    """Three agents between nodes 60 m apart settle at the quarter points (15 m gaps) on the
    line between them."""
    sim = Simulation(_world(), "mb1", 0, early_stop=False)
    sim.run()
    xy = sim.positions[:3]
    np.testing.assert_allclose(np.sort(xy[:, 0]), [25.0, 40.0, 55.0], atol=0.5)
    np.testing.assert_allclose(xy[:, 1], 20.0, atol=0.5)


def test_mb1_keeps_one_chain_per_node_pair():
    """One origin, two destinations 60 m apart in different directions: the agents split into
    one chain per pair (home pairs alternate A→B, A→C) instead of one chain aimed between."""
    sc = _world(
        arena={"width": 90, "height": 90},
        swarm={"size": 4, "start": {"center": [12, 12], "radius": 2}},
        nodes=[{"id": "A", "position": [10, 10]}, {"id": "B", "position": [70, 10]},
               {"id": "C", "position": [10, 70]}],
        stages=[{"packets": 3000, "traffic": {"A": {"out": 100}, "B": {"in": 50},
                                              "C": {"in": 50}}}])
    sim = Simulation(sc, "mb1", 0, early_stop=False, steps=8000)
    sim.run()
    xy = sim.positions[:4]
    on_ab = np.abs(xy[:, 1] - 10) < 2              # on the line y = 10 toward B
    on_ac = np.abs(xy[:, 0] - 10) < 2              # on the line x = 10 toward C
    assert on_ab.sum() == 2 and on_ac.sum() == 2, xy
    assert np.all(xy[on_ab, 0] > 20) and np.all(xy[on_ac, 1] > 20)


def test_spacing_lone_carrier_heads_for_the_sink_and_an_empty_lone_agent_for_the_source():
    """The chain rule for an agent with no source- or sink-ward neighbour: holding a packet it
    heads for the sink (``lone_carrier`` 1), empty it heads back to the source; with
    ``lone_carrier`` 0 it heads for the source either way. An agent that has a sink-ward
    neighbour but no source-ward one heads for the source, holding packets or not."""
    from behaviours._kernels import spacing_targets

    # agents 0 (lone, x = 40) and 1, 2 (x = 80, 81: 2 is sink-ward of 1); nodes source, sink
    P = np.array([[40.0, 20], [80, 20], [81, 20], [10, 20], [95, 20]])
    A = 3
    ptr = np.array([0, 0, 1, 2], np.int64)               # 1 hears 2 and 2 hears 1
    idx = np.array([2, 1], np.int64)
    ndist = np.array([1.0, 1.0])
    agents = np.arange(A, dtype=np.int64)
    sink_pos = np.repeat([[95.0, 20]], A, axis=0)
    src_pos = np.repeat([[10.0, 20]], A, axis=0)
    pair = np.full(A, 4, np.int64), np.full(A, 3, np.int64)

    def vx(head, lone):
        v, both, _ = spacing_targets(P, ptr, idx, ndist, agents, sink_pos, src_pos, pair[0],
                                     pair[1], A, 0.22, 0.1, 2.0, np.asarray(head, np.int64),
                                     lone)
        assert not both.any()
        np.testing.assert_allclose(np.abs(v[:, 0]), 0.22)
        np.testing.assert_allclose(v[:, 1], 0.0)
        return np.sign(v[:, 0])

    np.testing.assert_array_equal(vx([7, 7, -1], True), [1, -1, 1])
    np.testing.assert_array_equal(vx([-1, 7, -1], True), [-1, -1, 1])
    np.testing.assert_array_equal(vx([7, 7, -1], False), [-1, -1, 1])


def test_mb1_lone_carrier_ferries_packets_across_a_gap_no_link_spans():
    """One agent, nodes 90 m apart (links reach 30 m): no chain can span the gap, so MB-1's
    agent delivers only by carrying packets across it. With ``lone_carrier`` 1 (the default)
    it does, trip after trip; with 0 it turns back at the edge of the source's range and
    delivers nothing."""
    def delivered(lone):
        sc = _world(arena={"width": 100, "height": 40},
                    swarm={"size": 1, "start": {"center": [8, 20], "radius": 0.5}},
                    nodes=[{"id": "source", "position": [5, 20]},
                           {"id": "sink", "position": [95, 20]}],
                    behaviours={"mb1": {"lone_carrier": lone}})
        sim = Simulation(sc, "mb1", 0, early_stop=False, steps=12000)
        sim.run()
        return int(sim.traffic.delivered_data)

    assert delivered(0) == 0
    # It heads for its buffer head's destination, so with data and acknowledgements mixed it
    # turns at each node's range edge: a few packets a round trip, 8 in 12,000 steps here.
    assert delivered(1) >= 4


def test_lone_carrier_accepts_only_0_or_1(tmp_path):
    """A scenario's ``behaviours.<mb>.lone_carrier`` other than 0 or 1 is one line naming the
    file and key, exit status 2."""
    import subprocess
    import sys

    import yaml

    d = yaml.safe_load((ROOT / "scenarios/designed/env-1.1.yaml").read_text())
    d["behaviours"] = {"mb3": {"lone_carrier": 2}}
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(d))
    r = subprocess.run([sys.executable, "-m", "desim", "validate", str(f)], capture_output=True,
                       text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == f"{f}: behaviours.mb3.lone_carrier: must be 0 or 1, got 2"


def test_served_pairs_heaviest_first_one_orientation_per_pair():
    """Env 2.1's traffic gives A→B, A→C; all-to-all gives the three edges of the triangle."""
    assert served_pairs(np.array([100.0, 0, 0]), np.array([0, 50.0, 50])) == [(0, 1), (0, 2)]
    third = np.full(3, 33.0)
    assert served_pairs(third, third) == [(0, 1), (0, 2), (1, 2)]
    # A heavier second origin comes first.
    assert served_pairs(np.array([20.0, 80, 0]), np.array([50.0, 0, 50]))[0] == (1, 0)


def test_idle_agents_serve_their_home_pair_and_held_home_packets_keep_it():
    """Agent 0 (home A→B) holding only a C-bound packet serves A→C; holding one B-bound packet
    as well, it serves its home pair again; agent 1 (home A→C), empty, serves A→C."""
    from collections import deque

    from desim.sensing.observation import Sensing

    A, nodes = 2, np.array([[0.0, 0], [60, 0], [0, 60]])
    s = Sensing(A, nodes, [(0, 1), (0, 2)])
    positions = np.vstack([[[5.0, 5], [6, 6]], nodes])
    n = len(positions)
    nb = (np.zeros((A, n), bool), np.full((A, n), -np.inf), np.full((A, n), np.inf))
    origin = np.array([A, A], np.int64)             # both packets from node A
    dest = np.array([A + 2, A + 1], np.int64)       # packet 0 → C, packet 1 → B

    def served(queue0):
        queues = [deque(queue0), deque()] + [deque() for _ in nodes]
        by_dest = np.zeros((A, 3), np.int64)
        for pk in queue0:
            by_dest[0, dest[pk] - A] += 1
        heads = np.array([queue0[0] if queue0 else -1, -1])
        fill = np.array([len(q) for q in queues])
        obs = s.observe(0, positions, nb, fill, heads, origin, dest,
                        (np.full(A, np.inf), np.zeros((A, 2))),
                        (np.full(A, -np.inf), np.zeros((A, 2))), np.full(A, -100.0),
                        10, 0.022, 4.0, queues, lambda *a: True, by_dest)
        return [(int(o) - A, int(k) - A) for o, k in zip(obs.source, obs.sink)]

    assert served([]) == [(0, 1), (0, 2)]
    assert served([0]) == [(0, 2), (0, 2)]
    assert served([0, 1]) == [(0, 1), (0, 2)]


# -- MB-2 ------------------------------------------------------------------------------------


def test_mb2_holds_once_on_a_route_without_evening_the_chain():
    """In open space MB-2 moves by the chain rule only until data has a route from source to
    sink, then every agent holds where it is: the chain stays uneven, unlike MB-1's."""
    rec = {}
    sim = Simulation(_world(), "mb2", 0, early_stop=False, observers=[
        lambda sim, obs: rec.__setitem__(obs.step, sim.positions[:3].copy())
        if obs.step in (4000, 7999) else None])
    sim.run()
    np.testing.assert_array_equal(rec[4000], rec[7999])     # nobody moved in 400 s
    hops = sim.last_obs.hops_to_nodes()
    assert np.all(np.isfinite(hops[:3, :]))                # every agent on the route
    x = np.sort(np.concatenate([[10.0, 70.0], rec[7999][:, 0]]))
    gaps = np.diff(x)
    assert gaps.max() - gaps.min() > 3.0, gaps             # MB-1 ends with 15 m gaps ± 0.5


def test_mb2_orbits_a_long_wall_and_ends_linked_around_it():
    """One agent whose goal lies behind a 40 m signal-blocking wall: it reaches the wall, runs
    along it at the orbit distance (2 m) past its end without crossing it, and stops where it
    links the source and the sink around the wall."""
    wall = {"start": [40, 10], "end": [40, 50], "attenuation_db": 100}
    sc = _world(arena={"width": 80, "height": 60},
                swarm={"size": 1, "start": {"center": [30, 30], "radius": 0.5}},
                walls=[wall],
                nodes=[{"id": "source", "position": [20, 30]},
                       {"id": "sink", "position": [60, 30]}],
                stages=[{"packets": 50, "traffic": {"source": {"out": 100},
                                                    "sink": {"in": 100}}}])
    rec = []
    sim = Simulation(sc, "mb2", 0, early_stop=False, steps=3000, observers=[
        lambda sim, obs: rec.append((*sim.positions[0], sim.controller.behaviour.orbit[0],
                                     obs.wall_dist[0], obs.nbr[0, 1], obs.nbr[0, 2]))])
    sim.run()
    r = np.array(rec, float)
    orbiting = r[:, 2] != 0
    assert orbiting.sum() > 300
    steady = orbiting & (np.cumsum(orbiting) > 200)   # once the approach has settled
    np.testing.assert_allclose(r[steady, 3], 2.0, atol=0.1)
    ys = r[orbiting, 1]
    assert ys[-1] - ys[0] > 15 and np.all(np.diff(ys) > -1e-9)   # one way along the wall
    path = LineString(r[:, :2])
    assert not path.intersects(LineString([wall["start"], wall["end"]]))
    assert r[-1, 4] and r[-1, 5]                    # hears the source and the sink at the end
    assert np.all(np.hypot(*np.diff(r[:, :2], axis=0).T) <= MAX_STEP_M + 1e-12)


def _steer(last_pos, orbit):
    """mb2_steer for one agent at the origin, a wall 2 m east (normal (1, 0)), goal east."""
    v = np.array([[0.022, 0.0]])
    o = np.array([orbit], np.int64)
    od = np.array([2.0 if orbit else np.inf])
    sp = mb2_steer(v, np.zeros((1, 2)), np.asarray([last_pos], float), np.array([0.022]),
                   np.array([2.0]), np.array([[1.0, 0.0]]), o, od, np.array([False]),
                   np.array([False]), np.array([False]), 0.022, 2.0, 1.0, -0.3)
    return v[0], int(o[0]), sp[0]


def test_mb2_linked_both_ways_and_on_a_route_holds_anywhere():
    """No wall in sight: linked both ways and on a route, the chain-rule velocity is dropped;
    linked but off a route, it is kept."""
    for on_route, want in [(True, [0.0, 0.0]), (False, [0.022, 0.0])]:
        v = np.array([[0.022, 0.0]])
        mb2_steer(v, np.zeros((1, 2)), np.array([[-0.022, 0.0]]), np.array([0.022]),
                  np.array([np.inf]), np.zeros((1, 2)), np.zeros(1, np.int64),
                  np.array([np.inf]), np.array([False]), np.array([True]),
                  np.array([on_route]), 0.022, 2.0, 1.0, -0.3)
        np.testing.assert_allclose(v[0], want)


def test_mb2_starts_an_orbit_along_the_wall_and_reverses_when_blocked():
    """Facing a wall at the orbit distance, the agent moves along it at full speed (velocity
    perpendicular to the wall normal); blocked (it wanted to move but did not), it reverses."""
    v, o, speed = _steer([-0.022, 0.0], 0)          # moved last step: not blocked
    assert o != 0
    np.testing.assert_allclose(v, [0.0, 0.022 * o], atol=1e-12)
    assert speed == pytest.approx(0.022)
    v2, o2, _ = _steer([0.0, 0.0], o)               # did not move although it wanted to
    assert o2 == -o
    np.testing.assert_allclose(v2, -v, atol=1e-12)


# -- MB-3 ------------------------------------------------------------------------------------


def _mb3(undecoded, step, state, v=(0.0, 0.0), jam_dir=(1.0, 0.0), loud_dir=(0.0, 0.0)):
    """mb3_step for one agent; by default the jammer is due east (jam_dir (1, 0))."""
    vel = np.array([v], float)
    mb3_step(vel, np.array([0], np.int64), np.array([undecoded], float), state["streak"],
             np.array([jam_dir], float), np.array([loud_dir], float), state["last"],
             state["dir"], step, -78.0, 50, 500, 0.022)
    return vel[0]


def _fresh():
    return {"streak": np.zeros(1, np.int64), "last": np.full(1, -10**9, np.int64),
            "dir": np.zeros((1, 2))}


def test_mb3_busy_channel_is_a_false_positive_and_a_gap_resets_the_count():
    """No jammer, but 50 steps of undecodable energy from a transmitter due north (a busy
    channel): MB-3 takes it for jamming and retreats south. 49 loud steps, one quiet one and
    49 loud ones again never trigger."""
    state = _fresh()
    for step in range(49):
        _mb3(-70.0, step, state, jam_dir=(0.0, 0.0), loud_dir=(0.0, 1.0))
    _mb3(-90.0, 49, state, jam_dir=(0.0, 0.0), loud_dir=(0.0, 1.0))
    for step in range(50, 99):
        v = _mb3(-70.0, step, state, jam_dir=(0.0, 0.0), loud_dir=(0.0, 1.0))
        np.testing.assert_allclose(v, [0.0, 0.0])
    assert state["last"][0] < 0
    v = _mb3(-70.0, 99, state, jam_dir=(0.0, 0.0), loud_dir=(0.0, 1.0))
    np.testing.assert_allclose(v, [0.0, -0.022])
    assert state["last"][0] == 99


def test_mb3_detects_after_persist_steps_retreats_and_remembers_500_steps():
    state = _fresh()
    toward = (0.022, 0.0)                           # the spacing pulls it toward the jammer
    for step in range(49):                          # 49 loud steps: not yet a detection
        np.testing.assert_allclose(_mb3(-70.0, step, state, toward), toward)
    v = _mb3(-70.0, 49, state, toward)              # the 50th: detected, retreat at full speed
    np.testing.assert_allclose(v, [-0.022, 0.0])
    assert state["last"][0] == 49
    for step in range(50, 549):                     # quiet: never moves toward the source
        np.testing.assert_allclose(_mb3(-90.0, step, state, toward), [0.0, 0.0])
        np.testing.assert_allclose(_mb3(-90.0, step, state, (0.0, 0.01)), [0.0, 0.01])
    # 500 steps after the last detection the memory has lapsed.
    np.testing.assert_allclose(_mb3(-90.0, 549, state, toward), toward)


def test_mb3_detection_threshold_follows_the_radio():
    """Sensitivity − SNIR threshold − 3 dB: −78 dBm with the default radio, −83 with Env 2.x's."""
    from behaviours.mb3 import MB3

    mb3 = MB3(1, np.random.default_rng(0))
    for name, want in [("env-1.1", -78.0), ("env-2.3", -83.0)]:
        sc = desim.load_scenario(ROOT / "scenarios" / "designed" / f"{name}.yaml")
        sim = Simulation(sc, "mb3", 0, steps=1)
        sim.run()
        assert mb3.detect_dbm(sim.last_obs) == want


def test_mb3_leaves_a_jammer_zone_and_stays_out_while_it_remembers():
    """A chain whose midpoint is a −20 dBm jammer (−78 dBm zone radius ≈ 5.2 m): the MB-3 agent
    leaves the zone and re-enters it only once 500 steps have passed since its last detection
    (the spacing then pulls it back, it detects again and leaves again); MB-1 stays at the
    jammer."""
    sc = _world(arena={"width": 60, "height": 40},
                swarm={"size": 1, "start": {"center": [24, 20], "radius": 0.5}},
                nodes=[{"id": "source", "position": [10, 20]},
                       {"id": "sink", "position": [40, 20]}],
                jammers=[{"id": "j", "position": [25, 20], "power_dbm": -20}],
                stages=[{"packets": 2000, "traffic": {"source": {"out": 100},
                                                      "sink": {"in": 100}},
                         "jammers_active": ["j"]}])
    rec = []
    sim = Simulation(sc, "mb3", 0, early_stop=False, steps=3000, observers=[
        lambda sim, obs: rec.append((obs.step, obs.jam_dbm[0],
                                     sim.controller.behaviour.last_detect[0]))])
    sim.run()
    step, jam, last = np.array(rec, float).T
    inside = jam >= -78.0
    assert inside[0] and not inside[-1]
    entries = np.flatnonzero(~inside[:-1] & inside[1:]) + 1
    assert len(entries) >= 2                       # it does come back when the memory lapses
    assert np.all(step[entries] - last[entries - 1] >= 500)
    outside = np.diff(np.flatnonzero(np.diff(inside.astype(int)) != 0))[::2]
    assert np.all(outside >= 400)                  # out for most of the memory each time
    mb1 = Simulation(sc, "mb1", 0, early_stop=False, steps=3000)
    mb1.run()
    assert np.hypot(*(mb1.positions[0] - [25, 20])) < 5.0      # inside the zone


# -- Designed environments -------------------------------------------------------------------


@pytest.mark.parametrize("controller", ["mb1", "mb2", "mb3"])
@pytest.mark.parametrize("env", ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3", "3.1", "3.2"])
def test_designed_environment_runs_1000_steps(env, controller):
    """Each designed file loads and runs 1,000 steps with packets conserved every step
    (debug mode), agents inside the arena and no step longer than max speed allows."""
    sc = desim.load_scenario(ROOT / "scenarios" / "designed" / f"env-{env}.yaml")
    assert sc.label == env
    start = None
    sim = Simulation(sc, controller, 0, steps=1000, early_stop=False, debug=True)
    start = sim.positions[: sim.A].copy()
    sim.run()
    xy = sim.positions[: sim.A]
    assert np.all((xy >= 0) & (xy <= [sc.arena.width, sc.arena.height]))
    assert np.all(np.hypot(*(xy - start).T) <= 1000 * MAX_STEP_M + 1e-9)
    assert sim.traffic.created_data > 0


def test_separation_kernel_equals_the_array_formulation_bit_for_bit():
    """behaviours._kernels.separation against the dense array form it replaced (every agent
    against every swarm device, zeros summed for the ones not close), on random swarms; the
    kernel visits the neighbour lists (`desim.sensing.kernels.neighbour_lists`)."""
    from behaviours._kernels import separation
    from desim.sensing.kernels import neighbour_lists

    rng = np.random.default_rng(7)
    for _ in range(60):
        A = int(rng.integers(2, 120))
        n = A + 2
        pos = rng.uniform(0, rng.uniform(1, 30), (n, 2))
        d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
        nbr_dist = np.where(rng.random((A, n)) < 0.7, d[:A], np.inf)
        np.fill_diagonal(nbr_dist[:, :A], np.inf)
        agents = np.sort(rng.choice(A, int(rng.integers(1, A + 1)), replace=False)).astype(np.int64)
        v = rng.normal(size=(len(agents), 2))
        sep = float(rng.uniform(0.5, 5))
        dd = nbr_dist[agents, :A]
        with np.errstate(invalid="ignore"):
            w = np.where(dd < sep, (1.0 - dd / sep) / np.maximum(dd, 1e-6), 0.0)
        diff = pos[agents][:, None, :] - pos[None, :A, :]
        expected = v + 1.3 * np.sum(diff * w[:, :, None], axis=1)
        ptr, idx, ndist, _ = neighbour_lists(np.isfinite(nbr_dist), nbr_dist, nbr_dist)
        assert np.array_equal(separation(v, pos, ptr, idx, ndist, agents, A, sep, 1.3), expected)


def test_wall_repulsion_kernel_equals_the_array_formulation_bit_for_bit():
    """behaviours._kernels.repel_walls against the array form it replaced, with agents near a
    wall, with none in range, and at rest."""
    from behaviours._kernels import repel_walls

    rng = np.random.default_rng(11)
    for _ in range(200):
        A = int(rng.integers(1, 40))
        agents = np.sort(rng.choice(A, int(rng.integers(1, A + 1)), replace=False)).astype(np.int64)
        wd = np.where(rng.random(A) < 0.6, rng.uniform(0, 6, A), np.inf)
        ang = rng.uniform(0, 2 * np.pi, A)
        wdir = np.where(np.isfinite(wd)[:, None], np.column_stack([np.cos(ang), np.sin(ang)]), 0.0)
        v = rng.normal(size=(len(agents), 2)) * (rng.random((len(agents), 1)) < 0.8)
        gain, lidar = float(rng.uniform(0.1, 2)), 6.0
        w = wd[agents]
        near = np.isfinite(w)
        expected = v
        if near.any():
            rep = -wdir[agents] * np.where(near, gain * 1.0 * (1.0 - w / lidar), 0.0)[:, None]
            speed = np.linalg.norm(v, axis=1, keepdims=True)
            u = np.where(speed > 1e-9, v / np.maximum(speed, 1e-12), 0.0)
            along = np.sum(rep * u, axis=1, keepdims=True)
            expected = v + (rep - np.minimum(along, 0.0) * u)
        assert np.array_equal(repel_walls(v, wd, wdir, agents, gain, 1.0, lidar), expected)
