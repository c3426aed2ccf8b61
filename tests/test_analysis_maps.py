"""Tests for analysis.maps: environment drawing, jammer zones and behaviour maps."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from shapely.geometry import Point, Polygon

from analysis import draw_environment, jammer_zone_radius
from analysis.maps import BEHAVIOUR_COLOURS, jammer_zones, plot_behaviour_map, run_selections
from test_analysis_loading import scenario_of


def test_closed_form_zone_radius() -> None:
    """r = d0·10^((P_j − PL(d0) − (sensitivity − snir)) / (10 n)): 5 dBm → 39.6 m by default."""
    assert jammer_zone_radius(5.0) == pytest.approx(10 ** (39.95 / 25))
    assert jammer_zone_radius(5.0) == pytest.approx(39.6, abs=0.05)
    assert jammer_zone_radius(5.0, {"path_loss_exponent": 2.0}) == pytest.approx(
        10 ** (39.95 / 20))


def test_zone_without_walls_is_the_closed_form_disc() -> None:
    """With no walls the drawn zone's outline lies at the closed-form radius from the jammer."""
    sc = {**scenario_of("1.1"), "walls": [], "arena": {"width": 200, "height": 200}}
    sc["jammers"] = [{"id": "j1", "position": [100, 100], "power_dbm": 5}]
    (outline,), = jammer_zones(sc)
    dist = np.hypot(outline[:, 0] - 100, outline[:, 1] - 100)
    assert dist == pytest.approx(jammer_zone_radius(5.0), rel=1e-9)


def test_walls_shrink_the_zone() -> None:
    """Behind the 100 dB wall at x = 55 the zone stops; in the open it reaches the full radius."""
    (outline,), = jammer_zones(scenario_of("1.1"))  # jammer at (50, 50), 5 dBm
    zone = Polygon(outline)
    assert zone.contains(Point(54, 50)) and not zone.contains(Point(56, 50))
    assert zone.contains(Point(50, 50 + 0.99 * jammer_zone_radius(5.0)))


def test_draw_environment_draws_walls_nodes_jammers_start() -> None:
    """Walls thicker with attenuation, nodes and jammers labelled, zone and start region drawn."""
    fig = Figure()
    ax = fig.add_subplot()
    draw_environment(ax, scenario_of("1.1"))
    walls = [ln for ln in ax.lines if len(ln.get_xdata()) > 1]
    assert [len(w.get_xdata()) for w in walls] == [2, 3]
    assert walls[0].get_linewidth() < walls[1].get_linewidth()  # 5 dB thinner than 100 dB
    texts = {t.get_text() for t in ax.texts}
    assert {"source", "sink", "j1"} <= texts
    assert len(ax.patches) == 3  # arena border, jammer zone, start circle
    assert ax.get_xlim() == (0, 100)


def test_draw_environment_accepts_a_minimal_dict() -> None:
    """Missing keys take defaults: an empty scenario draws an empty 100 m arena."""
    fig = Figure()
    ax = fig.add_subplot()
    draw_environment(ax, {"name": "x"})
    assert ax.get_ylim() == (0, 100)


def test_inactive_jammer_is_marked_off_in_its_stage() -> None:
    """Per stage, a jammer not in jammers_active is drawn as off."""
    fig = Figure()
    ax = fig.add_subplot()
    draw_environment(ax, scenario_of("gen-a"), stage=1)
    assert "j1 (off)" in {t.get_text() for t in ax.texts}


def test_selections_and_colours() -> None:
    """Only selected rows are mapped; MB-1 red, MB-2 blue, MB-3 green."""
    agents = pa.table({"x": [1.0, 2.0, 3.0, 4.0], "y": [1.0, 2.0, 3.0, 4.0],
                       "behaviour": pa.array([1, 2, 3, 1], pa.int8()),
                       "stage": pa.array([0, 0, 0, 0], pa.int8()),
                       "selected": [True, True, True, False]})
    pts = run_selections(agents)
    assert pts["x"].tolist() == [1.0, 2.0, 3.0]
    fig = plot_behaviour_map(pts, scenario_of("1.1"), "t", runs=1)
    (scatter,) = fig.axes[0].collections
    assert [tuple(c[:3]) for c in scatter.get_facecolors()] == [
        to_rgba(BEHAVIOUR_COLOURS[b])[:3] for b in (1, 2, 3)]


def test_multi_stage_map_has_a_panel_per_stage() -> None:
    """A two-stage scenario gives two panels, each with its stage's selections."""
    agents = pa.table({"x": [1.0, 2.0, 3.0], "y": [1.0, 2.0, 3.0],
                       "behaviour": pa.array([1, 2, 3], pa.int8()),
                       "stage": pa.array([0, 1, 1], pa.int8()), "selected": [True] * 3})
    fig = plot_behaviour_map(run_selections(agents), scenario_of("gen-a"), "t", 1, [0, 1])
    assert [len(ax.collections[0].get_offsets()) for ax in fig.axes] == [1, 2]
