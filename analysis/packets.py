"""Per-packet flow records (packets.parquet): end-to-end delay, hop counts, delivery over time,
and the packets never delivered.

Each run is reduced once (`run_packets`) to small arrays, so a report over thousands of runs
keeps only delays and hop counts of data packets plus a few rows per run of undelivered ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from matplotlib.figure import Figure

from analysis.loading import controller_order, environment_order

__all__ = ["RunPackets", "delay_table", "plot_delay_cdf", "plot_delivery_rate", "plot_hops",
           "run_packets", "undelivered_table"]

#: Bin of the delivery-over-time curve, steps.
RATE_BIN = 1000
#: Undelivered packets listed per run (the count is always complete).
_LISTED = 20
_COLUMNS = ["id", "kind", "created", "delivered", "hops", "attempts", "failures", "held_by"]


@dataclass(frozen=True)
class RunPackets:
    """One run's data packets reduced: delays (steps, delivered ones), hop counts (delivered
    ones), delivery counts per RATE_BIN steps, the undelivered count and a few of them."""

    delays: np.ndarray
    hops: np.ndarray
    rate: np.ndarray
    undelivered: int
    left: pd.DataFrame


def run_packets(run_dir: str | Path) -> RunPackets | None:
    """`RunPackets` of a run directory's packets.parquet; None when the run has none."""
    path = Path(run_dir) / "packets.parquet"
    if not path.is_file():
        return None
    t = pq.read_table(path, columns=_COLUMNS).to_pandas()
    data = t[t["kind"] == "data"]
    done = data["delivered"].notna()
    delivered = data[done]
    delays = (delivered["delivered"] - delivered["created"]).to_numpy(np.int64)
    when = delivered["delivered"].to_numpy(np.int64)
    rate = np.bincount(when // RATE_BIN) if len(when) else np.zeros(0, np.int64)
    left = t[t["delivered"].isna()]
    return RunPackets(delays, delivered["hops"].to_numpy(np.int64), rate, int(len(left)),
                      left.head(_LISTED)[["id", "kind", "created", "hops", "attempts", "failures",
                                          "held_by"]].reset_index(drop=True))


def _groups(runs: pd.DataFrame, scans: list[RunPackets | None]):
    for env in environment_order(runs["environment"]):
        for ctl in controller_order(runs.loc[runs["environment"] == env, "controller"]):
            idx = [i for i in np.flatnonzero(((runs["environment"] == env)
                                              & (runs["controller"] == ctl)).to_numpy())
                   if scans[i] is not None]
            if idx:
                yield env, ctl, [scans[i] for i in idx]


def delay_table(runs: pd.DataFrame, scans: list[RunPackets | None]) -> pd.DataFrame:
    """Per environment × controller, over the data packets of its runs: runs, delivered,
    never delivered, end-to-end delay (delivered − created, steps) median and 95th percentile
    (numpy linear interpolation), mean hops."""
    out = []
    for env, ctl, parts in _groups(runs, scans):
        d = np.concatenate([p.delays for p in parts])
        h = np.concatenate([p.hops for p in parts])
        out.append({"environment": env, "controller": ctl, "runs": len(parts),
                    "delivered": int(len(d)), "undelivered": int(sum(p.undelivered for p in parts)),
                    "delay_median": float(np.median(d)) if len(d) else np.nan,
                    "delay_p95": float(np.percentile(d, 95)) if len(d) else np.nan,
                    "hops_mean": float(h.mean()) if len(h) else np.nan})
    return pd.DataFrame(out, columns=["environment", "controller", "runs", "delivered",
                                      "undelivered", "delay_median", "delay_p95", "hops_mean"])


def undelivered_table(runs: pd.DataFrame, scans: list[RunPackets | None]) -> pd.DataFrame:
    """Packets never delivered (data and acknowledgements), up to 20 per run, with where they
    were left (``held_by``: agent index, or A + node index)."""
    rows = []
    for i, p in enumerate(scans):
        if p is not None and p.undelivered:
            rows.append(p.left.assign(run_id=runs.at[i, "run_id"],
                                      environment=runs.at[i, "environment"],
                                      controller=runs.at[i, "controller"]))
    if not rows:
        return pd.DataFrame(columns=["run_id", "environment", "controller", "id", "kind",
                                     "created", "hops", "attempts", "failures", "held_by"])
    t = pd.concat(rows, ignore_index=True)
    return t[["run_id", "environment", "controller", "id", "kind", "created", "hops", "attempts",
              "failures", "held_by"]]


def _figure(xlabel: str, ylabel: str, title: str):
    """A report-sized figure and its axes, labelled (`_legend` adds the legend)."""
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return fig, ax


def _in_env(runs: pd.DataFrame, scans: list[RunPackets | None], env: str):
    return [(ctl, parts) for e, ctl, parts in _groups(runs, scans) if e == env]


def plot_delay_cdf(runs: pd.DataFrame, scans: list[RunPackets | None], env: str) -> Figure:
    """Empirical CDF of data packets' end-to-end delay in one environment, one line per controller."""
    fig, ax = _figure("end-to-end delay (steps)", "share of delivered data packets",
                      f"Env {env}: delay CDF")
    for ctl, parts in _in_env(runs, scans, env):
        d = np.sort(np.concatenate([p.delays for p in parts]))
        if len(d):
            ax.step(d, np.arange(1, len(d) + 1) / len(d), where="post", label=ctl)
    _legend(ax)
    return fig


def plot_hops(runs: pd.DataFrame, scans: list[RunPackets | None], env: str) -> Figure:
    """Hop-count histogram of delivered data packets in one environment, per controller."""
    fig, ax = _figure("hand-overs (hops)", "share of delivered data packets",
                      f"Env {env}: hop counts")
    groups = [(ctl, np.concatenate([p.hops for p in parts])) for ctl, parts in _in_env(runs, scans, env)]
    top = max((int(h.max()) for _, h in groups if len(h)), default=1)
    bins = np.arange(0.5, top + 1.5)
    for ctl, h in groups:
        if len(h):
            ax.hist(h, bins=bins, histtype="step", label=ctl, density=True)
    _legend(ax)
    return fig


def plot_delivery_rate(runs: pd.DataFrame, scans: list[RunPackets | None], env: str) -> Figure:
    """Data packets delivered per 1,000 steps over time, mean over runs, per controller."""
    fig, ax = _figure("step", f"data packets delivered per {RATE_BIN:,} steps",
                      f"Env {env}: delivery over time")
    for ctl, parts in _in_env(runs, scans, env):
        width = max(len(p.rate) for p in parts)
        if not width:
            continue
        mat = np.zeros((len(parts), width))
        for k, p in enumerate(parts):
            mat[k, :len(p.rate)] = p.rate
        ax.plot((np.arange(width) + 0.5) * RATE_BIN, mat.mean(axis=0), label=ctl)
    _legend(ax)
    return fig


def _legend(ax) -> None:
    """A legend of the controllers drawn, or a note that no data packet was delivered."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no data packet delivered", ha="center", va="center",
                transform=ax.transAxes)
