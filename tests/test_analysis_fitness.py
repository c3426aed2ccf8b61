"""Tests for analysis.fitness: the fitness table against hand-computed values, and its plots."""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.figure import Figure

from analysis import fitness_table, load_experiment
from analysis.fitness import plot_fitness, plot_fitness_grid
from test_analysis_loading import write_experiment


@pytest.fixture()
def runs(tmp_path: Path):
    return load_experiment(write_experiment(tmp_path / "exp")).runs


def test_fitness_table_equals_hand_computation(runs) -> None:
    """Median, linear quartiles, completion and n per environment × controller, failed excluded."""
    t = fitness_table(runs).set_index(["environment", "controller"])
    mb1 = t.loc[("1.1", "mb1")]  # [0.5, 0.6, -0.5]
    assert (mb1["n"], mb1["median"], mb1["q1"], mb1["q3"]) == (3, 0.5, 0.0, pytest.approx(0.55))
    assert mb1["completion_rate"] == pytest.approx(2 / 3)
    rhgn = t.loc[("1.1", "rhgn")]  # [0.48, 0.56, -0.52]; the failed seed 3 is not counted
    assert rhgn["n"] == 3 and rhgn["median"] == 0.48
    assert rhgn["q1"] == pytest.approx(-0.02) and rhgn["q3"] == pytest.approx(0.52)
    gen = t.loc[("gen-a", "mb1")]  # [-0.5, 0.2]
    assert gen["median"] == pytest.approx(-0.15) and gen["completion_rate"] == 0.5
    assert list(t.index.get_level_values(0).unique()) == ["1.1", "1.2", "gen-a"]


def test_missing_controller_has_no_row(runs) -> None:
    """A controller without runs in an environment has no row there (not a zero)."""
    t = fitness_table(runs)
    assert set(t.loc[t["environment"] == "1.2", "controller"]) == {"mb1", "rhgn"}
    assert "rand" not in set(t.loc[t["environment"] == "gen-a", "controller"])


def test_box_plots_have_one_box_per_controller(runs) -> None:
    """One figure per environment with a box per controller; the grid has one panel each."""
    fig = plot_fitness(runs, "1.1")
    assert isinstance(fig, Figure)
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["mb1\nn=3", "mb2\nn=3", "mb3\nn=3", "rhgn\nn=3", "rand\nn=3"]
    grid = plot_fitness_grid(runs)
    assert sum(ax.get_visible() for ax in grid.axes) == 3
