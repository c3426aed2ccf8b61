"""Training R-HGN from the MBs' observation patterns in the labelled designed environments."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from desim.errors import DesimError

__all__ = ["PART_NAMES", "TRAINING_ENVIRONMENTS", "derive_map", "fitness_table", "quanta_for", "train",
           "training_patterns", "uncertain_for"]

QUANTUM = 0.1  # the observation's resolution (rhgn.QUANTUM), without importing rhgn here

#: The environments R-HGN is trained on (the paper's six; 3.1 and 3.2 stay unseen).
TRAINING_ENVIRONMENTS = ("1.1", "1.2", "1.3", "2.1", "2.2", "2.3")


def _patterns(run_dir: Path, every: int) -> tuple[np.ndarray, str]:
    from desim.sensing.patterns import PatternRecorder

    rec = PatternRecorder.load(run_dir / "patterns.npz")
    keep = rec.steps % every == 0
    return rec.patterns()[keep], rec.label


MAP_NOTES = {
    "best": "environment -> behaviour by best median fitness of the MB runs (ties: the "
            "lower-numbered MB)",
    "robust": "environment -> behaviour among the MBs within 5% of the best median fitness of "
              "the MB runs (the paper's leniency), the one with the highest mean of its medians "
              "over all training environments (ties: the lower-numbered MB)",
}


def derive_map(table: Any, rule: str = "robust", tolerance: float = 0.05) -> dict[str, int]:
    """The environment → behaviour map from the MB runs' summary (`calibration.summarise`:
    env, controller, median per row).

    ``best``: the MB with the best median (ties: the lower-numbered). ``robust``: of the MBs
    whose median is at least ``best − tolerance·|best|`` (the "≥ 95% of f" rule of the
    reports), the one with the highest mean of its medians over every environment in the
    table — the MB that costs least where the environment has been misjudged (ties: the
    lower-numbered). With the designed environments MB-1 and MB-3 are alike where there is no
    jammer and MB-3 is far better where there is one, so ``robust`` maps 1.1, 2.1 and 2.2 to
    MB-3 where ``best`` maps them to MB-1."""
    if rule not in MAP_NOTES:
        raise DesimError(f"map rule {rule!r} must be one of {', '.join(MAP_NOTES)}")
    med = {(str(r.env), str(r.controller)): float(r.median) for r in table.itertuples()}
    envs = [e for e in TRAINING_ENVIRONMENTS if any(k[0] == e for k in med)]
    mbs = sorted({k[1] for k in med})
    overall = {m: float(np.mean([med[(e, m)] for e in envs if (e, m) in med])) for m in mbs}
    out: dict[str, int] = {}
    for env in envs:
        here = {m: med[(env, m)] for m in mbs if (env, m) in med}
        best = max(here.values())
        if rule == "best":
            pick = min((m for m in here if here[m] == best), key=lambda m: int(m[-1]))
        else:
            near = [m for m in here if here[m] >= best - tolerance * abs(best)]
            pick = min(near, key=lambda m: (-overall[m], int(m[-1])))
        out[env] = int(pick[-1])
    return out


def fitness_table(table: Any) -> dict[str, dict[str, float]]:
    """{environment: {behaviour number: median fitness}} of the MB runs' summary
    (`calibration.summarise`), the behaviour map's ``fitness`` (read by ``select: expected``)."""
    out: dict[str, dict[str, float]] = {}
    for r in table.itertuples():
        if str(r.env) in TRAINING_ENVIRONMENTS:
            out.setdefault(str(r.env), {})[str(r.controller)[2:]] = float(r.median)
    return {env: dict(sorted(row.items())) for env, row in sorted(out.items())}


#: The names of the observation's three parts (`rhgn.DEFAULT_PARTS`, DESIGN §4.9), in order.
PART_NAMES = ("network", "packets", "distance")


def uncertain_for(spec: dict[str, float]) -> tuple[float, ...] | None:
    """`rhgn.RHGN`'s ``uncertain`` from {part name: share} (None for no part); DesimError for an
    unknown part or a share outside [0, 1)."""
    out = [0.0] * len(PART_NAMES)
    for name, share in spec.items():
        if name not in PART_NAMES:
            raise DesimError(f"--uncertain: {name!r} is not a part ({', '.join(PART_NAMES)})")
        if not isinstance(share, (int, float)) or isinstance(share, bool) or not 0 <= share < 1:
            raise DesimError(f"--uncertain: {name}={share!r} must be a share in [0, 1)")
        out[PART_NAMES.index(name)] = float(share)
    return tuple(out) if any(out) else None


def quanta_for(spec: dict[str, float]) -> list[float]:
    """The 49 components' bin widths from {component name or fnmatch glob: width} (the names of
    `desim.sensing.patterns.PATTERN_COMPONENTS`, e.g. ``*_distance``); later keys win, every
    other component keeps 0.1. A key that matches no component is a DesimError."""
    import fnmatch

    from desim.sensing.patterns import PATTERN_COMPONENTS

    widths = [QUANTUM] * len(PATTERN_COMPONENTS)
    for key, width in spec.items():
        hit = [i for i, (name, _) in enumerate(PATTERN_COMPONENTS) if fnmatch.fnmatchcase(name, key)]
        if not hit:
            raise DesimError(f"--quantum: {key!r} matches no pattern component "
                             "(docs/observation.md lists them)")
        for i in hit:
            widths[i] = float(width)
    return widths


def training_patterns(runs: list[Path], every: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(patterns, labels, run index) of every ``every``-th step of the labelled training runs'
    pattern files (run directories ``runs``, sorted)."""
    pats, labels, groups = [], [], []
    for i, d in enumerate(runs):
        p, lab = _patterns(d, every)
        if lab in TRAINING_ENVIRONMENTS:
            pats.append(p)
            labels.append(np.full(len(p), lab))
            groups.append(np.full(len(p), i, np.int64))
    if not pats:
        raise DesimError("train: no pattern files of the training environments")
    return np.concatenate(pats), np.concatenate(labels), np.concatenate(groups)


def train(seeds: int, scenario_dir: str, model_path: str, work_dir: str, *,
          workers: int | None = None, every: int = 10, mode: str = "exact",
          client: Any = None, progress: bool = False,
          counting: str = "frequency", cap: int = 1, balance: bool = True,
          compose: str = "upper", map_rule: str = "robust", stale: str = "refuse",
          quanta: dict[str, float] | None = None, partial: str = "mean",
          carry: float = 0.0, rounds: int = 1,
          uncertain: dict[str, float] | None = None, select: str = "label") -> dict[str, Any]:
    """Run MB-1..MB-3 on the six labelled designed environments over ``seeds`` seeds with
    pattern recording (through the experiment runner, so it resumes), fit an `rhgn.RHGN` on
    every ``every``-th step's patterns of every agent, and save it to ``model_path`` with the
    environment → behaviour map (best MB by median fitness in these runs) beside it as
    ``<model>.map.json``. ``counting``: ``frequency`` counts a pattern once per occurrence,
    ``presence`` up to ``cap`` times per run that produced it (`rhgn.RHGN.fit`'s ``groups``
    and ``cap``); ``balance`` gives every environment the same prior (``fit``'s ``balance``);
    ``compose`` is the model's composition (``upper`` or ``mean``); ``map_rule`` how the
    behaviour map is derived (`derive_map`); ``quanta`` {component name or glob: bin width}
    the components compared in coarser bins than 0.1 (`quanta_for`); ``partial`` what a pattern
    with a part that does not recall predicts (``mean`` of the others, ``none``, or
    ``fallback``: the mean, counted only by an agent with no complete tuple); ``carry``
    the fraction of its collection an agent keeps at a selection, written into the map for
    runs that leave ``rhgn.carry`` unset (0: cleared, the paper's). ``uncertain`` {part name:
    share}: the parts (`PART_NAMES`) whose most probable label the upper HGN sees as
    "uncertain" where it holds less than that share (`rhgn.RHGN`'s ``uncertain``, docs/rhgn.md;
    docs/reproduction.md §12). ``select``: the selection rule written into the map for runs
    that leave ``rhgn.select`` unset ("label" or "expected"); the map always holds the MB runs'
    median fitness per environment and MB (``fitness``), which "expected" reads. ``rounds`` > 1: after
    the MB runs' model (round 1), each round runs R-HGN with the last round's model on the
    same environments and seeds with pattern recording, and fits again on the MB runs' patterns
    and every round's R-HGN runs' (docs/reproduction.md §11); each round's model is kept in
    the work directory. The behaviour map is always the MB runs'. Returns a small report
    (patterns used, map, model stats)."""
    from behaviours.rhgn_model import SELECTIONS, valid_carry

    if not valid_carry(carry):
        raise DesimError(f"--carry: {carry!r} must be a number in [0, 1)")
    if select not in SELECTIONS:
        raise DesimError(f"--select: {select!r} must be one of {', '.join(SELECTIONS)}")
    if rounds < 1:
        raise DesimError(f"--rounds: {rounds!r} must be >= 1")
    if counting not in ("frequency", "presence"):
        raise DesimError(f"--counting: {counting!r} must be 'frequency' or 'presence'")
    import rhgn
    from desim.experiments.calibration import MBS, summarise
    from desim.experiments.sweep import run_specs
    from desim.experiments.tasks import RunOptions
    from desim.scenario.loading import load_scenario, parse_scenario, scenario_to_dict
    from desim.scenario.study import RunSpec, apply_overrides

    scenarios = []
    for env in TRAINING_ENVIRONMENTS:
        path = os.path.join(scenario_dir, f"env-{env}.yaml")
        if not os.path.exists(path):
            raise DesimError(f"{path}: file not found (train needs the designed environments)")
        scenarios.append((path, load_scenario(path)))
    specs = [RunSpec(sc, path, c, s, {}) for path, sc in scenarios for c in MBS
             for s in range(seeds)]
    options = RunOptions(record_patterns=True, trace_every=100)

    def record(specs: list, desc: str, add: bool = False) -> tuple[set[str], Any]:
        """Make (or find) the runs: the ids of exactly these runs, and the directory's summary."""
        report = run_specs(specs, work_dir, workers=workers, client=client, progress=progress,
                           options=options, desc=desc, study="training", stale=stale, add=add)
        if report.failed:
            first = next(iter(report.failed.items()))
            raise DesimError(f"train: {len(report.failed)} runs failed, e.g. {first[0]}: "
                             f"{first[1]}")
        return set(report.done) | set(report.skipped), report.summary

    def fit(asked: set[str]):
        # Only the runs asked for: a work directory that also holds more seeds' runs (or
        # another call's) gives the model of exactly the seeds asked for.
        runs = sorted(p.parent for p in Path(work_dir, "runs").glob("*/patterns.npz")
                      if p.parent.name in asked)
        X, y, groups = training_patterns(runs, every)
        widths = quanta_for(quanta or {})
        model = rhgn.RHGN(list(TRAINING_ENVIRONMENTS), mode=mode, compose=compose,
                          partial=partial, uncertain=thresholds,
                          quanta=widths if any(w != QUANTUM for w in widths) else None).fit(
            X, y, groups if counting == "presence" else None, balance=balance, cap=cap)
        return model, len(X), len(runs)

    thresholds = uncertain_for(uncertain or {})
    mb_runs, summary = record(specs, "training runs")
    table = summarise(summary[summary["run_id"].isin(mb_runs)])
    bmap = derive_map(table, rule=map_rule)
    side = {"map": bmap, "seeds": seeds, "every": every, "counting": counting, "cap": cap,
            "balance": balance, "compose": compose, "partial": partial, "mode": mode,
            "map_rule": map_rule, "quanta": dict(quanta or {}), "carry": float(carry),
            "uncertain": dict(uncertain or {}),
            "rounds": rounds, "note": MAP_NOTES[map_rule],
            "select": select, "fitness": fitness_table(table)}
    asked = set(mb_runs)
    model, n_patterns, n_runs = fit(asked)
    for k in range(2, rounds + 1):
        last = Path(work_dir, f"round-{k - 1}.npz")
        _save(model, last, {**side, "rounds": k - 1})
        # The last round's model on the same environments and seeds (its map is the MBs').
        point = {"rhgn.model": str(last.absolute())}
        with_model = []
        for path, sc in scenarios:
            over = parse_scenario(apply_overrides(scenario_to_dict(sc), point, path), path)
            with_model += [RunSpec(over, path, "rhgn", s, dict(point)) for s in range(seeds)]
        asked |= record(with_model, f"round {k} R-HGN runs", add=True)[0]
        model, n_patterns, n_runs = fit(asked)
    _save(model, Path(model_path), side)
    return {"patterns": int(n_patterns), "runs": n_runs, "map": bmap, "stats": model.stats()}


def _save(model: Any, path: Path, side: dict[str, Any]) -> None:
    """The model file and its behaviour map beside it (``<model>.map.json``), atomically."""
    from desim.record.results import write_atomic_text

    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    write_atomic_text(path.with_suffix(".map.json"), json.dumps(side, indent=2) + "\n")
