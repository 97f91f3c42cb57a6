"""Options of `ddp_pin.solve`: `SolverOptions`, one frozen dataclass validated when made.

Each option belongs to a method (``default`` or ``paper``); an option of the other
method given a value is refused, not ignored. Defaults and units are in its docstring;
docs/algorithm.md says what each controls.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, get_args

import numpy as np

from .errors import ProblemError

#: The methods of `solve` (`SolverOptions.method`).
Method = Literal["default", "paper"]
METHODS: tuple[Method, ...] = get_args(Method)
#: The terminal conditions of the default method (`SolverOptions.terminal`).
Terminal = Literal["exact", "penalty"]
TERMINALS: tuple[Terminal, ...] = get_args(Terminal)


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Options of `solve`, validated when made.

    Args:
        method: ``default`` (multiple-shooting box DDP + augmented Lagrangian) or
            ``paper`` (Bestaoui 1991).
        terminal: ``exact`` (x_N = x_end to terminal_tol, default) or ``penalty`` (the
            default method with the fixed penalty ``penalty |x_N - x_end|^2`` and no
            multiplier: the problem Crocoddyl and the paper solve). The terminal condition
            belongs to the problem: prefer ``make_problem(..., terminal_penalty=p)``,
            which sets both.
        terminal_tol: required max |x_N - x_end| [m, rad, m/s, rad/s] (default method).
        dual_tol: required projected gradient of the Lagrangian in u, relative to the
            torque scale (unit-free).
        stationarity_tol: relative expected decrease below which a subproblem is solved.
        max_iter: forward passes at most (an int >= 1).
        penalty0: initial terminal penalty c, relative to the energy curvature W^-1.
        penalty_max: its ceiling; above it the goal counts as out of reach.
        penalty_growth: factor applied to c when the terminal error did not fall (> 1).
        subproblem_tol: while ``|e|`` is above the tolerance, a subproblem is solved once
            its expected decrease is below ``subproblem_tol e' P e``.
        inner_max_iter: DDP iterations at most between two outer updates.
        infeasible_tol: a smallest terminal error below ``max(infeasible_tol, 1e-4 of
            the move)`` is a floor of numerical precision (status stalled), not evidence
            of infeasibility.
        reg0: initial state regularisation, relative to the terminal metric P (>= 0).
        reg_max: largest regularisation before the solve is declared stalled.
        penalty: the paper's terminal penalty p (paper method and ``terminal="penalty"``);
            J has ``p |x_N - x_end|^2``.
        paper_c: the constant c of the paper's step test (eqn 33), <= 0.
        paper_tol: the paper method stops when the relative decrease is below this.
        line_search_fraction: accept a step when the actual decrease is at least this
            fraction of the expected one (default method), in (0, 1).
        min_step: smallest step of the line search (halving from 1), in (0, 1]; below it
            the regularisation is raised instead, as Crocoddyl does.
        second_order: Newton steps: the dynamics' second derivatives (forward differences
            of the Jacobians) weighted by the costate in the backward pass, wherever they
            keep every Quu positive definite; elsewhere the Gauss-Newton pass (default
            method).
        projection: a solve cut short (iteration limit, stall) whose last iterate ends near
            the goal projects it onto the goal and the path limits (a few Gauss-Newton
            corrections of least energy) and returns it when it is cheaper than every
            iterate that met them (default method; default True).
        multiplier_estimate: start the terminal multiplier at the least-squares (SQP) one,
            ``lam = -W^-1 y`` (docs/algorithm.md), instead of zero, where no previous result
            gives one (default method, exact terminal state; default False).
        second_start: a solve from the default start that ends cut short away from the
            goal (iteration limit or stall, no verdict) starts again, each with a budget of
            its own, from gravity compensation at q0 and then, where the quintic's torques
            leave the bounds, from the optimum of the problem with bounds widened to
            `solver.WIDENED` times them, and returns the best (docs/algorithm.md, "Start";
            default method, exact terminal state; default True).
        position_space: first solve the transfer with the knots' positions as unknowns
            (`ddp_pin.position_space`: inverse dynamics of both Euler steps, Newton's
            a primal-dual interior point on the bounds); when that converges it is the
            result, else the box DDP runs as without it (default method, exact terminal
            state, Euler steps, 1-dof joints; default False: see
            docs/findings.md#the-same-problem-with-the-positions-as-unknowns).
        position_space_fallback: a solve from the default start that ends cut short
            (iteration limit or stall) is solved again with the positions as unknowns
            (`ddp_pin.position_space`), from the box DDP's last states (warm) and then,
            with what is left, from the quintic, ``max_iter`` iterations in all; the first
            that converges is the result, else the box DDP's (default method, exact
            terminal state, Euler steps, 1-dof joints; default True).
        compiled: use the numba kernels (`ddp_pin._core`, the compiled dynamics and
            derivatives of `ddp_pin._aba` and `ddp_pin._aba_derivatives`; default). False
            is the reference path: the same backward pass interpreted by Python, the
            dynamics and derivatives through Pinocchio's bindings (slow; for checking, and
            what joints the kernels do not cover take anyway: `derivatives_path`).
    """

    method: Method = "default"
    terminal: Terminal = "exact"
    terminal_tol: float = 1e-8
    dual_tol: float = 1e-7
    stationarity_tol: float = 1e-10
    max_iter: int = 500
    penalty0: float = 1e2
    penalty_max: float = 1e12
    penalty_growth: float = 10.0
    subproblem_tol: float = 1e-3
    inner_max_iter: int = 10
    infeasible_tol: float = 1e-6
    reg0: float = 0.0
    reg_max: float = 1e8
    penalty: float = 1e8
    paper_c: float = 0.0
    paper_tol: float = 1e-7
    line_search_fraction: float = 0.1
    min_step: float = 2.0**-10
    compiled: bool = True
    multiplier_estimate: bool = False
    second_order: bool = True
    projection: bool = True
    second_start: bool = True
    position_space: bool = False
    position_space_fallback: bool = True

    def __post_init__(self):
        self._check_types_and_ranges()
        # options of the other method are refused, not silently ignored
        given = [
            f.name
            for f in dataclasses.fields(self)
            if f.name not in _COMMON_OPTIONS and getattr(self, f.name) != f.default
        ]
        if self.method == "paper":
            foreign = [n for n in given if n not in _PAPER_OPTIONS]
            valid = ", ".join(sorted(_COMMON_OPTIONS | _PAPER_OPTIONS))
        else:
            own = _PAPER_OPTIONS - {"penalty"} if self.terminal == "penalty" else _PAPER_OPTIONS
            foreign = [n for n in given if n in own]
            valid = "the fields of SolverOptions but " + ", ".join(sorted(own))
        if foreign:
            raise ProblemError(
                f"option {foreign[0]} = {getattr(self, foreign[0])!r} does not apply to "
                f"method={self.method!r}"
                + (" with terminal='exact'" if foreign[0] == "penalty" else "")
                + f"; valid for it: {valid}"
            )

    def _check_types_and_ranges(self):
        if self.terminal not in TERMINALS:
            raise ProblemError(f"unknown terminal {self.terminal!r}; valid: {', '.join(TERMINALS)}")
        if self.method not in METHODS:
            raise ProblemError(f"unknown method {self.method!r}; valid: {', '.join(METHODS)}")
        for name in BOOL_OPTIONS:
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ProblemError(f"{name} must be True or False, got {v!r}")
        for name in ("max_iter", "inner_max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ProblemError(f"{name} must be an integer >= 1, got {v!r}")
        positive = (
            "terminal_tol",
            "dual_tol",
            "stationarity_tol",
            "penalty0",
            "penalty_max",
            "penalty",
            "paper_tol",
            "subproblem_tol",
            "infeasible_tol",
            "reg_max",
        )
        for name in positive + (
            "reg0",
            "paper_c",
            "penalty_growth",
            "line_search_fraction",
            "min_step",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ProblemError(f"{name} must be a number, got {v!r}")
            if np.isnan(v):
                raise ProblemError(f"{name} must be a number, got nan")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ProblemError(f"{name} must be > 0, got {getattr(self, name)}")
        if not self.reg0 >= 0 or not np.isfinite(self.reg0):
            raise ProblemError(f"reg0 must be finite and >= 0, got {self.reg0}")
        if not self.reg_max > self.reg0:
            raise ProblemError(f"reg_max = {self.reg_max} must be > reg0 = {self.reg0}")
        if not self.penalty_growth > 1 or not np.isfinite(self.penalty_growth):
            raise ProblemError(f"penalty_growth must be finite and > 1, got {self.penalty_growth}")
        if not self.penalty0 <= self.penalty_max or not np.isfinite(self.penalty_max):
            raise ProblemError(
                f"penalty0 = {self.penalty0:g} must be <= penalty_max = {self.penalty_max:g} "
                "(finite)"
            )
        if not 0 < self.line_search_fraction < 1:
            raise ProblemError(
                f"line_search_fraction must be in (0, 1), got {self.line_search_fraction}"
            )
        if not 0 < self.min_step <= 1:
            raise ProblemError(f"min_step must be in (0, 1], got {self.min_step}")
        if self.paper_c > 0 or not np.isfinite(self.paper_c):
            raise ProblemError(f"paper_c must be <= 0 (a decrease test), got {self.paper_c}")


#: options that every method reads
_COMMON_OPTIONS = frozenset({"method", "max_iter", "compiled"})
#: options that only the paper's method reads (``penalty`` also ``terminal="penalty"``)
_PAPER_OPTIONS = frozenset({"paper_c", "paper_tol", "penalty"})

#: the boolean options of `SolverOptions`
BOOL_OPTIONS = (
    "compiled",
    "multiplier_estimate",
    "second_order",
    "projection",
    "second_start",
    "position_space",
    "position_space_fallback",
)
