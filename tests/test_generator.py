"""Tests of desim/experiments/generator.py and ``python -m desim generate``: the rules of experiment two's environments."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point

from desim.cli import main
from desim.experiments.generator import generate
from desim.scenario.schema import Scenario
from desim.scenario.loading import load_scenario
from desim.scenario.study import load_study

# The rules as docs/experiments.md states them, checked here with shapely and the propagation
# formula of DESIGN §4.1 rather than with the generator's own code.
PATH_CLEARANCE_M = 3.0       # no wall within 3 m of a node's path
START_CLEARANCE_M = 1.0      # no wall within 1 m of the swarm's start disc
ATTENUATION_DB = (5, 100)
SAMPLE_M = 0.5               # spacing of the points checked along each node path
COMMITTED = Path(__file__).resolve().parents[1] / "scenarios" / "generated"


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """200 environments of generator seed 0 (each file validated by loading it)."""
    return generate(200, 0, tmp_path_factory.mktemp("generated"))


def _paths(sc: Scenario) -> list[shapely.Geometry]:
    """Each node's whole path: its start, then every stage's waypoints in stage order."""
    out = []
    for node in sc.nodes:
        pts = [node.position] + [p for st in sc.stages for p in st.waypoints.get(node.id, ())]
        out.append(LineString(pts) if len(pts) > 1 else Point(pts[0]))
    return out


def _samples(path: shapely.Geometry, at: tuple[float, float]) -> np.ndarray:
    """(k, 2) points along a path every SAMPLE_M, its vertices, and each leg's point closest to ``at``."""
    if isinstance(path, Point):
        return np.array([[path.x, path.y]])
    coords = np.asarray(path.coords)
    pts = [coords]
    for a, b in zip(coords[:-1], coords[1:]):
        leg = LineString([a, b])
        n = max(2, int(math.ceil(leg.length / SAMPLE_M)) + 1)
        pts.append(np.linspace(a, b, n))
        near = leg.interpolate(leg.project(Point(at)))
        pts.append(np.array([[near.x, near.y]]))
    return np.vstack(pts)


def _jammer_dbm(sc: Scenario, points: np.ndarray) -> np.ndarray:
    """Jammer power at each point (n, 2), dBm: log-distance path loss and every wall segment its
    straight line meets (shapely), no shadowing."""
    (jam,) = sc.jammers
    r = sc.radio
    d = np.maximum(np.hypot(*(points - np.asarray(jam.position)).T), r.reference_distance_m)
    power = jam.power_dbm - (r.reference_loss_db + 10 * r.path_loss_exponent * np.log10(d / r.reference_distance_m))
    links = shapely.linestrings([[jam.position, tuple(p)] for p in points])
    for wall in sc.walls:
        for a, b in zip(wall.points[:-1], wall.points[1:]):
            power -= np.where(shapely.intersects(links, LineString([a, b])), wall.attenuation_db, 0.0)
    return power


def test_every_generated_file_keeps_every_rule(generated: list[Path]) -> None:
    """Over 200 files: 2–4 mobile nodes, 1–3 stages sharing 1000 packets evenly, valid traffic with
    no idle node, walls of 5–100 dB clear of every node path and of the start disc, a jammer at the
    nodes' starting centroid with every node outside its zone along its whole path."""
    attenuations: set[float] = set()
    jammer_states: set[bool] = set()
    shapes: set[tuple[int, int]] = set()
    for i, path in enumerate(generated):
        sc = load_scenario(path)  # validates
        assert (sc.name, sc.label) == (f"gen-{i:03d}", "generated") and path.name == f"{sc.name}.yaml"
        assert (sc.arena.width, sc.arena.height) == (100, 100)
        n, stages = len(sc.nodes), len(sc.stages)
        assert 2 <= n <= 4 and 1 <= stages <= 3
        shapes.add((n, stages))

        per, extra = divmod(1000, stages)
        assert [st.packets for st in sc.stages] == [per + (s < extra) for s in range(stages)]
        active: set[str] = set()
        for st in sc.stages:
            outs = {k: t.out for k, t in st.traffic.items()}
            ins = {k: t.in_ for k, t in st.traffic.items()}
            assert sum(outs.values()) == 100 and sum(ins.values()) == 100
            for node, share in outs.items():
                if share > 0:
                    assert any(ins[o] > 0 for o in ins if o != node), f"{path}: {node} sends to nobody"
            active |= {k for k in st.traffic if outs[k] > 0 or ins[k] > 0}
            assert set(st.jammers_active) <= {"j1"}
            jammer_states.add(bool(st.jammers_active))
        assert active == set(sc.node_ids), f"{path}: idle nodes {set(sc.node_ids) - active}"
        assert any(st.waypoints for st in sc.stages), f"{path}: no node moves"

        paths = _paths(sc)
        assert sc.walls, f"{path}: no obstacles"
        start = Point(sc.swarm.start.center)
        for w in sc.walls:
            line = LineString(w.points)
            assert ATTENUATION_DB[0] <= w.attenuation_db <= ATTENUATION_DB[1]
            attenuations.add(w.attenuation_db)
            assert all(0 <= x <= 100 and 0 <= y <= 100 for x, y in w.points)
            assert min(line.distance(p) for p in paths) >= PATH_CLEARANCE_M - 1e-9, f"{path}: wall on a path"
            assert line.distance(start) - sc.swarm.start.radius >= START_CLEARANCE_M - 0.01
        assert sc.free_start_region().area == pytest.approx(sc.start_region().area)

        (jam,) = sc.jammers
        centroid = np.mean([nd.position for nd in sc.nodes], axis=0)
        assert np.hypot(*(np.asarray(jam.position) - centroid)) <= 0.01
        threshold = sc.radio.sensitivity_dbm - sc.radio.snir_threshold_db
        for node, p in zip(sc.nodes, paths):
            worst = _jammer_dbm(sc, _samples(p, jam.position)).max()
            assert worst < threshold, f"{path}: node {node.id} in the jamming zone ({worst:.2f} dBm)"
    assert len(attenuations) > 20 and jammer_states == {True, False} and len(shapes) == 9


def test_generation_is_deterministic_in_the_seed(tmp_path: Path, generated: list[Path]) -> None:
    """The same seed gives the same bytes (whatever the count); another seed gives other files."""
    again = generate(5, 0, tmp_path / "again")
    assert [p.read_bytes() for p in again] == [p.read_bytes() for p in generated[:5]]
    other = generate(5, 1, tmp_path / "other")
    assert all(a.read_bytes() != b.read_bytes() for a, b in zip(other, again))


def test_study_file_lists_every_environment(generated: list[Path]) -> None:
    """study.yaml beside the files: study 'generated', every file once, experiment two's controllers, one seed."""
    study = load_study(generated[0].parent / "study.yaml")
    assert study.study == "generated"
    assert study.scenario_files == tuple(p.name for p in generated)
    assert study.controllers == ("mb1", "mb2", "mb3", "rand", "rhgn") and study.seeds == (0,)


def test_generate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``desim generate`` writes the files and the study; a bad count is a one-line error, exit 2."""
    assert main(["generate", "--count", "3", "--seed", "4", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen-000.yaml", "gen-001.yaml", "gen-002.yaml", "study.yaml"]
    assert main(["validate", *map(str, sorted(tmp_path.iterdir()))]) == 0
    capsys.readouterr()
    assert main(["generate", "--count", "0", "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.strip() == "--count: 0 must be an integer >= 1"


@pytest.mark.skipif(not (COMMITTED / "study.yaml").is_file(), reason="scenarios/generated not present")
def test_committed_environments_are_generator_seed_0(generated: list[Path]) -> None:
    """scenarios/generated holds the first 50 environments of seed 0, as the generator writes them."""
    committed = sorted(COMMITTED.glob("gen-*.yaml"))
    assert [p.name for p in committed] == [f"gen-{i:03d}.yaml" for i in range(50)]
    assert [p.read_bytes() for p in committed] == [p.read_bytes() for p in generated[:50]]
    assert load_study(COMMITTED / "study.yaml").scenario_files == tuple(p.name for p in committed)
