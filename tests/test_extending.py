"""docs/extending.md's example plug-in (docs/examples/desim-example-plugin): a behaviour, a
path-loss model and a MAC registered by entry points, installed as a separate distribution and
run in a sweep with two worker processes; and its model against its closed form."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = ROOT / "docs" / "examples" / "desim-example-plugin"

SCENARIO = {
    "name": "plug", "steps": 1500,
    "arena": {"width": 80, "height": 40},
    "swarm": {"size": 4, "start": {"center": [20, 20], "radius": 3}},
    "radio": {"model": "dual_slope"},
    "mac": {"kind": "p_persistent", "transmit_probability": 0.7},
    "behaviours": {"mb4": {"settle_steps": 100}},
    "nodes": [{"id": "source", "position": [10, 20]}, {"id": "sink", "position": [60, 20]}],
    "stages": [{"packets": 10, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}],
}


def test_dual_slope_matches_its_closed_form() -> None:
    sys.path.insert(0, str(PLUGIN))
    try:
        from desim_example_plugin.propagation import DualSlope
    finally:
        sys.path.remove(str(PLUGIN))
    m = DualSlope(n1=2.0, n2=3.5, breakpoint_m=10.0)
    d = np.array([1.0, 5.0, 10.0, 20.0, 100.0])
    want = np.where(d <= 10, 40.05 + 20 * np.log10(d), 40.05 + 20 + 35 * np.log10(d / 10))
    assert np.allclose(m.loss_db(d), want)
    assert np.allclose(m.distance_for_loss(m.loss_db(d)), d)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The example plug-in installed with pip as its own distribution into a directory of its
    own (not into desim's environment), as a user's package would be."""
    target = tmp_path_factory.mktemp("plugin-site")
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                           str(target), str(PLUGIN)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return target


def _env(site: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}


def test_the_plugin_is_found_by_entry_point(installed: Path) -> None:
    code = ("import json; from importlib.metadata import entry_points as e; "
            "print(json.dumps({g: sorted(x.name for x in e(group=g)) for g in "
            "['desim.behaviours', 'desim.propagation', 'desim.mac']}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_env(installed), check=True).stdout
    groups = json.loads(out)
    assert "mb4" in groups["desim.behaviours"] and "dual_slope" in groups["desim.propagation"]
    assert "p_persistent" in groups["desim.mac"]


def test_a_sweep_with_two_workers_runs_the_plugin(installed: Path, tmp_path: Path) -> None:
    (tmp_path / "env.yaml").write_text(yaml.safe_dump(SCENARIO))
    study = {"study": "plug", "scenario": "env.yaml", "controllers": ["mb4", "rand"], "seeds": 3}
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "desim", "sweep", str(tmp_path / "study.yaml"),
                           "--workers", "2", "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, env=_env(installed), timeout=600)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_parquet(out / "summary.parquet")
    assert len(table) == 6 and table["error"].isna().all()
    mb4 = next(d for d in (out / "runs").iterdir() if "-mb4-" in d.name)
    agents = pd.read_parquet(mb4 / "agents.parquet")
    assert (agents["behaviour"] == 4).all()
    # After settle_steps (100) the static relays do not move; before, they spread.
    late = agents[agents["step"] >= 101]
    early = agents[agents["step"] <= 100]
    assert len(late) and late.groupby("agent")[["x", "y"]].nunique().max().max() == 1
    assert early.groupby("agent")[["x", "y"]].nunique().max().max() > 1
    stored = yaml.safe_load((mb4 / "scenario.yaml").read_text())
    assert stored["radio"]["model"] == "dual_slope" and stored["mac"]["kind"] == "p_persistent"
    # Rand(MB) now draws among four behaviours.
    assert set(pd.read_parquet(out / "summary.parquet")["controller"]) == {"mb4", "rand"}


def test_without_the_plugin_its_names_are_refused(tmp_path: Path) -> None:
    (tmp_path / "env.yaml").write_text(yaml.safe_dump(SCENARIO))
    proc = subprocess.run([sys.executable, "-m", "desim", "validate", str(tmp_path / "env.yaml")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "radio.model: 'dual_slope' is not a path-loss model" in proc.stderr
