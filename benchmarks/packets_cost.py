"""Cost of the per-packet flow records (packets.parquet) at 1,000 data packets.

    python benchmarks/packets_cost.py [--env env-1.2] [--controller mb2] [--repeat 3]

Measured in one process: (a) the run with the flow bookkeeping (as desim runs), (b) the same run
with `Traffic.sent` made a no-op (the per-transmission part of the bookkeeping; the per-hand-over
counters cost one integer add each and are not removable without editing the kernel), and (c)
building the frame and writing it as Parquet. Prints each and the ratio of recording, (a − b) +
(c), to the run time (a). The same seed gives bit-identical runs, so the three share their work.
"""

from __future__ import annotations

import argparse
import io
import time

from desim.core.simulation import Simulation
from desim.net.traffic import Traffic
from desim.scenario.loading import load_scenario


def timed_run(sc, controller: str, seed: int) -> tuple[float, Simulation]:
    sim = Simulation(sc, controller, seed)
    t0 = time.perf_counter()
    sim.run()
    return time.perf_counter() - t0, sim


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="env-1.2")
    ap.add_argument("--controller", default="mb2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario(f"scenarios/designed/{args.env}.yaml")
    timed_run(sc, args.controller, args.seed)  # warm-up: compiled kernels loaded
    with_rec, without, frame_s = [], [], []
    real = Traffic.sent
    for _ in range(args.repeat):
        t, sim = timed_run(sc, args.controller, args.seed)
        with_rec.append(t)
        t0 = time.perf_counter()
        frame = sim.traffic.packet_frame(sim.node_ids)
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        frame_s.append(time.perf_counter() - t0)
        Traffic.sent = lambda self, pkt, ok: None
        try:
            without.append(timed_run(sc, args.controller, args.seed)[0])
        finally:
            Traffic.sent = real
    a, b, c = min(with_rec), min(without), min(frame_s)
    print(f"{args.env} {args.controller} seed {args.seed}: {sim.total_packets} data packets, "
          f"{len(frame)} rows, {buf.tell():,} bytes of Parquet")
    print(f"run with flow bookkeeping   {a:8.3f} s")
    print(f"run without Traffic.sent    {b:8.3f} s   (baseline, same process)")
    print(f"frame + Parquet             {c:8.3f} s")
    print(f"recording / run             {((a - b) + c) / a:8.1%}")


if __name__ == "__main__":
    main()
