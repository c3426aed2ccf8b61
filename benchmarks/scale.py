"""Scale: MB-1 in a 300 m arena with walls, from 8 to 10,000 agents; steps per second, peak
memory and usable links, each size in a fresh process.

    python benchmarks/scale.py                          # 8 ... 10,000 agents
    python benchmarks/scale.py --sizes 8 100 1000 10000 --steps 20
    python benchmarks/scale.py --controller rhgn        # R-HGN's swarm (patterns, recall, sharing)

The swarm starts spread over the arena (a disc of radius 140 m), so most agents move every step
and the radio recomputes their links: the expensive case. Cost per step is printed beside the
number of device pairs within link range ("links") and n², to show which it follows. The
baseline ratio is against a bare SimPy loop of 8 processes of the same steps, measured in the
same child process. Asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, resource, sys, time
sys.path.insert(0, {bench!r})
from run_speed import bare_simpy
from desim.core.simulation import Simulation
from desim.scenario.loading import parse_scenario
n = {n}
walls = [{{"start": [100, 0], "end": [100, 180], "attenuation_db": 100}},
         {{"start": [200, 120], "end": [200, 300], "attenuation_db": 20}},
         {{"start": [40, 240], "end": [160, 240], "attenuation_db": 20}}]
sc = parse_scenario({{
    "name": "scale", "steps": 1000, "arena": {{"width": 300, "height": 300}},
    "walls": walls,
    "nodes": [{{"id": "source", "position": [20, 150]}}, {{"id": "sink", "position": [280, 150]}}],
    "stages": [{{"packets": 1000, "traffic": {{"source": {{"out": 100}}, "sink": {{"in": 100}}}}}}],
    "swarm": {{"size": n, "start": {{"center": [150, 150], "radius": 140}}}},
}}, "scale.yaml")
sim = Simulation(sc, {controller!r}, 0, steps={warm} + {steps}, early_stop=False)
sim.run(until={warm})                      # kernels compiled, first full link computation done
t0 = time.perf_counter(); sim.run(); t = time.perf_counter() - t0
rx = sim.channel.mean_rx_dbm if sim.channel.dense else None
links = int((rx >= sim.sensitivity).sum() - 0) if rx is not None else -1
if rx is None:
    src, dst, _ = sim.channel.beacon_links(sim.active_jammers)
    links = int(len(src))
base = bare_simpy(8, {steps})
print(json.dumps({{"seconds": t, "baseline": base, "links": links, "dense": bool(sim.channel.dense),
                   "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 30, 100, 300, 1000, 3000, 10000])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--warm", type=int, default=5)
    ap.add_argument("--controller", default="mb1", help="controller of the swarm (default mb1)")
    args = ap.parse_args()
    print(f"{'agents':>7} {'steps/s':>9} {'ms/step':>9} {'ratio':>7} {'links':>10} "
          f"{'n^2':>12} {'peak MB':>8} {'channel':>7}")
    for n in args.sizes:
        code = _CHILD.format(bench=str(ROOT / "benchmarks"), n=n, steps=args.steps, warm=args.warm,
                             controller=args.controller)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, cwd=ROOT).stdout.strip().splitlines()[-1]
        r = json.loads(out)
        sps = args.steps / r["seconds"]
        print(f"{n:7d} {sps:9.1f} {1e3 / sps:9.2f} {r['seconds'] / r['baseline']:7.0f} "
              f"{r['links']:10,d} {(n + 2) ** 2:12,d} {r['rss_mb']:8.0f} "
              f"{'dense' if r['dense'] else 'sparse':>7}", flush=True)


if __name__ == "__main__":
    main()
