"""Tests of desim/experiments/sweep.py, desim/experiments/dask_backend.py and ``python -m desim sweep``: studies in worker
processes or on Dask."""

from __future__ import annotations

import copy
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

import desim
from desim.cli import main
from desim.errors import DesimError
from desim.scenario.loading import parse_scenario
from desim.core.simulation import Simulation
from desim.scenario.study import load_study
from desim.experiments.tasks import RunOutcome
from desim.experiments.sweep import run_specs

# Two agents between nodes 40 m apart, a jammer between them: each run takes a fraction of a second.
TINY: dict[str, Any] = {
    "name": "tiny",
    "steps": 150,
    "arena": {"width": 80, "height": 40},
    "swarm": {"size": 2, "start": {"center": [30, 20], "radius": 3}},
    "nodes": [{"id": "source", "position": [10, 20]}, {"id": "sink", "position": [50, 20]}],
    "jammers": [{"id": "j1", "position": [30, 32], "power_dbm": 0}],
    "stages": [{"packets": 5, "traffic": {"source": {"out": 100}, "sink": {"in": 100}},
                "jammers_active": ["j1"]}],
}


def _write(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _study(tmp_path: Path, scenario: dict[str, Any] | None = None, **keys: Any) -> Path:
    """A study file over tmp_path/env.yaml (TINY unless given)."""
    _write(tmp_path / "env.yaml", scenario or TINY)
    data = {"study": "t", "scenario": "env.yaml", "controllers": ["mb1", "mb3"], "seeds": 2, **keys}
    return _write(tmp_path / "study.yaml", data)


def _slow(steps: int) -> dict[str, Any]:
    """TINY with far nodes and many packets: it never completes, so it runs all ``steps``."""
    sc = copy.deepcopy(TINY)
    sc.update(name="slow", steps=steps)
    sc["nodes"][1]["position"] = [75, 20]
    sc["stages"][0]["packets"] = 1000
    return sc


def _run_dirs(out: Path) -> list[str]:
    return sorted(d.name for d in (out / "runs").iterdir())


def _without_wall_clock(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=["wall_seconds"])


def _sweep_process(study: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "desim", "sweep", str(study), "--out", str(out), "--no-progress", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _wait_for_runs(out: Path, n: int, proc: subprocess.Popen[str], timeout: float = 60.0) -> None:
    runs = out / "runs"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if runs.is_dir() and sum(not d.name.startswith(".") for d in runs.iterdir()) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"no {n} run directories after {timeout} s")


def _pool_workers(pid: int) -> list[int]:
    """Process ids of the pool workers (spawned children) of process ``pid`` (Linux /proc)."""
    kids: list[str] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            kids += (task / "children").read_text().split()
        except FileNotFoundError:  # a thread that just ended
            continue
    found = []
    for k in kids:
        try:
            if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                found.append(int(k))
        except FileNotFoundError:
            continue
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


linux_only = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="uses /proc to find workers")


# ------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("grid", "where", "rule"),
    [
        ({"swarm.sise": [2]}, "grid.swarm.sise", "did you mean 'size'"),
        ({"jammers[3].power_dbm": [5]}, "grid.jammers[3].power_dbm", "index 3 out of range (1 jammers)"),
        ({"swarm.size": [2, 0]}, "grid.swarm.size", "must be an integer from 1 to 10000, got 0"),
    ],
)
def test_bad_override_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             grid: dict[str, Any], where: str, rule: str) -> None:
    """A bad grid key, index or value stops the sweep before any run: one line naming file and key, exit 2."""
    study = _study(tmp_path, grid=grid)
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith(f"{study}: {where}: ") and rule in err
    assert not (tmp_path / "out").exists()


def test_bad_workers_and_locked_directory_are_user_errors(tmp_path: Path) -> None:
    """workers < 1 and a directory held by another sweep are DesimErrors, raised before any run."""
    specs = load_study(_study(tmp_path)).expand()
    with pytest.raises(DesimError, match="workers: 0 must be an integer >= 1"):
        run_specs(specs, tmp_path / "out", workers=0)
    out = tmp_path / "held"
    out.mkdir()
    with open(out / ".sweep.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(DesimError, match="another sweep"):
            run_specs(specs, out, workers=1)
    assert not (out / "runs").exists() or not _run_dirs(out)


# ---------------------------------------------------------------------------- determinism


def test_summary_identical_with_1_and_2_workers_and_dask(tmp_path: Path) -> None:
    """One study through 1 worker, 2 workers and a Dask LocalCluster: identical summary tables
    (wall-clock aside), one row per grid point × controller × seed with the grid values as columns."""
    distributed = pytest.importorskip("distributed")
    study = _study(tmp_path, grid={"jammers[0].power_dbm": [0, 10], "stages[0].packets": [3]})
    stale = tmp_path / "one" / "runs" / ".tiny-0123-mb1-s0.tmp-abcd"
    stale.mkdir(parents=True)

    seen: list[RunOutcome] = []
    one = desim.sweep(study, workers=1, out=tmp_path / "one", progress=seen.append)
    assert not stale.exists()  # an interrupted run's temporary directory is removed
    assert sorted(o.status for o in seen) == ["done"] * 8
    two = desim.sweep(study, workers=2, out=tmp_path / "two")
    # memory_limit=0: the workers are threads of this test process, whose RSS earlier tests may
    # have grown; Dask's memory monitor would otherwise pause them and the sweep would wait.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None, memory_limit=0) as cluster, \
            distributed.Client(cluster) as client:
        dask = desim.sweep(study, client=client, out=tmp_path / "dask")

    assert len(one) == 2 * 2 * 2 and one["run_id"].is_unique and one["run_id"].is_monotonic_increasing
    assert sorted(set(one["jammers[0].power_dbm"])) == [0, 10]
    assert set(one["stages[0].packets"]) == {3} and set(one["p"]) == {3}
    assert one["error"].isna().all() and one.attrs["sweep"]["done"] == 8
    pd.testing.assert_frame_equal(_without_wall_clock(one), _without_wall_clock(two))
    pd.testing.assert_frame_equal(_without_wall_clock(one), _without_wall_clock(dask))
    # The files are the table; a second sweep finds everything complete and runs nothing.
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "one" / "summary.parquet"), one)
    assert len(pd.read_csv(tmp_path / "one" / "summary.csv")) == 8
    again = run_specs(load_study(study).expand(), tmp_path / "two", workers=2)
    assert (len(again.skipped), again.done, again.failed) == (8, (), {})


# -------------------------------------------------------------------- resume and faults


@linux_only
def test_sweep_killed_with_sigkill_resumes_each_run_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """kill -9 of the sweep part-way: its workers exit, and a re-run completes every run exactly
    once, rewriting none of those already complete."""
    study = _study(tmp_path, _slow(1000), seeds=4)
    out = tmp_path / "out"
    proc = _sweep_process(study, out, "--workers", "2")
    _wait_for_runs(out, 1, proc)
    workers = _pool_workers(proc.pid)
    proc.kill()
    proc.communicate()
    end = time.monotonic() + 15
    while any(_alive(w) for w in workers) and time.monotonic() < end:
        time.sleep(0.1)
    assert workers and not any(_alive(w) for w in workers), "orphaned workers outlived the sweep"
    before = {d: (out / "runs" / d / "summary.json").stat().st_mtime_ns
              for d in _run_dirs(out) if not d.startswith(".")}
    assert 1 <= len(before) < 8

    assert main(["sweep", str(study), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"8 runs: {8 - len(before)} done, 0 failed, {len(before)} skipped" in line
    names = _run_dirs(out)
    assert len(names) == 8 and not any(n.startswith(".") for n in names)
    assert all((out / "runs" / n / "summary.json").is_file() for n in names)
    assert {d: (out / "runs" / d / "summary.json").stat().st_mtime_ns for d in before} == before
    table = pd.read_parquet(out / "summary.parquet")
    assert sorted(table["run_id"]) == names


@linux_only
def test_killed_worker_and_failing_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A worker killed with -9 loses nothing (its runs start again); a run that raises writes
    error.json while the others complete; the exit status is 1; a re-run skips the complete runs
    and retries the failed ones."""
    # The rhgn runs fail in the worker: their model file exists (so the sweep starts) but is not
    # a model, which only reading it shows.
    (tmp_path / "not-a-model.npz").write_text("junk\n")
    failing = {**_slow(1000), "rhgn": {"model": "not-a-model.npz"}}
    study = _study(tmp_path, failing, controllers=["mb1", "rhgn"], seeds=3)
    out = tmp_path / "out"
    proc = _sweep_process(study, out, "--workers", "2")
    _wait_for_runs(out, 1, proc)
    os.kill(_pool_workers(proc.pid)[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "6 runs: 3 done, 3 failed, 0 skipped" in stdout
    assert stderr.count("failed: ") == 3 and "not an R-HGN model file" in stderr

    names = _run_dirs(out)
    assert len(names) == 6 and not any(n.startswith(".") for n in names)
    for name in names:
        files = sorted(p.name for p in (out / "runs" / name).iterdir())
        if "-rhgn-" in name:
            assert files == ["error.json"]
            record = json.loads((out / "runs" / name / "error.json").read_text())
            assert "not an R-HGN model file" in record["error"] and "Traceback" in record["traceback"]
        else:
            assert "summary.json" in files and "error.json" not in files
    table = pd.read_parquet(out / "summary.parquet")
    assert table["error"].notna().sum() == 3 and table.loc[table["error"].isna(), "p_s"].notna().all()

    assert main(["sweep", str(study), "--out", str(out), "--workers", "1", "--no-progress"]) == 1
    assert "6 runs: 0 done, 3 failed, 3 skipped" in capsys.readouterr().out


# ----------------------------------------------------------------------------- paired seeds


def test_controllers_on_one_seed_share_placement_and_traffic() -> None:
    """Run i of every controller starts from the same agent positions and draws the same
    packets (origins and destinations), because those streams ignore the controller."""
    data = copy.deepcopy(TINY)
    data["nodes"].append({"id": "relay", "position": [30, 5]})
    data["stages"][0]["traffic"] = {"source": {"out": 50, "in": 20}, "sink": {"in": 80}, "relay": {"out": 50}}
    data["swarm"]["size"] = 6
    sc = parse_scenario(data)
    sims = [Simulation(sc, c, 7, steps=1) for c in ("mb1", "mb2", "mb3", "rand")]
    start = [s.positions[: s.A].copy() for s in sims]
    for s in sims:
        s.run()
    traffic = [(s.traffic.origins[:5].copy(), s.traffic.dests[:5].copy()) for s in sims]
    for pos, (orig, dest) in zip(start[1:], traffic[1:]):
        np.testing.assert_array_equal(pos, start[0])
        np.testing.assert_array_equal(orig, traffic[0][0])
        np.testing.assert_array_equal(dest, traffic[0][1])
    other = Simulation(sc, "mb1", 8, steps=1)
    assert not np.array_equal(other.positions[: other.A], start[0])  # the seed does matter


def test_seeds_option_runs_the_first_seeds_and_the_full_sweep_skips_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--seeds 1 of a 3-seed study runs seed 0 of each controller; the full sweep afterwards
    runs only seeds 1 and 2 and skips the two it finds."""
    study = _study(tmp_path, seeds=3)
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--no-progress", "--workers", "1",
                 "--seeds", "1"]) == 0
    assert [d.rsplit("-", 1)[1] for d in _run_dirs(out)] == ["s0", "s0"]
    assert main(["sweep", str(study), "--out", str(out), "--no-progress", "--workers", "1"]) == 0
    assert "4 done, 0 failed, 2 skipped" in capsys.readouterr().out
    assert len(_run_dirs(out)) == 6
    assert main(["sweep", str(study), "--out", str(out), "--no-progress", "--seeds", "0"]) == 2
