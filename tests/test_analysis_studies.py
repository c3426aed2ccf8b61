"""Tests for analysis.studies: median and bootstrap interval against each grid parameter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis import bootstrap_median, load_experiment, report, study_table
from test_analysis_loading import write_run, write_summary_parquet

#: fitness by (power, size, controller): three seeds each.
GRID = {(0, 8, "mb1"): [0.5, 0.6, 0.7], (0, 16, "mb1"): [0.1, 0.2, 0.3],
        (5, 8, "mb1"): [-0.1, 0.0, 0.1], (5, 16, "mb1"): [-0.5, -0.4, -0.3],
        (0, 8, "rhgn"): [0.55, 0.65, 0.75], (5, 8, "rhgn"): [0.2, 0.3, 0.4]}


@pytest.fixture()
def study_dir(tmp_path: Path) -> Path:
    for i, ((power, size, ctl), values) in enumerate(GRID.items()):
        h = f"{power:02d}{size:02d}" * 16
        for seed, f in enumerate(values):
            write_run(tmp_path / "runs", "1.1", ctl, seed, f, scenario_hash=h,
                      grid={"jammers[0].power_dbm": power, "swarm.size": size})
    write_summary_parquet(tmp_path)
    return tmp_path


def test_study_medians_pool_other_grid_keys(study_dir: Path) -> None:
    """Median per value of one key over every run with that value, per controller."""
    exp = load_experiment(study_dir)
    assert exp.grid_keys == ("jammers[0].power_dbm", "swarm.size")
    t = study_table(exp.runs, exp.grid_keys).set_index(["parameter", "value", "controller"])
    row = t.loc[("jammers[0].power_dbm", 0, "mb1")]
    assert row["n"] == 6 and row["median"] == pytest.approx(np.median([.5, .6, .7, .1, .2, .3]))
    assert t.loc[("swarm.size", 16, "mb1"), "median"] == pytest.approx(-0.1)
    assert ("swarm.size", 16, "rhgn") not in t.index  # no run: no row
    assert (t["ci_low"] <= t["median"] + 1e-12).all() and (t["median"] <= t["ci_high"] + 1e-12).all()


def test_bootstrap_is_seeded_and_reproducible(study_dir: Path) -> None:
    """Same seed → same intervals; a one-run cell has a zero-width interval."""
    exp = load_experiment(study_dir)
    a = study_table(exp.runs, exp.grid_keys, seed=1)
    b = study_table(exp.runs, exp.grid_keys, seed=1)
    assert a.equals(b)
    rng = np.random.default_rng(0)
    assert bootstrap_median(np.array([0.3]), rng) == (0.3, 0.3)
    low, high = bootstrap_median(np.arange(100.0), np.random.default_rng(0))
    assert 40 < low < 49.5 < high < 59


def test_report_draws_one_study_figure_per_key(study_dir: Path, tmp_path: Path) -> None:
    """The report has a study table and a figure per environment × grid key."""
    result = report(study_dir, tmp_path / "r")
    assert {"study_1.1_jammers[0].power_dbm", "study_1.1_swarm.size"} <= set(result.figures)
    assert len(result.tables["study"]) == 7  # power 0, 5 × 2 controllers; size 8 × 2, 16 × 1
