"""Named random streams of one run, spawned from one root SeedSequence."""

from __future__ import annotations

import numpy as np

__all__ = ["SEED_MAX", "STREAMS", "Streams", "check_seed"]

#: Seeds (run seeds, scenario seeds, generator seeds) are integers 0..SEED_MAX: the range of a
#: signed 64-bit integer, the type the summary table stores them in (docs/results.md).
SEED_MAX = 2**63 - 1


def check_seed(seed: object, what: str = "seed") -> int:
    """``seed`` as an int if it is an integer in 0..SEED_MAX; else a one-line DesimError."""
    from desim.errors import DesimError

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= SEED_MAX:
        shown = seed if isinstance(seed, (int, np.integer)) and abs(int(seed)) < 10**30 else \
            (f"an integer of {len(str(seed))} digits" if isinstance(seed, int) else repr(seed)[:40])
        raise DesimError(f"{what}: {shown} is not a seed (an integer 0..2**63-1)")
    return int(seed)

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
