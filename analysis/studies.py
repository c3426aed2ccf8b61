"""Study results: fitness against each grid parameter, with bootstrap intervals of the median."""

from __future__ import annotations

import numbers
import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from analysis.loading import controller_order, environment_order

__all__ = ["bootstrap_median", "study_table", "plot_study"]


def bootstrap_median(values: np.ndarray, rng: np.random.Generator, resamples: int = 2000,
                     level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the median: (low, high) at `level`.

    values: (n,) float64. Cost: O(resamples·n) memory and time (one (resamples, n) draw).
    """
    values = np.asarray(values, dtype=float)
    if len(values) == 1:
        return float(values[0]), float(values[0])
    medians = np.median(values[rng.integers(0, len(values), (resamples, len(values)))], axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(medians, [tail, 100 - tail])
    return float(low), float(high)


def _sorted_values(values: pd.Series) -> list:
    uniq = list(pd.unique(values.dropna()))
    if all(isinstance(v, numbers.Number) and not isinstance(v, bool) for v in uniq):
        return sorted(uniq)
    return sorted(uniq, key=str)


def study_table(runs: pd.DataFrame, grid_keys: Sequence[str], seed: int = 0,
                resamples: int = 2000) -> pd.DataFrame:
    """Median fitness and its bootstrap 95% interval per environment, grid key, value, controller.

    For grid key K and value v the runs are all runs with K = v, pooled over the other grid keys'
    values (the environment is ``base_environment`` when the runs have it: the label without the
    grid point). Each cell's generator is seeded from (seed, crc32 of the cell's name), so a cell's
    interval does not depend on which other cells exist. Columns: environment, parameter, value,
    controller, n, median, ci_low, ci_high.
    """
    out = []
    # A value of one key pools the other keys' values: group by the environment without its
    # grid point (Experiment.runs' base_environment) where the table has it.
    env_col = "base_environment" if "base_environment" in runs.columns else "environment"
    for env in environment_order(runs[env_col]):
        in_env = runs[runs[env_col] == env]
        for key in grid_keys:
            for value in _sorted_values(in_env[key]):
                at = in_env[in_env[key] == value]
                for ctl in controller_order(at["controller"]):
                    f = at.loc[at["controller"] == ctl, "fitness"].to_numpy(float)
                    cell = f"{env}|{key}|{value}|{ctl}".encode()
                    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(cell)]))
                    low, high = bootstrap_median(f, rng, resamples)
                    out.append({"environment": env, "parameter": key, "value": value,
                                "controller": ctl, "n": len(f), "median": float(np.median(f)),
                                "ci_low": low, "ci_high": high})
    return pd.DataFrame(out, columns=["environment", "parameter", "value", "controller", "n",
                                      "median", "ci_low", "ci_high"])


def plot_study(table: pd.DataFrame, environment: str, parameter: str) -> Figure:
    """Median fitness (bootstrap 95% interval as error bars) against one grid key, per controller."""
    cur = table[(table["environment"] == environment) & (table["parameter"] == parameter)]
    values = _sorted_values(cur["value"])
    numeric = all(isinstance(v, numbers.Number) and not isinstance(v, bool) for v in values)
    position = {v: (float(v) if numeric else i) for i, v in enumerate(values)}
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.add_subplot()
    for ctl in controller_order(cur["controller"]):
        line = cur[cur["controller"] == ctl]
        x = [position[v] for v in line["value"]]
        yerr = np.vstack([line["median"] - line["ci_low"], line["ci_high"] - line["median"]])
        ax.errorbar(x, line["median"], yerr=yerr, marker="o", ms=4, capsize=3, label=ctl)
    if not numeric:
        ax.set_xticks(range(len(values)), [str(v) for v in values])
    ax.axhline(0.0, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(parameter)
    ax.set_ylabel("median fitness")
    ax.set_title(f"Env {environment}: fitness against {parameter}")
    ax.legend(fontsize="small")
    return fig
