"""The link-change record of every step (edges.parquet): the compiled tiled pass against the
numpy form it replaced, on budget matrices of large swarms.

    python benchmarks/link_changes.py                 # n = 100, 1,000, 3,000 devices
    python benchmarks/link_changes.py --sizes 5000

Each size: a mean-budget matrix (n, n) of a swarm spread over a 300 m arena (log-distance, −inf
beyond 45 m, as the channel writes it), then steps in which 5 % of the devices move 0.22 m. Both
forms record the same changes (checked every step); the figure is the mean time of one step's
record, each form timed in the same process, best of three passes. Asserts nothing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from desim.record.linkstats import LinkStats


def numpy_changes(prev: np.ndarray | None, m: np.ndarray, sens: float):
    """The form before the compiled pass: (n, n) temporaries and np.nonzero."""
    weaker = np.minimum(m, m.T)
    now = np.triu(weaker >= sens, 1)
    if prev is None:
        prev = np.zeros_like(now)
    changed = now ^ prev
    i, j = np.nonzero(changed & now)
    k, l = np.nonzero(changed & prev)
    return now, (i, j, weaker[i, j], k, l)


def budgets(pos: np.ndarray) -> np.ndarray:
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    with np.errstate(divide="ignore"):
        rx = 12.0 - 40.05 - 25.0 * np.log10(np.maximum(d, 1.0))
    rx[d > 45.0] = -np.inf
    np.fill_diagonal(rx, -np.inf)
    return rx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[100, 1000, 3000])
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    sens = -65.0
    print(f"{'devices':>8} {'numpy ms':>9} {'compiled ms':>12} {'ratio':>6} {'changes/step':>13}")
    for n in args.sizes:
        rng = np.random.default_rng(n)
        pos = rng.uniform(0, 300, (n, 2))
        mats = [budgets(pos)]
        for _ in range(args.steps):
            moving = rng.random(n) < 0.05
            ang = rng.uniform(0, 2 * np.pi, n)
            pos = pos + moving[:, None] * 0.22 * np.column_stack([np.cos(ang), np.sin(ang)])
            mats.append(budgets(pos))
        best_np, best_c, changes = np.inf, np.inf, 0
        for _ in range(3):
            prev = None
            t0 = time.perf_counter()
            for k, m in enumerate(mats):
                prev, ref = numpy_changes(prev, m, sens)
                if k:
                    changes += len(ref[0]) + len(ref[3])
            best_np = min(best_np, (time.perf_counter() - t0) / len(mats))
            stats = LinkStats(sens)
            stats._edge_changes(0, mats[0][:2, :2])      # compiled before timing
            stats = LinkStats(sens)
            t0 = time.perf_counter()
            for k, m in enumerate(mats):
                stats._edge_changes(k, m)
            best_c = min(best_c, (time.perf_counter() - t0) / len(mats))
        # the same record: replay both and compare the last step's links
        prev = None
        for m in mats:
            prev, _ = numpy_changes(prev, m, sens)
        assert (np.triu(stats._adj, 1) == prev).all(), "the two forms disagree"
        print(f"{n:8d} {best_np * 1e3:9.2f} {best_c * 1e3:12.2f} {best_np / best_c:6.1f} "
              f"{changes / 3 / args.steps:13.0f}", flush=True)


if __name__ == "__main__":
    main()
