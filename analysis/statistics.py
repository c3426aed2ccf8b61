"""Controller comparisons: Mann-Whitney U tests and the paired "≥ 95% of an MB" shares."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy.stats import mannwhitneyu

from analysis.loading import controller_order, environment_order

__all__ = ["mann_whitney", "reaches_95", "at_least_95", "mb_ceiling", "mb_controllers", "OVERALL"]

#: Environment value of the rows that pool every environment.
OVERALL = "overall"
#: Absolute slack on the 95% rule so that e.g. 0.95 against 1.0 passes despite binary rounding.
_TOLERANCE = 1e-12


def mb_controllers(controllers: Sequence[str]) -> list[str]:
    """The fixed-behaviour controllers among `controllers` (names `mb<digits>`), in order."""
    return [c for c in controller_order(controllers) if re.fullmatch(r"mb\d+", c)]


def mann_whitney(runs: pd.DataFrame, reference: str) -> pd.DataFrame:
    """Two-sided Mann-Whitney U between `reference` and every other controller, per environment.

    Uses `scipy.stats.mannwhitneyu(ref, other, alternative="two-sided")` (exact for small samples
    without ties, else the normal approximation with tie correction). U is the reference's
    statistic. Environments without the reference have no rows; nor do absent controllers.
    """
    out = []
    for env in environment_order(runs["environment"]):
        in_env = runs[runs["environment"] == env]
        ref = in_env.loc[in_env["controller"] == reference, "fitness"].to_numpy(float)
        if len(ref) == 0:
            continue
        for ctl in controller_order(in_env["controller"]):
            if ctl == reference:
                continue
            other = in_env.loc[in_env["controller"] == ctl, "fitness"].to_numpy(float)
            res = mannwhitneyu(ref, other, alternative="two-sided")
            out.append({"environment": env, "reference": reference, "controller": ctl,
                        "n_reference": len(ref), "n_controller": len(other),
                        "U": float(res.statistic), "p": float(res.pvalue)})
    return pd.DataFrame(out, columns=["environment", "reference", "controller", "n_reference",
                                      "n_controller", "U", "p"])


def reaches_95(f: np.ndarray | float, of: np.ndarray | float) -> np.ndarray:
    """Whether fitness `f` is at least 95% of fitness `of`: `f ≥ of − 0.05·|of|` (elementwise).

    The |of| makes the rule meaningful for negative fitness: 95% of −0.5 is −0.525.
    """
    of = np.asarray(of, dtype=float)
    return np.asarray(f, dtype=float) >= of - 0.05 * np.abs(of) - _TOLERANCE


def at_least_95(runs: pd.DataFrame, reference: str, others: Sequence[str] = ("rand",)
                ) -> pd.DataFrame:
    """Share of paired instances in which a controller reaches ≥ 95% of each MB and of the best MB.

    An instance is one (environment, scenario hash, seed): the controllers compared ran the same
    scenario from the same seed. Rows: for `reference` and each of `others` present in the data,
    versus each MB controller (`mb<k>`, itself excluded) over the instances both ran, and versus
    "max" — the best MB of the instance — over the instances that every MB of that environment
    and the controller ran. Environment "overall" pools all instances (passes / pairs).
    Columns: environment, controller, versus, n (instances), passed, share.
    """
    key = ["environment", "scenario_hash", "seed"] if "scenario_hash" in runs else [
        "environment", "seed"]
    wide = runs.pivot_table(index=key, columns="controller", values="fitness", aggfunc="first")
    present = set(runs["controller"])
    compared = [reference] + [c for c in others if c in present and c != reference]
    rows = []
    for ctl in compared:
        if ctl not in wide:
            continue
        mbs = [m for m in mb_controllers(list(present)) if m != ctl]
        for env in environment_order(runs["environment"]):
            sub = wide.xs(env, level="environment")
            env_mbs = [m for m in mbs if m in sub and sub[m].notna().any()]
            for versus in env_mbs + (["max"] if env_mbs else []):
                if versus == "max":
                    pair = sub[[ctl] + env_mbs].dropna()
                    of = pair[env_mbs].max(axis=1)
                else:
                    pair = sub[[ctl, versus]].dropna()
                    of = pair[versus]
                if pair.empty:
                    continue
                passed = int(reaches_95(pair[ctl].to_numpy(), of.to_numpy()).sum())
                rows.append({"environment": env, "controller": ctl, "versus": versus,
                             "n": len(pair), "passed": passed, "share": passed / len(pair)})
    table = pd.DataFrame(rows, columns=["environment", "controller", "versus", "n", "passed",
                                        "share"])
    if table.empty:
        return table
    return _with_overall(table, ["controller", "versus"])


def _with_overall(table: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """``table`` (environment, ``by``..., n, passed, share) with the "overall" rows added: per
    ``by`` group, passes and instances summed over the environments."""
    pooled = table.groupby(by, sort=False, as_index=False)[["n", "passed"]].sum()
    pooled["share"] = pooled["passed"] / pooled["n"]
    pooled.insert(0, "environment", OVERALL)
    return pd.concat([table, pooled[table.columns]], ignore_index=True)


#: The `mb_ceiling` row of the selector that runs each scenario's MB of best median fitness.
MEDIAN_BEST = "median-best MB"


def mb_ceiling(runs: pd.DataFrame) -> pd.DataFrame:
    """What the MBs themselves score by `at_least_95`'s rule: the share of instances in which
    each fixed MB reaches ≥ 95% of the instance's best MB, and the same for a selector that
    runs each scenario's MB of best median fitness over that scenario's seeds (ties: the
    lower-numbered MB), its own run at each seed ("median-best MB").

    The instances are those every MB of the environment ran (as for "max" in `at_least_95`).
    The median-best row is the ceiling of a selector that picks the right MB before the first
    step and so repeats that MB's run; it knows every seed's outcome, so it is a bound, not a
    controller. Rows per environment, then "overall" pooling every instance. Columns:
    environment, controller, n, passed, share.
    """
    key = ["environment", "scenario_hash", "seed"] if "scenario_hash" in runs else [
        "environment", "seed"]
    wide = runs.pivot_table(index=key, columns="controller", values="fitness", aggfunc="first")
    mbs = [m for m in mb_controllers(list(set(runs["controller"]))) if m in wide]
    rows = []
    for env in environment_order(runs["environment"]):
        sub = wide.xs(env, level="environment")
        env_mbs = [m for m in mbs if sub[m].notna().any()]
        sub = sub[env_mbs].dropna()
        if sub.empty:
            continue
        best = sub.max(axis=1).to_numpy()
        for m in env_mbs:
            passed = int(reaches_95(sub[m].to_numpy(), best).sum())
            rows.append({"environment": env, "controller": m, "n": len(sub), "passed": passed})
        # The scenario of each instance: its hash (or the environment when runs carry none).
        scen = sub.index.get_level_values(0) if key[1] == "scenario_hash" else np.zeros(len(sub))
        medians = sub.groupby(scen).median()
        # idxmax takes the first maximum: the lower-numbered MB on a tie (columns in MB order).
        pick = medians.idxmax(axis=1)
        chosen = sub.to_numpy(float)[np.arange(len(sub)),
                                     sub.columns.get_indexer(pick.loc[scen].to_numpy())]
        passed = int(reaches_95(chosen, best).sum())
        rows.append({"environment": env, "controller": MEDIAN_BEST, "n": len(sub),
                     "passed": passed})
    table = pd.DataFrame(rows, columns=["environment", "controller", "n", "passed"])
    table["share"] = table["passed"] / table["n"]
    return table if table.empty else _with_overall(table, ["controller"])
