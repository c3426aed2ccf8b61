"""Reports: one pass over an experiment's result files, written as Markdown, HTML, PNG and CSV."""

from __future__ import annotations

import base64
import html
import re
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from analysis.accuracy import (RunPredictions, accuracy_table, confusion_table, error_rate_table,
                               plot_error_rate, run_predictions)
from analysis.fitness import fitness_table, plot_fitness, plot_fitness_grid
from analysis.network import graph_table, run_graph_metrics
from analysis.packets import (RunPackets, delay_table, plot_delay_cdf, plot_delivery_rate, plot_hops,
                              run_packets, undelivered_table)
from analysis.loading import (AnalysisError, Experiment, controller_order, environment_order,
                              load_experiment, read_run_summary, read_scenario, read_trace)
from analysis.maps import plot_behaviour_map, run_selections
from analysis.network import STEP_COLUMNS, network_table, run_network
from analysis.paper import ALPHA, GENERATED, Paper, beside_paper, load_paper, paper_runs
from analysis.statistics import OVERALL, at_least_95, mann_whitney, mb_controllers
from analysis.studies import plot_study, study_table

__all__ = ["Report", "report"]

_AGENT_COLUMNS = ("step", "stage", "behaviour", "prediction", "selected", "x", "y")


@dataclass
class Report:
    """What `report` wrote: the two documents, every table (raw, as in its CSV) and figure."""

    out_dir: Path
    markdown: Path
    html: Path
    reference: str | None
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    failed: pd.DataFrame = field(default_factory=pd.DataFrame)


@dataclass(frozen=True)
class _Block:
    """One element of the document: heading, text, table (a display frame) or figure (a PNG)."""

    kind: str
    text: str = ""
    level: int = 2
    frame: pd.DataFrame | None = None
    path: Path | None = None
    csv: str | None = None


@dataclass(frozen=True)
class _RunScan:
    predictions: RunPredictions | None
    selections: pd.DataFrame | None
    network: dict[str, float] | None
    packets: RunPackets | None = None
    graph: dict | None = None


def _scan_run(run_dir: str, controller: str, label: str | None) -> _RunScan:
    """Read one run's traces by column and reduce them to the report's per-run aggregates."""
    labels: list[str] = []
    if label is not None:
        labels = [str(x) for x in (read_run_summary(run_dir).get("labels") or [])]
    columns = []
    # Predictions are read only when they can be scored: the run's label set holds its truth.
    if label in labels:
        columns += ["step", "prediction"]
    # A fixed-MB controller selects one behaviour throughout: its map would be a single colour.
    if controller not in mb_controllers([controller]):
        columns += ["stage", "behaviour", "selected", "x", "y"]
    agents = read_trace(run_dir, "agents", columns) if columns else None
    predictions = selections = None
    if agents is not None and agents.num_rows:
        if {"step", "prediction"} <= set(agents.column_names):
            predictions = run_predictions(agents, controller, str(label), labels)
        if {"selected", "x", "y", "behaviour"} <= set(agents.column_names):
            selections = run_selections(agents)
    steps = read_trace(run_dir, "steps", list(dict.fromkeys([*STEP_COLUMNS, "stage"])))
    network = run_network(steps) if steps is not None and "connected" in steps.column_names \
        else None
    graph = None
    edges_path = Path(run_dir) / "edges.parquet"
    if edges_path.is_file() and steps is not None and "stage" in steps.column_names:
        summary = read_run_summary(run_dir)
        graph = run_graph_metrics(pd.read_parquet(edges_path), steps.to_pandas(),
                                  int(summary.get("n_agents", 0)), read_scenario(run_dir))
    return _RunScan(predictions, selections, network, run_packets(run_dir), graph)


def _scan_all(runs: pd.DataFrame, workers: int) -> list[_RunScan | None]:
    """`_scan_run` over every run with a directory, in row order (parallel when workers > 1)."""
    tasks = [(r.run_dir, r.controller, None if _missing(r.label) else str(r.label))
             for r in runs.assign(label=runs.get("label")).itertuples()]
    todo = [i for i, t in enumerate(tasks) if not _missing(t[0])]
    out: list[_RunScan | None] = [None] * len(tasks)
    if workers > 1 and len(todo) > 1:
        # forkserver, not fork: forking a process that holds pyarrow's thread pool can deadlock.
        with ProcessPoolExecutor(workers, mp_context=get_context("forkserver")) as pool:
            cols = list(zip(*(tasks[i] for i in todo)))
            done = pool.map(_scan_run, *cols, chunksize=max(1, len(todo) // (8 * workers)))
            for i, scan in zip(todo, done):
                out[i] = scan
    else:
        for i in todo:
            out[i] = _scan_run(*tasks[i])
    return out


def _missing(value: Any) -> bool:
    return value is None or value == "" or bool(pd.isna(value))


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).strip("_") or "x"


def _num(value: Any, digits: int = 3) -> str:
    if _missing(value):
        return ""
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}"
    return str(value)


def _pct(value: float) -> str:
    return "" if _missing(value) else f"{100 * value:.1f}%"


class _Writer:
    """Collects blocks, saves figures and CSV tables into the report directory."""

    def __init__(self, out_dir: Path, result: Report) -> None:
        self.out_dir, self.result, self.blocks = out_dir, result, []
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
        (out_dir / "tables").mkdir(parents=True, exist_ok=True)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(_Block("heading", text, level))

    def text(self, text: str) -> None:
        self.blocks.append(_Block("text", text))

    def table(self, name: str, raw: pd.DataFrame, shown: pd.DataFrame, caption: str) -> None:
        path = self.out_dir / "tables" / f"{name}.csv"
        raw.to_csv(path, index=False)
        self.result.tables[name] = raw
        self.result.files.append(path)
        self.blocks.append(_Block("table", caption, frame=shown, csv=f"tables/{name}.csv"))

    def figure(self, name: str, fig: Figure, caption: str) -> None:
        path = self.out_dir / "figures" / f"{_slug(name)}.png"
        fig.savefig(path, dpi=100)
        self.result.figures[name] = path
        self.result.files.append(path)
        self.blocks.append(_Block("figure", caption, path=path))


def _markdown(blocks: list[_Block], out_dir: Path) -> str:
    lines = []
    for b in blocks:
        if b.kind == "heading":
            lines += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "text":
            lines += [b.text, ""]
        elif b.kind == "table":
            f = b.frame
            cells = [[str(c).replace("|", "\\|") for c in row] for row in f.itertuples(index=False)]
            lines += [f"*{b.text}* ([csv]({b.csv}))", "",
                      "| " + " | ".join(map(str, f.columns)) + " |",
                      "|" + "---|" * len(f.columns)] + ["| " + " | ".join(r) + " |" for r in cells]
            lines.append("")
        else:
            lines += [f"![{b.text}]({b.path.relative_to(out_dir).as_posix()})", "", f"*{b.text}*",
                      ""]
    return "\n".join(lines)


_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #bbb;"
        "padding:2px 8px;text-align:right}th{background:#eee}caption{caption-side:top;"
        "text-align:left;font-style:italic;padding:4px 0}img{max-width:100%}"
        "figcaption{font-style:italic;margin-bottom:1.5em}")


def _html(blocks: list[_Block], title: str) -> str:
    """A self-contained page: inline CSS, figures as base64 PNG, no external reference."""
    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{esc(title)}</title>"
             f"<style>{_CSS}</style></head><body>"]
    for b in blocks:
        if b.kind == "heading":
            parts.append(f"<h{b.level}>{esc(b.text)}</h{b.level}>")
        elif b.kind == "text":
            parts.append(f"<p>{esc(b.text)}</p>")
        elif b.kind == "table":
            head = "".join(f"<th>{esc(str(c))}</th>" for c in b.frame.columns)
            body = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in row) + "</tr>"
                           for row in b.frame.itertuples(index=False))
            parts.append(f"<table><caption>{esc(b.text)} (CSV: {esc(b.csv)})</caption>"
                         f"<tr>{head}</tr>{body}</table>")
        else:
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{esc(b.text)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption>{esc(b.text)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _overview(w: _Writer, exp: Experiment) -> None:
    runs = exp.runs
    w.heading("Overview")
    w.text(f"Results: {exp.root} (table from {exp.source}). {len(runs)} runs, "
           f"{len(exp.failed)} failed, {len(exp.environments)} environments, "
           f"{len(exp.controllers)} controllers. Environment = scenario label when set, else its "
           f"name" + (f", followed by the run's grid point on the study's axes ("
                      f"{', '.join(exp.grid_axes)}): every statistic keeps grid points apart"
                      if exp.grid_axes else "") + ".")
    if exp.fixed_settings:
        fixed = ", ".join(f"{k} = {v}" for k, v in exp.fixed_settings.items())
        w.text(f"Fixed settings (an override with one value in every run, not a study axis): "
               f"{fixed}.")
    if len(runs):
        counts = runs.pivot_table(index="environment", columns="controller", values="fitness",
                                  aggfunc="size")
        counts = counts.reindex(index=exp.environments, columns=exp.controllers)
        shown = counts.map(lambda v: "" if _missing(v) else str(int(v))).reset_index()
        w.table("runs", counts.reset_index(), shown,
                "Successful runs per environment (rows) and controller (columns); a blank cell "
                "means no run.")
    if len(exp.failed):
        w.table("failed_runs", exp.failed, exp.failed,
                f"Failed runs (error.json), excluded from every statistic: n={len(exp.failed)}.")


def _fitness(w: _Writer, runs: pd.DataFrame) -> None:
    w.heading("Fitness")
    table = fitness_table(runs)
    shown = pd.DataFrame({"environment": table["environment"], "controller": table["controller"],
                          "n": table["n"], "median": table["median"].map(_num),
                          "Q1": table["q1"].map(_num), "Q3": table["q3"].map(_num),
                          "completed": table["completion_rate"].map(_pct)})
    w.table("fitness", table, shown,
            "Fitness = p_s/p − T_s/T per run; median and quartiles (Q1, Q3: linear-interpolation "
            "percentiles 25/75) over the n runs of each environment and controller; completed = "
            "share of runs that delivered and acknowledged every packet before T.")
    for env in environment_order(runs["environment"]):
        n = int((runs["environment"] == env).sum())
        w.figure(f"fitness_{env}", plot_fitness(runs, env),
                 f"Env {env}: fitness per controller (n runs under each box; box = quartiles, "
                 f"line = median, whiskers = 1.5 IQR, circles beyond). {n} runs.")
    w.figure("fitness_all", plot_fitness_grid(runs),
             f"Fitness per controller in every environment ({len(runs)} runs), as the paper's "
             f"Figure 5.")


def _comparisons(w: _Writer, runs: pd.DataFrame, reference: str | None) -> None:
    w.heading("Mann-Whitney U")
    if reference is None:
        w.text("No reference controller: rhgn has no runs and --reference was not given.")
    else:
        mwu = mann_whitney(runs, reference)
        if mwu.empty:
            w.text(f"No environment has runs of both {reference} and another controller.")
        else:
            wide = mwu.assign(cell=[f"{_num(p, 2)} ({a}/{b})" for p, a, b in
                                    zip(mwu["p"], mwu["n_reference"], mwu["n_controller"])])
            shown = wide.pivot(index="environment", columns="controller", values="cell")
            shown = shown.reindex(index=environment_order(mwu["environment"]),
                                  columns=controller_order(mwu["controller"])).fillna("")
            w.table("mann_whitney", mwu, shown.reset_index(),
                    f"Two-sided Mann-Whitney U p-values (scipy.stats.mannwhitneyu) of fitness: "
                    f"{reference} against each controller per environment; in brackets n of "
                    f"{reference} / n of the other controller.")
    w.heading("At least 95% of an MB")
    share = at_least_95(runs, reference) if reference is not None else pd.DataFrame()
    if share.empty:
        w.text("No paired instances of a reference controller (or rand) and an MB controller.")
        return
    share = share.assign(column=[f"{c} ≥95% {v}" for c, v in
                                 zip(share["controller"], share["versus"])])
    cells = share.assign(cell=[f"{_pct(s)} ({p}/{n})" for s, p, n in
                               zip(share["share"], share["passed"], share["n"])])
    shown = cells.pivot(index="environment", columns="column", values="cell")
    shown = shown.reindex(index=[e for e in environment_order(share["environment"])
                                 if e != OVERALL] + [OVERALL],
                          columns=list(dict.fromkeys(share["column"]))).fillna("")
    w.table("at_least_95", share.drop(columns="column"), shown.reset_index(),
            "Share of paired instances (same environment, scenario and seed) in which the "
            "controller's fitness f satisfies f ≥ g − 0.05·|g|, g the fitness of the named MB or "
            "of the best MB of that instance (max); in brackets passed/instances. Row "
            "'overall' pools every environment's instances.")


def _accuracy(w: _Writer, parts: list[RunPredictions]) -> None:
    w.heading("Environment prediction: accuracy and F1")
    table = accuracy_table(parts)
    if table.empty:
        w.text("No run carries predictions whose true environment label is in its label set.")
        return
    w.table("confusion", confusion_table([p for p in parts if p.truth in p.labels]),
            _confusion_shown(parts), "Counts of (agent, step) rows by true environment (rows) "
                                     "and predicted environment (columns; 'none' = no "
                                     "prediction), per controller.")
    shown = pd.DataFrame({"controller": table["controller"], "environment": table["environment"],
                          "runs": table["runs"], "n (agent-steps)": table["n"],
                          "accuracy": table["accuracy"].map(_pct), "F1": table["f1"].map(_pct),
                          "random accuracy": table["random_accuracy"].map(_pct),
                          "random F1": table["random_f1"].map(_pct), "k": table["k"]})
    w.table("accuracy", table, shown,
            "One-vs-all over every (agent, step) prediction of the controller's runs whose true "
            "label is among its k labels (no prediction counts as wrong): accuracy = "
            "(TP+TN)/(TP+FP+TN+FN), F1 = 2TP/(2TP+FP+FN). Random = uniform guessing over k "
            "equally frequent labels: accuracy (1+(k−1)²)/k², F1 1/k.")
    rate = error_rate_table(parts)
    shown = rate.groupby(["controller", "environment"], as_index=False).agg(
        steps=("step", "size"), mean_error=("error_rate", "mean"))
    scored = pd.DataFrame([(p.controller, p.truth) for p in parts if p.truth in p.labels],
                          columns=["controller", "environment"]).value_counts()
    shown.insert(2, "runs", [int(scored[(c, e)]) for c, e in
                             zip(shown["controller"], shown["environment"])])
    w.table("error_rate", rate, shown.assign(mean_error=shown["mean_error"].map(_pct)),
            "Error rate per step (full series in the CSV; n = agent rows at that step): mean "
            "over agents and runs of wrong predictions (no prediction counts as wrong); "
            "mean_error = its mean over steps.")
    for ctl in controller_order(rate["controller"]):
        mine = [p for p in parts if p.controller == ctl and p.truth in p.labels]
        w.figure(f"error_rate_{ctl}", plot_error_rate(rate, ctl),
                 f"{ctl}: error rate over steps per environment, mean over the agents of "
                 f"{len(mine)} runs (a run stops counting after it ends), as the paper's "
                 f"Figure 6.")


def _confusion_shown(parts: list[RunPredictions]) -> pd.DataFrame:
    conf = confusion_table([p for p in parts if p.truth in p.labels])
    conf = conf.assign(predicted=conf["predicted"].fillna("none"))
    wide = conf.pivot_table(index=["controller", "truth"], columns="predicted", values="count",
                            aggfunc="sum", fill_value=0)
    cols = environment_order(c for c in wide.columns if c != "none")
    wide = wide[cols + (["none"] if "none" in wide.columns else [])]
    return wide.reset_index()


def _maps(w: _Writer, runs: pd.DataFrame, scans: list[_RunScan | None]) -> None:
    w.heading("Behaviour maps")
    envs, ctls = runs["environment"].to_numpy(), runs["controller"].to_numpy()
    # An environment (a label, at a grid point) that several scenarios share (the generated
    # environments) gets one map per scenario, named by the scenario's name; by its content
    # hash only where two scenarios of one name differ.
    names = runs["scenario"].astype(str).to_numpy()
    hashes = runs["scenario_hash"].to_numpy() if "scenario_hash" in runs else [None] * len(runs)
    split = {e for e, n in pd.Series(list(hashes)).groupby(envs).nunique().items() if n > 1}
    same_name = {(e, nm) for (e, nm), n in pd.Series(list(hashes)).groupby([envs, names]).nunique().items() if n > 1}
    hashes = [None if envs[i] not in split else
              (f"{names[i]}-{str(hashes[i])[:8]}" if (envs[i], names[i]) in same_name else names[i])
              for i in range(len(runs))]
    groups: dict[tuple[str, str, str | None], list[int]] = {}
    for i, scan in enumerate(scans):
        if scan is not None and scan.selections is not None and len(scan.selections):
            key = (envs[i], ctls[i], hashes[i] if envs[i] in split else None)
            groups.setdefault(key, []).append(i)
    if not groups:
        w.text("No run of a behaviour-selecting controller (other than mb1, mb2, ...) recorded "
               "a selection; no map is drawn.")
        return
    for env in environment_order({k[0] for k in groups}):
        for ctl in controller_order({k[1] for k in groups if k[0] == env}):
            for key in sorted((k for k in groups if k[:2] == (env, ctl)), key=lambda k: str(k[2])):
                members, h = groups[key], key[2]
                scenario = read_scenario(runs.at[members[0], "run_dir"])
                n_stages = len(scenario.get("stages") or [])
                points = pd.concat([scans[i].selections for i in members], ignore_index=True)
                title = f"Env {env}, {ctl}" + (f", scenario {h}" if h else "")
                stages = list(range(n_stages)) if n_stages > 1 else None
                w.figure(f"map_{env}_{ctl}" + (f"_{h}" if h else ""),
                         plot_behaviour_map(points, scenario, title, len(members), stages),
                         f"{title}: agent positions at each behaviour selection over "
                         f"{len(members)} runs ({len(points)} selections; MB-1 red, MB-2 blue, "
                         f"MB-3 green), per stage when the scenario has several; walls drawn "
                         f"thicker with attenuation, nodes labelled, jammer zones (power above "
                         f"sensitivity − SNIR threshold, wall shadows included) shaded, dashed "
                         f"when inactive, swarm start dotted.")


def _network(w: _Writer, runs: pd.DataFrame, scans: list[_RunScan | None]) -> None:
    w.heading("Network")
    rows = [{"environment": runs.at[i, "environment"], "controller": runs.at[i, "controller"],
             **s.network} for i, s in enumerate(scans) if s is not None and s.network]
    if not rows:
        w.text("No run has a steps.parquet trace.")
        return
    table = network_table(pd.DataFrame(rows))
    shown = pd.DataFrame({"environment": table["environment"], "controller": table["controller"],
                          "runs": table["runs"],
                          "connected": table["connected_fraction"].map(_pct),
                          "mean hops": table["hops_mean"].map(lambda v: _num(v, 2)),
                          "runs connected": table["runs_connected"],
                          "mean components": table["components_mean"].map(lambda v: _num(v, 2))})
    w.table("network", table, shown,
            "Link graph per step (steps.parquet): connected = share of a run's steps at which the "
            "stage's origin→destination pair is connected, mean over runs; mean hops = shortest "
            "hop count over connected steps, mean over the runs that were ever connected; mean "
            "components = connected components of agents + nodes, mean over steps and runs.")


def _graph(w: _Writer, runs: pd.DataFrame, scans: list[_RunScan | None]) -> None:
    rows = [{"environment": runs.at[i, "environment"], "controller": runs.at[i, "controller"],
             **s.graph} for i, s in enumerate(scans) if s is not None and s.graph]
    if not rows:
        return
    table = graph_table(pd.DataFrame(rows))
    shown = table.assign(**{c: table[c].map(_num) for c in
                            ("churn_per_100", "algebraic_connectivity_mean", "longest_critical_steps")},
                         critical_fraction=table["critical_fraction"].map(_pct))
    w.table("graph", table, shown,
            "Link-graph metrics from the recorded link changes (edges.parquet, networkx), mean "
            "over runs: churn = links made or broken per 100 steps; algebraic connectivity = "
            "time mean of the Laplacian's second-smallest eigenvalue (0 while split); critical = "
            "share of steps at which some agent is an articulation point whose loss disconnects "
            "the stage's origin from its destination; longest critical = the longest total time "
            "one agent of a run was such a relay (steps).")


def _packets(w: _Writer, runs: pd.DataFrame, scans: list[_RunScan | None]) -> None:
    packs = [s.packets if s is not None else None for s in scans]
    if not any(p is not None for p in packs):
        return
    w.heading("Packets")
    table = delay_table(runs, packs)
    shown = table.assign(delay_median=table["delay_median"].map(_num),
                         delay_p95=table["delay_p95"].map(_num), hops_mean=table["hops_mean"].map(_num))
    w.table("packets", table, shown,
            "Data packets (packets.parquet) per environment × controller over all its runs: "
            "delivered and never delivered; end-to-end delay = delivered − created step, median "
            "and 95th percentile (numpy linear interpolation); mean hand-overs of the delivered.")
    for env in environment_order(table["environment"]):
        slug = _slug(env)
        w.figure(f"delay_cdf_{slug}", plot_delay_cdf(runs, packs, env),
                 f"Env {env}: empirical CDF of the delivered data packets' end-to-end delay.")
        w.figure(f"hops_{slug}", plot_hops(runs, packs, env),
                 f"Env {env}: hop counts of the delivered data packets (share per count).")
        w.figure(f"delivery_{slug}", plot_delivery_rate(runs, packs, env),
                 f"Env {env}: data packets delivered per 1,000 steps, mean over runs.")
    left = undelivered_table(runs, packs)
    if len(left):
        w.table("undelivered", left, left,
                "Packets never delivered (data and acknowledgements; up to 20 per run), with the "
                "device that held each at the end (held_by: agent index, or A + node index).")


def _studies(w: _Writer, exp: Experiment, seed: int) -> None:
    if not exp.grid_axes:
        return
    w.heading("Study")
    # Per axis value, pooled over the other axes (study_table groups by base_environment).
    table = study_table(exp.runs, exp.grid_axes, seed)
    shown = table.assign(median=table["median"].map(_num),
                         ci=[f"[{_num(a)}, {_num(b)}]" for a, b in
                             zip(table["ci_low"], table["ci_high"])]).drop(
        columns=["ci_low", "ci_high"])
    w.table("study", table, shown,
            f"Median fitness per grid value and controller, pooled over the other grid keys; ci = "
            f"percentile bootstrap 95% interval of the median (2000 resamples, seed {seed}).")
    for env in environment_order(table["environment"]):
        for key in exp.grid_axes:
            n = int(table.loc[(table["environment"] == env) & (table["parameter"] == key),
                              "n"].sum())
            w.figure(f"study_{env}_{key}", plot_study(table, env, key),
                     f"Env {env}: median fitness against {key}, one line per controller, error "
                     f"bars = bootstrap 95% interval; {n} runs, pooled over other grid keys.")


def _signed(value: float, unit: str = "", digits: int = 1) -> str:
    """A difference with its sign (+0.4, −12.0 pp); blank when missing."""
    return "" if _missing(value) else f"{value:+.{digits}f}{unit}".replace("-", "−")


def _paper(w: _Writer, exp: Experiment, accuracy: pd.DataFrame | None, paper: Paper) -> None:
    """The "Beside the paper" section: each paper table with desim's value of the same cell."""
    w.heading("Beside the paper")
    designed, generated, skipped = paper_runs(exp.runs, paper, exp.grid_keys)
    rows = f"{paper.designed[0]} … {paper.designed[-1]}" if paper.designed else "none"
    w.text(f"The paper's published values ({paper.path.name}, copied from {paper.source_file}; "
           f"each table named by its number and .tex label) beside desim's values of the same "
           f"environment and column, computed as in the sections above. Designed environments "
           f"are matched by label ({rows}); runs labelled "
           f"'{GENERATED}' or named gen-* are pooled into the paper's single "
           f"generated-environments row, one instance per scenario and seed. {len(designed)} "
           f"designed and {len(generated)} generated runs are compared"
           + (f"; {skipped} runs with a grid override are left out (the paper ran the "
              f"environments unmodified)" if skipped else "") + ". Difference = desim − paper.")
    frames = beside_paper(exp.runs, accuracy, paper, exp.grid_keys)
    if not frames:
        w.text("No run matches a row of the paper's tables (no designed environment 1.1 … 3.2 "
               "with its controllers, no generated environment).")
        return
    for key, frame in frames.items():
        if key == "paper_text":
            shown = pd.DataFrame({"value": frame["value"], "environments": frame["environments"],
                                  "column": frame["column"], "n": frame["n"],
                                  "desim": frame["desim"].map(lambda v: f"{v:.1f}%"),
                                  "paper": frame["paper"].map(lambda v: f"{v:g}%"),
                                  "difference": frame["difference"].map(
                                      lambda v: _signed(v, " pp"))})
            w.table(key, frame, shown,
                    "Values the paper states in its text: the ≥ 95%-of-the-best-MB share pooled "
                    "over the instances of the six trained environments (column controller:max) "
                    "and the completion rate in Env 3.1 (column = controller); n = instances or "
                    "runs; the source paragraph is in the CSV.")
            continue
        table = paper.tables[key[len("paper_"):]]
        head = (f"{table.title} of the paper ({table.source}): “{table.caption}” "
                f"{table.meaning}")
        if table.kind == "mann_whitney":
            shown = pd.DataFrame({
                "environment": frame["environment"],
                f"{table.subject} vs": frame["controller"],
                "desim p (n)": [f"{_num(p, 2)} ({a}/{b})" for p, a, b in
                                zip(frame["desim_p"], frame["n_reference"],
                                    frame["n_controller"])],
                "paper p": frame["paper"],
                "difference": frame["difference"].map(lambda v: _signed(v, digits=2)),
                f"same verdict at {ALPHA:g}": frame["same_verdict"].map(
                    {True: "yes", False: "no"})})
            note = (f" desim: two-sided Mann-Whitney U p-value of {table.subject} against the "
                    f"controller (n of {table.subject} / n of the other); difference only where "
                    f"the paper prints a value rather than a bound; same verdict = both p below "
                    f"{ALPHA:g} or both not.")
        elif table.kind == "at_least_95":
            shown = pd.DataFrame({
                "environment": frame["environment"], "column": frame["heading"],
                "desim": [f"{v:.1f}% ({p}/{n})" for v, p, n in
                          zip(frame["desim"], frame["passed"], frame["n"])],
                "paper": frame["paper"].map(lambda v: f"{v:g}%"),
                "difference": frame["difference"].map(lambda v: _signed(v, " pp"))})
            note = (" desim: share of paired instances with f ≥ g − 0.05·|g| (as in 'At least "
                    "95% of an MB'), in brackets passed/instances; difference in percentage "
                    "points.")
        else:
            shown = pd.DataFrame({
                "environment": frame["environment"], "measure": frame["heading"],
                "desim": frame["desim"].map(lambda v: f"{v:.1f}%"),
                "paper": frame["paper"].map(lambda v: f"{v:g}%"),
                "difference": frame["difference"].map(lambda v: _signed(v, " pp")),
                "runs": frame["runs"], "k": frame["k"]})
            note = (f" desim: one-vs-all accuracy and F1 of {table.subject}'s predictions over "
                    f"its k labels (as in 'Environment prediction'; the paper scores k = 6); "
                    f"difference in percentage points.")
        w.table(key, frame, shown, head + note)


def _writable(out_dir: str | Path) -> None:
    """Check, before any work, that the report directory can be created and written."""
    import tempfile

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise AnalysisError(f"--out: {out_dir}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise AnalysisError(f"--out: {out_dir}: cannot write there ({exc.strerror or exc})") from None


def report(results_dir: str | Path, out_dir: str | Path, reference: str | None = None, *,
           seed: int = 0, workers: int = 1, paper: bool | str | Path = False) -> Report:
    """Write report.md, report.html, figures/*.png and tables/*.csv for an experiment.

    reference: the controller compared against the others (default rhgn when it has runs).
    seed: root seed of the study bootstrap. workers: processes for the trace pass (1 = serial).
    paper: True adds the section "Beside the paper" (the paper's published values from
    analysis/paper.json beside desim's, tables/paper_*.csv); a path reads another file of that
    format. Reads only result files; each trace is read by column and reduced per run, so memory
    stays flat in the number of runs. Raises AnalysisError for a missing directory or reference,
    PaperError (an AnalysisError) for a malformed paper file.
    """
    facts = None if paper is False else load_paper(None if paper is True else paper)
    _writable(out_dir)
    exp = load_experiment(results_dir)
    runs = exp.runs
    present = set(runs["controller"])
    if reference is not None and reference not in present:
        raise AnalysisError(f"--reference {reference}: no successful run of that controller; "
                            f"controllers present: {', '.join(exp.controllers) or 'none'}")
    if reference is None and "rhgn" in present:
        reference = "rhgn"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = Report(out_dir=out, markdown=out / "report.md", html=out / "report.html",
                    reference=reference, failed=exp.failed)
    w = _Writer(out, result)
    w.heading("desim report", 1)
    _overview(w, exp)
    if len(runs):
        scans = _scan_all(runs, workers)
        _fitness(w, runs)
        _comparisons(w, runs, reference)
        _accuracy(w, [s.predictions for s in scans if s is not None and s.predictions])
        _maps(w, runs, scans)
        _network(w, runs, scans)
        _graph(w, runs, scans)
        _packets(w, runs, scans)
        _studies(w, exp, seed)
        if facts is not None:
            _paper(w, exp, result.tables.get("accuracy"), facts)
    result.markdown.write_text(_markdown(w.blocks, out))
    result.html.write_text(_html(w.blocks, f"desim report: {exp.root.name}"))
    result.files += [result.markdown, result.html]
    return result
