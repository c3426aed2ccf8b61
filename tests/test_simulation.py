"""The kernel end to end on small scenarios: determinism, conservation, traffic, motion."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import desim
from desim.scenario.loading import parse_scenario
from desim.core.simulation import Simulation


def test_small_relay_completes_with_positive_fitness(small):
    """Three MB-1 agents deliver and acknowledge all 20 packets before T; fitness = 1 − T_s/T."""
    r = desim.run(small, "mb1", seed=0)
    s = r.summary
    assert s["completed"] and s["p_s"] == 20 and s["acks_delivered"] == 20
    assert s["fitness"] == pytest.approx(1 - s["T_s"] / s["T"])
    assert 0 < s["T_s"] < s["T"]


def test_same_seed_same_results_different_seed_different_traces(small):
    """Same scenario, controller and seed twice → identical summary and traces; another seed
    changes the traces."""
    a = desim.run(small, "mb1", seed=4)
    b = desim.run(small, "mb1", seed=4)
    c = desim.run(small, "mb1", seed=5)
    drop = lambda s: {k: v for k, v in s.items() if k != "wall_seconds"}
    assert drop(a.summary) == drop(b.summary)
    for key in ("agents", "steps"):
        pd.testing.assert_frame_equal(a.traces[key], b.traces[key])
    assert not a.traces["agents"][["x", "y"]].equals(c.traces["agents"][["x", "y"]])


def test_conservation_holds_every_step(small_dict):
    """With the debug invariant on, created = delivered + buffered + waiting at every step of a
    run with two-way traffic and tight buffers (the run raises if it ever breaks)."""
    small_dict["swarm"]["buffer"] = 2
    small_dict["stages"][0]["traffic"] = {"source": {"out": 50, "in": 50},
                                          "sink": {"out": 50, "in": 50}}
    sim = Simulation(parse_scenario(small_dict, "t.yaml"), "mb1", 1, debug=True)
    sim.run()
    tr = sim.traffic
    assert tr.delivered_data == 20 and tr.delivered_acks == 20
    assert int(tr.fill.sum()) == 0


def test_one_transmission_or_reception_per_device_per_step(small, monkeypatch):
    """No device starts two transmissions in one step, and no device takes two packets."""
    import desim.core.simulation as kernel

    sim = Simulation(small, "mb1", 2)
    seen = []
    orig = kernel.receive

    def spy(sim, started):
        senders = [s for s, _, _ in started]
        assert len(senders) == len(set(senders))
        rec = sim._step_channel.resolve()
        taken = rec.taken[rec.taken >= 0]
        receivers = np.flatnonzero(rec.taken >= 0)
        assert not set(receivers) & set(senders)          # half duplex
        seen.append(len(taken))
        orig(sim, started)

    monkeypatch.setattr(kernel, "receive", spy)
    sim.run()
    assert sum(seen) > 0


def test_acknowledgements_reach_the_origin(small_dict):
    """Every delivered data packet's acknowledgement ends at the packet's origin node."""
    sim = Simulation(parse_scenario(small_dict, "t.yaml"), "mb1", 0)
    sim.run()
    tr = sim.traffic
    acks = np.flatnonzero(tr._kind[: tr.count] == 1)
    data = np.flatnonzero(tr._kind[: tr.count] == 0)
    assert len(acks) == len(data) == 20
    assert set(tr.dests[acks].tolist()) == set(tr.origins[data].tolist()) == {sim.A}


def test_two_stages_run_in_order(small_dict):
    """Stage 1's packets are created only after stage 0's data and acks are all home."""
    st = small_dict["stages"][0]
    small_dict["stages"] = [dict(st, packets=5),
                            {"packets": 6, "traffic": {"source": {"in": 100}, "sink": {"out": 100}}}]
    r = desim.run(parse_scenario(small_dict, "t.yaml"), "mb1", 0)
    steps = r.traces["steps"]
    first_stage1 = steps.loc[steps.stage == 1, "step"].min()
    assert (steps.loc[steps.step < first_stage1, "delivered"] <= 5).all()
    assert steps.loc[steps.step == first_stage1 - 1, "delivered"].item() == 5
    assert r.summary["p_s"] == 11 and r.summary["completed"]


def test_mobile_node_moves_at_node_speed_and_stops(small_dict):
    """A node with waypoints moves 0.011 m per step along them and stops at the last one."""
    small_dict["stages"][0]["waypoints"] = {"sink": [[40, 25], [43, 25]]}
    small_dict["steps"] = 1200
    sim = Simulation(parse_scenario(small_dict, "t.yaml"), "mb1", 0, early_stop=False)
    track = []
    sim.observers.append(lambda s, obs: track.append(s.positions[s.A + 1].copy()))
    sim.run()
    track = np.array(track)
    step_len = np.linalg.norm(np.diff(track, axis=0), axis=1)
    moving = step_len > 0
    full = np.isclose(step_len, 0.11 * 0.1, atol=1e-9)
    assert np.all(step_len <= 0.011 + 1e-9)
    assert (moving & ~full).sum() <= 2          # the corner and the arrival step only
    assert np.allclose(track[-1], [43, 25])
    assert moving.sum() == pytest.approx(8.0 / 0.011, abs=2)


def test_agents_never_cross_walls_or_exceed_max_speed(small_dict):
    """With a wall across the start region's exit, no agent's step is longer than
    max_speed × step, and none ends on the other side of a wall it was behind."""
    from shapely.geometry import LineString

    small_dict["walls"] = [{"start": [20, 5], "end": [20, 35], "attenuation_db": 100}]
    small_dict["steps"] = 1500
    r = desim.run(parse_scenario(small_dict, "t.yaml"), "mb1", 0)
    ag = r.traces["agents"].sort_values(["agent", "step"])
    wall = LineString([(20, 5), (20, 35)])
    for _, g in ag.groupby("agent"):
        xy = g[["x", "y"]].to_numpy(float)
        # traces are float32: allow their rounding (about 2e-6 m at these coordinates)
        assert np.all(np.linalg.norm(np.diff(xy, axis=0), axis=1) <= 0.022 + 1e-5)
        path = LineString(xy)
        assert not path.intersects(wall)


def test_unknown_controller_is_a_one_line_error(small):
    """A controller that does not exist is refused with the known names listed."""
    with pytest.raises(desim.DesimError, match="controller: .mb9. is not a known controller"):
        desim.run(small, "mb9")


def test_backoff_slots_equal_numpy_integers_draws():
    """BackoffSlots reproduces rng.integers(0, windows) call after call: powers of two, other
    windows (Lemire's redraws), windows of 1 (no draw) and block refills."""
    from radio import BackoffSlots

    for seed in range(20):
        cases = np.random.default_rng(100 + seed)
        ref, rng = np.random.default_rng(seed), np.random.default_rng(seed)
        slots = BackoffSlots(rng, 64, block=7)
        for _ in range(200):
            windows = cases.choice([1, 3, 5, 16, 32, 64, 1 << 31 | 1], int(cases.integers(1, 6)))
            assert slots.draw(windows.tolist()) == ref.integers(0, windows).tolist()
