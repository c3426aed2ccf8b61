"""Link-graph metrics per environment and controller, from steps.parquet."""

from __future__ import annotations

import math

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
