"""Named random streams of one run, spawned from one root SeedSequence."""

from __future__ import annotations

import numpy as np

__all__ = ["STREAMS", "Streams"]

#: The named streams of a run. The order is part of the reproducibility contract: a stream's
#: spawn key is its index here, so adding a stream at the end never reshuffles the others.
STREAMS = ("placement", "radio", "mac", "traffic", "behaviour")


class Streams:
    """One `numpy.random.Generator` per named model, all derived from (scenario seed, run seed).

    Controllers compared on one seed therefore start from the same placement and traffic, because
    those streams do not depend on the controller or on how many draws the behaviours make.
    """

    def __init__(self, scenario_seed: int, run_seed: int) -> None:
        self.root = np.random.SeedSequence([int(scenario_seed), int(run_seed)])
        for index, name in enumerate(STREAMS):
            child = np.random.SeedSequence(self.root.entropy, spawn_key=(index,))
            setattr(self, name, np.random.default_rng(child))

    placement: np.random.Generator
    radio: np.random.Generator
    mac: np.random.Generator
    traffic: np.random.Generator
    behaviour: np.random.Generator
