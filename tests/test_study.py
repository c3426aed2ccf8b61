"""Tests of desim/scenario/study.py: study files, dotted-key overrides and run expansion."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from desim.cli import main
from desim.errors import DesimError
from desim.scenario.schema import ScenarioError
from desim.scenario.loading import parse_scenario, scenario_hash
from desim.scenario.study import RunSpec, StudyError, apply_overrides, load_study, parse_study

BASE: dict[str, Any] = {
    "name": "tri",
    "nodes": [
        {"id": "A", "position": [10, 10]},
        {"id": "B", "position": [90, 10]},
        {"id": "C", "position": [50, 80]},
    ],
    "jammers": [{"id": "j1", "position": [50, 40], "power_dbm": 5}, {"id": "j2", "position": [50, 60], "power_dbm": 0}],
    "stages": [
        {"traffic": {"A": {"out": 100}, "B": {"in": 50}, "C": {"in": 50}}},
        {"traffic": {"A": {"in": 100}, "B": {"out": 50}, "C": {"out": 50}}, "jammers_active": ["j1"]},
    ],
}


def _base() -> dict[str, Any]:
    return copy.deepcopy(BASE)


def _write(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _study(tmp_path: Path, **keys: Any) -> Path:
    """A study file in tmp_path/studies/ over tmp_path/env.yaml (the base scenario)."""
    _write(tmp_path / "env.yaml", BASE)
    data = {"study": "s", "scenario": "../env.yaml", "controllers": ["mb1", "mb3"], "seeds": 3, **keys}
    return _write(tmp_path / "studies" / "study.yaml", data)


# ------------------------------------------------------------------------------ expansion


def test_grid_expansion_count_and_order(tmp_path: Path) -> None:
    """Runs = grid points × controllers × seeds; seeds vary fastest, then controllers, then the last grid key."""
    path = _study(tmp_path, grid={"jammers[0].power_dbm": [0, 5, 10], "swarm.size": [8, 16]})
    study = load_study(path)
    runs = study.expand()
    assert len(runs) == study.n_runs == 3 * 2 * 2 * 3
    assert all(isinstance(r, RunSpec) for r in runs)
    key = [(r.grid["jammers[0].power_dbm"], r.grid["swarm.size"], r.controller, r.seed) for r in runs]
    expected = [(p, n, c, s) for p in (0, 5, 10) for n in (8, 16) for c in ("mb1", "mb3") for s in (0, 1, 2)]
    assert key == expected
    for r in runs:
        assert r.scenario.jammers[0].power_dbm == r.grid["jammers[0].power_dbm"]
        assert r.scenario.swarm.size == r.grid["swarm.size"]
        assert Path(r.scenario_path) == (tmp_path / "env.yaml")
    assert len({scenario_hash(r.scenario) for r in runs}) == 6
    assert study.expand() == runs  # deterministic


def test_no_grid_and_explicit_seeds(tmp_path: Path) -> None:
    """Without a grid each run uses the base scenario unchanged; an explicit seed list is kept in order."""
    study = load_study(_study(tmp_path, seeds=[7, 3, 11]))
    runs = study.expand()
    assert [(r.controller, r.seed) for r in runs] == [(c, s) for c in ("mb1", "mb3") for s in (7, 3, 11)]
    base = parse_scenario(_base())
    assert all(r.scenario == base and r.grid == {} for r in runs)


def test_scenarios_list(tmp_path: Path) -> None:
    """`scenarios:` expands scenarios × controllers × seeds, scenario-major, paths relative to the study file."""
    for i in range(3):
        d = _base()
        d["name"] = f"env-{i}"
        _write(tmp_path / "designed" / f"env-{i}.yaml", d)
    path = _write(tmp_path / "studies" / "exp1.yaml", {
        "study": "exp1", "scenarios": [f"../designed/env-{i}.yaml" for i in range(3)],
        "controllers": ["mb1", "mb2", "rhgn"], "seeds": 2,
    })
    runs = load_study(path).expand()
    assert len(runs) == 3 * 3 * 2
    assert [r.scenario.name for r in runs[::6]] == ["env-0", "env-1", "env-2"]
    assert [Path(r.scenario_path).name for r in runs[:6]] == ["env-0.yaml"] * 6
    assert [(r.controller, r.seed) for r in runs[:6]] == [(c, s) for c in ("mb1", "mb2", "rhgn") for s in (0, 1)]


def test_flow_style_grid_with_quoted_keys(tmp_path: Path) -> None:
    """In a YAML flow mapping a key with brackets must be quoted; then it works like block style."""
    _write(tmp_path / "env.yaml", BASE)
    path = _write(tmp_path / "s.yaml", (
        "study: q\nscenario: env.yaml\ncontrollers: [mb1]\nseeds: 1\n"
        'grid: {"jammers[1].power_dbm": [1, 2], radio.path_loss_exponent: [3.0]}\n'
    ))
    runs = load_study(path).expand()
    assert [(r.scenario.jammers[1].power_dbm, r.scenario.radio.path_loss_exponent) for r in runs] == [(1, 3), (2, 3)]


# ------------------------------------------------------------------------------ overrides


def test_apply_overrides_sets_keys_and_leaves_input_alone() -> None:
    """Dotted keys with indices set values, creating default sections; the input dict is not changed."""
    data = _base()
    out = apply_overrides(data, {
        "radio.path_loss_exponent": 3.0,
        "jammers[1].power_dbm": 15,
        "stages[1].traffic.B.out": 30,
        "stages[1].traffic.C.out": 70,
        "swarm.start": {"rect": [[5, 5], [15, 15]]},
        "stages[0].waypoints.C": [[50, 80], [50, 60]],
    }, "study.yaml")
    assert data == BASE
    sc = parse_scenario(out)
    assert sc.radio.path_loss_exponent == 3.0 and sc.jammers[1].power_dbm == 15
    assert sc.stages[1].traffic["B"].out == 30 and sc.stages[1].traffic["C"].out == 70
    assert sc.swarm.start.kind == "rect" and sc.stages[0].waypoints["C"] == ((50, 80), (50, 60))


BAD_OVERRIDES = [
    ({"radio.path_los_exponent": 3}, "study.yaml: grid.radio.path_los_exponent: unknown key 'path_los_exponent' "
                                     "(did you mean 'path_loss_exponent'?)"),
    ({"radoi.path_loss_exponent": 3}, "study.yaml: grid.radoi.path_loss_exponent: unknown key 'radoi' "
                                      "(did you mean 'radio'?)"),
    ({"jammers[3].power_dbm": 1}, "study.yaml: grid.jammers[3].power_dbm: index 3 out of range (2 jammers)"),
    ({"walls[0].attenuation_db": 1}, "study.yaml: grid.walls[0].attenuation_db: index 0 out of range (0 walls)"),
    ({"jammers.power_dbm": 1}, "study.yaml: grid.jammers.power_dbm: jammers is a list: index it, e.g. jammers[0].power_dbm"),
    ({"swarm[0]": 1}, "study.yaml: grid.swarm[0]: swarm is a mapping, not a list"),
    ({"rhgn.model.x": 1}, "study.yaml: grid.rhgn.model.x: rhgn.model holds a single value, not a mapping"),
    ({"a..b": 1}, "study.yaml: grid.a..b: not a key path"),
    ({"swarm.size": 0}, "study.yaml: grid.swarm.size: must be an integer from 1 to 10000, got 0"),
    ({"jammers[0].power_dbm": "loud"}, "study.yaml: grid.jammers[0].power_dbm: must be a number, got 'loud'"),
    ({"stages[0].traffic.B.in": 120}, "study.yaml: grid.stages[0].traffic.B.in: 120 is above 100"),
    ({"stages[1].traffic.B.ot": 5}, "study.yaml: grid.stages[1].traffic.B.ot: unknown key 'ot' (did you mean 'out'?)"),
    ({"radio.shadowing": "link"}, "study.yaml: grid.radio.shadowing: must be 'per_transmission' or 'per_link', got 'link'"),
    ({"arena.width": 10}, "study.yaml: grid.arena.width=10: nodes[1].position: [90, 10] is outside the arena"),
    ({"stages[0].traffic.A.out": 50},
     "study.yaml: grid.stages[0].traffic.A.out=50: stages[0].traffic: out percentages sum to 50"),
    ({"stages[0].traffic.D.in": 5}, "study.yaml: grid.stages[0].traffic.D.in=5: stages[0].traffic.D: 'D' is not a node"),
]


@pytest.mark.parametrize(("overrides", "expected"), BAD_OVERRIDES, ids=[next(iter(o)) for o, _ in BAD_OVERRIDES])
def test_bad_override_gives_one_line_error(overrides: dict[str, Any], expected: str) -> None:
    """A bad key, index or value names the study file and grid.<key> in one line."""
    with pytest.raises(StudyError, match=re.escape(expected)) as info:
        apply_overrides(_base(), overrides, "study.yaml")
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ScenarioError) and isinstance(info.value, DesimError)


def test_bad_grid_value_in_a_study_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """expand() reports the first bad grid value with the study file; `validate` prints it and exits 2."""
    path = _study(tmp_path, grid={"swarm.size": [8, -1]})
    with pytest.raises(StudyError, match=re.escape(f"{path}: grid.swarm.size: must be an integer from 1 to 10000, got -1")):
        load_study(path).expand()
    assert main(["validate", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"{path}: grid.swarm.size: must be an integer from 1 to 10000, got -1\n"
    good = _study(tmp_path, grid={"swarm.size": [8, 16]})
    assert main(["validate", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: ok\n"


def test_error_in_one_of_several_scenarios_names_it(tmp_path: Path) -> None:
    """With a scenarios list, an override error says which scenario it arose in."""
    _write(tmp_path / "a.yaml", BASE)
    one_jammer = _base()
    one_jammer["jammers"] = one_jammer["jammers"][:1]
    one_jammer["stages"][1]["jammers_active"] = []
    _write(tmp_path / "b.yaml", one_jammer)
    path = _write(tmp_path / "s.yaml", {
        "study": "s", "scenarios": ["a.yaml", "b.yaml"], "controllers": ["mb1"], "seeds": 1,
        "grid": {"jammers[1].power_dbm": [3]},
    })
    with pytest.raises(StudyError, match=re.escape("grid.jammers[1].power_dbm: index 1 out of range (1 jammers) "
                                                   "(in scenario ")) as info:
        load_study(path).expand()
    assert str(info.value).endswith("b.yaml)")


# ------------------------------------------------------------------------------ study file


BAD_STUDIES = [
    ({"scenarios": ["../env.yaml"]}, "study.yaml: give either scenario (one file) or scenarios (a list of files)"),
    ({"controllers": []}, "controllers: must have at least 1 entry, got 0"),
    ({"controllers": ["mb1", "mb1"]}, "controllers: 'mb1' is listed twice"),
    ({"seeds": 0}, "seeds: a seed count must be >= 1, got 0"),
    ({"seeds": [1, -2]}, "seeds: seeds[1] must be an integer 0..2**63-1, got -2"),
    ({"seeds": [1, 1]}, "seeds: seed 1 is listed twice"),
    ({"seeds": "many"}, "seeds: must be a count (e.g. 20 for seeds 0..19) or a non-empty list of seeds, got 'many'"),
    ({"grid": {"swarm.size": 16}}, "grid.swarm.size: must be a list, got 16"),
    ({"grid": {"swarm.size": []}}, "grid.swarm.size: must have at least 1 entry, got 0"),
    ({"grid": {"swarm..size": [1]}}, "grid.swarm..size: 'swarm..size' is not a key path"),
    ({"controller": ["mb1"]}, "controller: unknown key (did you mean 'controllers'?)"),
    ({"study": "has space"}, "study: must start with a letter or digit"),
]


@pytest.mark.parametrize(("change", "expected"), BAD_STUDIES, ids=[str(c) for c, _ in BAD_STUDIES])
def test_bad_study_file(tmp_path: Path, change: dict[str, Any], expected: str) -> None:
    """Study-file schema errors are one line naming the study file and key."""
    path = _study(tmp_path, **change)
    with pytest.raises(StudyError, match=re.escape(expected)) as info:
        load_study(path).expand()
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_missing_scenario_file(tmp_path: Path) -> None:
    """A scenario path that does not exist names the study file and the key."""
    path = _write(tmp_path / "s.yaml", {"study": "s", "scenario": "nope.yaml", "controllers": ["mb1"], "seeds": 1})
    with pytest.raises(StudyError, match=re.escape(f"{path}: scenario: scenario file not found: ")):
        load_study(path).expand()


def test_bad_base_scenario_names_the_scenario_file(tmp_path: Path) -> None:
    """An invalid base scenario is reported against its own file, as `validate` would."""
    _write(tmp_path / "env.yaml", {**BASE, "steps": -1})
    path = _write(tmp_path / "s.yaml", {"study": "s", "scenario": "env.yaml", "controllers": ["mb1"], "seeds": 1})
    with pytest.raises(ScenarioError, match=re.escape(f"{tmp_path / 'env.yaml'}: steps: must be an integer from 1 to 10000000")):
        load_study(path).expand()


def test_parse_study_resolves_against_base_dir(tmp_path: Path) -> None:
    """parse_study resolves scenario paths against the given directory."""
    _write(tmp_path / "env.yaml", BASE)
    study = parse_study({"study": "s", "scenario": "env.yaml", "controllers": ["mb2"], "seeds": [4]},
                        source="inline", base_dir=str(tmp_path))
    assert study.scenario_paths == (str(tmp_path / "env.yaml"),)
    [run] = study.expand()
    assert (run.controller, run.seed, run.grid) == ("mb2", 4, {})


def test_index_into_a_mapping_that_is_present() -> None:
    """Indexing a mapping the base file does contain is reported the same way as one it omits."""
    data = {**_base(), "radio": {"tx_power_dbm": 10}}
    with pytest.raises(StudyError, match=re.escape("study.yaml: grid.radio[0]: radio is a mapping, not a list")):
        apply_overrides(data, {"radio[0]": 1}, "study.yaml")
