"""The notebook API: a Simulation stepped with run(until=...) and read through .state, run()
with recorders and with grid overrides applied."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import desim
from desim.cli import main
from desim.errors import DesimError
from desim.record.results import write_run
from desim.scenario.loading import load_scenario, parse_scenario


def test_a_run_stepped_in_parts_equals_one_run() -> None:
    sc = load_scenario("scenarios/designed/env-1.2.yaml")
    whole = desim.Simulation(sc, "mb2", 3, steps=3000).run()
    parts = desim.Simulation(sc, "mb2", 3, steps=3000)
    seen = []
    for until in (1, 999, 1000, 2500):
        parts.run(until=until)
        seen.append(parts.state.step)
    parts.run()
    assert seen == [1, 999, 1000, 2500] and parts.finished
    assert np.array_equal(parts.positions, whole.positions)
    assert parts.traffic.delivered_data == whole.traffic.delivered_data
    labels = list(whole.controller.labels)
    assert parts.trace.frame(labels).equals(whole.trace.frame(labels))
    assert parts.links.frame().equals(whole.links.frame())


def test_state_is_a_read_only_snapshot() -> None:
    sim = desim.Simulation(load_scenario("scenarios/designed/env-1.1.yaml"), "mb1", 0, steps=500)
    sim.run(until=200)
    st = sim.state
    assert st.step == 200 and st.positions.shape == (8, 2) and st.behaviour.tolist() == [1] * 8
    with pytest.raises(ValueError, match="read-only"):
        st.positions[0, 0] = 0.0
    before = st.positions.copy()
    sim.run(until=400)
    assert np.array_equal(st.positions, before) and not np.array_equal(sim.state.positions, before)
    with pytest.raises(DesimError, match="until: -1 must be a step >= 0"):
        sim.run(until=-1)


class _Speeds:
    """A user's recorder: the mean speed of the swarm each step."""

    name = "speeds"

    def __init__(self) -> None:
        self.rows: list[tuple[int, float]] = []

    def on_step(self, sim, obs) -> None:
        self.rows.append((int(sim.traffic.now), float(np.hypot(*sim.velocity.T).mean())))

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=["step", "mean_speed"])


def test_recorders_add_their_frames_to_the_run(tmp_path: Path) -> None:
    from desim.scenario.loading import scenario_to_dict

    sc = parse_scenario({**scenario_to_dict(load_scenario("scenarios/designed/env-1.1.yaml")),
                         "steps": 300}, "e.yaml")
    result = desim.run(sc, "mb1", 0, recorders=[_Speeds(), "degree"])
    assert list(result.traces["speeds"]["step"]) == list(range(300))
    degree = result.traces["degree"]
    assert set(degree["step"]) == set(range(0, 300, 10)) and (degree["degree"] >= 0).all()
    # Agents start in one disc, well within range of each other: everyone hears the others.
    assert (degree[degree["step"] == 0]["degree"] >= 7).all()
    run_dir = write_run(result, tmp_path)
    assert (run_dir / "speeds.parquet").is_file() and (run_dir / "degree.parquet").is_file()
    with pytest.raises(DesimError, match="'agents' is the name of a file"):
        bad = _Speeds()
        bad.name = "agents"
        desim.run(sc, "mb1", 0, recorders=[bad])


def test_record_option_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "scenarios/designed/env-2.2.yaml", "--steps", "200", "--record", "degree",
                 "--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*/degree.parquet"))) == 1
    capsys.readouterr()
    assert main(["run", "scenarios/designed/env-2.2.yaml", "--record", "nope", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == "--record: 'nope' is not a registered recorder; known: degree"


def test_grid_overrides_are_applied() -> None:
    r = desim.run("scenarios/designed/env-1.1.yaml", "mb1", 0, steps=100,
                  grid={"swarm.size": 5, "radio.model": "free_space"})
    assert r.summary["n_agents"] == 5 and r.scenario["radio"]["model"] == "free_space"
    assert r.summary["grid"] == {"swarm.size": 5, "radio.model": "free_space"}
    with pytest.raises(DesimError, match="swarm.sise"):
        desim.run("scenarios/designed/env-1.1.yaml", "mb1", 0, steps=100, grid={"swarm.sise": 5})
