"""Calibration check: do the hand-designed behaviours win and fail where the paper says they do?"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from desim.errors import DesimError

__all__ = ["ENVIRONMENTS", "MBS", "Check", "calibration_specs", "evaluate", "render"]


def _mb(name: str | None) -> str:
    """``mb2`` → ``MB-2``."""
    return f"MB-{name[-1]}" if name else "none"


def _best(tied: tuple[str, ...]) -> str:
    """``("mb1", "mb3")`` → ``MB-1 = MB-3`` (a tie of medians); ``()`` → ``none``."""
    return " = ".join(_mb(c) for c in tied) if tied else "none"


#: The eight designed environments, in the paper's order.
ENVIRONMENTS = ("1.1", "1.2", "1.3", "2.1", "2.2", "2.3", "3.1", "3.2")
MBS = ("mb1", "mb2", "mb3")

#: Best MB by median fitness that each environment must show (paper Table 2 and §4.4).
_BEST = {"1.1": {"mb1"}, "1.2": {"mb2"}, "1.3": {"mb1", "mb3"}, "2.1": {"mb1"},
         "2.2": {"mb1", "mb2"}, "2.3": {"mb3"}}


@dataclass(frozen=True)
class Check:
    """One expectation and whether the measured table meets it."""

    name: str
    passed: bool
    detail: str


def calibration_specs(seeds: int, scenario_dir: str) -> list:
    """The built-in study: every designed environment × MB-1..MB-3 × seeds 0..N−1."""
    from desim.scenario.loading import load_scenario
    from desim.scenario.study import RunSpec

    specs = []
    for env in ENVIRONMENTS:
        path = os.path.join(scenario_dir, f"env-{env}.yaml")
        if not os.path.exists(path):
            raise DesimError(f"{path}: file not found (calibrate needs the designed environments;"
                             " pass --scenarios DIR)")
        sc = load_scenario(path)
        for c in MBS:
            for s in range(seeds):
                specs.append(RunSpec(scenario=sc, scenario_path=path, controller=c, seed=s,
                                     grid={}))
    return specs


def summarise(summary: pd.DataFrame) -> pd.DataFrame:
    """Per environment × MB: n, median and quartiles of fitness, completion rate."""
    df = summary[summary["controller"].isin(MBS)].copy()
    df["env"] = df["label"].astype(str)
    g = df.groupby(["env", "controller"])["fitness"]
    out = pd.DataFrame({
        "n": g.size(),
        "q1": g.quantile(0.25),
        "median": g.median(),
        "q3": g.quantile(0.75),
        "completed": df.groupby(["env", "controller"])["completed"].mean(),
    })
    return out.reset_index()


def evaluate(table: pd.DataFrame) -> tuple[dict[str, str], list[Check]]:
    """The best MBs per environment (a tuple: more than one when medians tie) and every
    expectation's PASS/FAIL."""
    med = {(r.env, r.controller): r.median for r in table.itertuples()}
    comp = {(r.env, r.controller): r.completed for r in table.itertuples()}
    best: dict[str, tuple[str, ...]] = {}
    for env in ENVIRONMENTS:
        vals = {c: med.get((env, c), np.nan) for c in MBS}
        if all(np.isnan(v) for v in vals.values()):
            continue
        top = max(v for v in vals.values() if not np.isnan(v))
        # Equal medians are a tie, reported as such (e.g. MB-3 runs identical to MB-1's when
        # its jamming detector never fires); a tie containing a wanted MB meets "best is".
        best[env] = tuple(c for c in MBS if vals[c] == top)
    checks: list[Check] = []

    def m(env: str, c: str) -> float:
        return float(med.get((env, c), np.nan))

    for env, want in _BEST.items():
        got = best.get(env, ())
        checks.append(Check(f"Env {env}: best MB is {' or '.join(sorted(_mb(w) for w in want))}",
                            any(g in want for g in got), f"best {_best(got)}"))
    for c in ("mb1", "mb3"):
        checks.append(Check(f"Env 1.2: {_mb(c)} median < 0", m("1.2", c) < 0,
                            f"median {m('1.2', c):.3f}"))
    checks.append(Check("Env 1.3: MB-2 median < 0", m("1.3", "mb2") < 0,
                        f"median {m('1.3', 'mb2'):.3f}"))
    worst = min(MBS, key=lambda c: m("1.1", c) if not np.isnan(m("1.1", c)) else np.inf)
    checks.append(Check("Env 1.1: MB-2 is the worst MB", worst == "mb2", f"worst {_mb(worst)}"))
    checks.append(Check("Env 2.3: MB-3 median above MB-1's and MB-2's",
                        m("2.3", "mb3") > max(m("2.3", "mb1"), m("2.3", "mb2")),
                        f"MB-3 {m('2.3', 'mb3'):.3f}, MB-1 {m('2.3', 'mb1'):.3f}, "
                        f"MB-2 {m('2.3', 'mb2'):.3f}"))
    for c in MBS:
        checks.append(Check(f"Env 3.1: {_mb(c)} median <= 0", m("3.1", c) <= 0,
                            f"median {m('3.1', c):.3f}"))
        rate = float(comp.get(("3.1", c), np.nan))
        checks.append(Check(f"Env 3.1: {_mb(c)} completes in <= 10% of seeds", rate <= 0.10,
                            f"completed {rate:.0%}"))
    return best, checks


def render(table: pd.DataFrame, best: dict[str, str], checks: list[Check],
           command: str, date: str, failed: int = 0) -> str:
    """The calibration report as Markdown (docs/calibration.md is this, committed)."""
    lines = [
        "# Calibration of the designed environments", "",
        f"Generated by `{command}` on {date}. Fitness is `p_s/p − T_s/T` (T = 50,000 steps); "
        "each cell is median [q1, q3] over the seeds, then the share of runs that delivered and "
        "acknowledged every packet.", "",
        "| env | MB-1 | MB-2 | MB-3 | best |", "|---|---|---|---|---|",
    ]
    for env in ENVIRONMENTS:
        cells = []
        for c in MBS:
            row = table[(table.env == env) & (table.controller == c)]
            if row.empty:
                cells.append("—")
                continue
            r = row.iloc[0]
            cells.append(f"{r['median']:.3f} [{r.q1:.3f}, {r.q3:.3f}] ({r.completed:.0%}, n={r.n})")
        lines.append(f"| {env} | {' | '.join(cells)} | {_best(best.get(env, ()))} |")
    lines += ["", "| expectation | result | measured |", "|---|---|---|"]
    for ch in checks:
        lines.append(f"| {ch.name} | {'PASS' if ch.passed else 'FAIL'} | {ch.detail} |")
    n_pass = sum(ch.passed for ch in checks)
    lines += ["", f"{n_pass} of {len(checks)} expectations pass."
              + (f" {failed} runs failed with an error." if failed else ""), ""]
    return "\n".join(lines)


def run_calibration(seeds: int, workers: int | None, scenario_dir: str, out: str,
                    client: Any = None, progress: bool = False, add: bool = False,
                    stale: str = "refuse", respec: Any = None):
    """Run the built-in study through the experiment runner (resumable, like any sweep) and
    evaluate it: (table, best MB per environment, checks, the sweep's report).

    ``respec``: a function of the run specs returning the specs to run instead (the CLI's
    ``--idle-stop``, which gives the scenarios an ``idle_stop`` section, as ``desim sweep
    --idle-stop`` does, so a calibration reuses such a sweep's runs)."""
    from desim.experiments.sweep import run_specs

    specs = calibration_specs(seeds, scenario_dir)
    if respec is not None:
        specs = respec(specs)
    wanted = {(s.scenario.label, s.controller, s.seed) for s in specs}
    report = run_specs(specs, out, workers=workers, client=client, progress=progress,
                       desc="calibration", study="calibration", add=add, stale=stale)
    summary = report.summary
    if "error" in summary.columns:
        summary = summary[summary["error"].isna()]
    keys = list(zip(summary["label"].astype(str), summary["controller"], summary["seed"]))
    summary = summary[[k in wanted for k in keys]]
    table = summarise(summary)
    best, checks = evaluate(table)
    return table, best, checks, report
