"""Bit-identity check of whole runs: record digests of a fixed set of runs, or compare with a record.

    python benchmarks/identity_check.py --write ref.json     # record (e.g. before a change)
    python benchmarks/identity_check.py --check ref.json     # re-run, compare; exit 1 on a difference
    python benchmarks/identity_check.py --check ref.json --only env-2.2:mb1   # a subset

Each run (scenario, controller, seed, steps) keeps: delivered data and acknowledgements, end and
completed step, fitness, and sha256 digests of the final positions, of the trace arrays, of the
link-statistics rows, of the link changes (edges.parquet's rows), of a per-step record (float64 positions, sensed noise, undecoded noise,
buffer fills, neighbour matrices) and, for runs with the pattern builder, of every step's (A, 49)
pattern array. A speed change to the kernel, the radio or the behaviours must leave every digest
unchanged: the calibration sweeps depend on runs being reproducible to the last bit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import desim
from desim.core.simulation import Simulation
from desim.record.fitness import fitness

ROOT = Path(__file__).resolve().parents[1]

# (environment, controller, patterns): every run below is made for each seed in SEEDS.
RUNS = [
    ("env-1.1", "mb1", False), ("env-1.1", "mb2", False), ("env-1.2", "mb2", False),
    ("env-1.3", "mb1", False), ("env-1.3", "mb2", False), ("env-2.2", "mb1", False),
    ("env-2.2", "mb3", False), ("env-2.3", "mb3", False), ("env-3.2", "mb3", False),
    ("env-3.1", "mb2", False), ("env-2.3", "mb1", True), ("env-2.3", "mb2", True),
    ("env-2.3", "rhgn", False), ("env-1.2", "rhgn", False), ("env-3.2", "rhgn", False),
    # Variants that complete stages, move a node and draw per-link shadowing (see _variant).
    ("env-1.3/short", "mb1", False), ("env-2.2/two-stages", "mb3", False),
    ("env-2.2/mobile", "mb1", False),
    # 60 agents: the sparse channel and the sparse-path observation, link statistics and hops.
    ("env-1.2/swarm-60", "mb1", False), ("env-1.2/swarm-60", "mb2", False),
    ("env-2.3/swarm-60", "mb3", False), ("env-2.3/swarm-60", "rhgn", False),
]
SEEDS = (0, 1)


def _sha(*arrays) -> hashlib._Hash:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h


def _variant(name: str):
    """A designed scenario, or one changed to reach paths the designed runs do not in 3000 steps:
    ``short`` (30 packets: the run completes), ``two-stages`` (20 packets, then 20 with the
    jammer on), ``mobile`` (node A follows waypoints; per-link shadowing), ``swarm-60`` (60
    agents: more devices than the channel's dense form takes)."""
    env, _, kind = name.partition("/")
    sc = desim.load_scenario(ROOT / "scenarios" / "designed" / f"{env}.yaml")
    st = sc.stages[0]
    if kind == "short":
        sc = sc.model_copy(update={"stages": [st.model_copy(update={"packets": 30})]})
    elif kind == "two-stages":
        sc = sc.model_copy(update={"stages": [
            st.model_copy(update={"packets": 20}),
            st.model_copy(update={"packets": 20, "jammers_active": ("j1",)})]})
    elif kind == "mobile":
        wp = {"A": [[40.0, 30.0], [45.0, 60.0], [20.0, 20.0]]}
        sc = sc.model_copy(update={
            "stages": [st.model_copy(update={"waypoints": wp})],
            "radio": sc.radio.model_copy(update={"shadowing": "per_link"})})
    elif kind == "swarm-60":
        sc = sc.model_copy(update={"swarm": sc.swarm.model_copy(update={"size": 60})})
    return sc


def one_run(env: str, controller: str, seed: int, steps: int, patterns: bool) -> dict:
    sc = _variant(env)
    step_h = hashlib.sha256()
    pat_h = hashlib.sha256()
    observers = []

    def record(sim, obs):
        for a in (sim.positions, sim.noise_dbm, sim.undecoded_dbm, sim.traffic.fill,
                  np.asarray(obs.nbr, bool), obs.nbr_rx, obs.nbr_dist, obs.head, obs.sink,
                  obs.source):
            step_h.update(np.ascontiguousarray(a).tobytes())

    observers.append(record)
    if patterns:
        from desim.sensing.patterns import PatternBuilder

        builder = PatternBuilder(sc.swarm.size)
        observers.append(lambda sim, obs: pat_h.update(builder.update(obs).tobytes()))
    sim = Simulation(sc, controller, seed, steps=steps, observers=observers,
                     scenario_dir=str(ROOT / "scenarios" / "designed"))
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    tr = sim.traffic
    t_s = sim.completed_step if sim.completed_step is not None else sim.T
    t = sim.trace
    r = t.rows
    out = {
        "delivered": int(tr.delivered_data), "acks": int(tr.delivered_acks),
        "end_step": sim.end_step, "completed_step": sim.completed_step,
        "fitness": fitness(int(tr.delivered_data), sim.total_packets, int(t_s), sim.T),
        "final_positions": _sha(sim.positions).hexdigest(),
        "trace": _sha(t.step[:r], t.stage[:r], t.behaviour[:r], t.prediction[:r],
                      t.selected[:r], t.xy[:r]).hexdigest(),
        "links": hashlib.sha256(repr(sim.links.rows).encode()).hexdigest(),
        "edges": hashlib.sha256(pd.util.hash_pandas_object(
            sim.links.edge_frame(), index=False).to_numpy().tobytes()).hexdigest(),
        "per_step": step_h.hexdigest(),
    }
    if patterns:
        out["patterns"] = pat_h.hexdigest()
    return out, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--only", nargs="*", help="run only these env:controller keys")
    args = ap.parse_args()
    ref = None
    if args.check:
        record = json.loads(args.check.read_text())
        if record["steps"] != args.steps:
            sys.exit(f"{args.check}: recorded with --steps {record['steps']}, not {args.steps}")
        ref = record["runs"]
    results, bad, missing = {}, 0, 0
    for env, ctl, pat in RUNS:
        for seed in SEEDS:
            key = f"{env}:{ctl}{'+patterns' if pat else ''}:{seed}"
            if args.only and f"{env}:{ctl}" not in args.only and key not in args.only:
                continue
            res, wall = one_run(env, ctl, seed, args.steps, pat)
            results[key] = res
            status = ""
            if ref is not None and key not in ref:
                status = "not in the record (a run added since it was written)"
                missing += 1
            elif ref is not None:
                diff = [k for k in res if k in ref[key] and ref[key][k] != res[k]]
                status = "identical" if not diff else f"DIFFERS in {', '.join(diff)}"
                bad += bool(diff)
            print(f"{key:28s} {wall:6.2f} s  delivered {res['delivered']:4d}  "
                  f"T_s {res['completed_step']}  fitness {res['fitness']:.4f}  {status}",
                  flush=True)
    if args.write:
        args.write.write_text(json.dumps({"steps": args.steps, "runs": results}, indent=1))
    else:
        extra = f" ({missing} runs not in the record)" if missing else ""
        print(("all identical" if not bad else f"{bad} runs differ") + extra)
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
