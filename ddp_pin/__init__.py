"""ddp-pin: minimum-energy motion of robot manipulators by DDP, on Pinocchio."""

from .dynamics import INTEGRATORS, DiscreteModel
from .errors import DdpPinError, MissingDependencyError, ProblemError, RobotError
from .robot import Robot, known_robot_names, load_robot

__all__ = [
    "INTEGRATORS",
    "DdpPinError",
    "DiscreteModel",
    "MissingDependencyError",
    "ProblemError",
    "Robot",
    "RobotError",
    "known_robot_names",
    "load_robot",
]
__version__ = "0.1.0"
