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


def _metrics_from_scratch(edges: pd.DataFrame, steps: pd.DataFrame, n_agents: int,
                          scenario: dict, pairs: list[tuple[int, int]] | None = None) -> dict:
    """The metrics by the definition, per step: networkx's Laplacian and articulation points of
    the graph replayed up to that step (slow; the reference). ``pairs``: each stage's (origin,
    destination) node indices, read at every step from its stage (default: nodes 0 → 1)."""
    n = n_agents + len(scenario["nodes"])
    T = len(steps)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    fiedler = 0.0
    per_agent: dict[int, int] = {}
    critical = 0
    stage = steps["stage"].to_numpy()
    for t in range(T):
        o, d = pairs[stage[t]] if pairs else (0, 1)
        src, dst = n_agents + o, n_agents + d
        for row in edges[edges["step"] == t].itertuples():
            if row.added:
                g.add_edge(row.i, row.j)
            elif g.has_edge(row.i, row.j):
                g.remove_edge(row.i, row.j)
        lap = nx.laplacian_matrix(g, nodelist=range(n)).toarray().astype(float)
        fiedler += max(float(np.linalg.eigvalsh(lap)[1]), 0.0)
        if nx.has_path(g, src, dst):
            crit = [v for v in nx.articulation_points(g) if v < n_agents
                    and not nx.has_path(nx.restricted_view(g, [v], []), src, dst)]
            critical += bool(crit)
            for v in crit:
                per_agent[v] = per_agent.get(v, 0) + 1
    return {"churn_per_100": len(edges) * 100 / T, "algebraic_connectivity_mean": fiedler / T,
            "critical_fraction": critical / T, "critical_steps": per_agent}


def _flickering_edges(rng: np.random.Generator, n: int, times, low: int, high: int) -> pd.DataFrame:
    """Random link changes among n devices: at each step of ``times``, ``integers(low, high)``
    pairs drawn, each added if absent and removed if present (so links come and go)."""
    rows, present = [], set()
    for t in times:
        for _ in range(int(rng.integers(low, high))):
            i, j = sorted(rng.choice(n, 2, replace=False).tolist())
            added = (i, j) not in present
            present.symmetric_difference_update({(i, j)})
            rows.append((t, i, j, added, -60.0 if added else np.nan))
    return pd.DataFrame(rows, columns=["step", "i", "j", "added", "rx_dbm"])


def test_metrics_of_flickering_links_equal_the_per_step_definition() -> None:
    """Random link changes among 5 agents and 2 nodes, with links that come and go (so graphs
    recur and are looked up, not recomputed): every metric equals the per-step definition,
    the Fiedler value to a few ulps (per-step sums against per-spell products)."""
    n_agents, n = 5, 7
    edges = _flickering_edges(np.random.default_rng(5), n, range(0, 300, 3), 0, 3)
    steps = pd.DataFrame({"step": np.arange(300), "stage": np.zeros(300, int)})
    got = run_graph_metrics(edges, steps, n_agents, _scenario())
    want = _metrics_from_scratch(edges, steps, n_agents, _scenario())
    assert len(set(map(tuple, edges[["i", "j"]].to_numpy()))) < len(edges)   # links do recur
    assert got["critical_steps"] == want["critical_steps"] and want["critical_steps"]
    assert got["critical_fraction"] == want["critical_fraction"]
    assert got["churn_per_100"] == want["churn_per_100"]
    assert got["algebraic_connectivity_mean"] == pytest.approx(
        want["algebraic_connectivity_mean"], rel=1e-12, abs=1e-15)


def test_recorded_link_changes_replay_to_each_steps_graph_with_odd_budgets() -> None:
    """LinkStats' compiled change record, replayed step by step, gives exactly the links
    `radio.link_graph` builds from that step's matrix (the weaker direction ≥ sensitivity,
    NaN and ±inf budgets included) with the weaker budget of each link made."""
    from desim.record.linkstats import LinkStats

    rng = np.random.default_rng(7)
    n, sens = 23, -65.0
    stats = LinkStats(sens)
    mats = []
    m = rng.uniform(-80, -50, (n, n))
    for step in range(40):
        flip = rng.random((n, n)) < 0.08
        m = np.where(flip, rng.uniform(-80, -50, (n, n)), m)
        odd = rng.random((n, n))
        m = np.where(odd < 0.02, np.nan, np.where(odd > 0.98, -np.inf, m))
        m[rng.random((n, n)) < 0.01] = np.inf
        mats.append(m.copy())
        stats.record(step, 0, m, (0, 1), 0, 0, version=step)
    edges = stats.edge_frame()
    live: set[tuple[int, int]] = set()
    for step, m in enumerate(mats):
        made = {}
        for r in edges[edges.step == step].itertuples():
            if r.added:
                live.add((r.i, r.j))
                made[(r.i, r.j)] = r.rx_dbm
            else:
                live.remove((r.i, r.j))
        g = link_graph(m, sens)
        want = {(min(a, b), max(a, b)): np.float32(d["rx_dbm"]) for a, b, d in g.edges(data=True)}
        assert live == set(want), f"step {step}"
        assert made and made == {k: want[k] for k in made}, f"step {step}"


def test_critical_relays_follow_the_stage_of_every_step() -> None:
    """Three nodes, three stages with different pairs (a → b, b → c, c → a); links change every
    20 steps, the stage inside those intervals, at a link change, and at consecutive steps:
    critical steps per agent and the critical fraction equal the per-step definition, each
    step counted with its own stage's pair (the stage at an interval's start for the whole
    interval gives other figures here)."""
    n_agents, n = 4, 7
    edges = _flickering_edges(np.random.default_rng(11), n, range(0, 400, 20), 1, 4)
    stage = np.zeros(400, int)
    stage[70:120] = 1          # 70: inside an interval
    stage[120:121] = 2         # 120: at a link change, a one-step spell
    stage[121:250] = 1         # back to stage 1 at the next step
    stage[250:330] = 2
    stage[330:] = 0
    steps = pd.DataFrame({"step": np.arange(400), "stage": stage})
    scenario = {"nodes": [{"id": "a"}, {"id": "b"}, {"id": "c"}],
                "stages": [{"traffic": {"a": {"out": 100}, "b": {"in": 100}}},
                           {"traffic": {"b": {"out": 100}, "c": {"in": 100}}},
                           {"traffic": {"c": {"out": 100}, "a": {"in": 100}}}]}
    pairs = [(0, 1), (1, 2), (2, 0)]
    got = run_graph_metrics(edges, steps, n_agents, scenario)
    want = _metrics_from_scratch(edges, steps, n_agents, scenario, pairs)
    assert want["critical_steps"] and 0 < want["critical_fraction"] < 1
    assert got["critical_steps"] == want["critical_steps"]
    assert got["critical_fraction"] == want["critical_fraction"]
    # The test can tell: with each interval's first stage throughout, the figures differ.
    starts = steps.assign(stage=pd.Series(stage).groupby((np.arange(400) // 20)).transform("first"))
    assert _metrics_from_scratch(edges, starts, n_agents, scenario, pairs)["critical_steps"] != \
        want["critical_steps"]
