"""The report's sections, each a function writing its blocks (text, tables, figures) through a
`_Writer`: overview, fitness, comparisons, accuracy, behaviour maps, network, link graphs,
packets, studies and the paper beside desim."""

from __future__ import annotations

import pandas as pd

from analysis.accuracy import (
    RunPredictions,
    accuracy_table,
    confusion_table,
    error_rate_table,
    plot_error_rate,
)
from analysis.fitness import fitness_table, plot_fitness, plot_fitness_grid
from analysis.loading import (
    Experiment,
    controller_order,
    environment_order,
    read_scenario,
)
from analysis.maps import plot_behaviour_map
from analysis.network import (
    graph_table,
    network_table,
)
from analysis.packets import (
    delay_table,
    plot_delay_cdf,
    plot_delivery_rate,
    plot_hops,
    undelivered_table,
)
from analysis.paper import ALPHA, GENERATED, Paper
from analysis.paper_compare import beside_paper, paper_runs
from analysis.report_writer import (
    _missing,
    _num,
    _pct,
    _RunScan,
    _slug,
    _Writer,
)
from analysis.statistics import OVERALL, at_least_95, mann_whitney, mb_ceiling
from analysis.studies import plot_study, study_table

__all__ = []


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
    idle = runs["idle_stopped"].fillna(False).astype(bool) if "idle_stopped" in runs else None
    if idle is not None and idle.any():
        w.text(f"{int(idle.sum())} of {len(runs)} runs ended idle (the scenario's idle_stop: "
               f"no packet handed over for a while; not completed, T_s = T): "
               + ", ".join(f"{env} {n}" for env, n in
                           runs[idle].groupby("environment", sort=False).size().items()) + ".")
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
    w.table("at_least_95", share.drop(columns="column"), _shares_shown(share, "column"),
            "Share of paired instances (same environment, scenario and seed) in which the "
            "controller's fitness f satisfies f ≥ g − 0.05·|g|, g the fitness of the named MB or "
            "of the best MB of that instance (max); in brackets passed/instances. Row "
            "'overall' pools every environment's instances.")
    # What the MBs themselves score by the same rule: the shares above in context.
    ceiling = mb_ceiling(runs)
    if not ceiling.empty:
        w.table("mb_ceiling", ceiling, _shares_shown(ceiling, "controller"),
                "The same rule for the MBs themselves: the share of instances in which each MB "
                "reaches ≥ 95% of the instance's best MB, and in which 'median-best MB' does "
                "(each scenario's MB of best median fitness over its seeds, its own run at each "
                "seed: the ceiling of a selector that picks the right MB before the first step, "
                "and knows every seed's outcome to do so).")



def _shares_shown(share: pd.DataFrame, column: str) -> pd.DataFrame:
    """A table of shares (environment, n, passed, share) as shown: one row per environment
    (``overall`` last), one column per value of ``column`` in first-seen order, cells
    "share (passed/n)"."""
    cells = share.assign(cell=[f"{_pct(s)} ({p}/{n})" for s, p, n in
                               zip(share["share"], share["passed"], share["n"])])
    shown = cells.pivot(index="environment", columns=column, values="cell")
    shown = shown.reindex(index=[e for e in environment_order(share["environment"])
                                 if e != OVERALL] + [OVERALL],
                          columns=list(dict.fromkeys(share[column]))).fillna("")
    return shown.reset_index()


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
