"""The shipped scenarios and studies (package desim_scenarios): found by name from any
directory, listed by `desim list`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from desim.cli import main
from desim.scenario.shipped import resolve, shipped


def test_every_designed_environment_and_study_ships() -> None:
    names = shipped()
    assert names["designed"] == ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3",
                                 "env-3.1", "env-3.2"]
    assert {"paper-exp1", "paper-exp2", "jammer-power"} <= set(names["studies"])
    assert len(names["generated"]) == 50


def test_run_by_name_from_an_empty_directory(tmp_path: Path) -> None:
    """Nothing copied: a subprocess in an empty directory runs a shipped environment by name."""
    proc = subprocess.run([sys.executable, "-m", "desim", "run", "env-1.1", "--steps", "500",
                           "--out", "res"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("env-1.1 mb1 seed 0: fitness ")
    (run_dir,) = (tmp_path / "res").iterdir()
    assert json.loads((run_dir / "summary.json").read_text())["T"] == 500


def test_names_resolve_and_files_win(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve("env-2.3").endswith("designed/env-2.3.yaml")
    assert resolve("paper-exp1", ("studies",)).endswith("studies/paper-exp1.yaml")
    assert resolve("no-such") == "no-such"
    (tmp_path / "env-2.3").write_text("name: mine\n")     # a file of that name wins
    assert resolve("env-2.3") == "env-2.3"
    assert main(["validate", "env-1.2", "paper-exp2"]) == 0
    assert capsys.readouterr().out == "env-1.2: ok\npaper-exp2: ok\n"
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("designed (8):\n  env-1.1\n") and "studies (" in out and "generated (50):" in out
    assert main(["run", "no-such", "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.strip() == "no-such: file not found"


def test_desim_report_is_analysis_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "env-2.2", "--steps", "300", "--out", str(tmp_path / "exp" / "runs")]) == 0
    capsys.readouterr()
    assert main(["report", str(tmp_path / "exp"), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "report.md").is_file() and "wrote" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nowhere"), "--out", str(tmp_path / "rep2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "results directory does not exist" in err and "\n" not in err


def test_train_never_overwrites_the_shipped_model_unless_asked(capsys: pytest.CaptureFixture[str]) -> None:
    from behaviours.rhgn_controller import default_model_path

    before = Path(default_model_path()).read_bytes()
    assert main(["train", "--model", default_model_path()]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("is the model that ships with desim; give --replace-shipped to overwrite it, or another path")
    assert Path(default_model_path()).read_bytes() == before


@pytest.mark.parametrize("command", ["validate", "run", "sweep", "calibrate", "train", "generate",
                                     "render", "report", "list"])
def test_every_option_has_help_and_the_help_ends_with_an_example(command: str) -> None:
    from desim.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    for action in sub._actions:
        if action.dest != "help":
            assert action.help, f"{command} {action.option_strings or action.dest} has no help"
    text = sub.format_help().rstrip()
    assert text.splitlines()[-2].strip() == "example:"
    assert text.splitlines()[-1].strip().startswith(f"python -m desim {command}")


def test_render_refuses_an_extension_it_does_not_write(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["render", "env-1.1", "--out", str(tmp_path / "x.jpg")]) == 2
    assert capsys.readouterr().err.strip().endswith("render writes PNG pictures; give a name ending in .png")
    assert not (tmp_path / "x.jpg").exists()


def test_progress_defaults_follow_the_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    from desim.cli.common import _show_progress
    from desim.cli.main import build_parser

    args = build_parser().parse_args(["run", "env-1.1"])
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert _show_progress(args) is False
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert _show_progress(args) is True
    assert _show_progress(build_parser().parse_args(["run", "env-1.1", "--no-progress"])) is False
    assert _show_progress(build_parser().parse_args(["sweep", "s", "--progress"])) is True


def test_calibrate_and_train_default_to_the_shipped_environments(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from desim.cli.common import _designed_dir
    from desim.experiments.calibration import calibration_specs

    monkeypatch.chdir(tmp_path)            # no scenarios/ here
    designed = _designed_dir(None)
    assert (Path(designed) / "env-1.1.yaml").is_file() and _designed_dir("mine") == "mine"
    specs = calibration_specs(1, designed)
    assert len(specs) == 24 and {s.controller for s in specs} == {"mb1", "mb2", "mb3"}


@pytest.mark.parametrize("preset, expected", [(None, "system"), ("mimalloc", "mimalloc")])
def test_the_command_line_writes_results_with_the_system_allocator(preset, expected) -> None:
    """The command line makes Arrow allocate from the system allocator (mimalloc keeps about
    20 MB of arenas after a run's results are written, docs/performance.md), and keeps an
    allocator the user chose."""
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    if preset:
        env["ARROW_DEFAULT_MEMORY_POOL"] = preset
    code = ("import desim.cli.main, pyarrow\n"
            "print(pyarrow.default_memory_pool().backend_name)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == [expected]


def test_experiment_two_at_three_seeds_is_experiment_two_plus_two_seeds() -> None:
    """paper-exp2-seeds.yaml makes exactly paper-exp2.yaml's runs (the same run ids, so a sweep
    into a directory that holds them skips them) and the same environments × controllers at run
    seeds 1 and 2: a drift between the two files (a scenario, a controller, an option) fails."""
    from desim.record.results import run_id
    from desim.scenario.loading import scenario_hash
    from desim.scenario.study import load_study

    def ids(name: str) -> dict[tuple[str, str, int], str]:
        specs = load_study(resolve(name, ("studies",))).expand()
        return {(s.scenario.name, s.controller, s.seed):
                run_id(s.scenario.name, scenario_hash(s.scenario), s.controller, s.seed)
                for s in specs}

    one, three = ids("paper-exp2"), ids("paper-exp2-seeds")
    assert len(one) == 250 and len(three) == 750
    assert {k: v for k, v in three.items() if k[2] == 0} == one
    assert {k[2] for k in three} == {0, 1, 2}
    for seed in (1, 2):
        assert {k[:2] for k in three if k[2] == seed} == {k[:2] for k in one}
        # the other seeds' runs differ from seed 0's only in the seed
        assert all(three[(e, c, seed)] == one[(e, c, 0)][: -len("s0")] + f"s{seed}"
                   for e, c, _ in one)
