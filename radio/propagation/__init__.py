"""Path-loss models (log-distance, free space, two-ray ground) and Gaussian shadowing.

A path-loss model is a `PathLoss`: the mean loss in dB as a function of distance, its inverse,
and the smallest loss it can give. `LogDistance` (and `FreeSpace`, which is log-distance with
n = 2 and the Friis loss at d0) is the form the compiled kernels evaluate inline; any other model
is evaluated through its vectorised `_loss` and handed to the same kernels as a ready loss.

"""

from radio.propagation.base import (
                                    SPEED_OF_LIGHT_M_S,
                                    Db,
                                    Dbm,
                                    Metres,
                                    Mw,
                                    PathLoss,
                                    finite,
)
from radio.propagation.log_distance import (
                                    FreeSpace,
                                    LogDistance,
                                    free_space_from,
                                    log_distance_from,
)
from radio.propagation.shadowing import SHADOWING_MODES, Shadowing
from radio.propagation.two_ray import TwoRayGround, two_ray_ground_from

__all__ = ["Db", "Dbm", "FreeSpace", "LogDistance", "Metres", "Mw", "PathLoss", "SHADOWING_MODES",
           "SPEED_OF_LIGHT_M_S", "Shadowing", "TwoRayGround", "finite", "free_space_from",
           "log_distance_from", "two_ray_ground_from"]
