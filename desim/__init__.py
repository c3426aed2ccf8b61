"""desim: discrete-event network co-simulation of relaying robot swarms.

A scenario file describes the arena, walls, jammers, network nodes, traffic stages and the swarm;
`run` simulates it with a controller (a fixed behaviour MB-1..MB-3, Rand(MB) or R-HGN) and returns
fitness and traces.
"""

from __future__ import annotations

import logging
from typing import Any

from desim.errors import DesimError

# Library logging is silent unless the application configures it (`desim -v` does).
logging.getLogger("desim").addHandler(logging.NullHandler())

__all__ = ["DesimError", "RunResult", "Simulation", "load_scenario", "read_run", "run", "sweep",
           "version", "write_run"]

# Public names resolved on first use: `python -m desim validate` need not import pandas,
# scipy and networkx, which the runner and results modules pull in.
_LAZY = {
    "RunResult": "record.results", "read_run": "record.results", "write_run": "record.results",
    "run": "core.runner", "version": "core.runner", "Simulation": "core.simulation",
    "load_scenario": "scenario.loading", "sweep": "experiments.sweep",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'desim' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"desim.{module}"), name)
    globals()[name] = value
    return value
