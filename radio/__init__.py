"""Physics of the shared radio channel: propagation, walls, jammers, noise, reception, link graph.

A pure library (arrays in, arrays out): it imports no SimPy, no scenario and nothing from desim.
"""

from radio.channel import Channel
from radio.jammers import Jammers
from radio.linkgraph import link_graph, link_metrics
from radio.mac import BackoffSlots
from radio.noise import (
    NOISE_STATE_EDGES_DBM,
    dbm_to_mw,
    mw_to_dbm,
    noise_dbm,
    noise_state,
)
from radio.propagation import (
    Db,
    Dbm,
    FreeSpace,
    LogDistance,
    Metres,
    Mw,
    PathLoss,
    Shadowing,
    TwoRayGround,
)
from radio.reception import BROADCAST, Reception, StepChannel
from radio.walls import Walls

__all__ = [
    "BROADCAST", "BackoffSlots", "Channel", "Db", "Dbm", "FreeSpace", "Jammers", "LogDistance",
    "Metres", "Mw", "NOISE_STATE_EDGES_DBM", "PathLoss", "Reception", "Shadowing", "TwoRayGround", "StepChannel", "Walls", "dbm_to_mw",
    "link_graph", "link_metrics", "mw_to_dbm", "noise_dbm", "noise_state",
]
