"""Hostile input, outputs that cannot be written, run identity, signals and permissions: each
case ends in one line and exit status 2 (or the documented status), and nothing already written
is lost. One test (or a few) per case; the names say what they protect."""

from __future__ import annotations

import copy
import io
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

import desim
from desim.core import runner
from desim.cli import main
from desim.errors import DesimError
from desim.record.results import remove_orphans, run_id, write_run
from desim.scenario.schema import ScenarioError
from desim.scenario.loading import load_scenario, parse_scenario, read_mapping
from desim.scenario.errors import _show
from desim.scenario.study import StudyError, load_study
from desim.experiments.sweep import run_specs
from desim.experiments.directory import rebuild_summary, study_digest, summary_table

BASE: dict[str, Any] = {
    "name": "t",
    "steps": 200,
    "nodes": [{"id": "source", "position": [20, 50]}, {"id": "sink", "position": [80, 50]}],
    "stages": [{"packets": 100, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}],
}
BASE_TEXT = yaml.safe_dump(BASE, sort_keys=False)


def _write(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _bomb(levels: int = 9) -> str:
    """Nine anchors of nine aliases each: 9**levels values from a few hundred bytes."""
    parts = ["&a0 [" + ", ".join(["lol"] * 9) + "]"]
    parts += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def _study(tmp_path: Path, scenario: dict[str, Any] | None = None, name: str = "s", **keys: Any) -> Path:
    _write(tmp_path / "env.yaml", scenario or BASE)
    data = {"study": name, "scenario": "env.yaml", "controllers": ["mb1"], "seeds": 1, **keys}
    return _write(tmp_path / f"{name}.yaml", data)


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err, err
    return err


# ------------------------------------------------------------ 1, 10: YAML bombs and nesting


@pytest.mark.parametrize("where", ["unknown key", "value", "key", "study seeds", "study grid"])
def test_alias_bomb_is_refused_before_it_expands(tmp_path: Path, where: str) -> None:
    """9**9 values from 600 bytes are refused at reading, wherever the alias sits (a hang or
    an out-of-memory would fail this test by never finishing)."""
    b = _bomb()
    if where == "unknown key":
        text, reader = BASE_TEXT + f"extra: {b}\n", load_scenario
    elif where == "value":
        text, reader = BASE_TEXT.replace("name: t", f"name: t\ndescription: {b}"), load_scenario
    elif where == "key":
        text, reader = BASE_TEXT + f"? {b}\n: 1\n", load_scenario
    else:
        _write(tmp_path / "env.yaml", BASE)
        tail = f"seeds: {b}\n" if where == "study seeds" else \
            f"seeds: 1\ngrid: {{radio.path_loss_exponent: {b}}}\n"
        text, reader = "study: s\nscenario: env.yaml\ncontrollers: [mb1]\n" + tail, load_study
    path = _write(tmp_path / "f.yaml", text)
    with pytest.raises(ScenarioError, match=r"aliases expand this value to more than 1,000,000"):
        reader(path)


def test_bomb_in_validate_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "bomb.yaml", BASE_TEXT + f"extra: {_bomb()}\n")
    err = _one_line_exit_2(["validate", str(path)], capsys)
    assert err.startswith(f"{path}: line ") and "docs/scenario-reference.md#limits" in err


def test_deep_nesting_is_a_limit_not_a_recursion_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "deep.yaml", BASE_TEXT + "description: " + "[" * 400 + "]" * 400 + "\n")
    err = _one_line_exit_2(["validate", str(path)], capsys)
    assert "nested more than 32 levels deep" in err


def test_recursive_alias_and_alias_count_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="refers to the value that contains it"):
        read_mapping(_write(tmp_path / "r.yaml", "name: t\nextra: &x [1, *x]\n"))
    many = "name: t\nv: &v 1\nextra: [" + ", ".join(["*v"] * 1001) + "]\n"
    with pytest.raises(ScenarioError, match="more than 1000 alias uses"):
        read_mapping(_write(tmp_path / "m.yaml", many))
    # Ordinary anchors (a few reused blocks) are fine.
    fine = BASE_TEXT + "description: &d hello\n"
    assert read_mapping(_write(tmp_path / "ok.yaml", fine))["description"] == "hello"


def test_file_above_the_size_limit_is_refused_unread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import desim.scenario.loading as scen

    monkeypatch.setattr(scen, "MAX_YAML_BYTES", 100)
    with pytest.raises(ScenarioError, match="file is larger than"):
        read_mapping(_write(tmp_path / "big.yaml", BASE_TEXT + "#" * 200 + "\n"))


def test_error_values_are_shown_in_bounded_text() -> None:
    """The message shows at most 60 characters of any value, however large or deep."""
    huge: Any = ["lol"] * 9
    for _ in range(6):
        huge = [huge] * 9
    deep: Any = 1
    for _ in range(500):
        deep = [deep]
    for value in (huge, deep, list(range(10**6)), 10**5000, "x" * 10**6):
        text = _show(value)
        assert 0 < len(text) <= 60


# ----------------------------------------------------------------- 2: outputs checked first


def _no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*a: Any, **k: Any) -> None:
        raise AssertionError("simulated although the output cannot be written")

    monkeypatch.setattr(runner, "run", refuse)


def test_run_into_a_file_fails_before_simulating(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    scen = _write(tmp_path / "t.yaml", BASE)
    afile = _write(tmp_path / "afile", "x\n")
    _no_simulation(monkeypatch)
    err = _one_line_exit_2(["run", str(scen), "--out", str(afile)], capsys)
    assert err == f"--out: {afile}: exists and is not a directory"
    err = _one_line_exit_2(["run", str(scen), "--out", str(afile / "sub")], capsys)
    assert err.startswith(f"--out: {afile / 'sub'}: ")


def test_run_into_an_unwritable_directory_fails_before_simulating(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """A directory where no file can be created (read-only, or full): the write probe fails,
    so the run is refused before it starts. The probe's failure is injected, because root (as
    CI runs) may write into a 0555 directory."""
    import tempfile

    scen = _write(tmp_path / "t.yaml", BASE)
    out = tmp_path / "ro"
    out.mkdir()
    _no_simulation(monkeypatch)

    def denied(*a: Any, **k: Any) -> Any:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    err = _one_line_exit_2(["run", str(scen), "--out", str(out)], capsys)
    assert err == f"--out: {out}: cannot write there (Permission denied)"


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root bypasses directory permissions; the probe is tested by injection above")
def test_run_into_a_read_only_directory_fails_before_simulating(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    scen = _write(tmp_path / "t.yaml", BASE)
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    _no_simulation(monkeypatch)
    try:
        err = _one_line_exit_2(["run", str(scen), "--out", str(out)], capsys)
    finally:
        out.chmod(0o755)
    assert "cannot write there" in err


def test_names_are_bounded_so_run_ids_fit_a_file_name() -> None:
    data = {**BASE, "name": "n" * 300}
    with pytest.raises(ScenarioError, match="name: must be at most 64 characters"):
        parse_scenario(data, "t.yaml")
    longest = run_id("n" * 64, "f" * 64, "c" * 200, 2**63 - 1, early_stop=False)
    assert len(longest.encode()) <= 255


@pytest.mark.parametrize("command", ["sweep", "render", "generate", "report"])
def test_other_commands_refuse_an_output_that_is_a_file(
        tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]) -> None:
    afile = _write(tmp_path / "afile", "x\n")
    scen = _write(tmp_path / "t.yaml", BASE)
    if command == "sweep":
        argv = ["sweep", str(_study(tmp_path)), "--out", str(afile), "--no-progress"]
    elif command == "render":
        argv = ["render", str(scen), "--out", str(afile / "x.png")]
    elif command == "generate":
        argv = ["generate", "--count", "1", "--out", str(afile)]
    else:
        from analysis.__main__ import main as analysis_main

        assert analysis_main(["report", str(tmp_path), "--out", str(afile)]) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"error: --out: {afile}: exists and is not a directory"
        return
    err = _one_line_exit_2(argv, capsys)
    assert str(afile) in err and "Traceback" not in err


# ---------------------------------------------------------------------- 3, 9: seed range


def test_seeds_outside_the_documented_range_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = _study(tmp_path, seeds=[2**63])
    with pytest.raises(StudyError, match=r"seeds: seeds\[0\] must be an integer 0..2\*\*63-1"):
        load_study(study)
    with pytest.raises(ScenarioError, match="seed: "):
        parse_scenario({**BASE, "seed": 2**63}, "t.yaml")
    scen = _write(tmp_path / "t.yaml", BASE)
    err = _one_line_exit_2(["run", str(scen), "--seed", "-1"], capsys)
    assert err == "--seed: -1 is not a seed (an integer 0..2**63-1)"
    with pytest.raises(DesimError, match="is not a seed"):
        desim.run(parse_scenario(BASE, "t.yaml"), "mb1", 2**70)
    # The top of the range is a seed like any other.
    assert load_study(_study(tmp_path, seeds=[2**63 - 1])).seeds == (2**63 - 1,)


def test_a_hand_edited_huge_seed_does_not_break_the_summary_or_the_report(tmp_path: Path) -> None:
    """summary.json files edited by hand (seed 2**70, {}) neither stop the summary from being
    rebuilt nor crash the report: those runs are listed as failed, with the reason."""
    from analysis.loading import load_experiment
    from analysis.report import report

    good = desim.run(parse_scenario({**BASE, "steps": 50}, "t.yaml"), "mb1", 0)
    out = tmp_path / "exp"
    write_run(good, out / "runs")
    big = json.loads(json.dumps(good.summary))
    big["seed"] = 2**70
    (out / "runs" / "big").mkdir()
    (out / "runs" / "big" / "summary.json").write_text(json.dumps(big))
    (out / "runs" / "empty").mkdir()
    (out / "runs" / "empty" / "summary.json").write_text("{}")
    table = rebuild_summary(out)
    assert len(table) == 3 and (out / "summary.parquet").is_file()
    exp = load_experiment(out)
    assert len(exp.runs) == 1
    reasons = dict(zip(exp.failed["run_id"], exp.failed["error"]))
    assert "is not an integer 0..2**63-1" in reasons["big"]
    assert reasons["empty"] == "summary.json: no 'scenario'"
    rep = report(out, tmp_path / "rep")
    assert len(rep.failed) == 2 and rep.markdown.is_file()


# -------------------------------------------------------------------- 4: overrides in the id


def test_a_shortened_run_does_not_replace_the_full_one(tmp_path: Path) -> None:
    sc = parse_scenario({**BASE, "steps": 300}, "t.yaml")
    full = write_run(desim.run(sc, "mb1", 0), tmp_path)
    short = write_run(desim.run(sc, "mb1", 0, steps=120), tmp_path)
    assert full != short and full.is_dir() and short.is_dir()
    stored = yaml.safe_load((short / "scenario.yaml").read_text())
    summary = json.loads((short / "summary.json").read_text())
    assert stored["steps"] == summary["T"] == 120
    assert yaml.safe_load((full / "scenario.yaml").read_text())["steps"] == 300
    everything = write_run(desim.run(sc, "mb1", 0, early_stop=False), tmp_path)
    assert everything.name == full.name + "-full"


# ---------------------------------------------------------------- 5: code version in runs


def test_version_changes_with_the_sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pkg = tmp_path / "fakepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(runner, "_RESULT_PACKAGES", ("fakepkg",))
    runner.source_digest.cache_clear()
    try:
        first = runner.version()
        (pkg / "__init__.py").write_text("X = 2\n")
        runner.source_digest.cache_clear()
        second = runner.version()
        (pkg / "notes.txt").write_text("docs do not count\n")
        runner.source_digest.cache_clear()
        third = runner.version()
    finally:
        runner.source_digest.cache_clear()
    assert first != second and second == third and second.split("+src.")[1] != ""


def _fake_old_version(out: Path) -> list[Path]:
    runs = sorted(p for p in (out / "runs").iterdir() if not p.name.startswith("."))
    for d in runs:
        rec = json.loads((d / "summary.json").read_text())
        rec["version"], rec["fitness"] = "0.0.1+src.000000000000", -7.0
        (d / "summary.json").write_text(json.dumps(rec))
    return runs


def test_runs_of_another_version_are_refused_kept_or_rerun(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path, {**BASE, "steps": 60}, seeds=2))
    out = tmp_path / "out"
    run_specs(study.expand(), out, workers=1, study=study.study)
    _fake_old_version(out)
    with pytest.raises(DesimError, match=r"2 of the 2 complete runs were made by another desim "
                                         r"version \(0.0.1\+src.000000000000; this is "):
        run_specs(study.expand(), out, workers=1, study=study.study)
    kept = run_specs(study.expand(), out, workers=1, study=study.study, stale="keep")
    assert len(kept.skipped) == 2 and (kept.summary["fitness"] == -7.0).all()
    again = run_specs(study.expand(), out, workers=1, study=study.study, stale="rerun")
    assert len(again.done) == 2 and (again.summary["fitness"] != -7.0).all()
    assert set(again.summary["version"]) == {runner.version()}


# ------------------------------------------------------------- 6: one study per directory


def test_another_study_is_refused_unless_added(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s1 = _study(tmp_path, {**BASE, "steps": 60}, name="s1", seeds=2)
    s2 = _study(tmp_path, {**BASE, "steps": 60}, name="s2", controllers=["mb3"], seeds=2)
    out = tmp_path / "out"
    assert main(["sweep", str(s1), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    assert "the directory holds 2 runs of study s1" in capsys.readouterr().out
    err = _one_line_exit_2(["sweep", str(s2), "--out", str(out), "--workers", "1", "--no-progress"], capsys)
    assert "holds the runs of study s1" in err and "--add" in err
    assert len(pd.read_parquet(out / "summary.parquet")) == 2
    # Fewer seeds of the same study are the same study; the summary says what it holds.
    assert main(["sweep", str(s1), "--out", str(out), "--seeds", "1", "--no-progress"]) == 0
    line = capsys.readouterr().out
    assert "1 runs: 0 done, 0 failed, 1 skipped" in line and "the directory holds 2 runs" in line
    assert main(["sweep", str(s2), "--out", str(out), "--add", "--workers", "1", "--no-progress"]) == 0
    assert "holds 4 runs of 2 studies (s1, s2)" in capsys.readouterr().out
    recorded = json.loads((out / "study.json").read_text())["studies"]
    assert [r["name"] for r in recorded] == ["s1", "s2"]


def test_a_directory_of_unrecorded_runs_counts_as_another_study(tmp_path: Path) -> None:
    study = load_study(_study(tmp_path, {**BASE, "steps": 60}))
    out = tmp_path / "out"
    run_specs(study.expand(), out, workers=1)   # a library call: no record
    with pytest.raises(DesimError, match="holds runs of no recorded study"):
        run_specs(study.expand(), out, workers=1, study="s")
    assert run_specs(study.expand(), out, workers=1, study="s", add=True).ok


def test_study_identity_ignores_the_seeds() -> None:
    from desim.experiments.tasks import RunOptions
    from desim.experiments.sweep import _tasks

    base = parse_scenario(BASE, "t.yaml")
    from desim.scenario.study import RunSpec

    def tasks(ctls: list[str], seeds: int) -> Any:
        return _tasks([RunSpec(base, "t.yaml", c, s) for c in ctls for s in range(seeds)],
                      Path("/tmp"), RunOptions())

    assert study_digest(tasks(["mb1"], 2)) == study_digest(tasks(["mb1"], 5))
    assert study_digest(tasks(["mb1"], 2)) != study_digest(tasks(["mb1", "mb2"], 2))


# --------------------------------------------------------------------- 7: controller names


def test_a_misspelt_controller_is_refused_at_validation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = _study(tmp_path, controllers=["mb1", "mb9"])
    err = _one_line_exit_2(["validate", str(study)], capsys)
    assert err == (f"{study}: controllers[1]: 'mb9' is not a known controller (did you mean "
                   f"'mb3'?); known: mb1, mb2, mb3, rand, rhgn")
    with pytest.raises(ScenarioError, match="controller: 'rhgm' is not a known controller"):
        parse_scenario({**BASE, "controller": "rhgm"}, "t.yaml")
    scen = _write(tmp_path / "t.yaml", BASE)
    err = _one_line_exit_2(["run", str(scen), "--controller", "mb9"], capsys)
    assert err.startswith("--controller: 'mb9' is not a known controller")


def test_a_registered_controller_is_known() -> None:
    from desim.core.behaviour import _CONTROLLERS, check_controller, register_controller

    assert check_controller("mine") is not None
    register_controller("mine", lambda ctx: None)  # type: ignore[arg-type,return-value]
    try:
        assert check_controller("mine") is None
    finally:
        _CONTROLLERS.pop("mine")


# ------------------------------------------------------------------------ 8: behaviour map


@pytest.mark.parametrize(("body", "rule"), [
    ({"map": None}, "map: must be a mapping of environment label to behaviour number (1, 2, 3), got null"),
    ({"map": {"1.1": 9}}, "map.1.1: must be a behaviour number (1, 2, 3), got 9"),
    ({"map": {"1.1": 0}}, "map.1.1: must be a behaviour number (1, 2, 3), got 0"),
    ({"map": {"1.1": "2"}}, 'map.1.1: must be a behaviour number (1, 2, 3), got "2"'),
    ({"nomap": 1}, "no map key"),
    ("not json", "not a behaviour map"),
])
def test_a_bad_behaviour_map_is_one_line(tmp_path: Path, body: Any, rule: str) -> None:
    from behaviours.rhgn_controller import read_behaviour_map

    model = tmp_path / "m.npz"
    side = tmp_path / "m.map.json"
    side.write_text(body if isinstance(body, str) else json.dumps(body))
    with pytest.raises(DesimError) as info:
        read_behaviour_map(str(model))
    assert str(info.value).startswith(f"{side}: ") and rule in str(info.value)
    assert "\n" not in str(info.value)


def test_a_good_behaviour_map_is_read(tmp_path: Path) -> None:
    from behaviours.rhgn_controller import read_behaviour_map

    (tmp_path / "m.map.json").write_text(json.dumps({"map": {"1.1": 3, "2.3": 1}}))
    assert read_behaviour_map(str(tmp_path / "m.npz")) == {"1.1": 3, "2.3": 1}


def _rhgn_scenario(tmp_path: Path, model: str = "m.npz", body: Any = None) -> Path:
    """A scenario run by rhgn with ``rhgn.model`` relative to it; the model file is a stand-in
    (validate and sweep check that it exists, never load it), with ``body`` as its map."""
    (tmp_path / "models").mkdir(exist_ok=True)
    (tmp_path / "models" / "m.npz").write_bytes(b"not loaded")
    if body is not None:
        (tmp_path / "models" / "m.map.json").write_text(json.dumps(body))
    return _write(tmp_path / "env.yaml", {**BASE, "controller": "rhgn", "rhgn": {"model": f"models/{model}"}})


@pytest.mark.parametrize(("model", "body", "rule"), [
    ("m.npz", {"map": {"1.1": 9}}, "m.map.json: map.1.1: must be a behaviour number (1, 2, 3), got 9"),
    ("m.npz", {"map": None}, "m.map.json: map: must be a mapping of environment label"),
    ("gone.npz", None, "rhgn.model: {dir}/models/gone.npz: model file not found"),
], ids=["map 9", "map null", "missing model"])
def test_validate_checks_the_rhgn_model_and_its_behaviour_map(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        model: str, body: Any, rule: str) -> None:
    """`validate` gives the one line `run` would give, for a scenario run by rhgn and for a
    study with rhgn among its controllers; the relative model path is the scenario file's."""
    scen = _rhgn_scenario(tmp_path, model, body)
    study = _write(tmp_path / "s.yaml", {"study": "s", "scenario": "env.yaml", "controllers": ["mb1", "rhgn"],
                                         "seeds": 2})
    monkeypatch.chdir(tmp_path / "models")   # paths resolve against the files, not the cwd
    rule = rule.format(dir=tmp_path)
    for path in (scen, study):
        assert rule in _one_line_exit_2(["validate", str(path)], capsys)
    # The scenario as it is, under rhgn's own reading: the same line, not a traceback.
    with pytest.raises(DesimError, match=re.escape(rule)):
        runner.run(str(scen), steps=2)


def test_validate_accepts_a_good_behaviour_map_without_loading_the_model(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scen = _rhgn_scenario(tmp_path, body={"map": {"1.1": 3}})
    study = _write(tmp_path / "s.yaml", {"study": "s", "scenario": "env.yaml", "controllers": ["rhgn"], "seeds": 1})
    assert main(["validate", str(scen), str(study)]) == 0   # the stand-in model is never read
    assert capsys.readouterr().out.splitlines() == [f"{scen}: ok", f"{study}: ok"]
    # mb1 reads no model: a scenario naming a missing one is fine for a study of mb1 only.
    _rhgn_scenario(tmp_path, "gone.npz")
    assert main(["validate", str(_write(tmp_path / "s1.yaml", {"study": "s1", "scenario": "env.yaml",
                                                               "controllers": ["mb1"], "seeds": 1}))]) == 0


def test_a_sweep_with_a_bad_behaviour_map_runs_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Exit 2 before any run starts (item 7's rule), instead of every rhgn run failing."""
    _rhgn_scenario(tmp_path, body={"map": {"1.1": 0}})
    study = _write(tmp_path / "s.yaml", {"study": "s", "scenario": "env.yaml", "controllers": ["mb1", "rhgn"],
                                         "seeds": 2})
    err = _one_line_exit_2(["sweep", str(study), "--out", str(tmp_path / "E"), "--workers", "1"], capsys)
    assert err == f"{tmp_path}/models/m.map.json: map.1.1: must be a behaviour number (1, 2, 3), got 0"
    assert not (tmp_path / "E").exists()
    with pytest.raises(DesimError, match="got 0"):   # the library entry point too
        run_specs(load_study(study).expand(), tmp_path / "E2", workers=1)
    assert not (tmp_path / "E2").exists()


# ------------------------------------------------------------------------------ 11: limits


@pytest.mark.parametrize(("key", "value", "rule"), [
    ("steps", 3_000_000_000, "steps: 3000000000 is above 10000000"),
    ("swarm", {"size": 20_000}, "swarm.size: 20000 is above 10000"),
    ("swarm", {"buffer": 10**9}, "swarm.buffer: 1000000000 is above 100000"),
    ("arena", {"width": 1e308, "height": 100}, "arena.width: 1e+308 is above 1000000"),
])
def test_sizes_above_the_limits_are_refused_at_validation(key: str, value: Any, rule: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**BASE, key: value}, "t.yaml")
    assert str(info.value) == f"t.yaml: {rule}"


def test_packets_walls_and_grids_above_the_limits_are_refused(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["stages"][0]["packets"] = 10**9
    with pytest.raises(ScenarioError, match="stages\\[0\\].packets: 1000000000 is above 10000000"):
        parse_scenario(data, "t.yaml")
    data = copy.deepcopy(BASE)
    data["walls"] = [{"start": [1 + i * 1e-3, 1], "end": [1 + i * 1e-3, 2], "attenuation_db": 5}
                     for i in range(80_000)]
    with pytest.raises(ScenarioError, match="walls: must have at most 10000 entries, got 80000"):
        parse_scenario(data, "t.yaml")
    data["walls"] = [{"polyline": [[1 + i * 1e-3, 1 + (i % 2)] for i in range(10_001)], "attenuation_db": 5}] * 2
    with pytest.raises(ScenarioError, match="walls: 20,000 wall segments; at most 10,000"):
        parse_scenario(data, "t.yaml")
    with pytest.raises(StudyError, match="a seed count must be at most 100000"):
        load_study(_study(tmp_path, seeds=1_000_000_000))
    grid = {"radio.path_loss_exponent": [2 + i / 1000 for i in range(1, 1001)],
            "radio.shadowing_sigma_db": list(range(100))}
    with pytest.raises(StudyError, match="100,000 grid points; at most 10,000"):
        load_study(_study(tmp_path, grid=grid))


@pytest.mark.parametrize(("walls", "where", "limit"), [
    (", ".join(["{start: [1, 1], end: [2, 1], attenuation_db: 5}"] * 80_000), "walls", "10,000"),
    ("{polyline: [" + ", ".join(f"[{1 + i % 2}, {1 + i % 3}]" for i in range(80_001)) + "], attenuation_db: 5}",
     "walls[0].polyline", "10,001"),
], ids=["80,000 walls", "80,001-point polyline"])
def test_an_over_long_list_is_refused_while_the_file_is_read(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        walls: str, where: str, limit: str) -> None:
    """A file under the byte limit with 80,000 walls stops at the 10,001st, before anything is
    composed (the parser's events are counted), with the usual one limit line."""
    import desim.scenario.loading as loading

    path = _write(tmp_path / "walls.yaml", f"{BASE_TEXT}walls: [{walls}]\n")
    assert path.stat().st_size < loading.MAX_YAML_BYTES
    events = [0]

    class Counting(loading._Parser):  # type: ignore[misc, valid-type]
        def get_event(self) -> Any:
            events[0] += 1
            return super().get_event()

    def no_composing(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the file was composed")

    monkeypatch.setattr(loading, "_Parser", Counting)
    monkeypatch.setattr(loading._UniqueKeyLoader, "get_single_node", no_composing)
    err = _one_line_exit_2(["validate", str(path)], capsys)
    line = len(BASE_TEXT.splitlines()) + 1
    assert err == f"{path}: line {line}: {where}: more than {limit} entries (limit; docs/scenario-reference.md#limits)"
    # The whole file is some 1,000,000 events (80,000 walls of 13); 10,001 walls are 130,000.
    assert 0 < events[0] < 150_000


def test_list_limits_while_reading_follow_the_schema_and_keep_good_files(tmp_path: Path) -> None:
    """The limits read while parsing are the schema's (nodes, jammers, waypoints ...) and a file
    at the waypoint limit, with 200 walls, loads as before; libyaml reads it where PyYAML has
    it. (200 walls keep the test quick; reading 10,000 takes about 3 s.)"""
    import desim.scenario.loading as loading

    if yaml.__with_libyaml__:
        assert issubclass(loading._UniqueKeyLoader, yaml.CSafeLoader)
    data = copy.deepcopy(BASE)
    data["walls"] = [{"start": [1 + i * 1e-3, 1], "end": [1 + i * 1e-3, 2], "attenuation_db": 5}
                     for i in range(200)]
    data["stages"][0]["waypoints"] = {"sink": [[80, 50 + i % 2] for i in range(10_000)]}
    sc = load_scenario(_write(tmp_path / "ok.yaml", data))
    assert len(sc.walls) == 200 and len(sc.stages[0].waypoints["sink"]) == 10_000
    data["stages"][0]["waypoints"]["sink"].append([80, 50])
    with pytest.raises(ScenarioError, match=r"line \d+: stages\[0\].waypoints.sink: more than 10,000 entries"):
        load_scenario(_write(tmp_path / "wp.yaml", data))
    nodes = {**BASE, "nodes": [{"id": f"n{i}", "position": [1, 1]} for i in range(1001)]}
    with pytest.raises(ScenarioError, match=r"line \d+: nodes: more than 1,000 entries \(limit"):
        load_scenario(_write(tmp_path / "nodes.yaml", nodes))
    # Where the schema sets no bound (an unknown key), MAX_YAML_ITEMS does.
    with pytest.raises(ScenarioError, match=r"line \d+: extra: more than 100,000 entries"):
        read_mapping(_write(tmp_path / "x.yaml", BASE_TEXT + "extra: [" + "1," * 100_001 + "]\n"))


def test_a_run_that_cannot_fit_in_memory_is_refused_before_it_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import desim.core.compose as compose
    import desim.core.simulation as simulation

    sc = parse_scenario({**BASE, "swarm": {"size": 5000, "start": {"center": [50, 50], "radius": 30}}}, "t.yaml")
    need = compose.memory_estimate(sc, sc.steps)
    # Pairwise matrices dominate: 5,002**2 pairs at 100 bytes each, plus the traces.
    assert need >= 100 * 5002**2
    monkeypatch.setattr(compose, "available_bytes", lambda: need - 1)
    with pytest.raises(DesimError, match="needs about .* GiB and this machine has"):
        simulation.Simulation(sc, "mb1", 0)
    scen = _write(tmp_path / "big.yaml", {**BASE, "swarm": {"size": 5000, "start": {"center": [50, 50], "radius": 30}}})
    err = _one_line_exit_2(["run", str(scen), "--out", str(tmp_path / "o")], capsys)
    assert err.startswith(f"{scen}: swarm.size: a run of 5,000 agents")
    monkeypatch.setattr(compose, "available_bytes", lambda: need + 1)
    compose.check_memory(sc, sc.steps)  # fits: no error


_MEASURE = """
import gc, json, sys
import desim
from desim.core.compose import memory_estimate
from desim.scenario.loading import parse_scenario

def status(key):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith(key + ":"))

data = json.loads(sys.argv[1])
# Imports and compiled kernels first, the sparse channel's too (more than 40 devices).
desim.run(parse_scenario({**data, "swarm": {**data["swarm"], "size": 60}}), "mb1", 0)
gc.collect()
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")   # the peak RSS starts again from here: a kernel compiled above is not counted
before = status("VmRSS")
sc = parse_scenario(data)
desim.run(sc, "mb1", 0)
print(json.dumps({"measured": status("VmHWM") - before, "estimate": memory_estimate(sc, sc.steps)}))
"""


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="reads the peak RSS from /proc")
def test_the_memory_estimate_bounds_what_a_large_swarm_holds() -> None:
    """500 agents in one clump (every pair in link range, the worst case), 20 walls through
    the clump (half of all link-wall combinations are tested in full) and 10 jammers, 2 steps:
    the estimate is at least the run's peak RSS growth in a fresh process, and its pairwise part
    within 3x of it (an honest bound, not a refusal of everything)."""
    import math

    import desim.core.compose as compose

    spokes = [(10 * math.cos(math.pi * i / 20), 10 * math.sin(math.pi * i / 20)) for i in range(20)]
    data = {**BASE, "steps": 2, "swarm": {"size": 500, "start": {"center": [15, 50], "radius": 5}},
            "walls": [{"start": [15 + dx, 50 + dy], "end": [15 - dx, 50 - dy], "attenuation_db": 3}
                      for dx, dy in spokes],
            "jammers": [{"id": f"j{i}", "position": [5 + 9 * i, 90], "power_dbm": -20} for i in range(10)]}
    proc = subprocess.run([sys.executable, "-c", _MEASURE, json.dumps(data)], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["estimate"] >= got["measured"], got
    pairwise = compose._BYTES_PER_AGENT_DEVICE * 500 * 502 + compose._BYTES_PER_LINK * 502 * 501 // 2
    assert compose.links_bound(parse_scenario(data)) == 502 * 501 // 2   # a clump: every pair
    assert pairwise <= 3 * got["measured"], got
    import radio.walls

    assert compose._WALL_TEST_CHUNK == radio.walls._CHUNK   # the chunk the estimate assumes


# -------------------------------------------------------------------------- 12: zip bomb


def _model_with_member(tmp_path: Path, declared_shape: list[int], payload: bytes) -> Path:
    """A model file whose header declares one int8 array of ``declared_shape`` and whose member
    holds ``payload`` (compressed)."""
    from rhgn import modelfile

    header = {"format": modelfile.FORMAT, "version": modelfile.VERSION,
              "arrays": {"a": ["|i1", declared_shape]}, "sha256": "0" * 64}
    blob = np.frombuffer(json.dumps(header).encode(), np.uint8)
    buf = io.BytesIO()
    np.save(buf, blob)
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("header.npy", buf.getvalue())
        zf.writestr("a.npy", payload)
    return path


def test_model_zip_bomb_is_refused_from_the_declared_sizes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Members are refused by the sizes the zip declares, before any is inflated: here 64 MB of
    zeros (64 KB compressed) against a 4 MB limit, and a member larger than its array."""
    import tracemalloc

    from rhgn import modelfile
    from rhgn.modelfile import ModelFileError, read_model

    path = _model_with_member(tmp_path, [10], b"\0" * (64 << 20))
    assert path.stat().st_size < 1 << 20
    monkeypatch.setattr(modelfile, "MAX_MODEL_BYTES", 4 << 20)
    tracemalloc.start()
    try:
        with pytest.raises(ModelFileError, match="more than the 0 GiB limit|bytes uncompressed"):
            read_model(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20
    monkeypatch.setattr(modelfile, "MAX_MODEL_BYTES", 2 << 30)
    with pytest.raises(ModelFileError, match="array a: member declares 67,108,864 bytes, more than"):
        read_model(path)


# ---------------------------------------------------------------------------- 13: render


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_render_of_a_long_thin_arena_is_capped(tmp_path: Path) -> None:
    data = {**BASE, "arena": {"width": 100, "height": 100_000},
            "swarm": {"start": {"center": [50, 50], "radius": 5}}}
    scen = _write(tmp_path / "thin.yaml", data)
    png = tmp_path / "thin.png"
    assert main(["render", str(scen), "--out", str(png)]) == 0
    w, h = _png_size(png)
    assert w <= 700 and h <= 4 * 700


# ------------------------------------------------------------------ 14: damaged run files


def test_report_lists_a_run_with_a_truncated_trace_as_failed(tmp_path: Path) -> None:
    from analysis.loading import load_experiment
    from analysis.report import report

    sc = parse_scenario({**BASE, "steps": 50}, "t.yaml")
    out = tmp_path / "exp"
    a = write_run(desim.run(sc, "mb1", 0), out / "runs")
    b = write_run(desim.run(sc, "mb1", 1), out / "runs")
    steps = b / "steps.parquet"
    steps.write_bytes(steps.read_bytes()[: steps.stat().st_size // 2])
    exp = load_experiment(out)
    assert list(exp.runs["run_id"]) == [a.name]
    assert exp.failed.iloc[0]["run_id"] == b.name
    assert exp.failed.iloc[0]["error"].startswith("steps.parquet: unreadable")
    assert len(report(out, tmp_path / "rep").failed) == 1


def _damage(run: Path, how: str) -> None:
    """Damage a complete run directory after the fact, as a hand edit or a full disk would."""
    if how == "{}":
        (run / "summary.json").write_text("{}")
    elif how == "not json":
        (run / "summary.json").write_text('{"scenario": "t", "seed"')
    else:
        steps = run / "steps.parquet"
        steps.write_bytes(steps.read_bytes()[: steps.stat().st_size // 2])


@pytest.mark.parametrize("how", ["{}", "not json"])
def test_report_does_not_trust_a_summary_row_its_damaged_summary_json_contradicts(
        tmp_path: Path, how: str) -> None:
    """summary.parquet written before the damage still holds a good row for the run; the
    report lists the run under failed runs with the reason (and the row's environment)."""
    from analysis.loading import load_experiment
    from analysis.report import report

    sc = parse_scenario({**BASE, "steps": 50}, "t.yaml")
    out = tmp_path / "exp"
    a = write_run(desim.run(sc, "mb1", 0), out / "runs")
    b = write_run(desim.run(sc, "mb1", 1), out / "runs")
    rebuild_summary(out)
    _damage(b, how)
    exp = load_experiment(out)
    assert list(exp.runs["run_id"]) == [a.name]
    assert list(exp.failed["run_id"]) == [b.name]
    reason = exp.failed.iloc[0]["error"]
    assert reason == "summary.json: no 'scenario'" if how == "{}" else reason.startswith("summary.json: unreadable")
    assert exp.failed.iloc[0]["seed"] == 1 and exp.failed.iloc[0]["controller"] == "mb1"
    rep = report(out, tmp_path / "rep")
    assert len(rep.failed) == 1
    # A parquet row that still matches its summary.json is used as it is.
    assert exp.source == "summary.parquet"


def test_a_resumed_sweep_runs_damaged_runs_again_whatever_stale_says(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A {} summary.json is damaged, not 'another desim version (None)'; with --stale keep it
    is not counted complete; a truncated trace likewise. Both are run again and repaired."""
    study = _study(tmp_path, {**BASE, "steps": 50}, seeds=3)
    out = tmp_path / "out"
    sweep = ["sweep", str(study), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(sweep) == 0
    runs = sorted((out / "runs").iterdir())
    _damage(runs[1], "{}")
    _damage(runs[2], "trace")
    capsys.readouterr()
    assert main([*sweep, "--stale", "keep"]) == 0
    captured = capsys.readouterr()
    assert "3 runs: 2 done, 0 failed, 1 skipped" in captured.out
    assert "another desim version" not in captured.err
    assert f"damaged: {runs[1].name}: summary.json: no 'scenario' (not kept: the sweep runs it again)" in captured.err
    assert f"damaged: {runs[2].name}: steps.parquet: truncated" in captured.err
    table = pd.read_parquet(out / "summary.parquet")
    assert table["error"].isna().all() and list(table["seed"]) == [0, 1, 2]
    # The default (--stale refuse) says damaged too, never 'another desim version (None)'.
    _damage(runs[0], "not json")
    assert main(sweep) == 0
    assert "1 done, 0 failed, 2 skipped" in capsys.readouterr().out

    from desim.experiments.directory import run_damage

    assert [run_damage(r) for r in runs] == [None, None, None]
    _damage(runs[1], "{}")
    _damage(runs[2], "trace")
    assert run_damage(runs[1]) == "summary.json: no 'scenario'"
    assert run_damage(runs[2]) == "steps.parquet: truncated or not Parquet (no header or footer)"
    (runs[0] / "agents.parquet").unlink()
    assert run_damage(runs[0]) == "agents.parquet: missing"


# --------------------------------------------------------- 15: signals and orphaned writes


SLOW = {**BASE, "name": "slow", "steps": 4000, "nodes": [{"id": "source", "position": [5, 50]},
                                                        {"id": "sink", "position": [95, 50]}]}


def _interactive_signals() -> None:
    """In the child before exec: SIGINT at its default, as under a terminal. A test run started
    in the background of a non-interactive shell inherits SIGINT ignored, and Python keeps an
    inherited SIG_IGN, so Ctrl-C would never reach the sweep."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _sweep(study: Path, out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "desim", "sweep", str(study), "--out", str(out),
                             "--workers", "2", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interactive_signals)


def _wait_done(out: Path, proc: subprocess.Popen[str], n: int = 1, timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        runs = out / "runs"
        if runs.is_dir() and sum((d / "summary.json").is_file() for d in runs.iterdir()
                                 if not d.name.startswith(".")) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no run finished")


@pytest.mark.parametrize("how", ["sigterm", "double-ctrl-c", "burst"])
def test_sigterm_and_repeated_ctrl_c_keep_runs_and_rebuild_the_summary(tmp_path: Path, how: str) -> None:
    """SIGTERM, two Ctrl-C 50 ms apart, and a burst of Ctrl-C and SIGTERM with no gap (the
    later ones can arrive while the first is still being handled): the sweep stops with the
    first handled signal's status, keeps every finished run and rebuilds the summary.

    In the burst, which signal is handled first is the kernel's choice, not the sender's
    order: a process-directed signal goes to any of the sweep's threads, and a thread that
    took SIGINT can be descheduled before its C handler runs while another thread's SIGTERM
    is handled (seen once on a loaded 2-core machine: 143). So the burst's status is 130 or
    143, and everything else is asserted as for a single signal."""
    study = _study(tmp_path, SLOW, controllers=["mb1"], seeds=12)
    out = tmp_path / "out"
    proc = _sweep(study, out)
    _wait_done(out, proc)
    if how == "sigterm":
        proc.send_signal(signal.SIGTERM)
    elif how == "double-ctrl-c":
        proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
    else:
        for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM, signal.SIGINT, signal.SIGTERM):
            proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    want = {"sigterm": {143}, "double-ctrl-c": {130}, "burst": {130, 143}}[how]
    assert proc.returncode in want, stderr
    assert "interrupted after" in stdout and "Traceback" not in stderr
    finished = [d for d in (out / "runs").iterdir() if (d / "summary.json").is_file()]
    table = pd.read_parquet(out / "summary.parquet")
    assert len(finished) >= 1 and len(table) == len(finished)
    assert not [d for d in (out / "runs").iterdir() if d.name.startswith(".")]


def test_temporaries_of_a_killed_writer_are_removed_by_the_next_write(tmp_path: Path) -> None:
    from desim.record.results import _host_tag

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    orphan = tmp_path / f".t-x-mb1-s0.tmp-{dead.pid}-{_host_tag()}-abc"
    live = tmp_path / f".t-y-mb1-s0.tmp-{os.getppid()}-{_host_tag()}-abc"
    other_host = tmp_path / f".t-z-mb1-s0.tmp-{dead.pid}-00000000-abc"
    for d in (orphan, live, other_host):
        d.mkdir()
        (d / "summary.json").write_text("{}")
    remove_orphans(tmp_path)
    assert not orphan.exists() and live.exists() and other_host.exists()


def test_run_killed_mid_write_leaves_a_temporary_the_next_run_removes(tmp_path: Path) -> None:
    """kill -9 of `desim run` while it writes: its hidden directory goes at the next run into
    the same --out."""
    scen = _write(tmp_path / "t.yaml", {**BASE, "steps": 50})
    out = tmp_path / "out"
    code = ("import os, desim.record.results as r\n"
            "orig = r.RunResult\n"
            "import pandas as pd\n"
            "real = pd.DataFrame.to_parquet\n"
            "def slow(self, *a, **k):\n"
            "    real(self, *a, **k)\n"
            "    os.kill(os.getpid(), 9)\n"
            "pd.DataFrame.to_parquet = slow\n"
            f"from desim.cli import main; main(['run', {str(scen)!r}, '--out', {str(out)!r}])\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9
    left = [p for p in out.iterdir() if p.name.startswith(".")]
    assert len(left) == 1 and ".tmp-" in left[0].name
    assert main(["run", str(scen), "--out", str(out)]) == 0
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


# --------------------------------------------------------------------- 16: permissions


@pytest.mark.parametrize(("umask", "dir_mode", "file_mode"), [(0o022, 0o755, 0o644), (0o077, 0o700, 0o600)])
def test_results_follow_the_umask(tmp_path: Path, umask: int, dir_mode: int, file_mode: int) -> None:
    old = os.umask(umask)
    try:
        sc = parse_scenario({**BASE, "steps": 50}, "t.yaml")
        out = tmp_path / "exp"
        run_dir = write_run(desim.run(sc, "mb1", 0), out / "runs")
        rebuild_summary(out)
        scen = _write(tmp_path / "t.yaml", {**BASE, "steps": 50})
        assert main(["render", str(scen), "--out", str(tmp_path / "t.png")]) == 0
        assert main(["generate", "--count", "1", "--out", str(tmp_path / "gen")]) == 0
    finally:
        os.umask(old)
    assert run_dir.stat().st_mode & 0o777 == dir_mode
    for f in [*run_dir.iterdir(), out / "summary.parquet", out / "summary.csv", tmp_path / "t.png",
              *(tmp_path / "gen").iterdir()]:
        assert f.stat().st_mode & 0o777 == file_mode, f


# ---------------------------------------------------------------- 17: walls off the arena


def test_a_wall_entirely_outside_the_arena_is_refused() -> None:
    data = {**BASE, "walls": [{"start": [200, 200], "end": [300, 300], "attenuation_db": 10}]}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "t.yaml")
    assert str(info.value) == "t.yaml: walls[0]: the wall lies entirely outside the arena (x 0..100, y 0..100 m)"
    # A wall that crosses the arena with its ends outside is fine.
    data["walls"] = [{"start": [-10, 50], "end": [200, 50.5], "attenuation_db": 10}]
    assert parse_scenario(data, "t.yaml").walls[0].start == (-10.0, 50.0)


# ------------------------------------------------------------------- fault injection


def test_a_write_failing_part_way_leaves_no_partial_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An OSError on the second file of a run: no run directory, no temporary, a one-line error
    in error.json, and a sweep's other runs are unaffected."""
    from desim.scenario.loading import scenario_hash, scenario_to_dict
    from desim.experiments.tasks import RunOptions, execute_task, Task

    real = pd.DataFrame.to_parquet
    calls = {"n": 0}

    def flaky(self: pd.DataFrame, *a: Any, **k: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(28, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", flaky)
    sc = parse_scenario({**BASE, "steps": 50}, "t.yaml")
    with pytest.raises(OSError, match="No space left"):
        write_run(desim.run(sc, "mb1", 0), tmp_path / "a")
    assert list((tmp_path / "a").iterdir()) == []

    runs = tmp_path / "exp" / "runs"
    runs.mkdir(parents=True)
    task = Task("t-x-mb1-s0", str(runs), scenario_to_dict(sc), scenario_hash(sc), "mb1", 0, {}, RunOptions())
    calls["n"] = 0
    outcome = execute_task(task)
    assert outcome.status == "failed" and outcome.error == "OSError: [Errno 28] No space left on device"
    assert sorted(p.name for p in runs.iterdir()) == ["t-x-mb1-s0"]
    assert [p.name for p in (runs / "t-x-mb1-s0").iterdir()] == ["error.json"]
    # The next task of the sweep writes normally.
    second = execute_task(dataclasses_replace(task, run_id="t-x-mb1-s1", seed=1))
    assert second.status == "done" and (runs / "t-x-mb1-s1" / "summary.json").is_file()


def dataclasses_replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)


def test_a_long_trace_is_written_in_row_groups_and_reads_back_the_same(tmp_path: Path) -> None:
    """`write_parquet` writes a frame longer than its row-group size one group at a time; the
    file reads back as the frame, categorical, nullable and narrow dtypes included, and as
    the frame a one-shot `to_parquet` writes."""
    import pyarrow.parquet as pq

    from desim.record.results import write_parquet

    n = 1_003
    rng = np.random.default_rng(4)
    held = pd.array(rng.integers(0, 9, n), dtype="Int64")
    held[rng.random(n) < 0.3] = pd.NA
    df = pd.DataFrame({
        "step": np.arange(n, dtype=np.int32),
        "agent": (np.arange(n) % 8).astype(np.int16),
        "prediction": pd.Categorical.from_codes(rng.integers(-1, 6, n),
                                                categories=["1.1", "1.2", "1.3", "2.1", "2.2", "2.3"]),
        "selected": rng.random(n) < 0.1,
        "x": rng.random(n).astype(np.float32),
        "held_by": held,
    })
    write_parquet(df, tmp_path / "groups.parquet", rows=100)
    df.to_parquet(tmp_path / "whole.parquet", index=False)
    assert pq.ParquetFile(tmp_path / "groups.parquet").num_row_groups == 11
    assert pq.ParquetFile(tmp_path / "whole.parquet").num_row_groups == 1
    back = pd.read_parquet(tmp_path / "groups.parquet")
    pd.testing.assert_frame_equal(back, df)
    pd.testing.assert_frame_equal(back, pd.read_parquet(tmp_path / "whole.parquet"))
