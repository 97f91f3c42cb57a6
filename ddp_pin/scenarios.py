"""The mis-estimated loads of the paper's tests, and regulated runs under them.

The paper (section 4) designs the regulator on the nominal robot, whose third axis with
its load weighs `NOMINAL_LOAD` (4 kg, test 1), and runs it on the real robot with 2 and
6 kg (`LOADS`, tests 2 and 3). ``ddp-pin reproduce`` and ``ddp-pin play`` take both from
here: on the bundled arms (``cartesian``, ``ma23``) the body of the last joint changes
mass (`loaded_robots`); on any other robot a payload is added at the tool (`PAYLOADS`).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import TypeVar

import numpy as np

from .errors import ProblemError
from .regulator import Regulator, design_regulator
from .result import SolveResult
from .robot import Robot, bundled_robots_dir
from .simulate import ClosedLoopResult, simulate_closed_loop

#: mass [kg] of the last body with its load on the bundled arms, as the regulator assumes
#: (the paper's test 1; the URDFs' value).
NOMINAL_LOAD = 4.0
#: the real robot's last body with its load [kg] in the paper's tests 2 and 3.
LOADS = (2.0, 6.0)
#: the three tests of the paper: nominal, then the mis-estimated loads [kg].
PAPER_TESTS = (NOMINAL_LOAD, *LOADS)
#: default payloads added at the tool of any other robot [kg]; the controller assumes none.
#: Only added mass: removing 1 kg is impossible on many tools (UR5's last body: 0.19 kg).
PAYLOADS = (1.0, 2.0)
#: the bundled arms of the paper's tests.
PAPER_ARMS = ("cartesian", "ma23")

K = TypeVar("K", bound=Hashable)


def is_paper_arm(robot: Robot) -> bool:
    """True for the bundled ``cartesian`` and ``ma23`` arms (the paper's loads apply)."""
    return robot.name in PAPER_ARMS and robot.urdf_path.parent == bundled_robots_dir()


def load_joint(robot: Robot) -> str:
    """The joint whose body carries the load: the last one (``z``, ``elbow``)."""
    return robot.joint_names[-1]


def load_label(mass: float) -> str:
    """Label of the run whose last body weighs ``mass`` [kg]: ``"load 6 kg"``."""
    return f"load {mass:g} kg"


def loaded_robots(robot: Robot, masses: Sequence[float] = PAPER_TESTS) -> dict[float, Robot]:
    """The robot with its last body (with load) at each mass: mass [kg] -> robot."""
    joint = load_joint(robot)
    return {float(m): robot.with_body_mass(joint, float(m)) for m in masses}


def _checked_loads(loads) -> list[float]:
    """The loads [kg] as floats: a sequence of distinct finite numbers, not a string.

    A string was iterated (``"26"``: loads 2 and 6), and a load given twice was merged
    into one run under one label (an audit).
    """
    if isinstance(loads, (str, bytes)) or not isinstance(loads, (Sequence, np.ndarray)):
        raise ProblemError(f"loads = {loads!r}: give a sequence of masses in kg, e.g. [2, 6]")
    out = []
    for m in loads:
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, (int, float, np.number)):
            raise ProblemError(f"loads = {list(loads)!r}: {m!r} is not a mass in kg")
        if not np.isfinite(m):
            raise ProblemError(f"loads = {list(loads)!r}: {m!r} is not a finite mass in kg")
        if float(m) in out:
            raise ProblemError(f"loads = {list(loads)!r}: {float(m):g} kg is given twice")
        out.append(float(m))
    if not out:
        raise ProblemError("loads = []: give at least one mass in kg (or leave loads out)")
    return out


def perturbed_robots(robot: Robot, loads: Sequence[float] | None = None) -> dict[str, Robot]:
    """The mis-estimated robots of the playback: label -> robot.

    On the bundled arms (``cartesian``, ``ma23``: the paper's tests) the body of the last
    joint, with its load, weighs ``loads`` kg (default `LOADS`, 2 and 6 against the
    nominal 4), as in ``ddp-pin reproduce``. On any other robot a payload of ``loads`` kg
    is added at the tool (default `PAYLOADS`, +1 and +2 kg; a negative one removes mass,
    as long as the tool's body keeps some).
    """
    if loads is not None:
        loads = _checked_loads(loads)
    if is_paper_arm(robot):
        masses = LOADS if loads is None else loads
        return {load_label(m): r for m, r in loaded_robots(robot, masses).items()}
    loads = PAYLOADS if loads is None else loads
    return {f"payload {m:+g} kg": robot.with_payload(float(m)) for m in loads}


def regulated_runs(
    regulator: Regulator, robots: Mapping[K, Robot], settle_time: float
) -> dict[K, ClosedLoopResult]:
    """The regulator driving each real robot through the transfer, then ``settle_time`` [s].

    Args:
        regulator: the regulator designed on the nominal robot.
        robots: key -> real robot (`loaded_robots`, `perturbed_robots`).
        settle_time: hold at the goal after the transfer [s].

    Returns:
        key -> `simulate_closed_loop` run, in the mapping's order.
    """
    return {
        key: simulate_closed_loop(regulator, real, settle_time=settle_time)
        for key, real in robots.items()
    }


def closed_loop_runs(
    result: SolveResult,
    loads: Sequence[float] | None = None,
    *,
    problem=None,
    settle_time: float = 0.5,
) -> dict[str, ClosedLoopResult]:
    """The default regulator of a solved transfer on each robot of `perturbed_robots`.

    Args:
        result: the solved transfer (its ``problem`` gives the robot).
        loads: see `perturbed_robots`.
        problem: the result's problem, passed on to `design_regulator` (None: its own).
        settle_time: hold time after the transfer [s].

    Returns:
        label -> closed-loop run.
    """
    # its warnings (an unstable hold, a nominal robot left off the goal) reach the caller:
    # `ddp-pin play` prints them, where the view alone had hidden them
    regulator = design_regulator(result, problem)
    robots = perturbed_robots(result.problem.robot, loads)
    return regulated_runs(regulator, robots, settle_time)


__all__ = [
    "LOADS",
    "NOMINAL_LOAD",
    "PAPER_ARMS",
    "PAPER_TESTS",
    "PAYLOADS",
    "closed_loop_runs",
    "is_paper_arm",
    "load_joint",
    "load_label",
    "loaded_robots",
    "perturbed_robots",
    "regulated_runs",
]
