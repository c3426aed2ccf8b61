"""Report speed: `analysis.report` over a synthetic experiment, beside a bare column read.

Generates an experiment directory of `--runs` runs (8 designed environments × 5 controllers ×
seeds) with full traces of `--steps` steps × `--agents` agents each, then, in this process:
1. baseline: read, for every run, only the trace columns the report needs (pyarrow `columns=`);
2. the report (`analysis.report`), which reads the same columns and renders every figure.
Prints wall seconds, their ratio, and peak RSS (resource.getrusage) after each phase.
Asserts nothing.

    /work/venv/bin/python benchmarks/report_speed.py [--runs 2000] [--steps 5000] [--agents 8]
        [--workers 1] [--dir DIR] [--keep]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from analysis import report

ENVS = ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3", "3.1", "3.2"]
TRAINED = ENVS[:6]
CONTROLLERS = ["mb1", "mb2", "mb3", "rhgn", "rand"]


def _scenario(env: str, steps: int) -> dict:
    return {"name": f"env-{env}", "label": env, "steps": steps,
            "arena": {"width": 100, "height": 100},
            "swarm": {"size": 8, "start": {"center": [15, 50], "radius": 5}},
            "nodes": [{"id": "source", "position": [20, 50]}, {"id": "sink", "position": [80, 50]}],
            "walls": [{"start": [40, 30], "end": [40, 70], "attenuation_db": 5},
                      {"start": [60, 20], "end": [60, 80], "attenuation_db": 100}],
            "jammers": [{"id": "j1", "position": [50, 50], "power_dbm": 5}],
            "stages": [{"packets": 1000, "traffic": {"source": {"out": 100},
                                                     "sink": {"in": 100}},
                        "jammers_active": ["j1"] if env.startswith("2") else [],
                        "waypoints": {}}]}


def _write_run(runs: Path, env: str, ctl: str, seed: int, steps: int, agents: int,
               rng: np.random.Generator) -> dict:
    h = f"{ENVS.index(env):02d}" * 32
    run_id = f"env-{env}-{h[:12]}-{ctl}-s{seed}"
    run = runs / run_id
    run.mkdir(parents=True)
    fitness = float(np.clip(rng.normal(0.3 if ctl != "mb2" else -0.2, 0.3), -1, 1))
    summary = {"scenario": f"env-{env}", "label": env, "scenario_hash": h, "controller": ctl,
               "seed": seed, "p": 1000, "p_s": 1000, "acks_delivered": 1000, "T": steps,
               "T_s": steps, "fitness": fitness, "completed": fitness > 0, "n_agents": agents,
               "stages": 1, "labels": TRAINED if ctl == "rhgn" else [], "grid": {},
               "wall_seconds": 1.0, "sim_seconds": steps / 10, "version": "0.1.0"}
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "scenario.yaml").write_text(yaml.safe_dump(_scenario(env, steps)))
    n = steps * agents
    step = np.repeat(np.arange(steps, dtype=np.int32), agents)
    agent = np.tile(np.arange(agents, dtype=np.int16), steps)
    selected = step % 500 == 0
    if ctl == "rhgn":
        behaviour = rng.integers(1, 4, n).astype(np.int8)
        truth = ENVS.index(env) if env in TRAINED else 0
        codes = np.where(rng.random(n) < 0.9, truth, rng.integers(0, 6, n)).astype(np.int32)
        none = step < 10
        prediction = pa.DictionaryArray.from_arrays(pa.array(codes, mask=none),
                                                    pa.array(TRAINED))
    else:
        behaviour = np.full(n, 1 + seed % 3 if ctl == "rand" else int(ctl[-1]), np.int8)
        prediction = pa.DictionaryArray.from_arrays(pa.nulls(n, pa.int32()),
                                                    pa.array([], pa.string()))
    xy = np.cumsum(rng.normal(0, 0.02, (steps, agents, 2)), axis=0).reshape(n, 2) + 50
    pq.write_table(pa.table({
        "step": step, "agent": agent, "stage": np.zeros(n, np.int8), "behaviour": behaviour,
        "prediction": prediction, "selected": selected, "x": xy[:, 0].astype(np.float32),
        "y": xy[:, 1].astype(np.float32)}), run / "agents.parquet")
    connected = rng.random(steps) < 0.6
    pq.write_table(pa.table({
        "step": np.arange(steps, dtype=np.int32), "stage": np.zeros(steps, np.int8),
        "connected": connected,
        "hops": np.where(connected, rng.integers(1, 6, steps), -1).astype(np.int16),
        "components": rng.integers(1, 5, steps).astype(np.int16),
        "largest": np.full(steps, agents, np.int16),
        "delivered": np.arange(steps, dtype=np.int32),
        "transmissions": np.ones(steps, np.int16)}), run / "steps.parquet")
    return {k: v for k, v in summary.items() if k not in ("labels", "grid")}


def generate(root: Path, runs: int, steps: int, agents: int, seed: int = 0) -> None:
    """Write an experiment directory of `runs` runs with summary.parquet."""
    rng = np.random.default_rng(seed)
    per_seed = len(ENVS) * len(CONTROLLERS)
    rows = []
    for i in range(runs):
        env, ctl = ENVS[i % per_seed // len(CONTROLLERS)], CONTROLLERS[i % len(CONTROLLERS)]
        rows.append(_write_run(root / "runs", env, ctl, i // per_seed, steps, agents, rng))
    pd.DataFrame(rows).to_parquet(root / "summary.parquet")


def _peak_mb() -> float:
    """Peak RSS of this process in MB (Linux reports ru_maxrss in KB).

    With --workers > 1 the workers are children of the forkserver, not of this process, so
    their RSS is not included.
    """
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--agents", type=int, default=8)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--dir", type=Path, default=None,
                        help="experiment directory to reuse (generated if absent)")
    parser.add_argument("--keep", action="store_true", help="keep the generated directory")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="desim-report-bench-"))
    root = args.dir or tmp / "exp"
    if not (root / "summary.parquet").is_file():
        t0 = time.perf_counter()
        generate(root, args.runs, args.steps, args.agents)
        print(f"generated {args.runs} runs × {args.steps} steps × {args.agents} agents "
              f"({args.runs * args.steps * args.agents / 1e6:.0f}M agent rows) in "
              f"{time.perf_counter() - t0:.1f} s at {root}")
    size = sum(p.stat().st_size for p in root.rglob("*.parquet")) / 1e6
    print(f"parquet on disk: {size:.0f} MB; peak RSS so far {_peak_mb():.0f} MB")

    t0 = time.perf_counter()
    rows = 0
    for run in sorted((root / "runs").iterdir()):
        rows += pq.read_table(run / "agents.parquet", columns=[
            "step", "stage", "behaviour", "prediction", "selected", "x", "y"],
            read_dictionary=["prediction"]).num_rows
        pq.read_table(run / "steps.parquet", columns=["connected", "hops", "components"])
    baseline = time.perf_counter() - t0
    print(f"baseline (read the report's columns of every trace): {baseline:.1f} s, "
          f"{rows / 1e6:.0f}M agent rows; peak RSS {_peak_mb():.0f} MB")

    t0 = time.perf_counter()
    result = report(root, tmp / "report", workers=args.workers)
    wall = time.perf_counter() - t0
    print(f"report (workers={args.workers}): {wall:.1f} s = {wall / baseline:.2f} × baseline; "
          f"{len(result.figures)} figures, {len(result.tables)} tables; peak RSS "
          f"{_peak_mb():.0f} MB")
    if args.keep or args.dir:
        print(f"kept {tmp}")
    else:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
