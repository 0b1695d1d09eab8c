"""forgepath.robots: robot models, limits from motor data, payloads and symbolic dynamics.

Knows nothing of planning or control.
"""

from .dynamics import Dynamics
from .errors import DynamicsBuildError, RobotError
from .limits import Drive, JointLimits, Motor
from .loader import builtin_names, load
from .payload import Payload
from .robot import Robot

__all__ = [
    "Drive",
    "Dynamics",
    "DynamicsBuildError",
    "JointLimits",
    "Motor",
    "Payload",
    "Robot",
    "RobotError",
    "builtin_names",
    "load",
]
