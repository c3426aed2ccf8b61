"""Benchmark: the report's link-graph metrics of real runs (`analysis.network.run_graph_metrics`)
beside the form they replaced, measured in this process, with the results compared exactly.

The replaced form walked the edge changes with pandas `groupby` / `itertuples` and built a
networkx Laplacian (`nx.laplacian_matrix(...).toarray()`) and the articulation points at every
change step. The current one applies the changes from numpy arrays, builds the same Laplacian
from an adjacency matrix, and computes each distinct link graph once (a link that flickers at
the edge of range brings back graphs already met). It dominated `python -m analysis report`:
93 % of the samples of a report of experiment two (py-spy). The second baseline is the current
form before each change's stage spells were found by bisection over the run's stage changes
(it split every change's interval with `np.split`).

    python benchmarks/graph_metrics.py [DIR ...] [--runs N]

DIR: experiment directories (default: results/paper-exp2 and results/paper-exp1 where present);
the first N runs with an edges.parquet of each are used. Prints seconds, the ratio and whether
every figure is identical. Asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.loading import read_run_summary, read_scenario
from analysis.network import _pairs, run_graph_metrics


def replaced_form(edges: pd.DataFrame, steps: pd.DataFrame, n_agents: int, scenario: dict) -> dict:
    """`run_graph_metrics` as it was: networkx Laplacian and articulation points per change."""
    import networkx as nx

    T = int(len(steps))
    n_nodes = len(scenario.get("nodes", []))
    pairs = _pairs(scenario)
    stage_of = steps["stage"].to_numpy(np.int64) if "stage" in steps else np.zeros(T, np.int64)
    g = nx.Graph()
    g.add_nodes_from(range(n_agents + n_nodes))
    change_steps = sorted(set(edges["step"].tolist()))
    by_step = {s: grp for s, grp in edges.groupby("step")}
    bounds = change_steps + [T]
    fiedler_time = 0.0
    critical_time = 0
    per_agent: dict[int, int] = {}
    for k, s in enumerate(change_steps):
        for row in by_step[s].itertuples(index=False):
            if row.added:
                g.add_edge(int(row.i), int(row.j))
            elif g.has_edge(int(row.i), int(row.j)):
                g.remove_edge(int(row.i), int(row.j))
        start, end = max(0, s), min(T, bounds[k + 1])
        if end <= start:
            continue
        lap = nx.laplacian_matrix(g, nodelist=sorted(g.nodes())).toarray().astype(float)
        fiedler = float(np.linalg.eigvalsh(lap)[1]) if len(lap) > 1 else 0.0
        fiedler_time += max(fiedler, 0.0) * (end - start)
        spells = np.split(np.arange(start, end), np.flatnonzero(np.diff(stage_of[start:end])) + 1)
        cut = [v for v in nx.articulation_points(g) if v < n_agents]
        for spell in spells:
            st = int(stage_of[spell[0]]) if len(spell) else 0
            if not cut or st >= len(pairs):
                continue
            a, b = (n_agents + pairs[st][0], n_agents + pairs[st][1])
            if not nx.has_path(g, a, b):
                continue
            crit = [v for v in cut if not nx.has_path(nx.restricted_view(g, [v], []), a, b)]
            if crit:
                critical_time += len(spell)
                for v in crit:
                    per_agent[v] = per_agent.get(v, 0) + len(spell)
    return {"churn_per_100": len(edges) * 100 / T if T else math.nan,
            "algebraic_connectivity_mean": fiedler_time / T if T else math.nan,
            "critical_fraction": critical_time / T if T else math.nan,
            "critical_steps": per_agent}


def per_change_split_form(edges: pd.DataFrame, steps: pd.DataFrame, n_agents: int,
                      scenario: dict) -> dict:
    """`run_graph_metrics` before the stage spells were found by bisection: each change's
    interval split with `np.split` over `np.diff` of its stages (the same figures)."""
    import networkx as nx

    T = int(len(steps))
    n = n_agents + len(scenario.get("nodes", []))
    pairs = _pairs(scenario)
    stage_of = steps["stage"].to_numpy(np.int64) if "stage" in steps else np.zeros(T, np.int64)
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
        # Critical relays, per stage spell inside [start, end).
        spells = np.split(np.arange(start, end), np.flatnonzero(np.diff(stage_of[start:end])) + 1)
        for spell in spells:
            st = int(stage_of[spell[0]]) if len(spell) else 0
            if not cut or st >= len(pairs):
                continue
            a, b = (n_agents + pairs[st][0], n_agents + pairs[st][1])
            crit = critical_of.get((key, a, b))
            if crit is None:
                crit = critical_of[(key, a, b)] = [] if not nx.has_path(g, a, b) else [
                    v for v in cut if not nx.has_path(nx.restricted_view(g, [v], []), a, b)]
            if crit:
                critical_time += len(spell)
                for v in crit:
                    per_agent[v] = per_agent.get(v, 0) + len(spell)
    return {"churn_per_100": len(edges) * 100 / T if T else math.nan,
            "algebraic_connectivity_mean": fiedler_time / T if T else math.nan,
            "critical_fraction": critical_time / T if T else math.nan,
            "critical_steps": per_agent}


def _same(a: dict, b: dict) -> bool:
    """Every figure equal (NaN equal to NaN)."""
    return a == b or all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="*", type=Path)
    ap.add_argument("--runs", type=int, default=20, help="runs per directory (default 20)")
    args = ap.parse_args()
    dirs = args.dirs or [d for d in (Path("results/paper-exp2"), Path("results/paper-exp1"))
                         if d.is_dir()]
    if not dirs:
        raise SystemExit("no experiment directory: give one (e.g. a sweep's --out)")
    for d in dirs:
        runs = sorted(p.parent for p in (d / "runs").glob("*/edges.parquet"))[: args.runs]
        inputs = []
        for r in runs:
            steps = pd.read_parquet(r / "steps.parquet", columns=["stage"])
            inputs.append((pd.read_parquet(r / "edges.parquet"), steps,
                           int(read_run_summary(r).get("n_agents", 0)), read_scenario(r)))
        changes = sum(len(e) for e, *_ in inputs)
        t = time.perf_counter()
        old = [replaced_form(*x) for x in inputs]
        t_old = time.perf_counter() - t
        t = time.perf_counter()
        split = [per_change_split_form(*x) for x in inputs]
        t_split = time.perf_counter() - t
        t = time.perf_counter()
        new = [run_graph_metrics(*x) for x in inputs]
        t_new = time.perf_counter() - t
        same = all(_same(a, b) and _same(c, b) for a, c, b in zip(old, split, new))
        print(f"{d}: {len(runs)} runs, {changes:,} edge changes: replaced form {t_old:.2f} s, "
              f"per-change split {t_split:.2f} s, now {t_new:.2f} s "
              f"(x{t_old / max(t_new, 1e-9):.1f}, x{t_split / max(t_new, 1e-9):.2f}); "
              f"identical: {same}")


if __name__ == "__main__":
    main()
