"""The compiled kernels' on-disk cache, and the one line the first run of an install prints.

Every kernel is ``numba.njit(cache=True)``: compiled once and kept beside its source in
``__pycache__`` (for an installed desim, in the install's site-packages; where that is not
writable numba uses the user's cache directory), so each installed environment compiles once,
whatever the working directory. `ensure_compiled`, called by ``desim run`` and ``desim sweep``
before any work, compiles every kernel a run can need in one go the first time (a few short
runs of the shipped environments), says so in one line, and leaves a stamp beside the cache
so that later runs neither compile nor print.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import TextIO

__all__ = ["WARM_UP", "compiled_stamp", "ensure_compiled"]

#: Short runs that call every kernel: walls and a jammer, each behaviour and R-HGN.
WARM_UP = (("env-2.3", "mb1"), ("env-2.3", "mb2"), ("env-2.3", "mb3"), ("env-1.2", "rhgn"),
           ("env-3.2", "rhgn"))
WARM_UP_STEPS = 60
#: Seconds the first compile took on a 2-core machine (docs/performance.md).
COMPILE_SECONDS = 40


def compiled_stamp() -> Path | None:
    """Where the stamp of a finished compile lives: the kernels' own cache directory, named by
    the digest of desim's sources (an edited install compiles again). None without a cache."""
    from desim.core import kernels
    from desim.core.runner import source_digest

    cache = getattr(kernels.move_agents, "_cache", None)
    where = getattr(cache, "_cache_path", None)
    return None if where is None else Path(where) / f"desim-compiled-{source_digest()[:12]}"


def ensure_compiled(stream: TextIO | None = None) -> bool:
    """Compile every kernel now if this install never has (one line on ``stream``, stderr by
    default); True if it compiled. Results are unaffected: the warm-up runs are discarded."""
    stamp = compiled_stamp()
    if stamp is None or stamp.exists():
        return False
    out = stream or sys.stderr
    print(f"desim: compiling kernels, once per install, ~{COMPILE_SECONDS} s", file=out, flush=True)
    from desim.core.simulation import Simulation
    from desim.scenario.loading import load_scenario
    from desim.scenario.shipped import resolve

    t0 = time.perf_counter()
    for env, controller in WARM_UP:
        scenario = load_scenario(resolve(env, ("designed",)))
        Simulation(scenario, controller, 0, steps=WARM_UP_STEPS, early_stop=False).run()
    _rare_paths()
    seconds = time.perf_counter() - t0
    logging.getLogger("desim.core.jit").info("kernels compiled in %.1f s (stamp %s)", seconds, stamp)
    try:
        stamp.write_text(f"{seconds:.1f} s\n")
    except OSError:
        pass   # a read-only cache: numba falls back to its own; the line shows again next time
    return True


def _rare_paths() -> None:
    """Kernels the warm-up runs do not reach in 60 steps: a large swarm's (more devices than
    the channel's dense form takes), the swept-disc wall test (an agent
    at a wall), the jammers' mean power at arbitrary points, and nearest and per-part recall
    (``mode: nearest`` / ``fallback``) and one-pattern recall (`RHGN.predict_proba`) on the
    shipped model's own arrays, so the dtypes match a real run's, and the R-HGN controller's
    bookkeeping for either partial rule."""
    import numpy as np

    from behaviours.rhgn_model import default_model_path
    from desim.core.simulation import Simulation
    from desim.scenario.loading import load_scenario
    from desim.scenario.shipped import resolve
    from radio import Jammers, LogDistance, Walls
    from rhgn import RHGN

    # A swarm beyond the channel's dense form: the sparse channel, neighbour lists and arrays,
    # hop counts and link statistics over link lists.
    sc = load_scenario(resolve("env-1.2", ("designed",)))
    sc = sc.model_copy(update={"swarm": sc.swarm.model_copy(update={"size": 50})})
    sim = Simulation(sc, "mb2", 0, steps=5, early_stop=False)
    sim.run()
    sim.last_obs.nbr_rx           # the deferred neighbour arrays, which R-HGN's patterns read
    Walls([[[0.0, 0.0], [1.0, 0.0]]], [1.0]).motion_clear([[0.5, 1.0]], [[0.5, 0.9]], 0.2)
    Jammers([[0.0, 0.0]], [0.0], LogDistance()).power_dbm_at([[3.0, 4.0]], [True])
    for mode in ("nearest", "fallback"):
        model = RHGN.load(default_model_path(), mode=mode, cache_size=0)
        model.predict_proba_many(np.zeros((2, model.n_components)))
    model = RHGN.load(default_model_path(), cache_size=0)        # its own mode (snap)
    model.predict_proba(np.zeros(model.n_components))            # one pattern, kernel by kernel
    # The R-HGN controller's bookkeeping for the partial rule the shipped model does not use.
    from behaviours.rhgn_controller import warm_up_kernels

    warm_up_kernels()
