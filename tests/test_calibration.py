"""The calibration check's expectations, on hand-made summary tables."""

from __future__ import annotations

import os

import pandas as pd

from desim.experiments.calibration import ENVIRONMENTS, MBS, evaluate, render, summarise


def _summary(medians: dict[tuple[str, str], float], completed: float = 0.0) -> pd.DataFrame:
    rows = []
    for (env, c), f in medians.items():
        for seed in range(3):
            rows.append({"label": env, "controller": c, "seed": seed, "fitness": f,
                         "completed": seed < completed * 3})
    return pd.DataFrame(rows)


def _paper_like() -> dict[tuple[str, str], float]:
    m = {(e, c): 0.1 for e in ENVIRONMENTS for c in MBS}
    m.update({("1.1", "mb1"): 0.6, ("1.1", "mb2"): 0.0, ("1.1", "mb3"): 0.5,
              ("1.2", "mb1"): -1.0, ("1.2", "mb2"): 0.7, ("1.2", "mb3"): -1.0,
              ("1.3", "mb1"): 0.5, ("1.3", "mb2"): -1.0, ("1.3", "mb3"): 0.4,
              ("2.1", "mb1"): 0.4, ("2.2", "mb1"): 0.3, ("2.3", "mb3"): 0.3,
              ("3.1", "mb1"): -1.0, ("3.1", "mb2"): -1.0, ("3.1", "mb3"): -1.0})
    return m


def test_a_table_shaped_like_the_paper_passes_every_check():
    """Medians with the paper's winners and failures pass all expectations."""
    table = summarise(_summary(_paper_like()))
    best, checks = evaluate(table)
    assert best["1.2"] == ("mb2",) and best["2.3"] == ("mb3",)
    assert all(c.passed for c in checks), [c for c in checks if not c.passed]


def test_a_wrong_winner_and_a_completed_env_3_1_fail():
    """MB-2 beating MB-1 in Env 1.1 and MB-1 completing Env 3.1 each fail their check."""
    m = _paper_like()
    m[("1.1", "mb2")] = 0.9
    table = summarise(_summary(m))
    table.loc[(table.env == "3.1") & (table.controller == "mb1"), "completed"] = 0.5
    _, checks = evaluate(table)
    failed = {c.name for c in checks if not c.passed}
    assert "Env 1.1: best MB is MB-1" in failed
    assert "Env 1.1: MB-2 is the worst MB" in failed
    assert "Env 3.1: MB-1 completes in <= 10% of seeds" in failed
    assert len(failed) == 3


def test_equal_medians_are_a_tie_that_meets_best_when_it_holds_a_wanted_mb():
    """MB-3 runs identical to MB-1's (no detection) tie with it: Env 2.2 passes, the report says
    so; a tie that holds no wanted MB still fails."""
    m = _paper_like()
    m[("2.2", "mb3")] = m[("2.2", "mb1")]
    table = summarise(_summary(m))
    best, checks = evaluate(table)
    assert best["2.2"] == ("mb1", "mb3")
    by = {c.name: c for c in checks}
    assert by["Env 2.2: best MB is MB-1 or MB-2"].passed
    assert by["Env 2.2: best MB is MB-1 or MB-2"].detail == "best MB-1 = MB-3"
    assert "| MB-1 = MB-3 |" in render(table, best, checks, "cmd", "today")
    m[("2.3", "mb1")] = m[("2.3", "mb3")] = 0.2
    m[("2.3", "mb2")] = 0.2
    m[("2.1", "mb2")] = m[("2.1", "mb3")] = 0.9
    best, checks = evaluate(summarise(_summary(m)))
    by = {c.name: c for c in checks}
    assert best["2.1"] == ("mb2", "mb3") and not by["Env 2.1: best MB is MB-1"].passed
    assert not by["Env 2.3: MB-3 median above MB-1's and MB-2's"].passed


def test_calibrate_idle_stop_runs_the_run_ids_of_an_idle_stop_sweep(monkeypatch, tmp_path):
    """``desim calibrate --idle-stop`` asks for exactly the MB runs that ``desim sweep
    paper-exp1 --idle-stop`` makes (same run ids), so ``--add`` reuses them instead of running
    480 more; without it the ids differ (a scenario with ``idle_stop`` is another scenario)."""
    import desim.experiments.sweep as sweep
    from desim.cli.common import idle_stop_specs
    from desim.experiments.calibration import run_calibration
    from desim.record.results import run_id
    from desim.scenario.loading import scenario_hash
    from desim.scenario.shipped import resolve
    from desim.scenario.study import load_study

    class Asked(Exception):
        pass

    def ids(specs):
        return {run_id(s.scenario.name, scenario_hash(s.scenario), s.controller, s.seed)
                for s in specs}

    def capture(specs, *args, **kwargs):
        raise Asked(ids(specs))

    monkeypatch.setattr(sweep, "run_specs", capture)
    asked = {}
    for respec in (None, idle_stop_specs):
        try:
            run_calibration(2, 1, os.path.dirname(resolve("env-1.1")), str(tmp_path), respec=respec)
        except Asked as e:
            asked[respec] = e.args[0]
    study = [s for s in load_study(resolve("paper-exp1", ("studies",))).expand()
             if s.controller in MBS and s.seed < 2]
    assert len(asked[idle_stop_specs]) == len(ENVIRONMENTS) * len(MBS) * 2
    assert asked[idle_stop_specs] == ids(idle_stop_specs(study))
    assert asked[None] == ids(study) and not asked[None] & asked[idle_stop_specs]
