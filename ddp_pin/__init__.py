"""ddp-pin: minimum-energy motion of robot manipulators by DDP, on Pinocchio."""

from .duration import MinDurationResult, min_duration
from .dynamics import INTEGRATORS, DiscreteModel
from .errors import (
    DdpPinError,
    MissingDependencyError,
    ProblemError,
    RobotError,
    SimulationError,
)
from .problem import TransferProblem, make_problem
from .regulator import GainFit, Regulator, design_regulator
from .resolution import ResolutionCheck, check_resolution
from .result import IterationRecord, SolveResult, Status, load_result
from .robot import Robot, known_robot_names, load_robot
from .simulate import ClosedLoopResult, predicted_static_error, simulate_closed_loop
from .solver import SolverOptions, solve
from .sweep import SweepResult, sweep, sweep_plots
from .tradeoff import TradeoffResult, tradeoff

__all__ = [
    "INTEGRATORS",
    "ClosedLoopResult",
    "DdpPinError",
    "DiscreteModel",
    "GainFit",
    "IterationRecord",
    "MinDurationResult",
    "MissingDependencyError",
    "ProblemError",
    "Regulator",
    "ResolutionCheck",
    "Robot",
    "RobotError",
    "SimulationError",
    "SolveResult",
    "SolverOptions",
    "Status",
    "SweepResult",
    "TradeoffResult",
    "TransferProblem",
    "check_resolution",
    "design_regulator",
    "known_robot_names",
    "load_result",
    "load_robot",
    "make_problem",
    "min_duration",
    "predicted_static_error",
    "simulate_closed_loop",
    "solve",
    "sweep",
    "sweep_plots",
    "tradeoff",
]


def _version() -> str:
    """The installed distribution's version; pyproject's in a source tree never installed.

    The version is set in one place, ``pyproject.toml``.
    """
    import importlib.metadata

    try:
        return importlib.metadata.version("ddp-pin")
    except importlib.metadata.PackageNotFoundError:
        import re
        from pathlib import Path

        pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
        try:
            found = re.search(r'^version\s*=\s*"([^"]+)"', pyproject.read_text("utf-8"), re.M)
        except OSError:
            found = None
        return found.group(1) if found else "0+unknown"


__version__ = _version()
