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


def test_grid_points_are_their_own_environments(study_dir: Path, tmp_path: Path) -> None:
    """Fitness, Mann-Whitney and ≥ 95% keep every grid point apart (n = 3 seeds, never the
    12 runs of four grid points pooled), each labelled by its grid values."""
    exp = load_experiment(study_dir)
    assert exp.grid_axes == ("jammers[0].power_dbm", "swarm.size") and exp.fixed_settings == {}
    assert set(exp.runs["environment"]) == {
        "1.1 · jammers[0].power_dbm=0 · swarm.size=8", "1.1 · jammers[0].power_dbm=0 · swarm.size=16",
        "1.1 · jammers[0].power_dbm=5 · swarm.size=8", "1.1 · jammers[0].power_dbm=5 · swarm.size=16"}
    result = report(study_dir, tmp_path / "r")
    fit = result.tables["fitness"]
    row = fit[(fit["environment"] == "1.1 · jammers[0].power_dbm=5 · swarm.size=16")
              & (fit["controller"] == "mb1")].iloc[0]
    assert row["n"] == 3 and row["median"] == pytest.approx(-0.4)
    mw = result.tables["mann_whitney"]
    assert set(mw["n_reference"]) == {3}
    # The study section still pools the other key per value (6 runs for power 0, mb1).
    study = result.tables["study"].set_index(["parameter", "value", "controller"])
    assert study.loc[("jammers[0].power_dbm", 0, "mb1"), "n"] == 6


def test_a_grid_key_with_one_value_is_a_fixed_setting(tmp_path: Path) -> None:
    for seed, f in enumerate([0.4, 0.5, 0.6]):
        for ctl in ("mb1", "rhgn"):
            write_run(tmp_path / "runs", "1.1", ctl, seed, f, grid={"steps": 5000})
    write_summary_parquet(tmp_path)
    exp = load_experiment(tmp_path)
    assert exp.grid_axes == () and exp.fixed_settings == {"steps": 5000}
    assert set(exp.runs["environment"]) == {"1.1"}
    result = report(tmp_path, tmp_path / "r")
    text = result.markdown.read_text()
    assert "Fixed settings (an override with one value in every run, not a study axis): steps = 5000" in text
    assert "study" not in result.tables and not any(f.startswith("study_") for f in result.figures)
