"""The per-step recall call: `RHGN.predict_proba_many` with a memo against `RHGN.stream`.

    python benchmarks/rhgn_stream.py                 # Env 2.3 and 1.2, 3,000 steps each
    python benchmarks/rhgn_stream.py --steps 1000 --envs env-3.1

Records every step's (A, 49) patterns of an R-HGN run of each environment (the shipped model),
then replays that sequence of batches through both calls, interleaved, ``--rounds`` times in one
process, and prints the minimum µs per call of each and their ratio. Both calls' results are
compared on every batch (they must be equal to the bit; the benchmark stops if not). Asserts
nothing about time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def patterns_of(env: str, steps: int) -> tuple[list[np.ndarray], object]:
    from desim.core.simulation import Simulation
    from desim.scenario.loading import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "designed" / f"{env}.yaml")
    sim = Simulation(sc, "rhgn", 0, steps=steps)
    ctl = sim.controller
    seen: list[np.ndarray] = []
    update = ctl.builder.update

    def record(obs):
        out = update(obs)
        seen.append(out.copy())
        return out

    ctl.builder.update = record
    sim.run()
    return seen, ctl.model


def time_calls(model, batches: list[np.ndarray], rounds: int) -> tuple[float, float]:
    n = len(batches[0])
    best_many = best_stream = float("inf")
    for _ in range(rounds):
        memo: dict = {}
        t = time.perf_counter()
        for b in batches:
            model.predict_proba_many(b, memo)
        best_many = min(best_many, time.perf_counter() - t)
        stream = model.stream(n)
        t = time.perf_counter()
        for b in batches:
            stream.predict(b)
        best_stream = min(best_stream, time.perf_counter() - t)
    return best_many / len(batches) * 1e6, best_stream / len(batches) * 1e6


def check_equal(model, batches: list[np.ndarray]) -> None:
    memo: dict = {}
    stream = model.stream(len(batches[0]))
    for b in batches:
        complete = np.empty(len(b), np.bool_)
        p, f = model.predict_proba_many(b, memo, complete)
        q, g, c = stream.predict(b)
        if p.tobytes() != q.tobytes() or (f != g).any() or (complete != c).any():
            sys.exit("the stream's results differ from predict_proba_many's")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--envs", nargs="*", default=["env-2.3", "env-1.2"])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    print(f"{'env':10} {'agents':>6} {'steps':>6} {'many µs':>9} {'stream µs':>10} {'ratio':>6}")
    for env in args.envs:
        batches, model = patterns_of(env, args.steps)
        check_equal(model, batches)
        many, stream = time_calls(model, batches, args.rounds)
        print(f"{env:10} {len(batches[0]):6d} {len(batches):6d} {many:9.2f} {stream:10.2f} "
              f"{many / stream:5.2f}x")


if __name__ == "__main__":
    main()
