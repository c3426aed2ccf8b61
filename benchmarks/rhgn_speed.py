"""R-HGN speed, memory and distortion benchmark on synthetic swarm-like observations.

Prints figures; asserts nothing. Usage: python benchmarks/rhgn_speed.py [--quick] [--seed N]

The "against the layer walk" section measures, in this process, the recall this package used
before its compiled one (a walk up the layers through one Python dict per GN position, one
pattern at a time) on the same stored patterns, and prints both with their ratio.

Data: 49-component observations shaped like DESIGN 4.9, from agents that hold relay positions
for long spells (mean 1,000 steps) and move between them (mean 50 steps), as a converged swarm
does. Small counts and flags change now and then; while an agent moves its distances drift
(0.02 m per step, rounded to 0.1) and signal strengths follow them; absent neighbours give -1.
Each of 6 labels (environments) has its own source-sink distance, spacing, walls and jamming.
Training and recall sets come from different agents (different seeds), so recall meets
observations never seen in training, as a swarm does.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np

import rhgn

LABELS = ("1.1", "1.2", "1.3", "2.1", "2.2", "2.3")
DIST = (35, 37, 39, 41, 42, 44, 46)  # neighbour distances; 34 source-sink, 48 wall
SIGNAL = {36: 35, 38: 37, 40: 39, 43: 42, 45: 44, 47: 46}  # signal strength <- its distance
FLAGS = tuple(range(22, 34))
COUNTERS = tuple(range(3, 19))


def observations(n: int, seed: int, agents_per_label: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """n observations (n, 49) float64 on the 0.1 grid and their labels (n,) str."""
    rng = np.random.default_rng(seed)
    k = len(LABELS)
    agents = agents_per_label * k
    steps = -(-n // agents)
    env = np.repeat(np.arange(k), agents_per_label)
    spacing = np.array([6.0, 9.0, 12.0, 7.0, 15.0, 10.0])[env]
    busy = np.array([0.3, 0.5, 0.2, 0.6, 0.4, 0.7])[env]  # P(a neighbour holds packets)
    jammed = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 1.0])[env] > 0
    walls = np.array([0.8, 0.3, 0.5, 0.1, 0.6, 0.2])[env] * 4  # walls seen below this, m
    crowd = np.array([3, 2, 2, 4, 1, 3])[env]
    x = np.full((agents, 49), -1.0)
    x[:, 0] = crowd + rng.integers(0, 2, agents)
    x[:, 1] = rng.integers(0, 2, agents)  # sink id
    x[:, 2] = 2 + rng.integers(0, 2, agents)  # source id
    x[:, COUNTERS] = (np.arange(16) % 2 == 0) * 1.0  # one sink/source seen, no changes
    x[:, 20] = np.where(jammed, 4, 1)
    x[:, 21] = 0
    dist = rng.uniform(0.5, 1.5, (agents, len(DIST))) * spacing[:, None]
    present = rng.random((agents, len(DIST))) < np.array([0.95, 0.8, 0.8, 0.6, 0.3, 0.2, 0.2])
    source_sink = np.array([40.0, 55.0, 70.0, 50.0, 80.0, 65.0])[env] + rng.normal(0, 3, agents)
    wall = rng.uniform(0.3, 4.0, agents)
    jam = rng.uniform(-90.0, -50.0, agents)
    moving = np.zeros(agents, dtype=bool)
    slot_of_flag = np.repeat([0, 1, 2, 4, 5, 6], 2)  # flags follow their neighbour's presence
    out = np.empty((steps, agents, 49))
    for t in range(steps):
        flip = rng.random(agents) < np.where(moving, 1 / 50, 1 / 1000)
        moving ^= flip
        change = rng.random((agents, 49)) < np.where(moving, 0.02, 0.003)[:, None]
        x[:, 0] = np.clip(x[:, 0] + change[:, 0] * rng.integers(-1, 2, agents), 0, 8)
        for c in COUNTERS[1::2]:  # change counters: a switch now and then, forgotten later
            x[:, c] = np.clip(x[:, c] + change[:, c] * rng.choice([-1, 1], agents), 0, 3)
        x[:, 21] = np.clip(x[:, 21] + change[:, 21] * rng.integers(-1, 2, agents), 0, 10)
        has = rng.random((agents, 6)) < busy[:, None]
        full = has & (rng.random((agents, 6)) < 0.1)
        pairs = np.stack([has, full], axis=2).reshape(agents, 12).astype(float)
        new_flags = np.where(present[:, slot_of_flag], pairs, -1.0)
        x[:, FLAGS] = np.where(change[:, FLAGS], new_flags, x[:, FLAGS])
        x[:, FLAGS] = np.where(present[:, slot_of_flag], np.maximum(x[:, FLAGS], 0), -1.0)
        x[:, 20] = np.where(change[:, 20], np.clip(x[:, 20] + rng.integers(-1, 2, agents), 0, 6),
                            x[:, 20])
        dist += moving[:, None] * rng.normal(0, 0.02, dist.shape)
        np.clip(dist, 0.2, 100.0, out=dist)
        present ^= moving[:, None] & (rng.random(present.shape) < 0.002)
        wall += moving * rng.normal(0, 0.02, agents)
        jam += moving * rng.normal(0, 0.05, agents)
        x[:, DIST] = np.where(present, np.round(dist, 1), -1.0)
        for s, d in SIGNAL.items():
            j = DIST.index(d)
            rssi = 12 - 40.05 - 25 * np.log10(np.maximum(x[:, d], 0.1))
            x[:, s] = np.where(present[:, j], np.round(rssi, 1), -1.0)
        x[:, 34] = np.round(source_sink, 1)
        x[:, 48] = np.where(wall < walls, np.round(wall, 1), -1.0)
        x[:, 19] = np.where(jammed, np.round(jam, 1), -1.0)
        out[t] = x
    labels = np.array(LABELS)[env]
    flat = out.reshape(-1, 49)[:n]
    return np.round(flat, 1), np.tile(labels, steps)[:n]


def distinct_rows(a: np.ndarray) -> np.ndarray:
    """Distinct rows of a 2-D array (sorted as bytes: much faster than unique(axis=0))."""
    a = np.ascontiguousarray(a)
    view = a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()
    return a[np.unique(view, return_index=True)[1]]


def peak_rss_reset() -> bool:
    """Reset the process's peak-RSS mark (Linux); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def speed(n_train: int, n_recall: int, seed: int) -> None:
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    t = time.perf_counter()
    x, y = observations(n_train, seed)
    xr, _ = observations(n_recall, seed + 1)
    print(f"data: {n_train:,} training and {n_recall:,} recall observations generated in "
          f"{time.perf_counter() - t:.1f} s")
    for name, data in (("training", x), ("recall", xr)):
        whole = len(distinct_rows(data))
        parts = [len(distinct_rows(data[:, list(p)])) for p in rhgn.DEFAULT_PARTS]
        print(f"  {name}: distinct observations {whole:,} ({whole / len(data):.1%}); distinct "
              f"network / packets / distance parts {parts[0]:,} / {parts[1]:,} / {parts[2]:,}")

    before = rss_mb()
    reset = peak_rss_reset()
    t = time.perf_counter()
    model = rhgn.RHGN(LABELS, cache_size=1 << 20).fit(x, y)
    train_s = time.perf_counter() - t
    peak = peak_rss_mb()
    st = model.stats()
    print(f"\ntraining: {train_s:.1f} s ({train_s / n_train * 1e6:.1f} us per observation); "
          f"RSS {before:,.0f} MB before, peak {peak:,.0f} MB"
          f"{'' if reset else ' (process high-water mark)'}, {rss_mb():,.0f} MB after")
    for name, p in zip(("network", "packets", "distance"), st.parts):
        print(f"  {name:8s} S={p.size:2d}: {p.patterns:,} patterns, {sum(p.gns):,} GNs "
              f"(per layer {list(p.gns)}), {sum(p.entries):,} entries, ~{p.bytes / 2**20:,.0f} MiB")
    print(f"  upper    S={st.upper.size:2d}: {st.upper.patterns:,} patterns, "
          f"{sum(st.upper.gns)} GNs, {sum(st.upper.entries)} entries")
    print(f"  model memory ~{st.bytes / 2**20:,.0f} MiB; {st.tuples:,} tuples")

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model.rhgn")
        t = time.perf_counter()
        model.save(path)
        save_s = time.perf_counter() - t
        size = os.path.getsize(path)
        t = time.perf_counter()
        uncached = rhgn.RHGN.load(path, cache_size=0)
        load_s = time.perf_counter() - t
        near = rhgn.RHGN.load(path, mode="nearest", cache_size=0)
    print(f"model file: {size / 1e6:.1f} MB; save {save_s:.1f} s, load {load_s:.1f} s")

    # One pattern per call, on distinct recall patterns: without a cache, then cached. Each
    # figure is the best of three runs: other processes on the machine only ever add time.
    sample = distinct_rows(xr)
    sample = sample[np.random.default_rng(seed).permutation(len(sample))[:3000]]

    stored = x[np.random.default_rng(seed).permutation(len(x))[:3000]]

    def per_call(m: rhgn.RHGN, rows: np.ndarray) -> float:
        t = time.perf_counter()
        for row in rows:
            m.predict_proba(row)
        return (time.perf_counter() - t) / len(rows) * 1e6

    unc_us = min(per_call(uncached, sample) for _ in range(3))
    full_us = min(per_call(uncached, stored) for _ in range(3))
    model.clear_cache()
    per_call(model, sample)
    cac_us = min(per_call(model, sample) for _ in range(3))
    print(f"\nrecall, one pattern per call ({len(sample):,} distinct recall patterns, best of 3):")
    print(f"  uncached {unc_us:.1f} us; cached {cac_us:.2f} us (x{unc_us / cac_us:.0f} faster)")
    print(f"  uncached on training patterns (every GN position visited): {full_us:.1f} us")

    cold = []
    for _ in range(3):
        model.clear_cache()
        t = time.perf_counter()
        proba, failed = model.predict_proba_many(xr)
        cold.append((time.perf_counter() - t) / len(xr) * 1e6)
    warm = []
    for _ in range(3):
        t = time.perf_counter()
        model.predict_proba_many(xr)
        warm.append((time.perf_counter() - t) / len(xr) * 1e6)
    cold_us, warm_us = min(cold), min(warm)
    print(f"recall, batched over {len(xr):,} patterns ({distinct_rows(xr).shape[0]:,} distinct): "
          f"{cold_us:.2f} us per pattern from an empty cache, {warm_us:.2f} us cached "
          f"(x{unc_us / warm_us:.0f} vs uncached single)")
    print(f"  predictions for {1 - failed.mean():.1%} of the recall patterns (exact mode)")

    few = sample[:300]
    t = time.perf_counter()
    near.predict_proba(few[0])
    build_s = time.perf_counter() - t
    t = time.perf_counter()
    for row in few[1:]:
        near.predict_proba(row)
    near_us = (time.perf_counter() - t) / (len(few) - 1) * 1e6
    print(f"nearest mode: first recall {build_s:.1f} s (builds the nearest index), then "
          f"{near_us:.0f} us per uncached pattern")


class DictWalk:
    """Exact recall as rhgn did it before the compiled binary search: per column a dict from
    value to GN slot, per GN position a dict from packed entry key to node, walked layer by layer
    one pattern at a time (tests/test_rhgn_kernels.py holds the same walk as the reference)."""

    def __init__(self, size: int) -> None:
        self.width = size + (1 - size % 2)
        self.pad = [0] * (self.width - size)
        self.gates = [{} for _ in range(self.width)]
        self.tables = [[{} for _ in range(self.width - 2 * layer)]
                       for layer in range((self.width + 1) // 2)]

    @staticmethod
    def _key(layer, j, prev, m):
        lo, mid, hi = (j - 1, j, j + 1) if layer == 0 else (j, j + 1, j + 2)
        return (((prev[lo] if j > 0 else 0) << 42) | (prev[mid] << 21)
                | (prev[hi] if j < m - 1 else 0))

    def store(self, q: list[int]) -> int:
        prev = [g.setdefault(v, len(g)) for g, v in zip(self.gates, q + self.pad)]
        for layer, tabs in enumerate(self.tables):
            prev = [t.setdefault(self._key(layer, j, prev, len(tabs)), len(t))
                    for j, t in enumerate(tabs)]
        return prev[0]

    def recall(self, q: list[int]) -> int:
        prev = [g.get(v) for g, v in zip(self.gates, q + self.pad)]
        if None in prev:
            return -1
        for layer, tabs in enumerate(self.tables):
            prev = [t.get(self._key(layer, j, prev, len(tabs))) for j, t in enumerate(tabs)]
            if None in prev:
                return -1
        return prev[0]


def versus_walk(x: np.ndarray, xr: np.ndarray, n_store: int) -> None:
    """The compiled exact recall against the dict walk, both holding the first `n_store`
    distinct training patterns of each part, on the recall observations."""
    print(f"\nagainst the layer walk (the recall before the compiled one), up to {n_store:,} "
          f"distinct patterns stored per part, exact recall of {len(xr):,} observations' parts:")
    print(f"  {'part':8s} {'stored':>7s} {'walk us':>8s} {'batch of 8 us':>13s} {'ratio':>6s} "
          f"{'one batch us':>12s} {'ratio':>6s} {'walk MB':>8s} {'table MB':>8s} "
          f"{'walk build s':>12s} {'build s':>8s}")
    for name, part in zip(("network", "packets", "distance"), rhgn.DEFAULT_PARTS):
        codes = rhgn.quantise(distinct_rows(x[:, list(part)]))[:n_store]
        queries = rhgn.quantise(xr[:, list(part)])
        before = rss_mb()
        t = time.perf_counter()
        walk = DictWalk(len(part))
        for row in codes.tolist():
            walk.store(row)
        walk_build = time.perf_counter() - t
        walk_mb = rss_mb() - before
        t = time.perf_counter()
        hgn = rhgn.HGN(len(part))
        hgn.store_many(codes / 10)
        build = time.perf_counter() - t
        table_mb = (hgn._table().nbytes + hgn._order.nbytes) / 2**20
        rows = queries.tolist()
        t = time.perf_counter()
        want = np.array([walk.recall(q) for q in rows])
        walk_us = (time.perf_counter() - t) / len(rows) * 1e6
        hgn._recall_codes_many(queries)  # compiled (or read from the cache) before timing

        def best(batch: int) -> tuple[float, np.ndarray]:
            times = []
            for _ in range(3):
                t = time.perf_counter()
                got = np.concatenate([hgn._recall_codes_many(queries[i: i + batch])
                                      for i in range(0, len(queries), batch)])
                times.append((time.perf_counter() - t) / len(rows) * 1e6)
            return min(times), got

        batch8_us, got8 = best(8)
        batch_us, got = best(len(queries))
        assert (got == want).all() and (got8 == want).all()
        print(f"  {name:8s} {len(codes):7,d} {walk_us:8.2f} {batch8_us:13.2f} {walk_us / batch8_us:5.0f}x "
              f"{batch_us:12.3f} {walk_us / batch_us:5.0f}x {walk_mb:8.0f} {table_mb:8.1f} "
              f"{walk_build:12.1f} {build:8.2f}")
        del walk
    print("  (walk: one pattern per call, once; compiled: best of 3, in batches of 8 rows (a "
          "swarm's step) and in one batch. walk MB: RSS growth while the dicts were built; table "
          "MB: the compiled recall's pattern table and order. Both found the same ids.)")


def perturb(proto: np.ndarray, m: int, columns: list[tuple[np.ndarray, np.ndarray]],
            rng: np.random.Generator) -> np.ndarray:
    """A copy of `proto` with m components replaced by another value of that component, drawn
    with the frequencies it has in observations of all labels (`columns`: values and counts per
    component), so every replacement is a plausible value."""
    out = proto.copy()
    for c in rng.choice(49, size=m, replace=False):
        values, counts = columns[c]
        weight = np.where(values == out[c], 0, counts).astype(float)
        out[c] = rng.choice(values, p=weight / weight.sum()) if weight.sum() else out[c] + 0.1
    return out


def distortion(k_per_label: int, copies: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, y = observations(400_000 if k_per_label > 20 else 60_000, seed + 7)
    protos, labels = [], []
    for name in LABELS:
        rows = distinct_rows(x[y == name])
        pick = rows[rng.choice(len(rows), size=k_per_label, replace=False)]
        protos.append(pick)
        labels += [name] * k_per_label
    protos = np.concatenate(protos)
    columns = [np.unique(x[:, c], return_counts=True) for c in range(49)]
    labels = np.array(labels)
    exact = rhgn.RHGN(LABELS).fit(protos, labels)
    nearest = rhgn.RHGN(LABELS, mode="nearest").fit(protos, labels)
    try:
        from sklearn.neighbors import KNeighborsClassifier
        from sklearn.tree import DecisionTreeClassifier
        knn = KNeighborsClassifier(n_neighbors=1).fit(protos, labels)
        tree = DecisionTreeClassifier(random_state=seed).fit(protos, labels)
    except ImportError:
        knn = tree = None
    print(f"\ndistortion: {k_per_label} prototypes per label x {len(LABELS)} labels, trained "
          f"one-shot; {copies} perturbed copies per prototype; accuracy = argmax is the label "
          f"(no prediction counts as wrong); cover = share with a prediction")
    head = (f"  {'perturbed':>9s} | {'exact acc':>9s} {'cover':>6s} | {'nearest':>7s} | "
            f"{'1-NN numpy':>10s}")
    if knn is not None:
        head += f" | {'1-NN skl':>8s} {'tree skl':>8s}"
    print(head)
    for m in (0, 1, 2, 4, 8):
        tests = np.array([perturb(p, m, columns, rng) for p in protos for _ in range(copies)])
        truth = np.repeat(labels, copies)
        row = f"  {m:9d} |"
        pe, fe = exact.predict_proba_many(tests)
        guess = np.array(LABELS)[np.argmax(np.nan_to_num(pe, nan=-1), axis=1)]
        row += f" {np.mean((guess == truth) & ~fe):9.1%} {1 - fe.mean():6.1%} |"
        pn, _ = nearest.predict_proba_many(tests)
        row += f" {np.mean(np.array(LABELS)[np.argmax(pn, axis=1)] == truth):7.1%} |"
        d2 = ((tests[:, None, :] - protos[None, :, :]) ** 2).sum(axis=2)
        row += f" {np.mean(labels[np.argmin(d2, axis=1)] == truth):10.1%}"
        if knn is not None:
            row += (f" | {np.mean(knn.predict(tests) == truth):8.1%}"
                    f" {np.mean(tree.predict(tests) == truth):8.1%}")
        print(row)
    if knn is None:
        print("  (scikit-learn is not installed: the sklearn 1-NN and decision-tree columns are "
              "skipped; `pip install scikit-learn` or the project's [bench] extra adds them)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100k training, 40k recall")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    n_train, n_recall = (100_000, 40_000) if args.quick else (1_000_000, 400_000)
    speed(n_train, n_recall, args.seed)
    x, _ = observations(n_train // 4, args.seed)
    xr, _ = observations(n_recall // 4, args.seed + 1)
    versus_walk(x, xr, 20_000 if args.quick else 100_000)
    distortion(10 if args.quick else 50, 4 if args.quick else 10, args.seed)


if __name__ == "__main__":
    main()
