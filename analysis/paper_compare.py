"""desim's results beside the paper's published ones: the runs that match the paper's rows,
and each table (Mann-Whitney, at least 95% of the best MB, accuracy, the text's figures) side by
side with whether the verdict agrees."""

from __future__ import annotations

import math

import pandas as pd

from analysis.fitness import fitness_table
from analysis.loading import controller_order, environment_order
from analysis.paper import (
    ALPHA,
    GENERATED,
    Paper,
    PaperCell,
    PaperTable,
    load_paper,
)
from analysis.statistics import at_least_95, mann_whitney

__all__ = ['beside_accuracy', 'beside_at_least_95', 'beside_mann_whitney', 'beside_paper', 'beside_text', 'paper_runs']


def _is_generated(environment: str) -> bool:
    return environment == GENERATED or environment.startswith("gen-")


def paper_runs(runs: pd.DataFrame, paper: Paper, grid_keys: tuple[str, ...] = ()
               ) -> tuple[pd.DataFrame, pd.DataFrame, int]:
    """Split an experiment's runs into those the paper's designed and generated rows compare.

    Designed: runs whose environment (scenario label) is a designed row of the paper (1.1 ...
    3.2). Generated: runs labelled `generated` (the generator's label) or whose environment
    starts with `gen-`; their environment becomes `generated` so the statistics pool every
    generated instance, each instance still told apart by its scenario hash (or scenario name).
    Runs with a grid override (any of `grid_keys` set) are not the paper's environments and are
    left out, except `idle_stop` (`desim sweep --idle-stop`): it ends only runs that can no
    longer change their result, which score as if run to T (DESIGN §4.7; docs/performance.md,
    "Idle runs"), so such runs are the paper's environments.

    Returns
    -------
    designed, generated, skipped
        The two run tables and the number of runs left out for a grid override.
    """
    keep = pd.Series(True, index=runs.index)
    for key in grid_keys:
        if key == "idle_stop" or key.startswith("idle_stop."):
            continue
        if key in runs:
            keep &= runs[key].isna()
    skipped = int((~keep).sum())
    runs = runs[keep]
    envs = runs["environment"].astype(str)
    designed = runs[envs.isin(paper.designed).to_numpy(bool)].reset_index(drop=True)
    # A boolean array, not the mapped Series: on no runs that Series is empty and of object
    # dtype, and indexing with it would select columns (none) instead of rows.
    generated = runs[envs.map(_is_generated).to_numpy(bool)].copy()
    instance = generated["scenario"].astype(str)
    if "scenario_hash" in generated:
        instance = instance + ":" + generated["scenario_hash"].astype(str)
    generated["scenario_hash"] = instance
    generated["environment"] = GENERATED
    return designed, generated.reset_index(drop=True), skipped


def _same_verdict(ours: float, cell: PaperCell) -> bool:
    """Whether both p-values fall on the same side of ALPHA (a printed bound ≤ ALPHA is below)."""
    paper_low = cell.value < ALPHA if cell.exact else cell.value <= ALPHA
    return bool(ours < ALPHA) == paper_low


def beside_mann_whitney(runs: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's Mann-Whitney p-values beside a paper table of kind "mann_whitney".

    `analysis.statistics.mann_whitney(runs, table.subject)` (two-sided) per environment of
    `runs`, kept where the paper has the same environment and controller.

    Returns
    -------
    DataFrame
        table, environment, controller, n_reference, n_controller, U, desim_p, paper (as printed),
        paper_p (its number), paper_relation ("=" or the bound's sign), difference (desim − paper,
        exact paper values only), same_verdict (both below ALPHA, or both not).
    """
    cols = ["table", "environment", "controller", "n_reference", "n_controller", "U", "desim_p",
            "paper", "paper_p", "paper_relation", "difference", "same_verdict"]
    if runs.empty or table.subject not in set(runs["controller"]):
        return pd.DataFrame(columns=cols)
    rows = []
    for r in mann_whitney(runs, table.subject).itertuples(index=False):
        cell = table.rows.get(str(r.environment), {}).get(r.controller)
        if cell is None:
            continue
        rows.append({"table": table.title, "environment": r.environment,
                     "controller": r.controller, "n_reference": r.n_reference,
                     "n_controller": r.n_controller, "U": r.U, "desim_p": r.p,
                     "paper": cell.printed, "paper_p": cell.value,
                     "paper_relation": cell.relation,
                     "difference": r.p - cell.value if cell.exact else math.nan,
                     "same_verdict": _same_verdict(r.p, cell)})
    return pd.DataFrame(rows, columns=cols)


def beside_at_least_95(runs: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's "≥ 95%" shares, in percent, beside a paper table of kind "at_least_95".

    `analysis.statistics.at_least_95` over the paired instances of `runs`, for every
    controller the table's columns name (controller:versus).

    Returns
    -------
    DataFrame
        table, environment, column (controller:versus), heading (the paper's), n (instances),
        passed, desim (%), paper (%), difference (percentage points).
    """
    cols = ["table", "environment", "column", "heading", "n", "passed", "desim", "paper",
            "difference"]
    controllers = list(dict.fromkeys(c.split(":")[0] for c in table.columns))
    if runs.empty or not set(controllers) & set(runs["controller"]):
        return pd.DataFrame(columns=cols)
    share = at_least_95(runs, controllers[0], others=controllers[1:])
    rows = []
    for r in share.itertuples(index=False):
        col = f"{r.controller}:{r.versus}"
        cell = table.rows.get(str(r.environment), {}).get(col)
        if cell is None:
            continue
        rows.append({"table": table.title, "environment": r.environment, "column": col,
                     "heading": table.columns[col], "n": r.n, "passed": r.passed,
                     "desim": 100 * r.share, "paper": cell.value,
                     "difference": 100 * r.share - cell.value})
    out = pd.DataFrame(rows, columns=cols)
    order = {c: i for i, c in enumerate(table.columns)}
    envs = {e: i for i, e in enumerate(environment_order(out["environment"]))}
    return out.sort_values(["environment", "column"], key=lambda s: s.map(
        envs if s.name == "environment" else order), ignore_index=True)


def beside_accuracy(accuracy: pd.DataFrame, table: PaperTable) -> pd.DataFrame:
    """desim's accuracy and F1, in percent, beside a paper table of kind "accuracy".

    accuracy: the `analysis.accuracy.accuracy_table` of the experiment (the report's
    `accuracy` table); only the rows of the table's controller (rhgn) and environments are kept.

    Returns
    -------
    DataFrame
        table, environment, measure (a column key of the table: accuracy, f1), heading, runs,
        n (agent-steps of that environment), k (labels desim scored against; the paper's 6),
        desim (%), paper (%), difference (percentage points).
    """
    cols = ["table", "environment", "measure", "heading", "runs", "n", "k", "desim", "paper",
            "difference"]
    if accuracy is None or accuracy.empty:
        return pd.DataFrame(columns=cols)
    mine = accuracy[accuracy["controller"] == table.subject]
    rows = []
    for r in mine.itertuples(index=False):
        paper_row = table.rows.get(str(r.environment))
        if paper_row is None:
            continue
        for measure, cell in paper_row.items():
            ours = 100 * float(getattr(r, measure))
            rows.append({"table": table.title, "environment": r.environment, "measure": measure,
                         "heading": table.columns[measure], "runs": r.runs, "n": r.n, "k": r.k,
                         "desim": ours, "paper": cell.value, "difference": ours - cell.value})
    return pd.DataFrame(rows, columns=cols)


def beside_text(designed: pd.DataFrame, paper: Paper) -> pd.DataFrame:
    """desim's values beside the numbers the paper states in its text (not in a table).

    "at_least_95_pooled": the ≥ 95% share pooled over the instances of the listed environments
    (from `at_least_95`, passed / instances summed); rows only when every listed environment has
    runs. "completion": the completion rate of `analysis.fitness.fitness_table`.

    Returns
    -------
    DataFrame
        value (the key in the data file), environments, column, n, desim (%), paper (%),
        difference (percentage points), source.
    """
    cols = ["value", "environments", "column", "n", "desim", "paper", "difference", "source"]
    rows = []
    present = set(designed["environment"]) if len(designed) else set()
    for key, item in paper.text.items():
        if not set(item.environments) <= present:
            continue
        sub = designed[designed["environment"].isin(item.environments)]
        envs = ", ".join(item.environments)
        if item.kind == "at_least_95_pooled":
            ctls = list(dict.fromkeys(c.split(":")[0] for c in item.values))
            if not set(ctls) & set(sub["controller"]):
                continue
            share = at_least_95(sub, ctls[0], others=ctls[1:])
            share = share[share["environment"] != "overall"]
            for col, cell in item.values.items():
                ctl, versus = col.split(":")
                hit = share[(share["controller"] == ctl) & (share["versus"] == versus)]
                if hit.empty or set(hit["environment"]) != set(item.environments):
                    continue
                n, passed = int(hit["n"].sum()), int(hit["passed"].sum())
                rows.append({"value": key, "environments": envs, "column": col, "n": n,
                             "desim": 100 * passed / n, "paper": cell.value,
                             "difference": 100 * passed / n - cell.value, "source": item.source})
        elif item.kind == "completion":
            fit = fitness_table(sub)
            for ctl in controller_order(fit["controller"]):
                cell = item.values.get(ctl)
                got = fit[fit["controller"] == ctl]
                if cell is None or len(got) != len(item.environments):
                    continue
                n = int(got["n"].sum())
                rate = 100 * float((got["completion_rate"] * got["n"]).sum()) / n
                rows.append({"value": key, "environments": envs, "column": ctl, "n": n,
                             "desim": rate, "paper": cell.value, "difference": rate - cell.value,
                             "source": item.source})
    return pd.DataFrame(rows, columns=cols)


def beside_paper(runs: pd.DataFrame, accuracy: pd.DataFrame | None = None,
                 paper: Paper | None = None, grid_keys: tuple[str, ...] = ()
                 ) -> dict[str, pd.DataFrame]:
    """Every side-by-side table the experiment's runs allow.

    Parameters
    ----------
    runs
        `Experiment.runs`.
    accuracy
        The experiment's `accuracy_table` (None: no accuracy comparison).
    paper
        The paper data (default `load_paper()`).
    grid_keys
        `Experiment.grid_keys`: runs with an override are left out (see `paper_runs`).

    Returns
    -------
    dict
        "paper_<table key>" (e.g. "paper_table4") → the `beside_*` frame of that table, and
        "paper_text" → `beside_text`; only frames with at least one row, in table-number order.
    """
    paper = paper or load_paper()
    designed, generated, _ = paper_runs(runs, paper, grid_keys)
    out: dict[str, pd.DataFrame] = {}
    for table in sorted(paper.tables.values(), key=lambda t: t.number):
        sub = designed if table.environments == "designed" else generated
        if table.kind == "mann_whitney":
            frame = beside_mann_whitney(sub, table)
        elif table.kind == "at_least_95":
            frame = beside_at_least_95(sub, table)
        else:
            frame = beside_accuracy(accuracy, table) if table.environments == "designed" \
                else pd.DataFrame()
        if len(frame):
            out[f"paper_{table.key}"] = frame
    text = beside_text(designed, paper)
    if len(text):
        out["paper_text"] = text
    return out
