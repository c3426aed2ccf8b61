"""Tests for analysis.loading, and the synthetic results directory the analysis tests share."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from analysis import AnalysisError, load_experiment

LABELS = ["1.1", "1.2", "1.3"]

#: Fitness by (environment, controller) → one value per seed 0, 1, 2, ...
FITNESS = {
    ("1.1", "mb1"): [0.50, 0.60, -0.50],
    ("1.1", "mb2"): [0.40, 0.70, -0.20],
    ("1.1", "mb3"): [0.10, 0.20, 0.30],
    ("1.1", "rhgn"): [0.48, 0.56, -0.52],
    ("1.1", "rand"): [0.40, 0.50, -0.53],
    ("1.2", "mb1"): [0.30],
    ("1.2", "rhgn"): [0.35],
    ("gen-a", "mb1"): [-0.50, 0.20],
    ("gen-a", "rhgn"): [-0.52, 0.10],
}

#: rhgn predictions: (environment, seed) → per agent, one prediction per step 0..3.
PREDICTIONS = {
    ("1.1", 0): [[None, "1.1", "1.1", "1.1"], [None, "1.2", "1.1", "1.1"]],
    ("1.1", 1): [["1.1"] * 4, ["1.3", "1.1", "1.1", "1.1"]],
    ("1.1", 2): [[None, None, "1.2", "1.2"], ["1.1"] * 4],
    ("1.2", 0): [["1.1", "1.2", "1.2", "1.2"], ["1.2"] * 4],
    ("gen-a", 0): [["1.1"] * 4, ["1.1"] * 4],
    ("gen-a", 1): [["1.2"] * 4, ["1.2"] * 4],
}

#: steps.parquet per controller: connected, hops, components over steps 0..3.
STEPS = {"default": ([False, True, True, False], [-1, 2, 3, -1], [3, 1, 1, 2]),
         "mb2": ([False] * 4, [-1] * 4, [4, 4, 3, 3])}


def scenario_of(env: str) -> dict[str, Any]:
    """A small scenario dict per environment; gen-a has two stages and a mobile node."""
    base = {"name": f"env-{env}" if env != "gen-a" else "gen-a", "label": env if env != "gen-a"
            else None, "steps": 4, "arena": {"width": 100, "height": 100},
            "radio": {"path_loss_exponent": 2.5, "reference_distance_m": 1.0,
                      "reference_loss_db": 40.05, "sensitivity_dbm": -65, "snir_threshold_db": 10},
            "swarm": {"size": 2, "start": {"center": [15, 50], "radius": 5}},
            "nodes": [{"id": "source", "position": [20, 50]}, {"id": "sink", "position": [80, 50]}],
            "walls": [{"start": [40, 30], "end": [40, 70], "attenuation_db": 5},
                      {"polyline": [[55, 30], [55, 70], [60, 70]], "attenuation_db": 100}],
            "jammers": [{"id": "j1", "position": [50, 50], "power_dbm": 5}],
            "stages": [{"packets": 10, "traffic": {"source": {"out": 100}, "sink": {"in": 100}},
                        "jammers_active": ["j1"], "waypoints": {}}]}
    if env == "gen-a":
        base["swarm"]["start"] = {"rect": [[10, 40], [20, 60]]}
        base["stages"] = [
            {"packets": 5, "traffic": {"source": {"out": 100}, "sink": {"in": 100}},
             "jammers_active": ["j1"], "waypoints": {"sink": [[80, 60], [70, 70]]}},
            {"packets": 5, "traffic": {"sink": {"out": 100}, "source": {"in": 100}},
             "jammers_active": [], "waypoints": {"sink": [[60, 80]]}}]
    return base


def _hash(env: str) -> str:
    return (env.replace(".", "").replace("-", "") * 64)[:64]


def write_run(runs_dir: Path, env: str, controller: str, seed: int, fitness: float,
              grid: dict[str, Any] | None = None, scenario_hash: str | None = None) -> Path:
    """Write one run directory per docs/results.md with 2 agents × 4 steps of traces."""
    sc = scenario_of(env)
    h = scenario_hash or _hash(env)
    run_id = f"{sc['name']}-{h[:12]}-{controller}-s{seed}"
    run = runs_dir / run_id
    run.mkdir(parents=True)
    predicting = controller == "rhgn"
    summary = {"scenario": sc["name"], "label": sc["label"], "scenario_hash": h,
               "controller": controller, "seed": seed, "p": 10, "p_s": 10 if fitness > 0 else 5,
               "acks_delivered": 10, "T": 4, "T_s": 4, "fitness": fitness,
               "completed": fitness > 0, "n_agents": 2, "stages": len(sc["stages"]),
               "labels": LABELS if predicting else [], "grid": grid or {}, "wall_seconds": 0.1,
               "sim_seconds": 0.4, "version": "0.1.0"}
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "scenario.yaml").write_text(yaml.safe_dump(sc))
    preds = PREDICTIONS.get((env, seed)) if predicting else None
    behaviour = (None if controller == "rhgn" else 1 + seed % 3 if controller == "rand"
                 else int(controller[-1]))
    rows = []
    for agent in range(2):
        for step in range(4):
            b = behaviour or (1 if step < 2 else 2 + agent)
            rows.append({"step": step, "agent": agent, "stage": 0 if step < 2 else
                         len(sc["stages"]) - 1, "behaviour": b,
                         "prediction": preds[agent][step] if preds else None,
                         "selected": step in (0, 2), "x": 10.0 * step + agent, "y": 50.0 + agent})
    schema = pa.schema([("step", pa.int32()), ("agent", pa.int16()), ("stage", pa.int8()),
                        ("behaviour", pa.int8()), ("prediction", pa.dictionary(pa.int32(),
                                                                                 pa.string())),
                        ("selected", pa.bool_()), ("x", pa.float32()), ("y", pa.float32())])
    df = pd.DataFrame(rows)
    df["prediction"] = df["prediction"].astype("category") if preds else pd.Categorical(
        [None] * len(df), categories=["1.1"])
    pq.write_table(pa.Table.from_pandas(df, schema=schema, preserve_index=False),
                   run / "agents.parquet")
    connected, hops, comps = STEPS.get(controller, STEPS["default"])
    pq.write_table(pa.table({"step": pa.array(range(4), pa.int32()),
                             "stage": pa.array([0] * 4, pa.int8()),
                             "connected": connected, "hops": pa.array(hops, pa.int16()),
                             "components": pa.array(comps, pa.int16()),
                             "largest": pa.array([2] * 4, pa.int16()),
                             "delivered": pa.array(range(4), pa.int32()),
                             "transmissions": pa.array([1] * 4, pa.int16())}),
                   run / "steps.parquet")
    return run


def write_failed(runs_dir: Path, env: str, controller: str, seed: int) -> Path:
    """Write a failed run: error.json only."""
    sc = scenario_of(env)
    run = runs_dir / f"{sc['name']}-{_hash(env)[:12]}-{controller}-s{seed}"
    run.mkdir(parents=True)
    (run / "error.json").write_text(json.dumps({
        "scenario": sc["name"], "label": sc["label"], "scenario_hash": _hash(env),
        "controller": controller, "seed": seed, "error": "ValueError: boom\nsecond line",
        "traceback": "Traceback ..."}))
    return run


def write_summary_parquet(root: Path, grid_prefix: str = "") -> None:
    """Build summary.parquet from the run directories, as a sweep does."""
    rows = []
    for path in sorted((root / "runs").glob("*/summary.json")):
        row = json.loads(path.read_text())
        row.pop("labels")
        for k, v in row.pop("grid").items():
            row[grid_prefix + k] = v
        rows.append(row)
    pd.DataFrame(rows).to_parquet(root / "summary.parquet")


def write_experiment(root: Path, fitness: dict[tuple[str, str], list[float]] = FITNESS,
                     failed: bool = True, parquet: bool = True) -> Path:
    """The shared synthetic experiment: FITNESS runs, one failed rhgn run, summary.parquet."""
    for (env, ctl), values in fitness.items():
        for seed, f in enumerate(values):
            write_run(root / "runs", env, ctl, seed, f)
    if failed:
        write_failed(root / "runs", "1.1", "rhgn", 3)
    if parquet:
        write_summary_parquet(root)
    return root


@pytest.fixture()
def experiment_dir(tmp_path: Path) -> Path:
    return write_experiment(tmp_path / "exp")


def test_loads_runs_environments_and_failed(experiment_dir: Path) -> None:
    """Every successful run is a row; environment is the label, else the name; failed listed."""
    exp = load_experiment(experiment_dir)
    assert len(exp.runs) == sum(len(v) for v in FITNESS.values())
    assert exp.source == "summary.parquet"
    assert exp.environments == ["1.1", "1.2", "gen-a"]
    assert exp.controllers == ["mb1", "mb2", "mb3", "rhgn", "rand"]
    assert exp.failed[["environment", "controller", "seed", "error"]].values.tolist() == [
        ["1.1", "rhgn", 3, "ValueError: boom"]]
    assert exp.runs["run_dir"].map(lambda d: Path(d).is_dir()).all()
    assert exp.grid_keys == ()


def test_rebuilds_without_summary_parquet(tmp_path: Path) -> None:
    """Without summary.parquet the table is rebuilt from runs/*/summary.json, same content."""
    with_pq = load_experiment(write_experiment(tmp_path / "a"))
    without = load_experiment(write_experiment(tmp_path / "b", parquet=False))
    assert without.source == "summary.json files"
    cols = ["run_id", "environment", "controller", "seed", "fitness", "completed"]
    key = ["run_id"]
    pd.testing.assert_frame_equal(with_pq.runs[cols].sort_values(key).reset_index(drop=True),
                                  without.runs[cols].sort_values(key).reset_index(drop=True))
    assert len(without.failed) == 1


def test_accepts_directory_of_run_directories(tmp_path: Path) -> None:
    """A directory whose subdirectories are run directories loads; .tmp-* dirs are ignored."""
    write_run(tmp_path, "1.1", "mb1", 0, 0.5)
    write_run(tmp_path, "1.1", "mb2", 0, 0.4)
    (tmp_path / ".env-1.1-x.tmp-123").mkdir()
    exp = load_experiment(tmp_path)
    assert sorted(exp.runs["controller"]) == ["mb1", "mb2"]


@pytest.mark.parametrize("prefix", ["", "grid."])
def test_grid_columns_become_grid_keys(tmp_path: Path, prefix: str) -> None:
    """Grid columns named by the dotted key, with or without 'grid.', are the study's keys."""
    for i, power in enumerate([0, 5]):
        write_run(tmp_path / "runs", "1.1", "mb1", 0, 0.1 * i, grid={"jammers[0].power_dbm": power},
                  scenario_hash=f"{i}" * 64)
    write_summary_parquet(tmp_path, prefix)
    exp = load_experiment(tmp_path)
    assert exp.grid_keys == ("jammers[0].power_dbm",)
    assert sorted(exp.runs["jammers[0].power_dbm"]) == [0, 5]


def test_missing_directory_is_an_analysis_error(tmp_path: Path) -> None:
    """A results directory that does not exist, or holds no runs, is a one-line AnalysisError."""
    with pytest.raises(AnalysisError, match="does not exist"):
        load_experiment(tmp_path / "nope")
    with pytest.raises(AnalysisError, match="no runs found"):
        load_experiment(tmp_path)


def test_every_top_level_scenario_key_can_be_a_grid_column() -> None:
    """A study's override of any top-level section (``idle_stop`` from ``sweep --idle-stop``,
    ``mac``, ...) is shown as a grid axis or fixed setting; ``seed`` is the run seed's column,
    so its override arrives as ``grid.seed``."""
    from analysis.loading import _SCENARIO_KEYS
    from desim.scenario.schema import Scenario

    assert set(Scenario.model_fields) - {"seed"} <= _SCENARIO_KEYS
