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
    Recovery forwarding sends them around the wall's end."""
    sc = load_scenario(str(ROOT / "scenarios/designed/env-1.2.yaml"))
    sim = Simulation(sc, "rhgn", 5, debug=True)
    sim.run()
    assert sim.completed_step is not None and sim.completed_step < 30000
    assert sim.stalls == {}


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
