"""Link-graph metrics per environment and controller, from steps.parquet."""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from analysis.loading import controller_order, environment_order

__all__ = ["STEP_COLUMNS", "run_network", "network_table"]

#: The steps.parquet columns a report reads.
STEP_COLUMNS = ("connected", "hops", "components")


def run_network(steps: pa.Table) -> dict[str, float]:
    """One run's link-graph figures: steps, connected share, mean hops, mean components.

    connected_fraction: share of the run's steps at which the stage's origin→destination pair is
    connected; hops_mean: mean shortest hop count over those connected steps (NaN if none);
    components_mean: mean number of connected components over all steps. O(steps).
    """
    n = steps.num_rows
    connected = steps.column("connected").to_numpy(zero_copy_only=False).astype(bool)
    hops = steps.column("hops").to_numpy().astype(float) if "hops" in steps.column_names else None
    comps = (steps.column("components").to_numpy().astype(float)
             if "components" in steps.column_names else None)
    linked = connected & (hops >= 0) if hops is not None else connected
    return {"steps": n,
            "connected_fraction": float(connected.mean()) if n else math.nan,
            "hops_mean": float(hops[linked].mean()) if hops is not None and linked.any()
            else math.nan,
            "components_mean": float(comps.mean()) if comps is not None and n else math.nan}


def network_table(per_run: pd.DataFrame) -> pd.DataFrame:
    """Per environment × controller: means over runs of the `run_network` figures.

    per_run: one row per run with environment, controller and the `run_network` keys. Each run
    weighs the same whatever its length. hops_mean averages only runs with a connected step;
    `runs_connected` counts them.
    """
    out = []
    for env in environment_order(per_run["environment"]):
        in_env = per_run[per_run["environment"] == env]
        for ctl in controller_order(in_env["controller"]):
            cur = in_env[in_env["controller"] == ctl]
            hops = cur["hops_mean"].dropna()
            out.append({"environment": env, "controller": ctl, "runs": len(cur),
                        "connected_fraction": float(cur["connected_fraction"].mean()),
                        "hops_mean": float(hops.mean()) if len(hops) else math.nan,
                        "runs_connected": len(hops),
                        "components_mean": float(np.nanmean(cur["components_mean"]))
                        if cur["components_mean"].notna().any() else math.nan})
    return pd.DataFrame(out, columns=["environment", "controller", "runs", "connected_fraction",
                                      "hops_mean", "runs_connected", "components_mean"])


# --------------------------------------------------------------------------------------------
# Graph metrics from the recorded edge changes (edges.parquet), with networkx
# --------------------------------------------------------------------------------------------

#: Churn is counted per this many steps.
CHURN_STEPS = 100


def _pairs(scenario: dict) -> list[tuple[int, int]]:
    """Each stage's main origin → destination as node indices (the rule the run's steps trace
    uses: highest out %, then highest in % among the others, file order on ties)."""
    ids = [n["id"] for n in scenario.get("nodes", [])]
    out = []
    for st in scenario.get("stages", []):
        tr = st.get("traffic", {})
        o_pct = np.array([float((tr.get(i) or {}).get("out", 0)) for i in ids])
        i_pct = np.array([float((tr.get(i) or {}).get("in", 0)) for i in ids])
        o = int(np.argmax(o_pct))
        w = i_pct.copy()
        w[o] = -1.0
        out.append((o, int(np.argmax(w))))
    return out


def run_graph_metrics(edges: pd.DataFrame, steps: pd.DataFrame, n_agents: int,
                      scenario: dict) -> dict[str, Any]:
    """Link-graph metrics of one run, from its edge changes and its steps trace (for the stage
    of every step), with networkx. The graph is constant between two changes, so each is
    computed once per change and weighed by the steps it lasts; a graph met again (the same
    links) reuses what was computed for it.

    churn_per_100: links made or broken per 100 steps.
    algebraic_connectivity_mean: time mean of the Fiedler value (second-smallest Laplacian
        eigenvalue, `networkx.laplacian_matrix`, numpy eigvalsh; 0 while the graph is split).
    critical_fraction: share of steps at which some agent is a critical relay: an articulation
        point (`networkx.articulation_points`) whose removal disconnects the stage's main origin
        from its destination.
    critical_steps: {agent: steps it was a critical relay}.
    """
    import networkx as nx

    T = int(len(steps))
    n = n_agents + len(scenario.get("nodes", []))
    pairs = _pairs(scenario)
    stage_of = steps["stage"].to_numpy(np.int64) if "stage" in steps else np.zeros(T, np.int64)
    # Where the stage changes (steps i with stage_of[i] != stage_of[i − 1]), found once: a
    # change's interval [start, end) is cut into stage spells at the ones inside it.
    stage_at = stage_of.tolist()
    breaks = (np.flatnonzero(np.diff(stage_of)) + 1).tolist()
    g = nx.Graph()
    g.add_nodes_from(range(n))
    adj = np.zeros((n, n), np.int8)          # the same graph as g, for the Laplacian
    # The changes as arrays, grouped by step (a stable sort keeps each step's rows in file order).
    order = np.argsort(edges["step"].to_numpy(np.int64), kind="stable")
    e_step = edges["step"].to_numpy(np.int64)[order]
    e_i = edges["i"].to_numpy(np.int64)[order]
    e_j = edges["j"].to_numpy(np.int64)[order]
    e_add = edges["added"].to_numpy(bool)[order]
    cuts = np.flatnonzero(np.diff(e_step)) + 1
    firsts = np.concatenate([[0], cuts]) if len(e_step) else np.zeros(0, np.int64)
    lasts = np.concatenate([cuts, [len(e_step)]]) if len(e_step) else np.zeros(0, np.int64)
    change_steps = e_step[firsts].tolist()
    bounds = change_steps + [T]
    fiedler_time = 0.0
    critical_time = 0
    per_agent: dict[int, int] = {}
    # A link graph often returns to a state it was in (a link flickering at the edge of range):
    # its Fiedler value, articulation points and critical relays are then looked up, not
    # recomputed. The key is the adjacency matrix itself, so a hit is the same graph.
    seen: dict[bytes, tuple[float, list[int]]] = {}
    critical_of: dict[tuple[bytes, int, int], list[int]] = {}
    for k, s in enumerate(change_steps):
        for r in range(firsts[k], lasts[k]):
            i, j = int(e_i[r]), int(e_j[r])
            if e_add[r]:
                g.add_edge(i, j)
                adj[i, j] = adj[j, i] = 1
            elif g.has_edge(i, j):
                g.remove_edge(i, j)
                adj[i, j] = adj[j, i] = 0
        start, end = max(0, s), min(T, bounds[k + 1])
        if end <= start:
            continue
        key = adj.tobytes()
        known = seen.get(key)
        if known is None:
            # The Laplacian D − A of networkx.laplacian_matrix (unit weights, nodes 0..n−1).
            # In integers, then float: every off-diagonal zero is +0.0 as networkx's toarray()
            # gives (−0.0 would steer LAPACK's reflections and change the last bits).
            lap = (np.diag(adj.sum(axis=1, dtype=np.int64)) - adj).astype(float)
            fiedler = float(np.linalg.eigvalsh(lap)[1]) if n > 1 else 0.0
            known = seen[key] = (fiedler, [v for v in nx.articulation_points(g) if v < n_agents])
        fiedler, cut = known
        fiedler_time += max(fiedler, 0.0) * (end - start)
        if not cut:
            continue
        # Critical relays, per stage spell inside [start, end): cut at the stage changes b
        # with start < b < end.
        ends = [start] + breaks[bisect_right(breaks, start):bisect_left(breaks, end)] + [end]
        for s0, s1 in zip(ends, ends[1:]):
            st = stage_at[s0]
            if st >= len(pairs):
                continue
            a, b = (n_agents + pairs[st][0], n_agents + pairs[st][1])
            crit = critical_of.get((key, a, b))
            if crit is None:
                crit = critical_of[(key, a, b)] = [] if not nx.has_path(g, a, b) else [
                    v for v in cut if not nx.has_path(nx.restricted_view(g, [v], []), a, b)]
            if crit:
                critical_time += s1 - s0
                for v in crit:
                    per_agent[v] = per_agent.get(v, 0) + s1 - s0
    return {"churn_per_100": len(edges) * CHURN_STEPS / T if T else math.nan,
            "algebraic_connectivity_mean": fiedler_time / T if T else math.nan,
            "critical_fraction": critical_time / T if T else math.nan,
            "critical_steps": per_agent}


def graph_table(per_run: pd.DataFrame) -> pd.DataFrame:
    """Per environment × controller: means over runs of `run_graph_metrics`' figures, and the
    mean over runs of the longest time any one agent was a critical relay (steps)."""
    out = []
    for env in environment_order(per_run["environment"]):
        in_env = per_run[per_run["environment"] == env]
        for ctl in controller_order(in_env["controller"]):
            cur = in_env[in_env["controller"] == ctl]
            longest = [max(d.values(), default=0) for d in cur["critical_steps"]]
            out.append({"environment": env, "controller": ctl, "runs": len(cur),
                        "churn_per_100": float(cur["churn_per_100"].mean()),
                        "algebraic_connectivity_mean": float(cur["algebraic_connectivity_mean"].mean()),
                        "critical_fraction": float(cur["critical_fraction"].mean()),
                        "longest_critical_steps": float(np.mean(longest))})
    return pd.DataFrame(out, columns=["environment", "controller", "runs", "churn_per_100",
                                      "algebraic_connectivity_mean", "critical_fraction",
                                      "longest_critical_steps"])
