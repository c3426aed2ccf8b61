"""Tests for analysis.statistics: Mann-Whitney U against scipy, and the "≥ 95%" shares."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from analysis import at_least_95, load_experiment, mann_whitney, reaches_95
from analysis.statistics import MEDIAN_BEST, mb_ceiling
from test_analysis_loading import FITNESS, write_experiment, write_run, write_summary_parquet


@pytest.fixture()
def runs(tmp_path: Path):
    return load_experiment(write_experiment(tmp_path / "exp")).runs


def test_mann_whitney_equals_scipy(runs) -> None:
    """Every p-value and U equals scipy's two-sided test on the same fitness arrays."""
    t = mann_whitney(runs, "rhgn")
    assert len(t) == 4 + 1 + 1  # 1.1: mb1-3 + rand; 1.2: mb1; gen-a: mb1
    for row in t.itertuples():
        ref = FITNESS[(row.environment, "rhgn")]
        other = FITNESS[(row.environment, row.controller)]
        res = mannwhitneyu(ref, other, alternative="two-sided")
        assert (row.U, row.p) == (res.statistic, res.pvalue)
        assert (row.n_reference, row.n_controller) == (len(ref), len(other))


def test_95_rule_on_negative_fitness() -> None:
    """95% of −0.5 is −0.525: −0.52 passes, −0.53 fails; 0.95 of 1.0 passes despite rounding."""
    assert reaches_95(-0.52, -0.5) and not reaches_95(-0.53, -0.5)
    assert reaches_95(0.95, 1.0) and not reaches_95(0.9499, 1.0)
    assert reaches_95(np.array([0.0, -0.1]), np.array([0.0, 0.0])).tolist() == [True, False]


def test_at_least_95_equals_hand_computation(runs) -> None:
    """Shares per environment, versus each MB and the best MB, and pooled overall."""
    t = at_least_95(runs, "rhgn").set_index(["environment", "controller", "versus"])
    expect = {("1.1", "rhgn", "mb1"): (3, 2), ("1.1", "rhgn", "mb2"): (3, 1),
              ("1.1", "rhgn", "mb3"): (3, 2), ("1.1", "rhgn", "max"): (3, 1),
              ("1.1", "rand", "mb1"): (3, 0), ("1.1", "rand", "mb2"): (3, 1),
              ("1.1", "rand", "mb3"): (3, 2), ("1.1", "rand", "max"): (3, 0),
              ("1.2", "rhgn", "mb1"): (1, 1), ("1.2", "rhgn", "max"): (1, 1),
              ("gen-a", "rhgn", "mb1"): (2, 1), ("gen-a", "rhgn", "max"): (2, 1),
              ("overall", "rhgn", "mb1"): (6, 4), ("overall", "rhgn", "mb2"): (3, 1),
              ("overall", "rhgn", "mb3"): (3, 2), ("overall", "rhgn", "max"): (6, 3),
              ("overall", "rand", "mb1"): (3, 0), ("overall", "rand", "mb2"): (3, 1),
              ("overall", "rand", "mb3"): (3, 2), ("overall", "rand", "max"): (3, 0)}
    assert {k: (int(r["n"]), int(r["passed"])) for k, r in t.iterrows()} == expect
    assert t.loc[("overall", "rhgn", "max"), "share"] == 0.5


def test_missing_controller_column_is_absent(tmp_path: Path) -> None:
    """Without rand runs there is no rand row or column anywhere, not a zero."""
    no_rand = {k: v for k, v in FITNESS.items() if k[1] != "rand"}
    runs = load_experiment(write_experiment(tmp_path / "exp", no_rand)).runs
    assert "rand" not in set(at_least_95(runs, "rhgn")["controller"])
    assert "rand" not in set(mann_whitney(runs, "rhgn")["controller"])


def test_instance_without_every_mb_is_left_out_of_max(tmp_path: Path) -> None:
    """The best MB of an instance needs every MB of that environment on that seed."""
    fitness = {("1.1", "mb1"): [0.5, 0.5], ("1.1", "mb2"): [0.9], ("1.1", "rhgn"): [0.5, 0.5]}
    runs = load_experiment(write_experiment(tmp_path / "exp", fitness, failed=False)).runs
    t = at_least_95(runs, "rhgn").set_index(["environment", "versus"])
    assert (t.loc[("1.1", "max"), "n"], t.loc[("1.1", "max"), "passed"]) == (1, 0)
    assert (t.loc[("1.1", "mb1"), "n"], t.loc[("1.1", "mb1"), "passed"]) == (2, 2)


def test_mb_ceiling_per_scenario_medians_and_the_lower_mb_on_a_tie(tmp_path: Path) -> None:
    """Each MB's share of instances within 95 % of the instance's best MB, and the share of the
    MB with the best median over each scenario's seeds (by hand below). Env 1.1 holds two
    scenarios: A picks MB-1 by its own median (0.50 > 0.45 > 0.20) and passes one seed, B picks
    MB-2 and passes three; a median over the environment's six runs would pick MB-2 for both
    (5 passes, not 4). Env 1.2's medians tie (0.5, 0.5): MB-1 is taken (2 passes; MB-2 would
    pass 3). Its fourth seed has no MB-2 run and is left out."""
    runs_dir = tmp_path / "exp" / "runs"
    cases = {("1.1", "a" * 12): {"mb1": [0.50, 0.90, 0.10], "mb2": [0.60, 0.40, 0.45],
                                  "mb3": [-0.50, 0.91, 0.20]},
             ("1.1", "b" * 12): {"mb1": [0.2, 0.2, 0.2], "mb2": [0.5, 0.5, 0.5],
                                  "mb3": [0.1, 0.1, 0.1]},
             ("1.2", None): {"mb1": [0.5, 0.5, -1.0, 0.9], "mb2": [0.5, 0.5, 0.5]}}
    for (env, h), by_mb in cases.items():
        for ctl, values in by_mb.items():
            for seed, f in enumerate(values):
                write_run(runs_dir, env, ctl, seed, f, scenario_hash=h)
    write_summary_parquet(tmp_path / "exp")
    t = mb_ceiling(load_experiment(tmp_path / "exp").runs).set_index(["environment", "controller"])
    got = {k: (int(r["n"]), int(r["passed"])) for k, r in t.iterrows()}
    assert got == {("1.1", "mb1"): (6, 1), ("1.1", "mb2"): (6, 5), ("1.1", "mb3"): (6, 1),
                   ("1.1", MEDIAN_BEST): (6, 4),
                   ("1.2", "mb1"): (3, 2), ("1.2", "mb2"): (3, 3), ("1.2", MEDIAN_BEST): (3, 2),
                   ("overall", "mb1"): (9, 3), ("overall", "mb2"): (9, 8),
                   ("overall", "mb3"): (6, 1), ("overall", MEDIAN_BEST): (9, 6)}
    assert t.loc[("overall", MEDIAN_BEST), "share"] == 6 / 9
