"""Fitness p_s/p − T_s/T on both sides of zero (DESIGN §4.7)."""

import pytest

from desim.record.fitness import fitness


def test_completed_run_is_positive():
    """A run that delivers everything at step 12,500 of 50,000 scores 1 − 0.25."""
    assert fitness(1000, 1000, 12_500, 50_000) == pytest.approx(0.75)


def test_timed_out_run_is_non_positive():
    """A run that reaches T with 400 of 1000 delivered scores 0.4 − 1."""
    assert fitness(400, 1000, 50_000, 50_000) == pytest.approx(-0.6)


def test_nothing_delivered_is_minus_one():
    """No packet delivered within T is the worst fitness, −1."""
    assert fitness(0, 1000, 50_000, 50_000) == -1.0


def test_everything_delivered_at_the_limit_is_zero():
    """Delivering the last packet on the last step gives exactly 0."""
    assert fitness(1000, 1000, 50_000, 50_000) == 0.0


@pytest.mark.parametrize("args", [(1001, 1000, 10, 100), (1, 0, 10, 100), (1, 10, 101, 100)])
def test_out_of_range_arguments_are_refused(args):
    """Delivered above p, p = 0 or T_s above T are errors, not silent numbers."""
    with pytest.raises(ValueError):
        fitness(*args)
