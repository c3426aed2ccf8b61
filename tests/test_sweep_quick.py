"""`desim sweep STUDY --seeds N --steps N`: a study tried small, without editing it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from test_sweep import TINY

from desim.cli import main

ENV = {**TINY, "name": "q", "steps": 3000}   # test_sweep's tiny jammed pair, longer


def test_steps_override_changes_run_ids_and_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "env.yaml").write_text(yaml.safe_dump(ENV))
    study = {"study": "q", "scenario": "env.yaml", "controllers": ["mb1"], "seeds": 3,
             "grid": {"jammers[0].power_dbm": [0, 6]}}
    (tmp_path / "q.yaml").write_text(yaml.safe_dump(study))
    short, full = tmp_path / "short", tmp_path / "full"
    assert main(["sweep", str(tmp_path / "q.yaml"), "--seeds", "2", "--steps", "120", "--out", str(short),
                 "--workers", "1", "--no-progress"]) == 0
    assert main(["sweep", str(tmp_path / "q.yaml"), "--seeds", "2", "--out", str(full),
                 "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    short_ids = {p.name for p in (short / "runs").iterdir()}
    full_ids = {p.name for p in (full / "runs").iterdir()}
    assert len(short_ids) == len(full_ids) == 4 and not short_ids & full_ids
    for d in (short / "runs").iterdir():
        summary = json.loads((d / "summary.json").read_text())
        assert summary["T"] == 120 and summary["grid"]["steps"] == 120
        assert yaml.safe_load((d / "scenario.yaml").read_text())["steps"] == 120
    table = pd.read_parquet(short / "summary.parquet")
    assert set(table["grid.steps"] if "grid.steps" in table else table["steps"]) == {120}

    from analysis import report

    rep = report(short, tmp_path / "rep")
    text = rep.markdown.read_text()
    assert "Fixed settings (an override with one value in every run, not a study axis): steps = 120" in text
    assert "q · jammers[0].power_dbm=6" in text
    capsys.readouterr()
    assert main(["sweep", str(tmp_path / "q.yaml"), "--steps", "0", "--out", str(short),
                 "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == "--steps: 0 must be 1..10,000,000"


def test_idle_stop_option_changes_run_ids_keeps_a_scenario_s_own_and_is_recorded(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    own = {**ENV, "name": "own", "idle_stop": {"still_steps": 700, "steps": 900}}
    (tmp_path / "env.yaml").write_text(yaml.safe_dump(ENV))
    (tmp_path / "own.yaml").write_text(yaml.safe_dump(own))
    study = {"study": "q", "scenarios": ["env.yaml", "own.yaml"], "controllers": ["mb1"],
             "seeds": 1}
    (tmp_path / "q.yaml").write_text(yaml.safe_dump(study))
    plain, idle = tmp_path / "plain", tmp_path / "idle"
    for out, extra in ((plain, []), (idle, ["--idle-stop"])):
        assert main(["sweep", str(tmp_path / "q.yaml"), "--steps", "150", "--out", str(out),
                     "--workers", "1", "--no-progress", *extra]) == 0
    capsys.readouterr()
    plain_ids = {p.name for p in (plain / "runs").iterdir()}
    idle_ids = {p.name for p in (idle / "runs").iterdir()}
    assert len(idle_ids) == 2
    assert idle_ids & plain_ids == {i for i in plain_ids if i.startswith("own-")}  # own kept
    for d in (idle / "runs").iterdir():
        summary = json.loads((d / "summary.json").read_text())
        stop = yaml.safe_load((d / "scenario.yaml").read_text())["idle_stop"]
        assert stop == ({"still_steps": 700, "still_m": 1.0, "steps": 900} if d.name.startswith("own-")
                        else {"still_steps": 5000, "still_m": 1.0, "steps": 20000})
        assert summary["grid"]["idle_stop"] == "on" and summary["end_step"] == 150
