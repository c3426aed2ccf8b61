"""The hand-designed behaviours MB-1..MB-3 and the controllers that choose among them.

Importing this package registers them by name with `desim.core.behaviour`.
"""

from __future__ import annotations

from desim.core.behaviour import register_behaviour, register_controller

from .controllers import BEHAVIOUR_NAMES, FixedController, RandomController
from .mb1 import MB1
from .mb2 import MB2
from .mb3 import MB3

__all__ = ["MB1", "MB2", "MB3", "FixedController", "RandomController", "BEHAVIOUR_NAMES"]

for _name, _cls in (("mb1", MB1), ("mb2", MB2), ("mb3", MB3)):
    register_behaviour(_name, _cls)
    register_controller(_name, lambda ctx, _n=_name: FixedController(ctx, _n))
register_controller("rand", RandomController)


def rhgn_controller(ctx):
    """The R-HGN controller (entry point ``rhgn`` of desim.controllers). Imported on use: the
    rhgn package and its model are needed only by this controller."""
    from .rhgn_controller import RHGNController

    return RHGNController(ctx)


def _check_rhgn_inputs(options: dict, scenario_dir: str | None) -> None:
    """What a run of rhgn reads before it starts: the model file exists and the behaviour map
    beside it is valid (the model itself is not loaded). See check_controller_inputs."""
    from .rhgn_model import check_model

    check_model(options, scenario_dir)


rhgn_controller.check_inputs = _check_rhgn_inputs  # type: ignore[attr-defined]
register_controller("rhgn", rhgn_controller)
