"""Named random streams: reproducible, independent of each other."""

import numpy as np

from desim.core.seeds import STREAMS, Streams


def test_same_seeds_same_streams():
    """Two Streams from the same (scenario seed, run seed) draw the same numbers per stream."""
    a, b = Streams(3, 7), Streams(3, 7)
    for name in STREAMS:
        assert np.array_equal(getattr(a, name).random(5), getattr(b, name).random(5))


def test_streams_differ_from_each_other_and_across_seeds():
    """Different named streams, and different run seeds, give different draws."""
    s = Streams(0, 0)
    draws = {name: getattr(s, name).random(3).tobytes() for name in STREAMS}
    assert len(set(draws.values())) == len(STREAMS)
    assert not np.array_equal(Streams(0, 1).placement.random(3), Streams(0, 0).placement.random(3))


def test_drawing_from_one_stream_leaves_the_others_unchanged():
    """Using the behaviour stream heavily does not shift the placement stream (paired seeds)."""
    a, b = Streams(1, 2), Streams(1, 2)
    a.behaviour.random(10_000)
    assert np.array_equal(a.placement.random(4), b.placement.random(4))
