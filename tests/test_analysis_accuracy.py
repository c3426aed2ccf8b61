"""Tests for analysis.accuracy: one-vs-all accuracy/F1, random baseline and error rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from analysis import accuracy_table, error_rate_table, random_guess, run_predictions
from analysis import report
from test_analysis_loading import write_experiment


def _table(predictions: list[list[str | None]], dictionary: bool = True) -> pa.Table:
    """Agents table of per-agent prediction lists (one per step)."""
    steps = [s for p in predictions for s in range(len(p))]
    flat = [x for p in predictions for x in p]
    arr = pa.array(flat, pa.string())
    return pa.table({"step": pa.array(steps, pa.int32()),
                     "prediction": arr.dictionary_encode() if dictionary else arr})


def test_random_guess_matches_the_paper() -> None:
    """k = 6: TP, FP, TN, FN = 1/36, 5/36, 25/36, 5/36; accuracy 72.2%, F1 16.7%."""
    r = random_guess(6)
    assert (r["tp"], r["fp"], r["tn"], r["fn"]) == pytest.approx((1 / 36, 5 / 36, 25 / 36, 5 / 36))
    assert r["accuracy"] == pytest.approx(26 / 36) and r["f1"] == pytest.approx(1 / 6)


@pytest.mark.parametrize("dictionary", [True, False])
def test_accuracy_and_f1_equal_the_formulas(dictionary: bool) -> None:
    """On a hand-made confusion, accuracy = (TP+TN)/N and F1 = 2TP/(2TP+FP+FN); none is wrong."""
    labels = ["a", "b"]
    run_a = run_predictions(_table([["a", "a", None], ["b", "a", "a"]], dictionary), "c", "a",
                            labels)
    run_b = run_predictions(_table([["b", "b", "a"]], dictionary), "c", "b", labels)
    t = accuracy_table([run_a, run_b]).set_index("environment")
    # truth a: a×4, b×1, none×1; truth b: b×2, a×1; N = 9
    tp, fn, fp = 4, 2, 1
    tn = 9 - tp - fn - fp
    assert tuple(t.loc["a", ["TP", "FN", "FP", "TN"]]) == (tp, fn, fp, tn)
    assert t.loc["a", "accuracy"] == pytest.approx((tp + tn) / 9)
    assert t.loc["a", "f1"] == pytest.approx(2 * tp / (2 * tp + fp + fn))
    tp, fn, fp = 2, 1, 1
    assert tuple(t.loc["b", ["TP", "FN", "FP"]]) == (tp, fn, fp)
    assert t.loc["b", "f1"] == pytest.approx(2 * tp / (2 * tp + fp + fn))
    assert t.loc["a", "random_accuracy"] == pytest.approx(0.5)
    assert t.loc["a", "random_f1"] == pytest.approx(0.5) and t.loc["a", "k"] == 2


def test_error_rate_is_mean_wrong_per_step() -> None:
    """At each step: wrong (or no) predictions over the agent rows present at that step."""
    labels = ["a", "b"]
    parts = [run_predictions(_table([["a", None, "a"], ["b", "a", "a"]]), "c", "a", labels),
             run_predictions(_table([["a"], ["a"]]), "c", "a", labels)]
    t = error_rate_table(parts)
    assert t["step"].tolist() == [0, 1, 2]
    assert t["n"].tolist() == [4, 2, 2]
    assert t["error_rate"].tolist() == [0.25, 0.5, 0.0]


def test_experiment_accuracy_equals_hand_computation(tmp_path: Path) -> None:
    """The synthetic experiment's rhgn predictions: 32 agent-steps over envs 1.1 and 1.2."""
    result = report(write_experiment(tmp_path / "exp"), tmp_path / "report")
    t = result.tables["accuracy"].set_index("environment")
    assert list(t.index) == ["1.1", "1.2"]  # gen-a has no label: no ground truth
    assert tuple(t.loc["1.1", ["runs", "n", "TP", "FP", "FN", "TN"]]) == (3, 24, 16, 1, 8, 7)
    assert t.loc["1.1", "accuracy"] == pytest.approx(23 / 32)
    assert t.loc["1.1", "f1"] == pytest.approx(32 / 41)
    assert tuple(t.loc["1.2", ["TP", "FP", "FN", "TN"]]) == (7, 3, 1, 21)
    assert t.loc["1.2", "f1"] == pytest.approx(14 / 18)
    assert t.loc["1.1", "random_accuracy"] == pytest.approx(5 / 9)
    rate = result.tables["error_rate"]
    e11 = rate[rate["environment"] == "1.1"]
    assert np.allclose(e11["error_rate"], [4 / 6, 2 / 6, 1 / 6, 1 / 6])
    assert rate.loc[rate["environment"] == "1.2", "error_rate"].tolist() == [0.5, 0, 0, 0]
