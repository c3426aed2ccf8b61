"""Every designed environment × every controller: wall time, ratio to a bare SimPy loop, and
peak memory of each run, each in a fresh process (the worst case users pay, not the cheapest).

    python benchmarks/designed_matrix.py                  # 50,000 steps, early stop off
    python benchmarks/designed_matrix.py --steps 10000    # a quicker look
    python benchmarks/designed_matrix.py --docs docs/performance.md   # and write the table there

The baseline is measured in the same child process as its run: 8 SimPy processes × the same
steps of unit timeouts. Each run is made as `desim run` makes it (`desim.core.runner.run`, then
`write_run` into a temporary directory); the seconds are its simulation's. Peak RSS is the
child's own (`resource.getrusage`), so it includes the interpreter and libraries: "sim" when the
simulation ends, "run" once the results are written (the peak a user's run reaches). R-HGN's
overhead is against the mean of the three MBs in the same environment. Asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENVS = ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3", "env-3.1", "env-3.2"]
CONTROLLERS = ["mb1", "mb2", "mb3", "rand", "rhgn"]

_CHILD = """
import json, resource, sys, tempfile, time
sys.path.insert(0, {bench!r})
import os; os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")   # as the command line
from run_speed import bare_simpy
from desim.core import runner
from desim.core.simulation import Simulation
from desim.record.results import write_run
from desim.scenario.loading import load_scenario
def hwm():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
sc = load_scenario({path!r})
Simulation(sc, {ctl!r}, 0, steps=50, early_stop=False).run()      # compiled kernels loaded
base = bare_simpy(8, {steps})
timed = {{}}
run = Simulation.run
def measured(self, *a, **k):
    t0 = time.perf_counter(); out = run(self, *a, **k)
    timed.update(seconds=time.perf_counter() - t0, sim_mb=hwm())
    return out
Simulation.run = measured
# The whole run as `desim run` makes it: simulate, build the traces, write the results.
result = runner.run({path!r}, {ctl!r}, 0, steps={steps}, early_stop=False)
with tempfile.TemporaryDirectory() as out:
    write_run(result, out)
print(json.dumps({{**timed, "baseline": base, "rss_mb": hwm()}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--envs", nargs="+", default=ENVS)
    ap.add_argument("--controllers", nargs="+", default=CONTROLLERS)
    ap.add_argument("--docs", metavar="FILE",
                    help="also write the table between the designed-matrix markers of FILE")
    args = ap.parse_args()
    rows = {}
    print(f"{'env':8} {'ctl':5} {'seconds':>8} {'ratio':>6} {'sim MB':>7} {'run MB':>7}")
    for env in args.envs:
        for ctl in args.controllers:
            code = _CHILD.format(bench=str(ROOT / "benchmarks"),
                                 path=str(ROOT / "scenarios" / "designed" / f"{env}.yaml"),
                                 ctl=ctl, steps=args.steps)
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True, cwd=ROOT).stdout.strip().splitlines()[-1]
            r = json.loads(out)
            rows[(env, ctl)] = r
            print(f"{env:8} {ctl:5} {r['seconds']:8.2f} {r['seconds'] / r['baseline']:6.1f} "
                  f"{r['sim_mb']:7.0f} {r['rss_mb']:7.0f}", flush=True)
    if "rhgn" in args.controllers:
        print("\nR-HGN against the mean of MB-1..MB-3 in the same environment:")
        for env in args.envs:
            mbs = [rows[(env, c)]["seconds"] for c in ("mb1", "mb2", "mb3") if (env, c) in rows]
            if mbs and (env, "rhgn") in rows:
                print(f"  {env}: x{rows[(env, 'rhgn')]['seconds'] / (sum(mbs) / len(mbs)):.2f}")
    worst = max(rows.items(), key=lambda kv: kv[1]["seconds"])
    print(f"\nworst: {worst[0][0]} {worst[0][1]} {worst[1]['seconds']:.2f} s "
          f"(ratio {worst[1]['seconds'] / worst[1]['baseline']:.1f}), steps {args.steps}")
    if args.docs:
        write_docs(Path(args.docs), rows, args.steps)


START, END = "<!-- designed-matrix:start -->", "<!-- designed-matrix:end -->"


def write_docs(path: Path, rows: dict, steps: int) -> None:
    """Replace the text between the markers of ``path`` with this run's table."""
    envs = sorted({e for e, _ in rows})
    ctls = [c for c in CONTROLLERS if any((e, c) in rows for e in envs)]
    head = "| env | " + " | ".join(ctls) + " | R-HGN ÷ MB mean |"
    lines = [f"{steps:,} steps, early stop off; seconds (ratio to the bare SimPy loop, peak MB "
             "when the simulation ends / once the results are written).", "",
             head, "|" + "---|" * (len(ctls) + 2)]
    for e in envs:
        cells = []
        for c in ctls:
            r = rows.get((e, c))
            cells.append("" if r is None else
                         f"{r['seconds']:.2f} ({r['seconds'] / r['baseline']:.0f}, "
                         f"{r['sim_mb']:.0f} / {r['rss_mb']:.0f})")
        mbs = [rows[(e, c)]["seconds"] for c in ("mb1", "mb2", "mb3") if (e, c) in rows]
        over = (f"×{rows[(e, 'rhgn')]['seconds'] / (sum(mbs) / len(mbs)):.2f}"
                if mbs and (e, "rhgn") in rows else "")
        lines.append(f"| {e} | " + " | ".join(cells) + f" | {over} |")
    text = path.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{path}: no {START} ... {END} section to write")
    before, rest = text.split(START, 1)
    _, after = rest.split(END, 1)
    path.write_text(before + START + "\n" + "\n".join(lines) + "\n" + END + after)
    print(f"{path}: table written")


if __name__ == "__main__":
    main()
