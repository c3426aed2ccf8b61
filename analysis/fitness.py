"""Fitness summaries per environment and controller, and their box plots."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from analysis.loading import controller_order, environment_order

__all__ = ["fitness_table", "plot_fitness", "plot_fitness_grid"]


def fitness_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Median, quartiles, mean, completion rate and n of fitness per environment × controller.

    runs: the `Experiment.runs` table (columns environment, controller, fitness, completed).
    Quartiles are numpy's linear-interpolation percentiles 25 and 75. Rows in environment order,
    then controller order; a controller with no run in an environment has no row there.
    """
    out = []
    for env in environment_order(runs["environment"]):
        in_env = runs[runs["environment"] == env]
        for ctl in controller_order(in_env["controller"]):
            f = in_env.loc[in_env["controller"] == ctl, "fitness"].to_numpy(float)
            done = in_env.loc[in_env["controller"] == ctl, "completed"] if "completed" in in_env \
                else pd.Series(dtype=bool)
            q1, med, q3 = np.percentile(f, [25, 50, 75])
            out.append({"environment": env, "controller": ctl, "n": len(f), "median": med,
                        "q1": q1, "q3": q3, "mean": float(f.mean()), "min": float(f.min()),
                        "max": float(f.max()),
                        "completion_rate": float(done.mean()) if len(done) else math.nan})
    return pd.DataFrame(out, columns=["environment", "controller", "n", "median", "q1", "q3",
                                      "mean", "min", "max", "completion_rate"])


def _boxes(ax, runs: pd.DataFrame, env: str) -> None:
    in_env = runs[runs["environment"] == env]
    ctls = controller_order(in_env["controller"])
    data = [in_env.loc[in_env["controller"] == c, "fitness"].to_numpy(float) for c in ctls]
    ax.boxplot(data, whis=1.5)
    ax.set_xticks(range(1, len(ctls) + 1), [f"{c}\nn={len(d)}" for c, d in zip(ctls, data)])
    ax.axhline(0.0, color="0.6", lw=0.8, ls=":")
    ax.set_title(f"Env {env}")
    ax.set_ylabel("fitness")


def plot_fitness(runs: pd.DataFrame, env: str) -> Figure:
    """Box plot of fitness per controller in one environment (boxes: quartiles, whiskers 1.5 IQR)."""
    fig = Figure(figsize=(6, 4), layout="constrained")
    _boxes(fig.add_subplot(), runs, env)
    return fig


def plot_fitness_grid(runs: pd.DataFrame, columns: int = 4) -> Figure:
    """Box plots of every environment side by side, as the paper's Figure 5."""
    envs = environment_order(runs["environment"])
    cols = min(columns, len(envs))
    rows = math.ceil(len(envs) / cols)
    fig = Figure(figsize=(4 * cols, 3.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, env in zip(axes.flat, envs):
        _boxes(ax, runs, env)
    for ax in axes.flat[len(envs):]:
        ax.set_visible(False)
    return fig
