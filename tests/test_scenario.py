"""Tests of desim/scenario/schema.py and desim/scenario/errors.py: schema, defaults, one-line errors,
canonical form and hash."""

from __future__ import annotations

import copy
import pickle
import re
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from desim.cli import main
from desim.errors import DesimError
from desim.scenario.schema import Scenario, ScenarioError, NodeTraffic
from desim.scenario.loading import dump_scenario, load_scenario, parse_scenario, scenario_hash, scenario_to_dict

VALID: dict[str, Any] = {
    "name": "tiny",
    "nodes": [{"id": "source", "position": [20, 50]}, {"id": "sink", "position": [80, 50]}],
    "walls": [{"start": [40, 30], "end": [40, 70], "attenuation_db": 5}],
    "jammers": [{"id": "j1", "position": [50, 50], "power_dbm": 10}],
    "stages": [{"packets": 100, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}],
}


def _valid() -> dict[str, Any]:
    return copy.deepcopy(VALID)


def _with(mutate: Callable[[dict[str, Any]], None]) -> str:
    d = _valid()
    mutate(d)
    return yaml.safe_dump(d, sort_keys=False)


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """A mutation that sets a dotted/indexed key (tests only; the real overrides live in study.py)."""
    tokens = [int(t) if t.isdigit() else t for t in re.findall(r"[^.\[\]]+", path)]

    def mutate(d: dict[str, Any]) -> None:
        cur: Any = d
        for t in tokens[:-1]:
            cur = cur.setdefault(t, {}) if isinstance(t, str) else cur[t]
        cur[tokens[-1]] = value

    return mutate


def _drop(key: str) -> Callable[[dict[str, Any]], None]:
    return lambda d: d.pop(key)


# (id, file text or None for "no file", expected message after "FILE: ")
BAD: list[tuple[str, str | None, str]] = [
    ("unknown-key", _with(_set("radio.path_los_exponent", 3)),
     "radio.path_los_exponent: unknown key (did you mean 'path_loss_exponent'?)"),
    ("unknown-top-key", _with(_set("stepz", 3)), "stepz: unknown key (did you mean 'steps'?)"),
    ("wrong-type", _with(_set("steps", "many")), "steps: must be an integer from 1 to 10000000, got 'many'"),
    ("bool-for-number", _with(_set("radio.tx_power_dbm", True)), "radio.tx_power_dbm: must be a number, got true"),
    ("negative-size", _with(_set("swarm.size", -3)), "swarm.size: must be an integer from 1 to 10000, got -3"),
    ("fractional-int", _with(_set("swarm.buffer", 2.5)), "swarm.buffer: must be an integer from 1 to 100000, got 2.5"),
    ("negative-attenuation", _with(_set("walls.0.attenuation_db", -5)),
     "walls[0].attenuation_db: must be a number >= 0, got -5"),
    ("percent-above-100", _with(_set("stages.0.traffic.sink.in", 120)), "stages[0].traffic.sink.in: 120 is above 100"),
    ("bad-literal", _with(_set("radio.shadowing", "perlink")),
     "radio.shadowing: must be 'per_transmission' or 'per_link', got 'perlink' (did you mean 'per_link'?)"),
    ("bad-point", _with(_set("nodes.0.position", [1, 2, 3])),
     "nodes[0].position: must be a point [x, y] in metres, got [1, 2, 3]"),
    ("traffic-sum", _with(_set("stages.0.traffic.source.out", 50)),
     "stages[0].traffic: out percentages sum to 50; they must sum to 100 (within 1)"),
    ("traffic-not-a-node", _with(_set("stages.0.traffic.relay", {"in": 0})),
     "stages[0].traffic.relay: 'relay' is not a node (nodes: source, sink)"),
    ("own-destination", _with(_set("stages.0.traffic", {"source": {"out": 100, "in": 100}, "sink": {}})),
     "stages[0].traffic.source: 'source' sends packets (out 100) but no other node receives any (in > 0)"),
    ("waypoint-unknown-node", _with(_set("stages.0.waypoints", {"ghost": [[1, 1]]})),
     "stages[0].waypoints.ghost: 'ghost' is not a node (nodes: source, sink)"),
    ("waypoint-outside", _with(_set("stages.0.waypoints", {"sink": [[80, 50], [80, 150]]})),
     "stages[0].waypoints.sink[1]: [80, 150] is outside the arena (x 0..100, y 0..100 m)"),
    ("jammers-active-unknown", _with(_set("stages.0.jammers_active", ["j9"])),
     "stages[0].jammers_active[0]: 'j9' is not a jammer (jammers: j1)"),
    ("node-outside-arena", _with(_set("nodes.1.position", [120, 50])),
     "nodes[1].position: [120, 50] is outside the arena (x 0..100, y 0..100 m)"),
    ("jammer-outside-arena", _with(_set("jammers.0.position", [50, -1])),
     "jammers[0].position: [50, -1] is outside the arena"),
    ("start-outside-arena", _with(_set("swarm.start", {"center": [3, 50], "radius": 5})),
     "swarm.start: the start disc (center [3, 50], radius 5 m) reaches outside the arena"),
    ("start-rect-outside", _with(_set("swarm.start", {"rect": [[90, 10], [110, 20]]})),
     "swarm.start: the start rect [[90, 10], [110, 20]] reaches outside the arena"),
    ("start-inside-wall-box", _with(_set("swarm.start", {"rect": [[39.9, 40], [40.1, 60]]})),
     "swarm.start: no room to start: the start region lies entirely within collision_radius 0.2 m of walls or the arena's edge"),
    ("start-both-forms", _with(_set("swarm.start", {"center": [15, 50], "radius": 5, "rect": [[1, 1], [2, 2]]})),
     "swarm.start: give either center and radius, or rect, not both"),
    ("zero-length-wall", _with(_set("walls.0.end", [40, 30])),
     "walls[0]: zero-length wall: start and end are both [40, 30]"),
    ("zero-length-polyline", _with(_set("walls", [{"polyline": [[1, 1], [5, 1], [5, 1]], "attenuation_db": 5}])),
     "walls[0].polyline[2]: zero-length segment: [5, 1] repeats polyline[1]"),
    ("duplicate-node-id", _with(lambda d: d["nodes"].append({"id": "sink", "position": [1, 1]})),
     "nodes[2].id: duplicate node id 'sink' (also nodes[1])"),
    ("duplicate-jammer-id", _with(lambda d: d["jammers"].append({"id": "j1", "position": [1, 1], "power_dbm": 0})),
     "jammers[1].id: duplicate jammer id 'j1' (also jammers[0])"),
    ("missing-name", _with(_drop("name")), "name: required key is missing"),
    ("misspelt-name", _with(lambda d: d.update(nmae=d.pop("name"))), "nmae: unknown key (did you mean 'name'?)"),
    ("bad-name", _with(_set("name", "my env")), "name: must start with a letter or digit"),
    ("one-node", _with(lambda d: d["nodes"].pop()), "nodes: must have at least 2 entries, got 1"),
    ("no-stages", _with(_set("stages", [])), "stages: must have at least 1 entry, got 0"),
    ("stage-not-mapping", _with(_set("stages", [None])), "stages[0]: must be a mapping, got null"),
    ("nan", _with(_set("step_seconds", float("nan"))), "step_seconds: must be a finite number, got nan"),
    # libyaml's wording (desim reads with it where PyYAML has it), else the pure Python parser's
    ("yaml-syntax", "name: x\nradio: {tx_power_dbm: 3\n",
     f"line 3: YAML syntax error: {'did not find ' if yaml.__with_libyaml__ else ''}expected ',' or '}}'"),
    ("yaml-duplicate-key", "name: x\nname: y\n", "line 2: YAML syntax error: duplicate key 'name'"),
    ("not-a-mapping", "- name: x\n- name: y\n", "top level must be a mapping of keys, got a list"),
    ("empty-file", "", "file is empty (expected a mapping of keys)"),
    ("missing-file", None, "file not found"),
]


def _write(tmp_path: Path, case: str, text: str | None) -> Path:
    path = tmp_path / f"{case}.yaml"
    if text is not None:
        path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("case", "text", "expected"), BAD, ids=[b[0] for b in BAD])
def test_bad_file_gives_one_line_error(tmp_path: Path, case: str, text: str | None, expected: str) -> None:
    """Every bad file raises ScenarioError whose one-line message is 'FILE: key.path: rule'."""
    path = _write(tmp_path, case, text)
    with pytest.raises(ScenarioError, match=re.escape(expected)) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    assert isinstance(info.value, DesimError)


# The categories checked through a real `python -m desim validate` subprocess. Interpreter start-up
# (importing desim) dominates, so every category goes through one batch call, a few through a call
# of their own, and every case also through desim.cli.main.main in-process.
CLI_CASES = [
    "unknown-key", "wrong-type", "negative-size", "traffic-sum", "traffic-not-a-node",
    "waypoint-unknown-node", "jammers-active-unknown", "node-outside-arena", "start-outside-arena",
    "start-inside-wall-box", "zero-length-wall", "yaml-syntax", "not-a-mapping", "missing-name",
    "duplicate-node-id", "missing-file",
]
_BY_ID = {b[0]: b for b in BAD}


def _validate(*paths: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "desim", "validate", *map(str, paths)], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize("case", ["unknown-key", "traffic-sum", "yaml-syntax", "missing-file"])
def test_bad_file_on_the_command_line(tmp_path: Path, case: str) -> None:
    """`python -m desim validate FILE` exits 2 and prints exactly the error line on stderr, no traceback."""
    path = _write(tmp_path, case, _BY_ID[case][1])
    proc = _validate(path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{path}: ") and _BY_ID[case][2] in lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_every_category_on_the_command_line(tmp_path: Path) -> None:
    """One `validate` over one bad file per category: exit 2, exactly one stderr line per file, in order."""
    paths = [_write(tmp_path, case, _BY_ID[case][1]) for case in CLI_CASES]
    proc = _validate(*paths)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == len(CLI_CASES), proc.stderr
    for case, path, line in zip(CLI_CASES, paths, lines):
        assert line.startswith(f"{path}: ") and _BY_ID[case][2] in line, (case, line)


@pytest.mark.parametrize(("case", "text", "expected"), BAD, ids=[b[0] for b in BAD])
def test_bad_file_through_cli_main(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, text: str | None, expected: str
) -> None:
    """desim.cli.main.main(['validate', FILE]) returns 2 with one stderr line for every bad case."""
    path = _write(tmp_path, case, text)
    assert main(["validate", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"{path}: {err.split(': ', 1)[1]}" and err.count("\n") == 1
    assert expected in err


def test_validate_good_and_bad_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`validate` prints 'FILE: ok' for good files, an error line for bad ones, and exits 2 if any is bad."""
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(VALID))
    bad = tmp_path / "bad.yaml"
    bad.write_text(_with(_set("swarm.size", 0)))
    assert main(["validate", str(good)]) == 0
    assert capsys.readouterr() == (f"{good}: ok\n", "")
    both = _validate(good, bad)
    assert both.returncode == 2
    assert both.stdout == f"{good}: ok\n"
    assert both.stderr == f"{bad}: swarm.size: must be an integer from 1 to 10000, got 0\n"


def test_defaults_are_filled_as_designed() -> None:
    """Keys left out take the documented defaults (docs/scenario-reference.md)."""
    sc = parse_scenario(_valid())
    assert (sc.label, sc.description, sc.seed, sc.steps, sc.step_seconds) == (None, "", 0, 50000, 0.1)
    assert (sc.arena.width, sc.arena.height) == (100.0, 100.0)
    r = sc.radio
    assert (r.tx_power_dbm, r.path_loss_exponent, r.reference_distance_m, r.reference_loss_db) == (12, 2.5, 1.0, 40.05)
    assert (r.shadowing_sigma_db, r.shadowing, r.noise_floor_dbm, r.sensitivity_dbm) == (3.0, "per_transmission", -100, -65)
    assert (r.snir_threshold_db, r.carrier_sense_dbm, r.backoff_slots) == (10, -68, 16)
    s = sc.swarm
    assert (s.size, s.max_speed, s.buffer, s.lidar_range, s.collision_radius) == (8, 0.22, 10, 4.0, 0.2)
    assert s.start.kind == "circle" and s.start.center == (15.0, 50.0) and s.start.radius == 5.0
    assert sc.node_speed == 0.11 and sc.controller == "mb1"
    assert sc.stages[0].jammers_active == () and sc.stages[0].waypoints == {}
    assert sc.stages[0].traffic["sink"] == NodeTraffic(**{"in": 100}) and sc.stages[0].traffic["sink"].out == 0
    # mode None: the model file's own recall mode
    assert (sc.rhgn.model, sc.rhgn.mode, sc.rhgn.initial_behaviour) == (None, None, "mb1")
    assert (sc.rhgn.share_every, sc.rhgn.select_every, sc.rhgn.share) == (10, 500, "beacon")
    d = _valid()
    del d["stages"][0]["packets"]
    assert parse_scenario(d).stages[0].packets == 1000


def test_label_number_becomes_string(tmp_path: Path) -> None:
    """`label: 1.1` in YAML (a float) is the label "1.1"; ids written as numbers become strings."""
    path = tmp_path / "env.yaml"
    path.write_text(yaml.safe_dump(VALID) + "label: 1.1\n")
    assert load_scenario(path).label == "1.1"
    d = _valid()
    d["nodes"][0]["id"] = 1
    d["stages"][0]["traffic"] = {1: {"out": 100}, "sink": {"in": 100}}
    assert parse_scenario(d).node_ids == ("1", "sink")


def test_accessors() -> None:
    """wall_segments expands polylines; node_ids and total_packets follow the file."""
    d = _valid()
    d["walls"].append({"polyline": [[55, 30], [55, 70], [60, 70]], "attenuation_db": 100})
    d["stages"].append({"packets": 50, "traffic": {"source": {"in": 100}, "sink": {"out": 100}}})
    sc = parse_scenario(d)
    segs, att = sc.wall_segments()
    assert segs.shape == (3, 2, 2) and att.shape == (3,)
    np.testing.assert_array_equal(segs[1], [[55, 30], [55, 70]])
    np.testing.assert_array_equal(segs[2], [[55, 70], [60, 70]])
    np.testing.assert_array_equal(att, [5, 100, 100])
    assert sc.node_ids == ("source", "sink") and sc.jammer_ids == ("j1",)
    assert sc.total_packets == 150
    d["walls"] = []
    segs, att = parse_scenario(d).wall_segments()
    assert segs.shape == (0, 2, 2) and att.shape == (0,)


def test_traffic_tolerance_accepts_thirds() -> None:
    """33/33/33 is accepted (sums within 1 of 100); 33/33 is not."""
    d = _valid()
    d["nodes"].append({"id": "c", "position": [50, 80]})
    d["stages"][0]["traffic"] = {n: {"out": 33, "in": 33} for n in ("source", "sink", "c")}
    parse_scenario(d)
    del d["stages"][0]["traffic"]["c"]
    with pytest.raises(ScenarioError, match=r"out percentages sum to 66"):
        parse_scenario(d)


def test_start_inside_closed_room_is_fine() -> None:
    """A start region enclosed by walls (a room) is valid: only the walls' collision band is blocked."""
    d = _valid()
    d["walls"] = [{"polyline": [[5, 40], [25, 40], [25, 60], [5, 60], [5, 40]], "attenuation_db": 100}]
    sc = parse_scenario(d)
    assert sc.free_start_region().area > 0.9 * sc.start_region().area


def test_start_region_check_grows_only_the_walls_near_the_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """The free start region is the start disc less a 2r band around each wall near it, and walls
    far from the start are never grown (so hundreds of crossing walls elsewhere cost nothing)."""
    import math

    import shapely

    d = _valid()
    d["swarm"] = {"start": {"center": [15, 50], "radius": 5}, "collision_radius": 0.2}
    d["walls"] = [{"start": [15, 40], "end": [15, 60], "attenuation_db": 5}]
    one = parse_scenario(copy.deepcopy(d)).free_start_region()
    # A 0.4 m band along a 10 m diameter leaves the disc less 4 m^2 (within the polygon
    # approximation of the circle).
    assert one.area == pytest.approx(math.pi * 25 - 0.4 * 10, rel=5e-3)
    rng = np.random.default_rng(1)
    d["walls"] += [{"start": rng.uniform(60, 100, 2).tolist(), "end": rng.uniform(60, 100, 2).tolist(),
                    "attenuation_db": 5} for _ in range(300)]
    grown: list[int] = []
    real = shapely.buffer
    monkeypatch.setattr(shapely, "buffer", lambda g, r, **kw: (
        grown.append(len(g)) if isinstance(g, np.ndarray) else None) or real(g, r, **kw))
    many = parse_scenario(d).free_start_region()
    assert grown and max(grown) == 1          # only the wall through the start was grown
    assert many.equals_exact(one, 0.0)


def test_round_trip_and_dump(tmp_path: Path) -> None:
    """dict -> model -> dict is stable, the dict is plain data, and dump/load gives an equal model."""
    d = _valid()
    d["walls"].append({"polyline": [[55, 30], [55, 70]], "attenuation_db": 5})
    d["swarm"] = {"start": {"rect": [[10, 40], [20, 60]]}}
    d["label"] = 1.2
    sc = parse_scenario(d)
    plain = scenario_to_dict(sc)
    assert yaml.safe_load(yaml.safe_dump(plain)) == plain
    assert parse_scenario(plain) == sc
    assert scenario_to_dict(parse_scenario(plain)) == plain
    assert plain["stages"][0]["traffic"]["sink"] == {"out": 0.0, "in": 100.0}
    assert plain["swarm"]["start"] == {"rect": [[10.0, 40.0], [20.0, 60.0]]}
    assert plain["walls"][0] == {"start": [40.0, 30.0], "end": [40.0, 70.0], "attenuation_db": 5.0}
    path = tmp_path / "out.yaml"
    dump_scenario(sc, path)
    assert load_scenario(path) == sc
    assert list(tmp_path.iterdir()) == [path]


def test_hash_is_stable_and_sensitive() -> None:
    """The hash ignores how a file was written (defaults, 20 vs 20.0) and changes with any value."""
    a = parse_scenario(_valid())
    explicit = scenario_to_dict(a)
    assert scenario_hash(parse_scenario(explicit)) == scenario_hash(a)
    assert re.fullmatch(r"[0-9a-f]{64}", scenario_hash(a))
    changed = _valid()
    changed["jammers"][0]["power_dbm"] = 11
    assert scenario_hash(parse_scenario(changed)) != scenario_hash(a)


def test_models_are_frozen_and_errors_pickle() -> None:
    """A Scenario cannot be changed in place; a ScenarioError survives pickling (worker processes)."""
    sc = parse_scenario(_valid())
    with pytest.raises(Exception):
        sc.steps = 3  # type: ignore[misc]
    err = ScenarioError("env.yaml", "swarm.size", "must be an integer >= 1, got 0")
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) and again.path == "swarm.size"


def test_programmatic_construction_is_checked() -> None:
    """Scenario.model_validate applies the same cross-reference rules as parse_scenario."""
    d = _valid()
    d["stages"][0]["jammers_active"] = ["nope"]
    with pytest.raises(ValueError, match="is not a jammer"):
        Scenario.model_validate(d)


# ---------------------------------------------------------------- property test: mutations

_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
_VALUES = st.one_of(_SCALARS, st.lists(_SCALARS, max_size=3), st.lists(st.lists(_SCALARS, max_size=3), max_size=3),
                    st.dictionaries(st.text(max_size=5), _SCALARS, max_size=2))


def _places(d: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path in nested data, containers included."""
    out = [prefix] if prefix else []
    if isinstance(d, dict):
        for k, v in d.items():
            out += _places(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out += _places(v, prefix + (i,))
    return out


_FULL = scenario_to_dict(parse_scenario(VALID))
_PLACES = _places(_FULL)


@st.composite
def _mutated(draw: st.DrawFn) -> dict[str, Any]:
    d = copy.deepcopy(_FULL)
    for _ in range(draw(st.integers(1, 3))):
        place = draw(st.sampled_from(_PLACES))
        parent: Any = d
        try:
            for k in place[:-1]:
                parent = parent[k]
            key = place[-1]
            parent[key]  # the place may have gone in an earlier mutation
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, (dict, list)):
            continue  # an earlier mutation made a container a string: nothing to edit in it
        action = draw(st.sampled_from(["delete", "change", "add"]))
        if action == "delete":
            del parent[key]
        elif action == "change":
            parent[key] = draw(_VALUES)
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(_VALUES)
        else:
            parent.append(draw(_VALUES))
    return d


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_mutations_load_or_raise_scenario_error(data: dict[str, Any]) -> None:
    """Any mutation of a valid scenario either validates or raises a one-line ScenarioError."""
    try:
        sc = parse_scenario(data, source="m.yaml")
    except ScenarioError as exc:
        assert str(exc).startswith("m.yaml: ") and "\n" not in str(exc)
    else:
        assert parse_scenario(scenario_to_dict(sc)) == sc
