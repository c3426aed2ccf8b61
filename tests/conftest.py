"""Shared fixtures: small scenarios that run in well under a second."""

from __future__ import annotations

import copy

import pytest

from desim.scenario.loading import parse_scenario


@pytest.fixture(scope="session", autouse=True)
def _kernels_compiled():
    """Compile every kernel once before any test (what the first `desim run` of an install
    does), so that no test's output depends on whether it happened to run first."""
    import io

    from desim.core.jit import ensure_compiled

    ensure_compiled(io.StringIO())


SMALL = {
    "name": "small",
    "label": "small",
    "steps": 3000,
    "arena": {"width": 60, "height": 40},
    "swarm": {"size": 3, "start": {"center": [12, 20], "radius": 2}},
    "nodes": [{"id": "source", "position": [10, 20]}, {"id": "sink", "position": [40, 20]}],
    "stages": [{"packets": 20, "traffic": {"source": {"out": 100}, "sink": {"in": 100}}}],
}


@pytest.fixture
def small_dict():
    """A plain-data scenario: 3 agents relaying 20 packets over 30 m."""
    return copy.deepcopy(SMALL)


@pytest.fixture
def small(small_dict):
    return parse_scenario(small_dict, "small.yaml")
