"""Tests for analysis.network: per-run link-graph figures and their table."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pytest

from analysis import network_table, report, run_network
from test_analysis_loading import write_experiment


def test_run_network_counts_connected_steps_and_hops() -> None:
    """Connected share over all steps; mean hops over connected steps only."""
    steps = pa.table({"connected": [True, False, True, True], "hops": [2, -1, 3, 4],
                      "components": [1, 3, 1, 1]})
    r = run_network(steps)
    assert r == {"steps": 4, "connected_fraction": 0.75, "hops_mean": 3.0,
                 "components_mean": 1.5}
    never = run_network(pa.table({"connected": [False], "hops": [-1], "components": [2]}))
    assert never["connected_fraction"] == 0 and math.isnan(never["hops_mean"])


def test_network_table_from_experiment(tmp_path: Path) -> None:
    """Means over runs; a never-connected controller has no mean hop count and 0 runs connected."""
    t = report(write_experiment(tmp_path / "exp"), tmp_path / "r").tables["network"]
    t = t.set_index(["environment", "controller"])
    assert tuple(t.loc[("1.1", "mb1"), ["runs", "connected_fraction", "hops_mean",
                                        "runs_connected", "components_mean"]]) == (
        3, 0.5, 2.5, 3, 1.75)
    mb2 = t.loc[("1.1", "mb2")]
    assert mb2["connected_fraction"] == 0 and math.isnan(mb2["hops_mean"])
    assert mb2["runs_connected"] == 0 and mb2["components_mean"] == 3.5
    assert ("1.2", "mb2") not in t.index


def test_network_table_weighs_runs_equally() -> None:
    """A long run does not outweigh a short one."""
    per_run = pd.DataFrame([{"environment": "e", "controller": "c", "steps": 10,
                             "connected_fraction": 1.0, "hops_mean": 2.0, "components_mean": 1.0},
                            {"environment": "e", "controller": "c", "steps": 1000,
                             "connected_fraction": 0.0, "hops_mean": float("nan"),
                             "components_mean": 3.0}])
    row = network_table(per_run).iloc[0]
    assert row["connected_fraction"] == 0.5 and row["hops_mean"] == 2.0
    assert row["runs_connected"] == 1 and row["components_mean"] == pytest.approx(2.0)
