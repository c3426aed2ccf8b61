"""What R-HGN costs on top of the MB it runs: each designed environment × MB-k, MB-k alone
against R-HGN whose behaviour map sends every environment to MB-k (initial behaviour MB-k too).

    python benchmarks/rhgn_overhead.py                    # 5,000 steps, all eight environments
    python benchmarks/rhgn_overhead.py --steps 2000 --envs env-2.3 --mbs mb3

With belief sharing on the beacon (no data slot, DESIGN §4.12) such an R-HGN run moves and
sends exactly as MB-k does, so the two runs are the same trajectory and the ratio is R-HGN's own
cost: pattern building, recall, sharing, selection and its trace columns. The benchmark checks
that the runs are the same (packets delivered and acknowledged, the completion step, the final
positions and buffers) and says so per row;
a row whose runs differ is not a pure overhead figure. Times are CPU seconds
(`time.process_time`, less sensitive to other jobs on the machine), each the minimum of
``--rounds`` interleaved rounds, in one process, early stop off. Asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ENVS = ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3", "env-3.1", "env-3.2"]


def forced_model(where: Path, number: int) -> Path:
    """A copy of the shipped model whose map sends every label to behaviour ``number``."""
    from behaviours.rhgn_model import default_model_path

    src = Path(default_model_path())
    dst = where / f"all-mb{number}.npz"
    shutil.copyfile(src, dst)
    side = json.loads(src.with_suffix(".map.json").read_text())
    side["map"] = {label: number for label in side["map"]}
    dst.with_suffix(".map.json").write_text(json.dumps(side))
    return dst


def run_once(scenario, controller: str, steps: int) -> tuple[float, tuple]:
    """CPU seconds of one run and what identifies its trajectory."""
    from desim.core.simulation import Simulation

    sim = Simulation(scenario, controller, 0, steps=steps, early_stop=False, trace_every=1)
    t0 = time.process_time()
    sim.run()
    cpu = time.process_time() - t0
    st = sim.state
    return cpu, (st.delivered, st.acknowledged, st.completed_step, st.positions.tobytes(),
                 st.buffer_fill.tobytes())


def main() -> None:
    from desim.scenario.loading import parse_scenario, read_mapping

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--envs", nargs="+", default=ENVS)
    ap.add_argument("--mbs", nargs="+", default=["mb1", "mb2", "mb3"])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rhgn-overhead-"))
    try:
        models = {mb: forced_model(tmp, int(mb[2:])) for mb in args.mbs}
        print(f"{args.steps} steps, early stop off, CPU seconds (min of {args.rounds} rounds)")
        print(f"{'env':8} {'MB':4} {'MB s':>7} {'R-HGN s':>8} {'ratio':>6}  same run")
        ratios = []
        for env in args.envs:
            data = read_mapping(ROOT / "scenarios" / "designed" / f"{env}.yaml")
            plain = parse_scenario(data, env)
            for mb in args.mbs:
                forced = parse_scenario({**data, "rhgn": {"model": str(models[mb]),
                                                          "initial_behaviour": mb}}, env)
                run_once(forced, "rhgn", 50)      # kernels and the model loaded, untimed
                best = {"mb": np.inf, "rhgn": np.inf}
                keys = {}
                for _ in range(args.rounds):
                    for ctl, sc in (("mb", plain), ("rhgn", forced)):
                        cpu, keys[ctl] = run_once(sc, mb if ctl == "mb" else "rhgn", args.steps)
                        best[ctl] = min(best[ctl], cpu)
                same = keys["mb"] == keys["rhgn"]
                ratio = best["rhgn"] / best["mb"]
                if same:
                    ratios.append(ratio)
                print(f"{env:8} {mb:4} {best['mb']:7.2f} {best['rhgn']:8.2f} {ratio:6.2f}  "
                      f"{'yes' if same else 'NO (trajectories differ)'}", flush=True)
        if ratios:
            print(f"\nR-HGN over the MB it runs, same trajectories: x{min(ratios):.2f} to "
                  f"x{max(ratios):.2f} (median x{float(np.median(ratios)):.2f}, {len(ratios)} rows)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
