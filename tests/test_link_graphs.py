"""Link graphs as networkx: RunResult.link_graph(step) replayed from the recorded link changes
equals the graph built from scratch; the networkx metrics against closed forms."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pandas as pd
import pytest

import desim
from analysis.network import run_graph_metrics
from desim.scenario.loading import load_scenario
from radio import link_graph


@pytest.mark.parametrize(("env", "controller"), [("env-1.2", "mb2"), ("env-2.2", "mb1")])
def test_replayed_graph_equals_the_graph_built_from_scratch(env: str, controller: str) -> None:
    sc = load_scenario(f"scenarios/designed/{env}.yaml")
    result = desim.run(sc, controller, 1, steps=2500)
    graphs = result.link_graphs([0, 1, 700, 1999, 2499])
    for step, g in graphs.items():
        sim = desim.Simulation(sc, controller, 1, steps=2500)
        sim.run(until=step + 1)   # steps 0..step simulated, as recorded at the end of `step`
        ref = link_graph(sim.channel.mean_rx_dbm, sim.sensitivity)
        assert sorted(g.edges()) == sorted(ref.edges()), step
        assert g.number_of_nodes() == sim.n
        pos = np.array([g.nodes[v]["pos"] for v in range(sim.n)])
        assert np.allclose(pos, sim.positions, atol=1e-4)
        assert [g.nodes[v]["kind"] for v in range(sim.n)] == ["agent"] * sim.A + ["node"] * sim.N
    g = result.link_graph(700)
    assert sorted(g.edges()) == sorted(graphs[700].edges())
    assert all(np.isfinite(d["rx_dbm"]) and d["rx_dbm"] >= -70 for _, _, d in g.edges(data=True))


def _scenario(n_nodes: int = 2) -> dict:
    return {"nodes": [{"id": "source"}, {"id": "sink"}][:n_nodes],
            "stages": [{"traffic": {"source": {"out": 100}, "sink": {"in": 100}}}]}


def test_metrics_of_a_relay_chain_match_their_closed_forms() -> None:
    """source(2) – agent 0 – agent 1 – sink(3) for 400 steps: a path of four nodes, whose
    Fiedler value is 2 − 2 cos(π/4); both agents are critical relays throughout; four link
    changes over 400 steps are 1 per 100 steps."""
    edges = pd.DataFrame({"step": [0, 0, 0], "i": [0, 0, 1], "j": [1, 2, 3],
                          "added": [True, True, True], "rx_dbm": [-60.0, -60, -60]})
    steps = pd.DataFrame({"step": np.arange(400), "stage": np.zeros(400, int)})
    m = run_graph_metrics(edges, steps, 2, _scenario())
    assert m["algebraic_connectivity_mean"] == pytest.approx(2 - 2 * math.cos(math.pi / 4))
    assert m["critical_fraction"] == 1.0 and m["critical_steps"] == {0: 400, 1: 400}
    assert m["churn_per_100"] == pytest.approx(3 * 100 / 400)


def test_a_link_break_splits_the_graph_and_ends_criticality() -> None:
    """The chain breaks at step 100 (agent 1 – sink): from then on the pair is disconnected,
    nobody is critical and the algebraic connectivity is 0."""
    edges = pd.DataFrame({"step": [0, 0, 0, 100], "i": [0, 0, 1, 1], "j": [1, 2, 3, 3],
                          "added": [True, True, True, False], "rx_dbm": [-60.0, -60, -60, np.nan]})
    steps = pd.DataFrame({"step": np.arange(400), "stage": np.zeros(400, int)})
    m = run_graph_metrics(edges, steps, 2, _scenario())
    assert m["critical_steps"] == {0: 100, 1: 100} and m["critical_fraction"] == 0.25
    assert m["algebraic_connectivity_mean"] == pytest.approx((2 - 2 * math.cos(math.pi / 4)) / 4)
    # networkx agrees on the articulation points of the intact chain.
    g = nx.path_graph([2, 0, 1, 3])
    assert set(nx.articulation_points(g)) == {0, 1}
