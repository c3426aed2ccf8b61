"""Liveness (DESIGN §4.6): packets with a route make progress; the stall check flags those that
do not, and tells a stuck forwarding rule (stalled) from a lost contention (starved)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from desim.scenario.loading import load_scenario
from desim.core.simulation import Simulation
from desim.net.traffic import Traffic

ROOT = Path(__file__).resolve().parents[1]


def _one_packet_at_agent():
    """One agent, two nodes; one data packet for node 2 handed to agent 0 at step 0."""
    tr = Traffic(1, 2, 10)
    tr.start_stage(0, 1, np.array([100.0, 0]), np.array([0.0, 100]), np.random.default_rng(0))
    tr.transfer(0, 1, 0)
    return tr


ROUTE = np.array([[1.0, 1.0], [np.inf, 0], [0, np.inf]])     # agent 0 one hop from both
NO_ROUTE = np.full((3, 2), np.inf)
REACH = np.ones((2, 2), bool)


def test_a_packet_with_a_route_that_is_never_sent_is_stalled_after_the_limit():
    tr = _one_packet_at_agent()
    for step in range(100, 2001, 100):
        stalled, blocked, starved = tr.stalled(step, ROUTE, REACH, limit=2000)
        assert (stalled, blocked, starved) == ([], [], []), step   # route seen from step 100
    stalled, blocked, starved = tr.stalled(2100, ROUTE, REACH, limit=2000)
    assert stalled == [(0, 0)] and blocked == starved == []


def test_a_packet_whose_next_hops_are_all_full_is_blocked_not_stalled():
    tr = _one_packet_at_agent()
    tr.stalled(100, ROUTE, REACH, limit=2000)
    full = np.zeros((3, 2), bool)
    assert tr.stalled(2100, ROUTE, REACH, limit=2000, progress=full) == ([], [(0, 0)], [])
    assert tr.stalled(2100, ROUTE, REACH, limit=2000, progress=~full) == ([(0, 0)], [], [])


def test_a_route_lost_at_one_check_starts_the_count_again():
    tr = _one_packet_at_agent()
    for step in range(100, 2101, 100):
        tr.stalled(step, NO_ROUTE if step == 1000 else ROUTE, REACH, limit=2000)
    assert tr.stalled(2900, ROUTE, REACH, limit=2000) == ([], [], [])
    assert tr.stalled(3100, ROUTE, REACH, limit=2000)[0] == [(0, 0)]


def test_a_packet_its_holder_keeps_sending_without_success_is_starved_not_stalled():
    tr = _one_packet_at_agent()
    tr.stalled(100, ROUTE, REACH, limit=2000)
    tr.now = 1500
    tr.tried([0], [0])
    assert tr.stalled(2100, ROUTE, REACH, limit=2000) == ([], [], [(0, 0)])
    # Handed on at step 2200: moved, neither.
    tr.now = 2200
    tr.transfer(0, 0, 2)
    assert tr.stalled(4500, ROUTE, REACH, limit=2000) == ([], [], [])


def test_a_long_queue_behind_a_working_node_is_not_stalled():
    """A node with many packets waiting hands one on every so often: its head is not stalled
    although the packets behind have waited longer than the limit."""
    tr = Traffic(1, 2, 10)
    tr.start_stage(0, 50, np.array([100.0, 0]), np.array([0.0, 100]), np.random.default_rng(0))
    for k, step in enumerate(range(0, 4000, 100)):
        tr.stalled(step, ROUTE, REACH, limit=2000)
        if step % 1000 == 0:                       # one hand-over every 1000 steps
            tr.now = step
            tr.transfer(tr.head(1), 1, 0)
            tr.transfer(tr.head(0), 0, 2)
        assert [w for _, w in tr.stalled(step, ROUTE, REACH, limit=2000)[0] if w == 1] == []
    tr.stalled(4000, ROUTE, REACH)
    # No hand-over since 3000 (the acknowledgements waiting at node 2 never moved either).
    assert (tr.head(1), 1) in tr.stalled(5100, ROUTE, REACH)[0]


def test_env_1_2_rhgn_seed_5_completes_with_no_stalled_packet():
    """Regression: all data delivered by step ~15,000, then the relay east of the 100 dB wall
    held acknowledgements with no greedy hop west, and none came home in 50,000 steps.
    Recovery forwarding sends them around the wall's end.

    The case needs a swarm that mixes MB-2 and MB-3 spells at the wall, which the model shipped
    now does not do in this seed (it runs MB-2 throughout and completes at step 12,892 without
    recovery). So the run uses the model of docs/reproduction.md §9
    (tests/data/rhgn-section9.npz, the same file as that commit's shipped model) with
    ``rhgn.carry: 0.5``: the swarm gets round the wall and acknowledgements wait east of it
    again; the observer checks that recovery forwarding was needed."""
    from desim.scenario.loading import parse_scenario, scenario_to_dict

    sc = load_scenario(str(ROOT / "scenarios/designed/env-1.2.yaml"))
    data = scenario_to_dict(sc)
    data["rhgn"] = {**(data.get("rhgn") or {}), "carry": 0.5,
                    "model": str(ROOT / "tests" / "data" / "rhgn-section9.npz")}
    sc = parse_scenario(data, "env-1.2.yaml")
    in_recovery = []
    sim = Simulation(sc, "rhgn", 5, debug=True, observers=[
        lambda sim, obs: in_recovery.append(obs.step)
        if np.isfinite(sim.traffic.recover).any() else None])
    sim.run()
    assert sim.completed_step is not None and sim.completed_step < 30000
    assert sim.stalls == {}
    assert len(in_recovery) > 1000               # packets needed recovery for a long time


ENVS = ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3", "3.1", "3.2"]


@pytest.mark.parametrize("controller", ["mb1", "mb2", "mb3", "rand", "rhgn"])
@pytest.mark.parametrize("env", ENVS)
def test_debug_runs_raise_no_stall_flag(env, controller):
    """3,000-step debug runs (stall checks from step 2,000 on, conservation every step) of
    every designed environment × controller: no flag (debug mode raises on one)."""
    sc = load_scenario(str(ROOT / f"scenarios/designed/env-{env}.yaml"))
    for seed in (1,):
        sim = Simulation(sc, controller, seed, steps=3000, debug=True)
        sim.run()
        assert sim.stalls == {}


# -- idle runs (the scenario's idle_stop) ------------------------------------------------------

def _watch(still_steps=500, still_m=1.0, steps=2000, n=3):
    from desim.net.liveness import IdleWatch
    from desim.scenario.schema import IdleStop

    return IdleWatch(IdleStop(still_steps=still_steps, still_m=still_m, steps=steps),
                     np.zeros((n, 2)))


def test_a_still_run_without_hand_overs_is_idle_after_still_steps():
    w = _watch(still_steps=500)
    jitter = np.full((3, 2), 0.9)                 # within still_m of where it stood
    assert [w.idle(k, jitter, -1, 0) for k in (99, 299, 499)] == [False, False, True]


def test_a_hand_over_or_a_new_stage_starts_both_windows_again():
    w = _watch(still_steps=500, steps=2000)
    still = np.zeros((3, 2))
    assert not w.idle(399, still, 350, 0)         # a packet changed hands at step 350
    assert not w.idle(799, still, 350, 0)         # 400 still steps since: not yet
    assert w.idle(899, still, 350, 0)
    w = _watch(still_steps=500)
    assert not w.idle(399, still, -1, 1)          # the next stage began
    assert not w.idle(799, still, -1, 1) and w.idle(899, still, -1, 1)


def test_a_moving_swarm_is_idle_only_after_steps_without_a_hand_over():
    w = _watch(still_steps=500, still_m=1.0, steps=2000)
    answers = []
    for k in range(99, 2200, 100):
        pos = np.zeros((3, 2))
        pos[1, 0] = 1.5 * (k // 100)              # one device walks 1.5 m per check
        answers.append((k, w.idle(k, pos, -1, 0)))
    assert [k for k, idle in answers if idle][0] == 1999


def test_a_transmission_restarts_the_still_window_from_the_step_after_it():
    w = _watch(still_steps=500, steps=2000)
    still = np.zeros((3, 2))
    assert not w.idle(399, still, -1, 0, 250)     # something was sent at step 250
    assert not w.idle(699, still, -1, 0, 250)     # 449 silent still steps since
    assert w.idle(799, still, -1, 0, 250)         # 549
    w = _watch(still_steps=500, steps=2000)
    answers = [w.idle(k, still, -1, 0, k - 50) for k in range(99, 2100, 100)]   # sends always
    assert answers.index(True) == 19              # only the 2,000 steps without a hand-over


def test_one_node_moving_keeps_the_run_from_being_still():
    w = _watch(still_steps=500, steps=10_000)
    pos = np.zeros((3, 2))
    for k in range(99, 1000, 100):
        pos[2, 1] += 1.1                          # a mobile node: the last device
        assert not w.idle(k, pos, -1, 0)


def _idle_scenario(name, **stop):
    from desim.scenario.loading import parse_scenario, scenario_to_dict

    data = scenario_to_dict(load_scenario(ROOT / "scenarios" / "designed" / f"{name}.yaml"))
    return parse_scenario({**data, "idle_stop": stop}, source=f"{name}.yaml")


def test_without_idle_stop_the_canonical_form_and_hash_are_unchanged():
    from desim.scenario.loading import scenario_hash, scenario_to_dict

    sc = load_scenario(ROOT / "scenarios" / "designed" / "env-1.2.yaml")
    assert "idle_stop" not in scenario_to_dict(sc)
    assert scenario_hash(_idle_scenario("env-1.2")) != scenario_hash(sc)   # a new run id


@pytest.mark.parametrize("stop, key", [({"still_m": 0}, "idle_stop.still_m"),
                                       ({"steps": 50}, "idle_stop.steps"),
                                       ({"still": 1}, "idle_stop.still")])
def test_bad_idle_stop_values_name_the_key(stop, key):
    from desim.errors import DesimError

    with pytest.raises(DesimError, match=f"env-1.2.yaml: {key}"):
        _idle_scenario("env-1.2", **stop)


def test_a_run_stuck_at_a_wall_ends_idle_with_the_result_it_has_at_t():
    """Env 1.2, MB-1: the chain presses against the 100 dB wall and delivers nothing. With
    idle_stop it ends once still for 5,000 steps, with the fitness of the run to T."""
    from desim.core.runner import run

    full = run(ROOT / "scenarios" / "designed" / "env-1.2.yaml", "mb1", 0, steps=12_000,
               trace_every=100).summary
    idle = run(_idle_scenario("env-1.2"), "mb1", 0, steps=12_000, trace_every=100).summary
    assert not full["idle_stopped"] and full["end_step"] == 12_000
    assert idle["idle_stopped"] and 5_000 <= idle["end_step"] < 12_000
    assert idle["end_step"] % 100 == 0                       # checked every 100 steps
    for key in ("p_s", "acks_delivered", "T_s", "fitness", "completed"):
        assert idle[key] == full[key], key


def test_a_run_that_keeps_delivering_is_never_stopped_and_is_unchanged():
    from desim.core.runner import run

    plain = run(ROOT / "scenarios" / "designed" / "env-2.2.yaml", "mb1", 3, trace_every=50)
    idle = run(_idle_scenario("env-2.2"), "mb1", 3, trace_every=50)
    assert plain.summary["completed"]
    assert not idle.summary["idle_stopped"] and idle.summary["end_step"] == plain.summary["T_s"]
    for key in ("p_s", "acks_delivered", "T_s", "fitness", "completed"):
        assert idle.summary[key] == plain.summary[key], key
    assert idle.traces["steps"].equals(plain.traces["steps"])
    assert idle.traces["agents"].equals(plain.traces["agents"])


def test_no_early_stop_runs_all_t_steps_whatever_idle_stop_says():
    sim = Simulation(_idle_scenario("env-1.2", still_steps=100, steps=100), "mb1", 0,
                     steps=3_000, early_stop=False)
    sim.run()
    assert sim.end_step == 3_000 and not sim.stopped_idle and sim.idle is None
