"""Measures of solved transfers and closed-loop runs, as the reproduction reports them.

Each takes the results of `ddp_pin.solver.solve`, `ddp_pin.regulator.design_regulator`
or `ddp_pin.simulate.simulate_closed_loop` and returns a number (or one per joint); the
reproduction (``ddp-pin reproduce``) and the notebooks judge the paper's claims by them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .problem import TransferProblem
from .regulator import Regulator
from .result import SolveResult
from .simulate import ClosedLoopResult


def position_miss(problem: TransferProblem, res: SolveResult) -> float:
    """Largest |q_N - q_end| [m or rad] (the terminal error of the positions only)."""
    return float(np.abs(res.q[-1] - problem.q_end).max())


def smoothness(fine: SolveResult, coarse: SolveResult, joint: int, amplitude: float) -> float:
    """Largest |q_j(t) - q_j,fine(t)| over the transfer, relative to ``amplitude``.

    Both trajectories are read as the piecewise-linear signals the discrete model
    describes (eqn 6), on a grid 10x finer than the finest period.

    Args:
        fine: the trajectory at the finest sampling period (``.t`` [s] and ``.q``).
        coarse: the trajectory compared with it (same duration).
        joint: index of the joint compared.
        amplitude: size of the move of that joint [m or rad] (the scale of the result).

    Returns:
        The largest distance over the amplitude [-], 0 for identical trajectories.
    """
    t = np.linspace(0.0, float(fine.t[-1]), 10 * len(fine.t) + 1)
    a = np.interp(t, fine.t, fine.q[:, joint])
    b = np.interp(t, coarse.t, coarse.q[:, joint])
    return float(np.abs(a - b).max() / abs(amplitude))


def torque_step(res: SolveResult, joint: int) -> float:
    """Largest jump of the torque between periods, relative to its range (staircase)."""
    u = res.u[:, joint]
    span = float(u.max() - u.min())
    return float(np.abs(np.diff(u)).max() / span) if len(u) > 1 and span > 0 else 0.0


def monotone_decreasing(values: Sequence[float]) -> bool:
    """True when every value is at most the one before."""
    return all(b <= a for a, b in zip(values, values[1:]))


def diag_r2(reg: Regulator) -> tuple[np.ndarray, np.ndarray]:
    """R^2 of the linear fit of each diagonal Kp_ii and Kv_ii, shape (nv,) each."""
    s = reg.fit.summary()
    return np.asarray(s["r2_kp"]), np.asarray(s["r2_kv"])


def feedback_peak(run: ClosedLoopResult, reg: Regulator) -> float:
    """Largest |u - u*| the regulator requests during the transfer [N or N m].

    Before saturation (``u_requested``): the correction its gains ask for, which the torque
    bounds may clip (so it can exceed ``u_max - u_min``; the applied torques cannot).
    """
    n = run.n_transfer
    return float(np.abs(run.u_requested[:n] - reg.u_ref).max())


__all__ = [
    "diag_r2",
    "feedback_peak",
    "monotone_decreasing",
    "position_miss",
    "smoothness",
    "torque_step",
]
