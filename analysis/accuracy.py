"""Environment-prediction accuracy: one-vs-all accuracy and F1, the random baseline, error rate."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from matplotlib.figure import Figure

from analysis.loading import controller_order, environment_order

__all__ = ["RunPredictions", "run_predictions", "confusion_table", "accuracy_table",
           "random_guess", "error_rate_table", "plot_error_rate"]


@dataclass(frozen=True)
class RunPredictions:
    """The prediction aggregates of one run, all a report needs from its agents.parquet.

    counts: predicted label → number of (agent, step) rows (None = no prediction).
    wrong: (steps,) float64, wrong predictions per step summed over agents (none counts as wrong).
    rows: (steps,) int64, agents with a row at that step.
    """

    controller: str
    truth: str
    labels: tuple[str, ...]
    counts: dict[str | None, int]
    wrong: np.ndarray
    rows: np.ndarray


def run_predictions(agents: pa.Table, controller: str, truth: str, labels: Sequence[str]
                    ) -> RunPredictions:
    """Aggregate one run's `step` and `prediction` columns against the true label `truth`.

    Works on the dictionary codes, never on strings: O(rows) numpy work per run.
    """
    pred = agents.column("prediction").combine_chunks()
    if not pa.types.is_dictionary(pred.type):
        pred = pred.dictionary_encode()
    values = pred.dictionary.to_pylist()
    none = len(values)  # code of "no prediction"
    codes = pc.fill_null(pred.indices, none).to_numpy(zero_copy_only=False).astype(np.int64)
    steps = agents.column("step").to_numpy()
    counts_by_code = np.bincount(codes, minlength=none + 1)
    counts: dict[str | None, int] = {}
    for code, n in enumerate(counts_by_code):
        if n:
            label = None if code == none else values[code]
            counts[label] = counts.get(label, 0) + int(n)
    right = [i for i, v in enumerate(values) if v == truth]
    wrong = ~np.isin(codes, right) if right else np.ones(len(codes), dtype=bool)
    return RunPredictions(controller=controller, truth=truth, labels=tuple(labels), counts=counts,
                          wrong=np.bincount(steps, weights=wrong.astype(float)),
                          rows=np.bincount(steps))


def confusion_table(parts: Iterable[RunPredictions]) -> pd.DataFrame:
    """Counts of (controller, truth, predicted) over runs; predicted is None for no prediction."""
    total: dict[tuple[str, str, str | None], int] = {}
    for part in parts:
        for predicted, n in part.counts.items():
            key = (part.controller, part.truth, predicted)
            total[key] = total.get(key, 0) + n
    return pd.DataFrame([(*k, n) for k, n in total.items()],
                        columns=["controller", "truth", "predicted", "count"])


def random_guess(k: int) -> dict[str, float]:
    """One-vs-all rates of guessing uniformly over k labels, the true labels equally frequent.

    TP = 1/k², FP = FN = (k−1)/k², TN = (k−1)²/k²; accuracy = (1 + (k−1)²)/k², F1 = 1/k.
    For k = 6 (the paper): 1/36, 5/36, 25/36, 5/36, accuracy 72.2%, F1 16.7%.
    """
    tp, fp, fn, tn = 1 / k**2, (k - 1) / k**2, (k - 1) / k**2, (k - 1) ** 2 / k**2
    return {"tp": tp, "fp": fp, "fn": fn, "tn": tn, "accuracy": tp + tn,
            "f1": 2 * tp / (2 * tp + fp + fn)}


def accuracy_table(parts: Sequence[RunPredictions]) -> pd.DataFrame:
    """One-vs-all accuracy and F1 per controller and environment, beside the random baseline.

    Per controller, over every (agent, step) of its runs whose true label is in its label set
    (the union of its runs' `labels`): for environment e, TP = predicted e when true e,
    FN = true e but predicted anything else or nothing, FP = predicted e when true is not e,
    TN = the rest. Accuracy = (TP+TN)/(TP+FP+TN+FN); F1 = 2TP/(2TP+FP+FN).
    Runs of an environment outside the label set (no ground truth) are left out.
    """
    out = []
    for ctl in controller_order({p.controller for p in parts}):
        mine = [p for p in parts if p.controller == ctl]
        labels = environment_order({lab for p in mine for lab in p.labels})
        mine = [p for p in mine if p.truth in labels]
        if not mine:
            continue
        conf = confusion_table(mine)
        n_all = int(conf["count"].sum())
        k = len(labels)
        base = random_guess(k)
        for env in environment_order({p.truth for p in mine}):
            truth_e, pred_e = conf["truth"] == env, conf["predicted"] == env
            tp = int(conf.loc[truth_e & pred_e, "count"].sum())
            fn = int(conf.loc[truth_e, "count"].sum()) - tp
            fp = int(conf.loc[pred_e, "count"].sum()) - tp
            tn = n_all - tp - fn - fp
            denom = 2 * tp + fp + fn
            out.append({"controller": ctl, "environment": env,
                        "runs": sum(p.truth == env for p in mine), "n": tp + fn,
                        "TP": tp, "FP": fp, "FN": fn, "TN": tn, "accuracy": (tp + tn) / n_all,
                        "f1": 2 * tp / denom if denom else math.nan, "k": k,
                        "random_accuracy": base["accuracy"], "random_f1": base["f1"]})
    return pd.DataFrame(out, columns=["controller", "environment", "runs", "n", "TP", "FP", "FN",
                                      "TN", "accuracy", "f1", "k", "random_accuracy",
                                      "random_f1"])


def error_rate_table(parts: Iterable[RunPredictions]) -> pd.DataFrame:
    """Mean over agents and runs of wrong predictions per step, per controller and environment.

    Only runs whose true label is in their label set. At step t the mean is over the (agent, run)
    rows present at t: a run that ended before t no longer counts. Columns: controller,
    environment, step, n (agent rows at that step), error_rate (0..1).
    """
    wrong: dict[tuple[str, str], np.ndarray] = {}
    rows: dict[tuple[str, str], np.ndarray] = {}
    for part in parts:
        if part.truth not in part.labels:
            continue
        key = (part.controller, part.truth)
        for acc, add in ((wrong, part.wrong), (rows, part.rows)):
            cur = acc.get(key, np.zeros(0, dtype=add.dtype))
            if len(cur) < len(add):
                cur = np.concatenate([cur, np.zeros(len(add) - len(cur), dtype=add.dtype)])
            cur[: len(add)] += add
            acc[key] = cur
    frames = []
    for ctl in controller_order({k[0] for k in wrong}):
        for env in environment_order({k[1] for k in wrong if k[0] == ctl}):
            w, r = wrong[(ctl, env)], rows[(ctl, env)]
            keep = r > 0
            frames.append(pd.DataFrame({"controller": ctl, "environment": env,
                                        "step": np.flatnonzero(keep), "n": r[keep],
                                        "error_rate": w[keep] / r[keep]}))
    if not frames:
        return pd.DataFrame(columns=["controller", "environment", "step", "n", "error_rate"])
    return pd.concat(frames, ignore_index=True)


def plot_error_rate(table: pd.DataFrame, controller: str) -> Figure:
    """Error rate (%) over steps, one curve per environment, as the paper's Figure 6.

    The step axis is symmetric-log (linear below 10 steps) because errors fall within the first
    ~100 of 50,000 steps.
    """
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    mine = table[table["controller"] == controller]
    for env in environment_order(mine["environment"]):
        cur = mine[mine["environment"] == env]
        ax.plot(cur["step"], 100 * cur["error_rate"], lw=1, label=f"Env {env}")
    ax.set_xscale("symlog", linthresh=10)
    ax.set_xlabel("step")
    ax.set_ylabel("error rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"{controller}: wrong predictions per agent and step")
    ax.legend(fontsize="small")
    return fig
