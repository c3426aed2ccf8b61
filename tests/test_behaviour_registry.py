"""Behaviours and controllers by entry point, their parameters as scenario keys
(``behaviours.<name>.<parameter>``), and Rand(MB) over whatever behaviours are registered."""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

import numpy as np
import pytest

import desim
from desim.core import behaviour as registry_api
from desim.core import registry
from desim.scenario.schema import ScenarioError
from desim.scenario.loading import load_scenario, parse_scenario, scenario_hash, scenario_to_dict
from desim.scenario.study import StudyError, parse_study


def _env(name: str = "env-1.2") -> dict[str, Any]:
    return scenario_to_dict(load_scenario(f"scenarios/designed/{name}.yaml"))


def test_builtin_behaviours_and_controllers_are_entry_points() -> None:
    assert sorted(ep.name for ep in entry_points(group="desim.behaviours")) == ["mb1", "mb2", "mb3"]
    assert sorted(ep.name for ep in entry_points(group="desim.controllers")) == ["rand", "rhgn"]
    assert registry_api.known_controllers() == ["mb1", "mb2", "mb3", "rand", "rhgn"]
    assert registry_api.behaviour_numbers() == {1: "mb1", 2: "mb2", 3: "mb3"}


def test_parameters_come_from_the_behaviours_dataclasses() -> None:
    assert registry_api.behaviour_parameters("mb1") == {
        "separation_m": (float, 2.0), "wall_gain": (float, 0.8), "lone_carrier": (int, 1)}
    mb3 = registry_api.behaviour_parameters("mb3")
    assert mb3["memory_steps"] == (int, 500) and mb3["separation_m"] == (float, 2.0)
    assert set(registry_api.behaviour_parameters("mb2")) == {
        "keep_m", "radial_gain", "release_cos", "separation_m", "wall_gain", "lone_carrier"}


@pytest.mark.parametrize(("section", "message"), [
    ({"mb2": {"kep_m": 3}}, "behaviours.mb2.kep_m: unknown parameter of mb2 (did you mean 'keep_m'?)"),
    ({"mb4": {}}, "behaviours.mb4: 'mb4' is not a behaviour (did you mean 'mb3'?); known: mb1, mb2, mb3"),
    ({"mb3": {"memory_steps": 2.5}}, "behaviours.mb3.memory_steps: must be an integer, got 2.5"),
    ({"mb1": {"wall_gain": "high"}}, "behaviours.mb1.wall_gain: must be a number, got 'high'"),
])
def test_bad_behaviour_parameters_are_one_line(section: dict, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**_env(), "behaviours": section}, "e.yaml")
    assert str(info.value) == f"e.yaml: {message}"


def test_a_parameter_reaches_the_behaviour_and_changes_the_run() -> None:
    """MB-2's orbit distance set to 3 m (default 2 m): the controller's MB-2 holds 3 m and the
    agents' paths differ; an MB-3 integer parameter arrives as an int."""
    data = {**_env(), "steps": 2000}
    base = parse_scenario(data, "e.yaml")
    wide = parse_scenario({**data, "behaviours": {"mb2": {"keep_m": 3.0},
                                                  "mb3": {"memory_steps": 600}}}, "e.yaml")
    sim = desim.Simulation(wide, "mb2", 0)
    assert sim.controller.behaviour.p.keep_m == 3.0 and sim.controller.behaviour.spacing.separation_m == 2.0
    mb3 = desim.Simulation(wide, "mb3", 0).controller.behaviour
    assert mb3.p.memory_steps == 600 and isinstance(mb3.p.memory_steps, int)
    a = desim.run(base, "mb2", 0).traces["agents"]
    b = desim.run(wide, "mb2", 0).traces["agents"]
    assert np.abs(a["x"].to_numpy() - b["x"].to_numpy()).max() > 0.5


def test_parameters_are_sweepable_by_dotted_key(tmp_path) -> None:
    study = parse_study({"study": "s", "scenario": "scenarios/designed/env-1.2.yaml",
                         "controllers": ["mb2"], "seeds": 1,
                         "grid": {"behaviours.mb2.keep_m": [2.0, 3.0]}}, "s.yaml", base_dir=".")
    specs = study.expand()
    assert [s.scenario.behaviours for s in specs] == [{"mb2": {"keep_m": 2.0}}, {"mb2": {"keep_m": 3.0}}]
    with pytest.raises(StudyError, match=r"grid.behaviours.mb2.kep_m: unknown parameter of mb2"):
        parse_study({"study": "s", "scenario": "scenarios/designed/env-1.2.yaml",
                     "controllers": ["mb2"], "seeds": 1,
                     "grid": {"behaviours.mb2.kep_m": [2.0]}}, "s.yaml", base_dir=".").expand()


def test_default_sections_keep_the_hash() -> None:
    base = load_scenario("scenarios/designed/env-1.2.yaml")
    same = parse_scenario({**_env(), "behaviours": {}, "mac": {}}, "e.yaml")
    assert scenario_hash(same) == scenario_hash(base)
    assert "behaviours" not in scenario_to_dict(base)


class _MB4:
    """A plug-in behaviour: everyone stands still and sends nothing."""

    number = 4
    parameter_classes = ()

    def __init__(self, n_agents: int, rng: np.random.Generator, dt: float = 0.1, overrides=None) -> None:
        self.n = n_agents

    def decide(self, obs, agents):
        from desim.core.behaviour import NO_TX, Decision

        k = len(agents)
        return Decision(np.zeros((k, 2)), np.full(k, NO_TX), np.full(k, -1))


def test_rand_draws_over_every_registered_behaviour(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a fourth behaviour registered, Rand(MB) picks it for about a quarter of the seeds
    (Binomial(200, 1/4): 50 ± 6.1; 4.5 sd bounds) and a run of it is a valid run."""
    registry_api._load_builtin()
    monkeypatch.setitem(registry_api._BEHAVIOURS, "mb4", _MB4)
    assert registry_api.behaviour_numbers()[4] == "mb4"
    data = {**_env("env-2.2"), "steps": 2}
    sc = parse_scenario(data, "e.yaml")
    picks = [int(desim.Simulation(sc, "rand", s).controller.behaviour.number) for s in range(200)]
    assert set(picks) == {1, 2, 3, 4}
    assert abs(picks.count(4) - 50) < 4.5 * np.sqrt(200 * 0.25 * 0.75)
    from behaviours.controllers import FixedController

    monkeypatch.setitem(registry_api._CONTROLLERS, "mb4", lambda ctx: FixedController(ctx, "mb4"))
    result = desim.run(parse_scenario({**data, "steps": 200}, "e.yaml"), "mb4", 0)
    assert result.summary["p_s"] == 0 and (result.traces["agents"]["behaviour"] == 4).all()


def test_rand_draws_independently_in_scenarios_that_share_their_seeds() -> None:
    """Scenarios with the same scenario seed run on the same run seed (the generated
    environments of a study) no longer all draw one MB: over 300 names the three MBs are
    drawn uniformly (chi-square with 2 degrees of freedom below 13.8, p = 0.001), and one
    scenario with one seed always draws the same MB."""
    from scipy import stats

    data = {**_env("env-2.2"), "steps": 2}
    picks = []
    for i in range(300):
        sc = parse_scenario({**data, "name": f"gen-{i:03d}"}, "e.yaml")
        picks.append(int(desim.Simulation(sc, "rand", 0).controller.behaviour.number))
    counts = np.bincount(picks, minlength=4)[1:]
    assert counts.sum() == 300
    assert stats.chisquare(counts).statistic < 13.8
    sc = parse_scenario({**data, "name": "gen-007"}, "e.yaml")
    again = {int(desim.Simulation(sc, "rand", 0).controller.behaviour.number) for _ in range(3)}
    assert again == {picks[7]}
