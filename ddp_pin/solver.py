"""DDP for the minimum-energy transfer: exact torque bounds and an exact terminal state.

Default method (``method="default"``), an outer loop around an inner DDP:

- **Inner: multiple-shooting box DDP.** Gauss-Newton backward pass with the box QP
  ``min 1/2 du' Quu du + Qu' du, u_min - u <= du <= u_max - u`` at every knot (Tassa,
  Mansard, Todorov 2014), feedback rows zero on clamped controls; the forward pass clips
  to the box, so no returned torque is ever outside the bounds. The nominal trajectory
  may have gaps ``f(x_k, u_k) (-) x_{k+1}`` (FDDP, Mastalli et al. 2020): the LQ model
  carries them and a step ``a`` closes the fraction ``a`` of each.
- **Start.** A rest-to-rest quintic in joint space from q0 to q_end (through
  ``pin.integrate``, so that continuous joints stay right), and the problem's own step
  driven along it by inverse dynamics (``pin.rnea``): a trajectory without gaps that
  ends at x_end. When its torques would leave the bounds, the quintic's states with
  clipped torques, and gaps (`ddp_pin.start`, which builds both).
- **Outer: a preconditioned augmented Lagrangian on ``e = x_N (-) x_end = 0``.** The
  merit is ``L + lam' e + 1/2 e' P e`` with ``P = c W^-1``, W the reachability Gramian
  of the linearised model (``1/2 e' W^-1 e`` is the least energy that moves x_N by e). So
  the penalty is measured in the problem's own energy, whatever its units, and equally
  stiff along every joint however uneven the control authority. When the inner DDP is
  solved: if ``|e|_W`` fell by 4x since the last update, ``lam <- lam + P e`` (each
  update divides the error by about ``1 + c`` on a linear model); else ``c <- 10 c``.
  A fixed absolute penalty (the first release: mu = 1e4) is too weak for a heavy arm and
  too stiff for a light one.
- **Path limits** by the same augmented Lagrangian (PHR), with the limits a step is
  predicted to reach guessed active in the LQ model (`_BoxDdpSolver.guess_limits`).
- **Infeasibility, with evidence.** When c reaches ``penalty_max`` and ``|e|`` still
  does not fall, a least-squares phase (``lam = 0``, energy weighing ``1/penalty_max``)
  finds the smallest terminal error the bounds allow; only if that is above
  ``terminal_tol`` is the transfer reported infeasible, with the joints that fall short.

Stopping criteria (default method), checked after each backward pass:

1. converged: ``max |e| <= terminal_tol`` (the primal residual) and the subproblem
   stationary: its expected decrease below ``stationarity_tol`` relative to the merit
   (in absolute value; at the goal, on an unregularised model), or the dual residual
   (the projected gradient of the Lagrangian in u, over the torque scale, both in the
   metric of R) below ``dual_tol``. Both residuals are in the log and the result;
2. infeasible: as above;
3. stalled: the line search fails with the regularisation at ``reg_max``;
4. iteration limit: ``max_iter`` forward passes. The iterate returned is then the
   cheapest one that met the goal, if any did.

The paper's method (``method="paper"``) is described in `solve` and implemented in
`_PaperSolver`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping

import numpy as np
import pinocchio as pin

from . import _aba, _core, _trial, feasibility, position_space
from .dynamics import DiscreteModel, announce_compile
from .errors import ProblemError
from .options import METHODS as METHODS  # re-exported: the CLI's choices
from .options import SolverOptions
from .problem import TransferProblem
from .result import IterationRecord, SolveResult, Status
from .start import (
    initial_torques,
    initial_trajectory,
    quintic_states,
    quintic_torques,
)

#: the backward pass interpreted by Python (``compiled=False``): the same code, no numba
_BACKWARD_INTERPRETED = getattr(_core.backward_pass, "py_func", _core.backward_pass)
_NEWTON_INTERPRETED = getattr(_core.newton_backward_pass, "py_func", _core.newton_backward_pass)
#: an absent second-derivative tensor (`_core.newton_backward_pass`)
_NO_TENSOR = np.zeros((0, 1, 1, 1))
_TINY = float(np.finfo(float).tiny)

#: how an infeasible message quotes the least-squares evidence: a local search (an audit
#: found SciPy's least_squares 3x nearer the goal on a MA23 transfer), in the metric W^-1
_LS_END = (
    "the least-squares phase ends at max|x_N - x_end| = {err:.4g} (a local minimum of the "
    "goal error, in the energy metric)"
)
#: the same after SciPy's bounded least squares found no end nearer (`search_goal`)
_LS_END_CONFIRMED = _LS_END[:-1] + (
    "; SciPy's bounded least squares from there and from the start found none nearer)"
)
#: the same after SciPy's bounded least squares went nearer the goal (`search_goal`)
_SEARCH_END = (
    "SciPy's bounded least squares on the goal error, from the least-squares phase's end "
    "and from the start, ends at max|x_N - x_end| = {err:.4g} (a local minimum, in the "
    "energy metric)"
)
#: weight of the floor under the terminal metric (`_BoxDdpSolver.error_floor`)
FLOOR = 1e-2
#: smallest non-zero state regularisation, relative to the terminal metric P
REG_STEP = 1e-9
#: backward passes at most that re-guess which limits the step reaches (`guess_limits`)
LIMIT_GUESSES = 3
#: most nominals between two tries of the Newton pass after failures (`lq_pass`)
NEWTON_WAIT_MAX = 16
#: nominals a set of second-derivative tensors serves (`lq_pass`): 2, the Hessian lags one
#: step behind every other iteration (Shamanskii's modified Newton), for half the sweeps
NEWTON_TENSOR_AGE = 2
#: shares of the knots, the last ones, whose tensors are computed and probed before the
#: others': a Newton pass that fails there is not worth the rest (`_newton_probe`)
NEWTON_PROBES = (0.1, 0.25, 0.5)
#: largest error of a guessed limit's model at the nominal, over the expected decrease
LIMIT_GUESS_ERROR = 0.5
#: corrections at most of `_BoxDdpSolver.project_to_goal` (each rolled out and halved)
PROJECTION_STEPS = 8
#: A spent inner budget grows the penalty instead of moving the multiplier when the
#: multiplier's energy 1/2 lam' W lam exceeds this multiple of the path's energy L. On the
#: linear model the two are equal at the optimum; measured (docs/findings.md), feasible
#: transfers that crawl stay below 130 at every outer update, and infeasible ones (UR5 in
#: 0.1-0.14 s) are above 6e3 from their second update on.
MULTIPLIER_ENERGY_MAX = 1e3


Logger = Callable[[IterationRecord], None]


def print_log_header(file=None) -> None:
    """Print the header of the iteration table (the paper's Table 1 plus diagnostics).

    ``|x_N-x_end|`` and ``dual`` are the two KKT residuals the default method stops on:
    the primal one and the projected gradient of the Lagrangian in u (unit-free).
    """
    print(
        f"{'iter':>4} {'L(u)':>14} {'rho':>7} {'decrease':>11} {'|x_N-x_end|':>11} "
        f"{'dual':>9} {'bound viol':>10} {'reg':>8} {'penalty':>8}",
        file=file,
        flush=True,
    )


def print_log_row(rec: IterationRecord, file=None) -> None:
    """Print one row of the iteration table."""
    print(
        f"{rec.iteration:>4d} {rec.cost:>14.6f} {rec.rho:>7.4g} {rec.decrease:>11.4e} "
        f"{rec.terminal_error:>11.3e} {rec.dual_residual:>9.2e} {rec.bound_violation:>10.3e} "
        f"{rec.regularization:>8.1e} {rec.penalty:>8.1e}",
        file=file,
        flush=True,
    )


def solve(
    problem: TransferProblem,
    options: SolverOptions | None = None,
    *,
    initial_guess: np.ndarray | SolveResult | None = None,
    log: Logger | None = None,
    **option_overrides,
) -> SolveResult:
    """Solve the minimum-energy transfer by DDP.

    ``method="default"``: box DDP with an augmented Lagrangian on the terminal state (see
    the module docstring for the stopping criteria).

    ``method="paper"``: the paper's eqns 14-33: the bounds relaxed by Lagrange multipliers
    ``v1, v2 >= 0`` updated by projected gradient after every iteration, the terminal state
    by the penalty ``p |x_N - x_end|^2``, the backward run with the frozen ``E`` of eqn 9
    and ``G^k = T [0; D(q^k)^-1]``, and the step ``rho`` halved until
    ``J(u(rho)) - J(u^-) < c rho`` (eqn 33). It stops when the relative decrease of J is
    below ``paper_tol``. Torques may then exceed the bounds by what the multipliers have
    not yet removed, and the goal is missed by what the penalty allows: both are reported.

    Args:
        problem: the transfer.
        options: solver options; keyword overrides (``method="paper"``, ...) apply on top.
        initial_guess: torques (N, nv) or a previous result to warm-start from; default
            `initial_trajectory` (a quintic and its inverse dynamics; for the paper's
            method, gravity compensation at q0). With ``position_space=True`` a result's
            states start the position-space phase (`_position_space_start`).
        log: called with each `IterationRecord` as it is made (e.g. `print_log_row`),
            the position-space solver's too, numbered on over all of the call's runs
            (`_Numbering`); those of a run that is not the result (a failed try, a start
            not returned) are logged, not in the result.
        **option_overrides: fields of `SolverOptions` to change (``method="paper"``, ...).

    Returns:
        The `SolveResult`; its ``status`` says whether it converged.
    """
    if not isinstance(problem, TransferProblem):
        raise ProblemError(
            f"problem = {problem!r} ({type(problem).__name__}): give a TransferProblem "
            "(ddp_pin.make_problem)"
        )
    if isinstance(options, Mapping):
        raise ProblemError(
            f"options = {dict(options)!r} is a dict: give SolverOptions(...) or the options "
            "as keywords, e.g. solve(problem, max_iter=3)"
        )
    if options is not None and not isinstance(options, SolverOptions):
        raise ProblemError(
            f"options = {options!r} ({type(options).__name__}): give SolverOptions(...) or None"
        )
    try:
        options = options or SolverOptions()
        if option_overrides:
            options = dataclasses.replace(options, **option_overrides)
    except TypeError as exc:  # an unknown option name
        fields = ", ".join(f.name for f in dataclasses.fields(SolverOptions))
        raise ProblemError(f"{exc}; valid options: {fields}") from None
    options = checked_options(problem, options)
    t_start = time.perf_counter()  # solve_time includes building the initial guess
    xs0 = None
    if initial_guess is not None:
        us0 = initial_guess.u if isinstance(initial_guess, SolveResult) else initial_guess
        try:
            us0 = np.array(us0, dtype=float)
        except (TypeError, ValueError):
            raise ProblemError(
                f"initial guess {initial_guess!r} is not torques: give an array (N, nv) = "
                f"({problem.N}, {problem.robot.nv}), a SolveResult or None"
            ) from None
        if us0.shape != (problem.N, problem.robot.nv):
            raise ProblemError(
                f"initial guess has shape {us0.shape}; expected (N, nv) = "
                f"({problem.N}, {problem.robot.nv})"
            )
        if not np.all(np.isfinite(us0)):
            raise ProblemError("initial guess has non-finite torques")
    announce_compile(problem.integrator)  # the inputs are checked: kernels run from here
    numbering = _Numbering()
    solver = (
        None
        if options.method == "paper"
        else _BoxDdpSolver(problem, options, log, t_start, numbering)
    )
    if initial_guess is None:
        if solver is not None:
            # the states too, gapped or not: a tracked start's own rollout may drift away
            # from them on an unstable arm (`_BoxDdpSolver.start_with_gaps`)
            xs0, us0 = initial_trajectory(problem, solver.dm)
        else:
            us0 = initial_torques(problem)
    try:
        if solver is None:
            paper = _PaperSolver(problem, options, log, t_start)
            return _timed(paper.run(us0, guessed=initial_guess is not None), t_start)
        phase_note = ""
        phase_start = _position_space_start(problem, options, initial_guess)
        if phase_start is not None:
            start = None if phase_start is _QUINTIC else phase_start
            phase = position_space.solve_position_space(
                problem, options.max_iter, start, _phase_progress(log, 0)
            )
            numbering.done = phase.iterations  # the box DDP's records count on after them
            if phase.converged:
                return _timed(_position_space_result(problem, options, phase, t_start), t_start)
            phase_note = (
                f"; note: the position-space phase did not converge after {phase.iterations} "
                f"iterations ({phase.message}; "
                f"L = {phase.cost:.10g}, stationarity {phase.dual_residual:.1e}): the box "
                "DDP ran" + (" from its default start" if initial_guess is None else "")
            )
        if isinstance(initial_guess, SolveResult) and initial_guess.iterations:
            if initial_guess.method == "default" and options.terminal == "exact":
                # warm start the terminal multiplier and its penalty too
                lam0 = initial_guess.terminal_multiplier
                if lam0.shape == (problem.model.ndx,):
                    result = solver.run(us0, None, lam0, initial_guess.iterations[-1].penalty)
                    result.message += phase_note
                    return _timed(result, t_start)
        if options.position_space and phase_start is None:
            why = position_space.why_not(problem, penalty=options.terminal != "exact")
            if why is not None:
                phase_note += (
                    f"; note: position_space=True does not apply to {why}: the box DDP ran alone"
                )
        result = solver.run(us0, xs0)
        result.message += phase_note
        if initial_guess is None and _away_without_verdict(result, options):
            result = _other_starts(problem, options, log, t_start, result, numbering)
        if (
            initial_guess is None
            and phase_start is None
            and options.position_space_fallback
            and options.terminal == "exact"  # (the transcription meets x_N exactly)
            and result.status in (Status.ITERATION_LIMIT, Status.STALLED)
            and position_space.applies(problem)
        ):
            solver = None  # its workspace: the position-space solver needs its own
            result = _position_space_fallback(problem, options, result, t_start, log, numbering)
        return _timed(result, t_start)
    except ZeroDivisionError:
        # the compiled articulated-body algorithm divided by a zero pivot: `load_robot`
        # checks the mass matrix at a few configurations, not along every path
        raise ProblemError(
            f"the mass matrix of {problem.robot.name!r} is singular somewhere along the "
            "solve's path (a division by zero in the dynamics): a joint there moves no "
            "inertia about its axis; check the URDF's inertias"
        ) from None


def checked_options(problem: TransferProblem, options: SolverOptions) -> SolverOptions:
    """The options ``solve`` runs ``problem`` with, or a `ProblemError` if they do not fit it.

    The problem's terminal condition goes into them (`_with_problem_terminal`); the paper's
    method has no joint damping. The CLI calls this before its first line of output.
    """
    options = _with_problem_terminal(options, problem)
    if options.method == "paper" and problem.damping is not None:
        raise ProblemError(
            f"method='paper' solves the paper's model, without joint damping; this problem has "
            f"damping = {problem.damping.tolist()}: use the default method, or damping=None"
        )
    return options


def _timed(result: SolveResult, t_start: float) -> SolveResult:
    """``result`` with ``solve_time`` the whole call's wall time since ``t_start`` [s].

    A run stamps its own result when it ends; the other starts and the position-space
    fallback after it would otherwise not count (a pendulum solve of 1.9 s said 0.55 s).
    """
    result.solve_time = time.perf_counter() - t_start
    return result


def _phase_record(entry: tuple, offset: int) -> IterationRecord:
    """The `IterationRecord` of one `PositionSpaceResult.log` entry, numbered after ``offset``."""
    it, cost, merit, decrease, alpha, step, excess, dual, c, lm, updates = entry
    return IterationRecord(
        iteration=offset + it,
        cost=cost,
        merit=merit,
        rho=alpha,
        decrease=decrease,
        terminal_error=0.0,
        bound_violation=excess,
        regularization=lm,
        penalty=c,
        step=step,
        updates=updates,
        dual_residual=dual,
        newton=True,
    )


def _phase_progress(log: Logger | None, offset: int) -> Callable[[tuple], None] | None:
    """The position-space solver's ``progress``: each iteration to ``log`` as it is made."""
    if log is None:
        return None
    return lambda entry: log(_phase_record(entry, offset))


#: `_position_space_start`'s answer for the phase's own start (the quintic)
_QUINTIC = np.empty(0)


def _position_space_start(
    problem: TransferProblem,
    options: SolverOptions,
    initial_guess: np.ndarray | SolveResult | None,
) -> np.ndarray | None:
    """Where the position-space phase starts: `_QUINTIC`, a result's states, or None (no phase).

    The phase runs with ``options.position_space`` where it applies, from the quintic
    without a guess, from the states of a `SolveResult` given as guess (a converged box
    DDP result is confirmed there in tens of iterations: docs/findings.md); a torque
    array as guess leaves it out (its states would be a rollout, which diverges on the
    arms the phase is for).
    """
    if not (
        options.position_space and options.terminal == "exact" and position_space.applies(problem)
    ):
        return None
    if initial_guess is None:
        return _QUINTIC
    if isinstance(initial_guess, SolveResult):
        xs = np.asarray(initial_guess.x, float)
        if xs.shape == (problem.N + 1, problem.model.nx) and np.all(np.isfinite(xs)):
            return xs
    return None


def _position_space_fallback(
    problem: TransferProblem,
    options: SolverOptions,
    result: SolveResult,
    t_start: float,
    log: Logger | None,
    numbering: _Numbering,
) -> SolveResult:
    """A box DDP solve cut short (iteration limit or stall), solved again in position space.

    `SolverOptions.position_space_fallback`: the position-space solver from the DDP's last
    states (where the DDP had got to, in torques within their bounds: a warm start), with
    ``max_iter`` iterations at most; if it stops short of converging and of that budget
    (no acceptable step), from the quintic with the rest. The first that converges is the
    result, its iterations after the DDP's. On the gravity-unstable arms the DDP crawls on
    (UR10, Panda: docs/findings.md) the positions-as-unknowns problem is far better
    conditioned. Else the DDP's result, with a note of the tries.
    """
    tried: list[tuple[str, int]] = []  # (start, iterations) of each try that failed
    spent = 0
    for label, start in (("the box DDP's last iterate", result.x), ("the quintic", None)):
        budget = options.max_iter - spent  # max_iter in all
        if budget < 1:
            break
        offset = numbering.done  # the DDP runs' iterations and the failed tries'
        phase = position_space.solve_position_space(
            problem, budget, start, _phase_progress(log, offset)
        )
        numbering.done = offset + phase.iterations
        if phase.converged:
            res = _position_space_result(
                problem, options, phase, t_start, result.iterations, offset
            )
            res.message = (
                f"converged in {phase.iterations} position-space iterations from {label}, "
                f"after the box DDP's {len(result.iterations)} ({result.status.value})"
                + "".join(f" and {n} position-space iterations from {t}" for t, n in tried)
                + "; "
                + res.message.split("; ", 1)[-1]
            )
            if result.terminal_error <= options.terminal_tol and result.cost < res.cost:
                # another local minimum: the DDP's path was on its way to a cheaper one
                res.message += (
                    f"; note: the box DDP's path, not converged, had less energy (L = "
                    f"{result.cost:.10g} against {res.cost:.10g}): another local minimum "
                    "is likely near it (position_space_fallback=False and a larger "
                    "max_iter follow it)"
                )
            return res
        tried.append((label, phase.iterations))
        spent += phase.iterations
    where = ", ".join(
        f"{n} from {'this last iterate' if t.startswith('the box') else t}" for t, n in tried
    )
    result.message += (
        f"; note: the position-space solver did not converge either ({spent} iterations: {where})"
    )
    return result


def _position_space_result(
    problem: TransferProblem,
    options: SolverOptions,
    phase: position_space.PositionSpaceResult,
    t_start: float,
    before: list[IterationRecord] | None = None,
    offset: int | None = None,
) -> SolveResult:
    """The `SolveResult` of a converged position-space phase (`SolverOptions.position_space`).

    Its history: ``before`` (the box DDP's records), then the phase's, numbered from
    ``offset`` (default after ``before``; the fallback's counts its failed tries too).

    Its states meet ``x_N = x_end`` by construction; ``alpha`` is zero (a converged path
    has no step left) and ``beta`` the LQ feedback of the torque model linearised along
    it with the regulator's default terminal weight (`regulator.riccati_gains`), so that
    ``design_regulator(result, gains="ddp")`` has gains to use.
    """
    from .regulator import DEFAULT_TERMINAL_WEIGHT, riccati_gains

    dm = problem.model
    xs, us = phase.x, phase.u
    N, nv, ndx = problem.N, dm.nv, dm.ndx
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
    dm.linearize(xs, us, Fx, Fu)  # one batch call (compiled where the model allows)
    W = DEFAULT_TERMINAL_WEIGHT * np.eye(ndx)
    K = riccati_gains(Fx, Fu, problem.R, W)
    history = list(before or [])
    offset = len(history) if offset is None else offset
    history += [_phase_record(entry, offset) for entry in phase.log]
    err = float(np.abs(dm.state_difference(problem.x_end, xs[-1])).max())
    res = SolveResult(
        problem=problem,
        method=options.method,
        t=problem.times,
        x=xs.copy(),
        u=us.copy(),
        alpha=np.zeros((N, nv)),
        beta=-K,
        cost=problem.cost(us),
        terminal_error=err,
        status=Status.CONVERGED,
        message=(
            f"converged in {phase.iterations} position-space iterations (the knots' "
            f"positions as unknowns, torques by inverse dynamics); max|x_N - x_end| = "
            f"{err:.3g}, stationarity {phase.dual_residual:.1e}"
        ),
        iterations=history,
        solve_time=time.perf_counter() - t_start,
        terminal_multiplier=np.zeros(ndx),
        dual_residual=phase.dual_residual,
        active_limits=phase.active_limits,
        derivatives_path=phase.derivatives_path,
    )
    res.message += res.resolution_note(dm, xs[1:])
    res.message += res.friction_note()
    return res


def _away_without_verdict(result: SolveResult, options: SolverOptions) -> bool:
    """A default solve cut short (iteration limit, stalled) away from the goal."""
    return (
        options.second_start
        and options.terminal == "exact"
        and result.status in (Status.ITERATION_LIMIT, Status.STALLED)
        and not result.terminal_error <= options.terminal_tol
    )


def _other_starts(
    problem: TransferProblem,
    options: SolverOptions,
    log: Logger | None,
    t_start: float,
    first: SolveResult,
    numbering: _Numbering,
) -> SolveResult:
    """The solve again from other starts, in turn, after one that ended away from the goal.

    The starts: gravity compensation at q0 (`initial_torques`); then, when the quintic's
    inverse dynamics leave the bounds, the optimum of the problem with the bounds widened
    until they fit (its own start then has no gaps), clipped to the bounds. They stop at
    the first solve that converges; the best of all is returned (converged, else at the
    goal, else nearest it), its message saying what each start did.

    Solves of tight-bound transfers are chaotic in their start (session 14's comparison
    with SLSQP): on MA23 at a third of its torque range the quintic start ended 0.37 from
    the goal after 500 iterations and gravity compensation 1.1e-6; on a 3-joint chain with
    asymmetric bounds the quintic stopped 0.016 away and gravity compensation converged;
    on a 4-joint chain with bounds three times its free optimum's peak torques both
    stalled (6.8 and 13.6 away), and the widened problem's optimum, inside the bounds,
    converged in 59 iterations.
    """
    results = [("the quintic start", first)]

    def attempt(label: str, us: np.ndarray) -> bool:
        try:
            res = _BoxDdpSolver(problem, options, log, t_start, numbering).run(us)
        except ProblemError:  # its rollout overflows: no solve from there
            return False
        results.append((label, res))
        return res.converged

    if not attempt("gravity compensation at q0", initial_torques(problem)):
        widened = _widened_optimum(problem, options, t_start)
        if widened is not None:
            attempt("the optimum with widened bounds, clipped", widened)

    def rank(item: tuple[str, SolveResult]) -> tuple:
        r = item[1]
        at_goal = r.terminal_error <= options.terminal_tol
        return (not r.converged, not at_goal, r.cost if at_goal else r.terminal_error)

    label, best = min(results, key=rank)
    tried = "; ".join(
        f"from {name}: {r.status.value} {r.terminal_error:.3g} from the goal after "
        f"{len(r.iterations)} iterations"
        for name, r in results
    )
    best.message += f"; note: started again (second_start) {tried}: this is the result of {label}"
    return best


#: how far `_widened_optimum` widens the bounds: times the quintic's largest torques
WIDENED = 10.0


def _widened_optimum(
    problem: TransferProblem, options: SolverOptions, t_start: float
) -> np.ndarray | None:
    """The optimum, clipped to the bounds, of the problem whose bounds fit the quintic.

    Each joint's bounds widened to `WIDENED` times the largest torque of the quintic's
    inverse dynamics (`quintic_torques`) where that is outside them: its start then has no
    gaps and its bounds rarely bind (at 1.5 times, the 4-joint chain of `_other_starts`
    stalled 1.55 from the goal). None when they already fit (the first solve's start
    was this one) or the widened solve does not converge.
    """
    peak = WIDENED * np.abs(quintic_torques(problem, quintic_states(problem))).max(axis=0)
    lo, hi = np.minimum(problem.u_min, -peak), np.maximum(problem.u_max, peak)
    if np.array_equal(lo, problem.u_min) and np.array_equal(hi, problem.u_max):
        return None
    wide = problem.with_(u_min=lo, u_max=hi)
    solver = _BoxDdpSolver(wide, options, None, t_start)
    try:
        res = solver.run(*reversed(initial_trajectory(wide, solver.dm)))
    except ProblemError:
        return None
    if not res.converged:
        return None
    return np.clip(res.u, problem.u_min, problem.u_max)


def overflow_knot(xs: np.ndarray) -> int:
    """The first knot whose state is not finite (an overflowing rollout), or -1."""
    bad = np.flatnonzero(~np.isfinite(xs).all(axis=1))
    return int(bad[0]) if bad.size else -1


#: a returned path whose state leaves the move's scale by this factor has diverged
#: (`divergence_knot`): the whips of the hard arms' optima stay below 3e3 of it (UR10's
#: wrist at 1155 rad/s on a move of 0.3 rad in 0.6 s)
DIVERGED = 1e6


def divergence_knot(problem: TransferProblem, xs: np.ndarray) -> int:
    """The first knot of a finite path xs (N+1, nx) that has left the move's scale, or -1.

    The scale is the largest of the move's displacements and the joints' finite ranges
    [m, rad], ``d``: a position more than `DIVERGED` ``d`` from q0, or a speed above
    `DIVERGED` ``d / duration``, is no motion of the robot (a blown-up step kept finite).
    """
    p, nq = problem, problem.robot.nq
    dq = np.abs(p.model.state_differences(np.broadcast_to(p.x0, xs.shape), xs))
    nv = dq.shape[1] // 2
    move = float(np.abs(p.model.state_difference(p.x0, p.x_end))[:nv].max())
    lo, hi = p.robot.lower_limit, p.robot.upper_limit
    ranges = (hi - lo)[np.isfinite(hi - lo) & (hi > lo)]
    scale = max(move, float(ranges.max()) if ranges.size else 0.0)
    if not scale > 0.0:
        return -1
    out = (dq[:, :nv].max(axis=1) > DIVERGED * scale) | (
        np.abs(xs[:, nq:]).max(axis=1) > DIVERGED * scale / p.duration
    )
    bad = np.flatnonzero(out)
    return int(bad[0]) if bad.size else -1


def overflow_phrase(problem: TransferProblem, xs: np.ndarray, k: int) -> str:
    """Where a rollout xs (N+1, nx) overflows at knot k, and the fastest joint before it."""
    nq, dt = problem.robot.nq, problem.dt
    v = np.abs(xs[:k, nq:])
    fastest = ""
    if v.size:
        i, j = np.unravel_index(int(np.argmax(v)), v.shape)
        unit = problem.robot.units()[j]
        fastest = f"; joint {problem.robot.joint_names[j]!r} at {v[i, j]:.3g} {unit}/s at knot {i}"
    return (
        f"overflows at knot {k} (t = {k * dt:g} s){fastest}: under {problem.integrator} "
        f"at dt = {dt:g} s the discrete model diverges along these torques (a smaller dt or "
        "integrator='rk4' keeps a fast motion finite)"
    )


def divergence_phrase(problem: TransferProblem, xs: np.ndarray, k: int) -> str:
    """Where a finite path xs diverges (`divergence_knot` k), and its fastest joint."""
    nq = problem.robot.nq
    v = np.abs(xs[:, nq:])
    i, j = np.unravel_index(int(np.argmax(v)), v.shape)
    unit = problem.robot.units()[j]
    return (
        f"diverge from knot {k} (t = {k * problem.dt:g} s; joint "
        f"{problem.robot.joint_names[j]!r} up to {v[i, j]:.3g} {unit}/s): {DIVERGED:.0e} times "
        "the move's scale, no motion of the robot. The transfer may be too short for the "
        "torque bounds (ddp-pin min-duration finds the shortest), or the time step too "
        "coarse for it (a smaller dt or integrator='rk4')"
    )


def _with_problem_terminal(options: SolverOptions, problem: TransferProblem) -> SolverOptions:
    """The options with the problem's terminal condition (`TransferProblem.terminal_penalty`).

    A problem with a terminal penalty p is solved with ``terminal="penalty"`` and
    ``penalty=p`` (the default method) or ``penalty=p`` (the paper's). The older way, the
    options alone (``terminal="penalty", penalty=p`` on an exact problem), still works. A
    penalty given both ways must be the same number.
    """
    p = problem.terminal_penalty
    if p is None:
        return options
    default_penalty = SolverOptions.__dataclass_fields__["penalty"].default
    if options.penalty not in (default_penalty, p):
        raise ProblemError(
            f"the terminal penalty is given twice: problem.terminal_penalty = {p:g} and "
            f"penalty = {options.penalty:g}; give it once, on the problem"
        )
    if options.method == "paper":
        return dataclasses.replace(options, penalty=p)
    return dataclasses.replace(options, terminal="penalty", penalty=p)


class _Trajectory:
    """States, torques and Jacobians of one rollout, with per-knot views made once."""

    def __init__(self, N: int, nq: int, nv: int, ndx: int):
        # zeros, not empty: the first rollout reads the nominal states as 0 * (x - xbar),
        # and uninitialised memory may hold NaN (0 * NaN = NaN)
        self.xs = np.zeros((N + 1, nq + nv))
        self.us = np.zeros((N, nv))
        self.Fx = np.zeros((N, ndx, ndx))
        self.Fu = np.zeros((N, ndx, nv))
        self.linearized = True  # Fx, Fu are those of xs, us
        self.cost = 0.0  # L(us), set with us


class _Workspace:
    """Arrays allocated once per solve: nominal and trial trajectories, gains."""

    def __init__(self, problem: TransferProblem):
        dm = problem.model
        N, ndx, nv = problem.N, dm.ndx, dm.nv
        self.nom = _Trajectory(N, dm.nq, nv, ndx)
        self.trial = _Trajectory(N, dm.nq, nv, ndx)
        self.k = np.zeros((N, nv))
        self.K = np.zeros((N, nv, ndx))
        self.dx = np.zeros(ndx)
        # a second trial's states and torques (the line search compares two candidates)
        self._spare = (np.zeros_like(self.trial.xs), np.zeros_like(self.trial.us), 0.0)

    def swap(self):
        """Make the trial trajectory the nominal one."""
        self.nom, self.trial = self.trial, self.nom

    def swap_trial_states(self):
        """Exchange the trial's states, torques and cost with the spare ones.

        Not its Jacobians: for a trial whose Jacobians are not computed yet.
        """
        t = self.trial
        (t.xs, t.us, t.cost), self._spare = self._spare, (t.xs, t.us, t.cost)


class _Numbering:
    """The iterations one `solve` call has made so far, over all its runs.

    The box DDP, its other starts and the position-space tries number their records on
    from it, so that the log (the CLI's table) counts on from one run to the next
    instead of starting again at 1.
    """

    def __init__(self) -> None:
        self.done = 0


class _SolverBase:
    def __init__(
        self,
        problem: TransferProblem,
        options: SolverOptions,
        log: Logger | None,
        t_start: float | None = None,
        numbering: _Numbering | None = None,
    ):
        self.p = problem
        self.o = options
        self.log = log
        self.numbering = _Numbering() if numbering is None else numbering
        # a model of its own (Pinocchio Data included): solves of one problem from several
        # threads do not share scratch memory
        shared = problem.model
        if options.compiled or shared.compiled_model is None:
            self.dm = shared.copy()
        else:
            self.dm = DiscreteModel(
                problem.robot.model, problem.dt, problem.integrator, compiled=False
            )
        self.w = _Workspace(problem)
        self.Rinv = np.linalg.inv(problem.R)
        # the dual residual's floor under the torque scale (`dual_residual`), from the start
        self.u_floor: float | None = None
        self.reg = options.reg0
        self.dual = 0.0
        self.model_excess = 0.0
        self.stall_reason = ""
        # gaps[k+1] = f(x_k, u_k) (-) x_{k+1} of the nominal (multiple shooting), and of
        # the trial
        self.gaps = np.zeros((problem.N + 1, self.dm.ndx))
        self.gaps_t = np.zeros_like(self.gaps)
        self.has_gaps = False
        self.version = 0  # counts the nominals (accept, start_with_gaps)
        self._floor: np.ndarray | None = None
        self.history: list[IterationRecord] = []
        self.x_end = problem.x_end
        self.nv = problem.robot.nv
        self.euclidean = self.dm.euclidean
        # compiled forward dynamics for the trials, where the model allows it
        fast = self.dm.derivatives_path == "compiled" and options.method == "default"
        self.cm = self.dm.compiled_model if fast else None
        self._no_gaps = np.zeros((0, self.dm.ndx))
        self._e = np.zeros(self.dm.ndx)  # the compiled merit's terminal error
        self._zero_K = np.zeros_like(self.w.K)
        self._t0 = time.perf_counter() if t_start is None else t_start

    def rollout(
        self, us_src: np.ndarray, alpha: float, with_feedback: bool, clip: bool = True
    ) -> None:
        """Trial rollout ``u = clip(ubar + alpha k + K dx)`` into the trial trajectory.

        Compiled (`ddp_pin._aba.rollout`, every integrator, gaps included) when the model
        compiles, Jacobians left to `accept`; otherwise a Python loop with Pinocchio,
        Jacobians along. The
        paper's method rolls out without clipping (``clip=False``): it relaxes the bounds
        by multipliers.
        """
        w, dm, p = self.w, self.dm, self.p
        lo, hi = p.u_min, p.u_max
        w.trial.xs[0] = p.x0
        gapped = self.has_gaps and with_feedback and alpha < 1.0
        self.gaps_t[:] = (1.0 - alpha) * self.gaps if gapped else 0.0
        if self.cm is not None and clip:
            # the whole trial in one compiled call (forward dynamics of `_aba`); its
            # Jacobians are computed by `accept` only if the line search takes it
            # without feedback, xbar is the trial itself: dx = 0 whatever the nominal holds
            if with_feedback:
                a, K, xbar = alpha, w.K, w.nom.xs
            else:
                a, K, xbar = 0.0, self._zero_K, w.trial.xs
            w.trial.cost = _aba.rollout(
                *self.cm.args,
                p.x0,
                us_src,
                w.k,
                K,
                xbar,
                a,
                lo,
                hi,
                dm.scheme,
                dm.dt,
                p.R,
                self.gaps_t if gapped else self._no_gaps,
                w.trial.xs,
                w.trial.us,
            )
            w.trial.linearized = False
            return
        for k in range(p.N):
            u = us_src[k]
            if with_feedback:
                w.dx[:] = dm.state_difference(w.nom.xs[k], w.trial.xs[k])
                u = u + alpha * w.k[k] + w.K[k] @ w.dx
            if clip:
                np.clip(u, lo, hi, out=w.trial.us[k])
            else:
                w.trial.us[k] = u
            trial = w.trial
            dm.derivatives(
                trial.xs[k], trial.us[k], trial.Fx[k], trial.Fu[k], xnext=trial.xs[k + 1]
            )
            if gapped:
                # FDDP: the trial keeps the fraction 1 - alpha of each gap
                w.trial.xs[k + 1] = dm.state_integrate(w.trial.xs[k + 1], -self.gaps_t[k + 1])
        w.trial.cost = p.cost(w.trial.us)
        w.trial.linearized = True

    def start_with_gaps(self, xs0: np.ndarray) -> None:
        """Take the states xs0 (N+1, nx) and the torques in ``w.nom.us`` as the nominal.

        The torques are rolled out first: where that rollout stays within 1e-6 of xs0
        (a `tracking_rollout` start, consistent up to rounding) it is the nominal. Where
        it drifts away (torques clipped to the bounds, or an arm unstable enough that
        rounding grows along the rollout: a random 4-joint chain, x 100 every 8 steps,
        1e165 at knot 120), a multiple-shooting start: Jacobians at every knot and the
        gaps ``f(x_k, u_k) (-) x_{k+1}``, closed under the LQ feedback.
        """
        w, dm = self.w, self.dm
        with np.errstate(over="ignore", invalid="ignore"):
            self.rollout(w.nom.us, 0.0, with_feedback=False)
            drift = np.abs(w.trial.xs - xs0).max()
        if drift <= 1e-6 * max(1.0, np.abs(xs0).max()):
            self.accept()
            return
        w.nom.xs[:] = xs0
        w.nom.xs[0] = self.p.x0
        xnext = np.empty((self.p.N, dm.nx))
        dm.linearize(w.nom.xs, w.nom.us, w.nom.Fx, w.nom.Fu, xnext=xnext)  # one batch call
        self.gaps[1:] = dm.state_differences(w.nom.xs[1:], xnext)
        w.nom.cost = self.p.cost(w.nom.us)
        w.nom.linearized = True
        self.has_gaps = bool(np.abs(self.gaps).max() > 0)
        self.version += 1

    def set_nominal(self, us: np.ndarray) -> None:
        """The torques us (N, nv), rolled out without feedback (clipped), as the nominal."""
        self.w.nom.us[:] = us
        self.rollout(self.w.nom.us, 0.0, with_feedback=False)
        self.accept()

    def accept(self) -> None:
        """Make the trial the nominal trajectory, with its Jacobians and gaps."""
        w = self.w
        self.gaps, self.gaps_t = self.gaps_t, self.gaps
        self.has_gaps = _core.abs_max(self.gaps) > 0.0
        self.version += 1
        w.swap()
        nom = w.nom
        if not nom.linearized:
            # the compiled rollout left its Jacobians to here: once, if it is accepted
            self.dm.linearize(nom.xs, nom.us, nom.Fx, nom.Fu)
            nom.linearized = True

    def terminal_error_vec(self, xN: np.ndarray) -> np.ndarray:
        """``x_N (-) x_end`` in the tangent space, shape (2nv,)."""
        return self.dm.state_difference(self.x_end, xN)

    def terminal_jacobian(self, xN: np.ndarray) -> np.ndarray | None:
        """D e / d x_N (tangent), or None when it is the identity."""
        if self.euclidean:
            return None
        nv, nq = self.dm.nv, self.dm.nq
        J = np.eye(2 * nv)
        J[:nv, :nv] = pin.dDifference(
            self.dm.model, self.x_end[:nq], xN[:nq], pin.ArgumentPosition.ARG1
        )
        return J

    def bound_violation(self, us: np.ndarray) -> float:
        """Largest excursion of the torques us (N, nv) past their bounds [N, N m]."""
        return _core.box_excess(us, self.p.u_min, self.p.u_max)

    def record(self, **kw) -> IterationRecord:
        self.numbering.done += 1
        rec = IterationRecord(iteration=self.numbering.done, **kw)
        self.history.append(rec)
        if self.log is not None:
            self.log(rec)
        return rec

    def make_result(
        self, xs, us, status: Status, message: str, lam: np.ndarray, err: float | None = None
    ) -> SolveResult:
        """The result of the path (xs, us); ``err`` overrides its goal error (`without_gaps`)."""
        if err is None:
            err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
        res = SolveResult(
            problem=self.p,
            method=self.o.method,
            t=self.p.times,
            x=xs.copy(),
            u=us.copy(),
            alpha=self.w.k.copy(),
            beta=self.w.K.copy(),
            cost=self.p.cost(us),
            terminal_error=err,
            status=status,
            message=message,
            iterations=list(self.history),
            solve_time=time.perf_counter() - self._t0,
            terminal_multiplier=np.asarray(lam, float).copy(),
            dual_residual=float(self.dual),
            active_limits=self.active_limits(xs),
            derivatives_path=self.dm.derivatives_path,
        )
        k = overflow_knot(xs)
        if k >= 0:
            # the notes below measure a path: an overflowing one has none to measure
            res.message += f"; the states returned {overflow_phrase(self.p, xs, k)}"
            return res
        k = divergence_knot(self.p, xs)
        if k >= 0:
            res.message += f"; the states returned {divergence_phrase(self.p, xs, k)}"
            return res
        res.message += self.gravity_note(status)
        if status is Status.ITERATION_LIMIT:
            res.message += (
                "; to go on, solve again from this result (initial_guess=result; CLI: "
                "--initial-guess FILE) or with a larger max_iter"
            )
        # the model's own steps along a path without gaps are its next states
        res.message += res.resolution_note(self.dm, None if self.has_gaps else xs[1:])
        res.message += res.friction_note()
        # the nominal's Jacobians are current (`accept`); another iterate is linearised
        nom = self.w.nom
        res.message += res.sensitivity_note(
            self.dm, nom.Fx if xs is nom.xs and nom.linearized else None
        )
        return res

    def refuse_overflow(self, xs: np.ndarray, guessed: bool) -> None:
        """Refuse a start whose rollout xs (N+1, nx) overflows.

        Nothing can be linearised along it: the solve would stall before its first step
        and return non-finite states. Raises ProblemError naming the knot and the cause
        (``guessed``: the user's initial guess, else the method's own start).
        """
        k = overflow_knot(xs)
        if k < 0:
            return
        if guessed:
            raise ProblemError(
                f"the initial guess's rollout {overflow_phrase(self.p, xs, k)}; give torques "
                "whose rollout stays finite, or no initial guess (the default start)"
            )
        raise ProblemError(f"the start's rollout {overflow_phrase(self.p, xs, k)}")

    def gravity_note(self, status: Status) -> str:
        """For a solve from rest that did not converge: the joints the bounds cannot hold at q0.

        Not evidence of infeasibility (the arm may fall and still arrive), but why a start
        at rest moves at once, and a likely reason for a failed solve.
        """
        p = self.p
        if status is Status.CONVERGED or np.any(p.v0 != 0.0):
            return ""
        g = self.dm.gravity(p.q0)
        # rounding is no excess: UR5's pan joint "needs 1.4e-15" against a bound of 0
        tol = 1e-9 * max(float(np.abs(g).max()), float(np.abs(p.u_max - p.u_min).max()))
        over = np.flatnonzero((g > p.u_max + tol) | (g < p.u_min - tol))
        if over.size == 0:
            return ""
        i = int(over[np.argmax(np.abs(g[over]))])
        bound = p.u_max[i] if g[i] > p.u_max[i] else p.u_min[i]
        return (
            f"; note: the torque bounds cannot hold the arm at rest at q0 against gravity "
            f"({over.size} joint(s); joint {p.robot.joint_names[i]!r} needs {g[i]:.4g}, "
            f"its bound is {bound:.4g})"
        )

    def active_limits(self, xs: np.ndarray) -> list[dict]:
        """The path bounds the states xs touch: none (the paper's method has none)."""
        return []

    def held_limits_phrase(self) -> str:
        """`` and the position and velocity limits`` (those the problem holds), for messages."""
        labels = self.p.path_bounds.labels
        held = [q for q in ("position", "velocity") if any(b.endswith(q) for b in labels)]
        return f" and the {' and '.join(held)} limits" if held else ""

    def shortfall_message(self, xN: np.ndarray) -> str:
        """Which joints miss the goal and by how much (for an infeasible transfer)."""
        e = self.terminal_error_vec(xN)
        nv = self.dm.nv
        names = self.p.robot.joint_names
        units = self.p.robot.units()
        parts = []
        scale = max(np.abs(e).max(), 1e-300)
        # the move of each joint, in the tangent space (a continuous joint's angle)
        move = self.dm.difference_q(self.p.q0, self.p.q_end)
        for i in np.argsort(-np.maximum(np.abs(e[:nv]), np.abs(e[nv:]))):
            if max(abs(e[i]), abs(e[nv + i])) < 0.01 * scale:
                continue
            # short: the joint stopped before its goal, moving towards it
            where = "short of" if e[i] * (np.sign(move[i]) or 1.0) < 0 else "past"
            parts.append(
                f"joint {names[i]!r} ends {abs(e[i]):.4g} {units[i]} {where} its goal, "
                f"velocity off by {e[nv + i]:+.4g} {units[i]}/s"
            )
        return "; ".join(parts)


_LimitState = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]


class _BoxDdpSolver(_SolverBase):
    """Multiple-shooting box DDP inside a preconditioned augmented Lagrangian on x_N = x_end.

    The outer loop owns the terminal multiplier ``lam`` and the penalty ``P = c W^-1``;
    `inner` runs DDP iterations on the merit ``L + lam' e + 1/2 e' P e`` until its
    expected decrease is small beside what the next outer update changes, or its budget
    of iterations is spent.
    """

    def run(
        self,
        us0: np.ndarray,
        xs0: np.ndarray | None = None,
        lam0: np.ndarray | None = None,
        c0: float | None = None,
    ) -> SolveResult:
        o, p, w = self.o, self.p, self.w
        ndx = self.dm.ndx
        if xs0 is None:  # a torque guess (the default start comes with its states)
            with np.errstate(over="ignore", invalid="ignore"):
                self.set_nominal(us0)
            self.refuse_overflow(w.nom.xs, guessed=True)
        else:
            w.nom.us[:] = us0
            self.start_with_gaps(xs0)
        self.us_start = w.nom.us.copy()
        self.evidence = _LS_END  # what the infeasible message quotes (`search_goal`)
        self.init_limits()
        self.init_second_order()
        phase, c, Winv, P, lam = self.first_round(lam0, c0)
        self.updates = 0
        # (cost, xs, us, lam, iterations done) of the cheapest iterate at the goal
        self.best: tuple[float, np.ndarray, np.ndarray, np.ndarray, int] | None = None
        #: the note of a projection onto the goal that failed (`project_to_goal`), or ""
        self.projection_failed = ""
        restarted = stiff_restarted = False
        polish = None  # (err, xs, us, lam, iterations) of the first converged iterate
        e_ref = np.inf  # W-norm of e at the last outer update
        # (|e|_W, torques, multiplier) of the iterate nearest the goal (`inner` keeps it),
        # |e|_W of the terminal error alone, in the metric of the last outer update
        self.nearest: tuple[float, np.ndarray, np.ndarray] | None = None
        self.Winv_now = Winv
        message = ""
        while True:
            outcome = self.inner(
                lam,
                P,
                c,
                final=phase in ("penalty", "least-squares"),
                # the penalty problem has no outer loop: its one subproblem runs to the end
                budget=o.max_iter if phase == "penalty" else o.inner_max_iter,
                min_iter=1 if polish is not None else 0,
            )
            e = self.terminal_error_vec(w.nom.xs[-1])
            err = float(np.abs(e).max())
            viol = p.limit_violation(w.nom.xs)
            feasible = err <= o.terminal_tol and viol <= o.terminal_tol
            if outcome in ("limit", "stalled"):
                status = Status.ITERATION_LIMIT if outcome == "limit" else Status.STALLED
                message = self.cut_short_message(outcome, phase, feasible)
                break
            if phase == "penalty":
                status = Status.CONVERGED
                message = (
                    f"converged (penalty p = {o.penalty:g}): L = {p.cost(w.nom.us):.10g}, "
                    f"max|x_N - x_end| = {err:.3g}"
                )
                break
            if phase == "least-squares":
                if outcome == "budget":
                    # evidence of infeasibility is a solved least-squares phase, never a
                    # spent budget: keep at it (max_iter still bounds the whole solve)
                    continue
                verdict, message = self.least_squares_verdict(err, viol, feasible, restarted)
                if verdict == "infeasible":
                    status = Status.INFEASIBLE
                    break
                if verdict == "stalled":
                    status = Status.STALLED
                    break
                # the least-squares phase (or the search after it) reached the goal: it was
                # feasible after all; the augmented Lagrangian starts again from there. From
                # penalty0, not at the ceiling: at c = 1e12 the subproblem's model is so
                # stiff that its expected decrease passes the stationarity test far from a
                # minimum (a tight-bound chain of the fuzz: "converged" at L = 80680 with a
                # dual residual of 707; from penalty0: L = 80677)
                restarted, phase = True, "al"
                lam, c, Winv, P, e_ref = self.restart_al()
                continue
            if feasible and outcome == "solved" and polish is None and self.stiff(c):
                # stationary in a model too stiff to tell (`stiff`): once, the augmented
                # Lagrangian starts again from this iterate at penalty0, as a warm start
                # would; a second time, no claim of convergence
                if not stiff_restarted:
                    stiff_restarted = True
                    lam, c, Winv, P, e_ref = self.restart_al()
                    continue
                status = Status.STALLED
                message = (
                    f"at the goal, stationary only in the model at the ceiling penalty "
                    f"({o.penalty_max:g}): the projected gradient is {self.dual:.3g} of the "
                    f"torque scale (tolerance {o.dual_tol:g})"
                )
                break
            if feasible and outcome == "solved":
                if polish is None and err > 0:
                    # One more multiplier update while it is cheap: near the optimum it
                    # divides |e| by about 1 + c, and the cost error (~ lam' e) with it.
                    # Kept only if the subproblem is solved again nearer the goal.
                    polish = (err, w.nom.xs.copy(), w.nom.us.copy(), lam.copy(), len(self.history))
                    lam = lam + P @ e
                    self.update_limit_multipliers(w.nom.xs)
                    self.updates += 1
                    continue
                status = Status.CONVERGED
                break
            if polish is not None:
                # the polishing round did not settle: the converged iterate is kept below
                status = Status.STALLED
                break
            # ---- outer update (bound-constrained Lagrangian schedule)
            Winv = self.Winv_now = self.inverse_gramian()
            e_W = self.primal_error_W(e, Winv, w.nom.xs)
            spent, priced_out = self.budget_outcome(outcome, lam, Winv, c, e_W, e_ref)
            if feasible or e_W <= 0.25 * e_ref or spent:
                # enough progress, or an inner budget spent (a first-order step on the dual
                # after a bounded amount of primal work, as ProxDDP and ALTRO do): update
                # the multipliers, keep the penalty
                lam = lam + P @ e
                self.update_limit_multipliers(w.nom.xs)
                e_ref = min(e_ref, e_W) if outcome == "budget" else e_W
                self.updates += 1
            elif c < o.penalty_max:
                c = min(c * o.penalty_growth, o.penalty_max)
                if priced_out:
                    # the multiplier ran away from the goal: back to the iterate nearest
                    # it, with its multiplier, and on with a stiffer penalty
                    lam = self.restore_nearest(e, Winv, lam)
            else:
                # the penalty is at its ceiling and |e| stopped falling: find the smallest
                # terminal error inside the bounds (energy weighs 1/penalty_max) as evidence,
                # from the iterate nearest the goal (not from wherever an unsettled
                # multiplier has pushed the path: a local floor far away is no evidence)
                self.restore_nearest(e, Winv, lam)
                phase, lam = "least-squares", np.zeros(ndx)
            P = self.set_penalty(c, Winv)
            # each subproblem starts unregularised: a regularisation left high by the last
            # one shrinks the step, and with it the expected decrease, so far that the new
            # one would pass as solved before any iteration (measured: the penalty run up
            # to its ceiling in 8 empty rounds, then a false "infeasible")
            self.reg = o.reg0
        xs, us = w.nom.xs, w.nom.us
        err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
        if polish is not None and not (
            status is Status.CONVERGED
            and err <= polish[0]
            and p.limit_violation(xs) <= o.terminal_tol
        ):
            err, xs, us, lam, _ = polish
            status = Status.CONVERGED
        if status is Status.CONVERGED and phase != "penalty":
            message = f"converged: L = {p.cost(us):.10g}, max|x_N - x_end| = {err:.2e}"
        returned = ""
        if status is not Status.CONVERGED and phase != "penalty":
            status, message, returned, xs, us, lam = self.back_to_best(status, message, xs, us, lam)
            err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
            if self.has_gaps and xs is w.nom.xs:
                xs, err, note = self.without_gaps(us)
                returned += note
        status, message = self.verdict_message(status, message, xs, err, returned)
        viol = p.limit_violation(xs)
        if viol > o.terminal_tol and phase != "penalty":
            message += f"; the path leaves its limits by {viol:.3g} ({p.worst_limit(xs)})"
            if status is Status.CONVERGED:
                status = Status.STALLED
        return self.make_result(xs, us, status, message, lam, err)

    def verdict_message(
        self, status: Status, message: str, xs: np.ndarray, err: float, returned: str
    ) -> tuple[Status, str]:
        """The final status and message of a solve that ended at the path xs, ``err`` off.

        A velocity-limit proof makes it infeasible whatever the phase did (settled or cut
        short); an infeasible one quotes its evidence and the joints that fall short; any
        other unconverged one says after how many iterations, why and where it was
        (``returned``: what was returned instead of the last iterate).
        """
        p, o = self.p, self.o
        if self.proof:
            return Status.INFEASIBLE, (
                f"infeasible: {self.proof}; {self.evidence.format(err=err)}: "
                + self.shortfall_message(xs[-1])
            )
        if status is Status.INFEASIBLE:
            if err <= o.terminal_tol:
                # the evidence reaches the goal only outside the limits (an audit: "do not
                # let the robot reach x_end ... ends 7.9e-13 short", a start on a limit
                # moving outward): say that, not a shortfall of rounding size
                return status, (
                    f"infeasible: the torque bounds{self.held_limits_phrase()} do not let the "
                    f"robot reach x_end in {p.duration:g} s inside its limits; the nearest "
                    f"path found reaches the goal (max|x_N - x_end| = {err:.3g}) only outside "
                    "them"  # the caller adds by how much and where
                )
            return status, (
                f"infeasible: the torque bounds{self.held_limits_phrase()} do not let the robot "
                f"reach x_end in {p.duration:g} s; {self.evidence.format(err=err)}: "
                + self.shortfall_message(xs[-1])
            )
        if status is not Status.CONVERGED:
            return status, (
                f"{status.value} after {len(self.history)} iterations"
                f"{': ' + message if message else ''}; "
                f"max|x_N - x_end| = {err:.3g} (tolerance {o.terminal_tol:g}){returned}"
            )
        return status, message

    def first_round(
        self, lam0: np.ndarray | None, c0: float | None
    ) -> tuple[str, float, np.ndarray, np.ndarray, np.ndarray]:
        """The phase, penalty c, metric W^-1, terminal weight P and multiplier to start with.

        A penalty problem has its one phase; a transfer that `speed_proof` rules out starts
        with the least-squares phase, which finds how far it gets (the evidence); any other
        with the augmented Lagrangian at ``penalty0`` (or the warm start's ``c0``, ``lam0``).
        """
        o, ndx = self.o, self.dm.ndx
        self.proof = ""
        self.searched = False  # `search_goal` runs once per solve
        if o.terminal == "penalty":
            self.rho[:] = 2.0 * o.penalty
            return (
                "penalty",
                float("nan"),
                np.eye(ndx),
                2.0 * o.penalty * np.eye(ndx),
                np.zeros(ndx),
            )
        Winv = self.inverse_gramian()
        self.proof = self.speed_proof()
        if self.proof:  # out of reach whatever the torques: straight to the evidence
            return (
                "least-squares",
                o.penalty_max,
                Winv,
                self.set_penalty(o.penalty_max, Winv),
                np.zeros(ndx),
            )
        c = o.penalty0 if c0 is None else float(np.clip(c0, o.penalty0, o.penalty_max))
        if lam0 is not None:
            lam = np.array(lam0, float)
        elif o.multiplier_estimate:
            lam = self.least_squares_multiplier(Winv)
        else:
            lam = np.zeros(ndx)
        return "al", c, Winv, self.set_penalty(c, Winv), lam

    def restart_al(self) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, float]:
        """The augmented Lagrangian started again from the nominal, as a warm start would.

        Returns ``(lam, c, Winv, P, e_ref)``: no multiplier, ``c = penalty0``, the Gramian
        of the nominal, and no reference error yet; the regularisation back at ``reg0``.
        """
        c = self.o.penalty0
        Winv = self.Winv_now = self.inverse_gramian()
        self.reg = self.o.reg0
        return np.zeros(self.dm.ndx), c, Winv, self.set_penalty(c, Winv), np.inf

    def stiff(self, c: float) -> bool:
        """Whether a subproblem solved at penalty ``c`` proves nothing about stationarity.

        At the ceiling penalty the terminal weight is so stiff that the LQ model's expected
        decrease passes the stationarity test far from a minimum, while the projected
        gradient (the dual residual) says otherwise: a tight-bound chain of session 11's
        fuzz ended "converged" there at L = 80680 with a dual residual of 707, and a warm
        start from it converges to L = 21847 (dual 8e-11).
        """
        return c >= self.o.penalty_max and not self.dual <= self.o.dual_tol

    def least_squares_verdict(
        self, err: float, viol: float, feasible: bool, restarted: bool
    ) -> tuple[str, str]:
        """What a solved least-squares phase says: ``(verdict, message)``.

        The phase ended ``err`` from the goal and ``viol`` past the path limits.

        ``infeasible``: farther than ``max(infeasible_tol, 1e-4 of the move)``, and
        `search_goal` found no way nearer. ``stalled``: within that floor but not at the
        goal (a floor of numerical precision, not evidence), or after a restart already.
        ``reached`` (the phase met the goal) and ``searched`` (the search did): the
        augmented Lagrangian starts again.
        """
        o = self.o
        floor = max(o.infeasible_tol, 1e-4 * self.move_scale())
        verdict = "reached"
        if max(err, viol) > floor:
            # a local minimum of DDP's: weak evidence on its own (`search_goal`)
            if not self.search_goal(max(err, viol), floor):
                return "infeasible", ""
            verdict = "searched"
        if not feasible and verdict == "reached":
            return "stalled", f"terminal error stopped falling at {err:.3g}"
        if restarted:
            return "stalled", "the augmented Lagrangian did not settle after a feasible restart"
        return verdict, ""

    def search_goal(self, err: float, floor: float) -> bool:
        """SciPy's bounded least squares on the goal error, after the least-squares phase.

        That phase ends at a local minimum of DDP's (weak evidence on tight-bound chains:
        `ddp_pin.feasibility`). From its end and from the solve's start, once per solve,
        and not after a `speed_proof`: `feasibility.nearest_to_goal`, in the phase's own
        energy metric. An end nearer the goal in that metric (the goal error and the path
        limits' excursions) becomes the nominal, the evidence the message then quotes.
        Returns True when it is within ``floor`` of the goal (``err`` the phase's
        distance, in the same units): the transfer is feasible after all.
        """
        if self.searched or self.proof or self.linear_dynamics():
            return False
        self.searched = True
        Winv = self.inverse_gramian()
        e_W = self.primal_error_W(self.terminal_error_vec(self.w.nom.xs[-1]), Winv, self.w.nom.xs)
        found = feasibility.nearest_to_goal(
            self.p,
            self.dm,
            [self.w.nom.us.copy(), self.us_start],
            self.terminal_error_vec,
            self.terminal_jacobian,
            Winv,
            goal=self.o.terminal_tol,
        )
        # nearer in the phase's own metric (the energy metric), or within the floor
        if found is None or not (found[1] <= floor or found[2] < e_W):
            self.evidence = _LS_END_CONFIRMED
            return False
        self.set_nominal(found[0])
        self.evidence = _SEARCH_END
        return found[1] <= floor

    def linear_dynamics(self) -> bool:
        """Whether the step is affine, as far as two paths show (then no search is needed).

        True when the model is Euclidean and the step Jacobians are the same, to 1e-12 of
        their size, at every knot of the nominal and of the start's rollout (the Cartesian
        arm's). The least-squares phase is then a convex problem (a quadratic in u, the
        path limits linear), whose minimum is the global one: `search_goal` would only
        confirm it (measured: 0.33 s on each infeasible row of the README's sweep, 540
        rows in 64 s instead of 25).
        """
        if not self.euclidean:
            return False
        w, dm = self.w, self.dm
        Fx, Fu = np.empty_like(w.nom.Fx), np.empty_like(w.nom.Fu)
        with np.errstate(all="ignore"):
            dm.linearize(dm.rollout(self.p.x0, self.us_start), self.us_start, Fx, Fu)
        for A in (w.nom.Fx, w.nom.Fu, Fx, Fu):
            ref = w.nom.Fx[0] if A.shape == w.nom.Fx.shape else w.nom.Fu[0]
            if not np.all(np.abs(A - ref) <= 1e-12 * max(1.0, _core.abs_max(ref))):
                return False
        return True

    def speed_proof(self) -> str:
        """Why the velocity limits alone rule the transfer out, or "" (Euler steps only).

        Semi-implicit Euler moves joint i by ``T (v_1 + ... + v_N)``, with ``v_N = v_end``
        at the goal; explicit Euler by ``T (v_0 + ... + v_N-1)``, with ``v_0 = v0``. With
        ``|v_k| <= vmax_i`` held at knots 1..N and the goal met (both to ``terminal_tol``),
        neither moves it farther than ``T (|v_end_i| + tol + (N - 1) (vmax_i + tol))``
        (explicit: ``T (|v0_i| + (N - 1) (vmax_i + tol))``): a goal farther than that, by
        more than the goal's tolerance (the tangent distance, the short way round a
        continuous joint), is out of reach whatever the torques. RK4's stages move between
        the knots: no bound.
        """
        p, tol = self.p, self.o.terminal_tol
        vmax = p.velocity_limits
        if vmax is None or p.integrator == "rk4":
            return ""
        dq = np.abs(self.dm.difference_q(p.q0, p.q_end))
        end = np.abs(p.v0) if p.integrator == "euler" else np.abs(p.v_end) + tol
        reach = p.dt * (end + (p.N - 1) * (vmax + tol))
        short = np.where(np.isfinite(vmax), dq - reach - tol - 1e-9 * dq, -np.inf)
        i = int(np.argmax(short))
        if not short[i] > 0.0:
            return ""
        unit = p.robot.units()[i]
        return (
            f"the velocity limits alone rule it out: joint {p.robot.joint_names[i]!r} must "
            f"move {dq[i]:.4g} {unit} in {p.duration:g} s, and at its limit of "
            f"{vmax[i]:.4g} {unit}/s the {p.integrator} steps move it {reach[i]:.4g} {unit} "
            f"at most"
        )

    def cut_short_message(self, outcome: str, phase: str, feasible: bool) -> str:
        """Why the solve stopped (``limit``, ``stalled``), and where it was.

        In the least-squares phase the message says so, and gives no verdict either way;
        ``feasible``: its last iterate is at the goal inside the limits (the transfer is
        feasible, its energy not minimised).
        """
        message = self.stall_reason if outcome == "stalled" else ""
        if phase == "least-squares":
            if feasible:
                what = (
                    "the search for the smallest terminal error the bounds allow (after "
                    f"the penalty reached its ceiling, {self.o.penalty_max:g}) had reached "
                    "the goal: the transfer is feasible, but its energy was not minimised"
                )
            else:
                what = (
                    f"the penalty at its ceiling ({self.o.penalty_max:g}) had not closed the "
                    f"goal, and the search for the smallest terminal error the bounds allow "
                    f"(the evidence of infeasibility) had not settled"
                )
            message += (", " if message else "") + what
        return message

    def without_gaps(self, us: np.ndarray) -> tuple[np.ndarray, float, str]:
        """The states the torques us reach from x0, for a nominal whose gaps never closed.

        A multiple-shooting nominal ends at x_end by construction, whatever its torques do:
        its goal error says nothing. Returns the rollout of us, its goal error and a note
        for the message; when that rollout diverges, the nominal's states with an infinite
        error (the note says where it diverges).
        """
        gap = _core.abs_max(self.gaps)
        with np.errstate(all="ignore"):
            rolled = self.dm.rollout(self.p.x0, us)
        bad = np.flatnonzero(~np.isfinite(rolled).all(axis=1))
        if bad.size == 0:
            err = float(np.abs(self.terminal_error_vec(rolled[-1])).max())
            note = (
                f"; its multiple-shooting gaps never closed (largest {gap:.3g}): the path "
                "returned is what its torques do from x0"
            )
            return rolled, err, note
        note = (
            f"; its multiple-shooting gaps never closed (largest {gap:.3g}), and its "
            f"torques' rollout from x0 diverges at knot {bad[0]}: the states returned are "
            "the multiple-shooting guess, not a path of its torques"
        )
        return self.w.nom.xs, float("inf"), note

    def back_to_best(self, status: Status, message: str, xs, us, lam):
        """The cheapest iterate that met the goal, if the final one (xs, us) does not.

        A solve never returns a worse iterate than one it has met the goal with (a
        penalty solve, whose merit only approaches the goal, returns its last; the caller
        does not ask). A last iterate cut short near the goal is first projected onto it
        (`project_to_goal`). An iterate at the goal also overrules an ``infeasible`` finding:
        whatever the least-squares phase found, it is no evidence that the goal is out of
        reach. Returns ``(status, message, note, xs, us, lam)``, the note for the message.
        """
        p, o = self.p, self.o
        projected = ""
        stopped = status in (Status.ITERATION_LIMIT, Status.STALLED)
        if o.projection and stopped and xs is self.w.nom.xs:
            projected = self.project_to_goal()
            xs, us = self.w.nom.xs, self.w.nom.us  # kept or restored, the nominal
        err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
        if self.best is None or max(err, p.limit_violation(xs)) <= o.terminal_tol:
            return status, message, projected, xs, us, lam
        last = f"the last one was {err:.3g} from the goal at L = {p.cost(us):.10g}"
        L_best, xs, us, lam, k_best = self.best
        note = (
            f"; returned the cheapest iterate that met the goal (after iteration "
            f"{k_best}, L = {L_best:.10g}); {last}"
            + self.projection_failed
            # the advice "solve again from this result" would restart from that iterate
            + (
                f" (initial_guess=result goes on from iteration {k_best}; a larger "
                "max_iter from the last)"
                if status is Status.ITERATION_LIMIT
                else ""
            )
        )
        if status is Status.INFEASIBLE:
            status = Status.STALLED
            message = "the least-squares phase ended away from a goal an iterate had met"
        return status, message, note, xs, us, lam

    def project_to_goal(self) -> str:
        """Bring a last iterate that ends near the goal onto it; a note for the message.

        A solve cut short (iteration limit, stall) may end a little off the goal and its
        path limits, cheaper than any iterate that met them, which would then be returned
        instead (often the start). Up to PROJECTION_STEPS Gauss-Newton projections move
        it onto them (ALTRO's projection): each is the least correction that the
        linearised model says cancels the residuals, the goal error and every path limit
        passed so far (held on the bound), in closed loop on the last backward pass's
        gains (`_least_correction`), open loop where no closed-loop step passes
        (`_projection_step`). Near the goal the correction is small and its linear model
        exact. The result is kept, as the new nominal, only when it meets the goal and
        the limits to ``terminal_tol`` and costs less than the cheapest iterate that met
        them so far; otherwise the nominal is restored. The gains ``w.K`` and ``w.k`` are
        restored either way. Returns "" when nothing was kept.
        """
        o, p, w = self.o, self.p, self.w
        if self.has_gaps:
            return ""
        err0 = float(np.abs(self.terminal_error_vec(w.nom.xs[-1])).max())
        if max(err0, p.limit_violation(w.nom.xs)) <= o.terminal_tol:
            return ""  # at the goal already
        if self.best is not None and w.nom.cost >= self.best[0]:
            return ""  # it could only come back dearer than an iterate at the goal
        saved, saved_k, saved_K = w.nom.us.copy(), w.k.copy(), w.K.copy()
        # the feedback of the closed-loop steps: the last gains, none on a torque at its
        # bound; an open-loop step (no feedback) where a closed-loop one fails
        margin = 1e-9 * (p.u_max - p.u_min)
        closed = saved_K.copy()
        closed[(w.nom.us >= p.u_max - margin) | (w.nom.us <= p.u_min + margin)] = 0.0
        Winv = self.inverse_gramian()
        held = np.zeros((p.N, self.lim.it.size), dtype=bool)  # the limits passed so far
        note = ""
        for steps in range(1, PROJECTION_STEPS + 1):
            held |= self._excess(w.nom.xs) > 0
            if not any(self._projection_step(K, held, Winv) for K in (closed, self._zero_K)):
                break
            self.accept()
            err = float(np.abs(self.terminal_error_vec(w.nom.xs[-1])).max())
            if max(err, p.limit_violation(w.nom.xs)) <= o.terminal_tol:
                if self.best is None or w.nom.cost < self.best[0]:
                    note = (
                        f"; the last iterate ended {err0:.3g} from the goal: projected onto "
                        f"it in {steps} steps (L = {w.nom.cost:.10g})"
                    )
                break
        w.k[:], w.K[:] = saved_k, saved_K
        if not note:
            self.set_nominal(saved)
            self.projection_failed = (
                f"; its projection onto the goal did not reach it in {steps} steps"
            )
        return note

    def _projection_step(self, K: np.ndarray, held: np.ndarray, Winv: np.ndarray) -> bool:
        """One projection step on the gains K (N, nv, ndx) into the trial; whether it holds.

        The least correction (`_least_correction`) is rolled out in closed loop on K and
        halved until the residuals (the goal error and the ``held`` limits, in ``W^-1``)
        fall by half of what its linear model promises. Leaves ``w.k``, ``w.K`` set.
        """
        o, w = self.o, self.w
        w.K[:] = K
        found = self._least_correction(self.terminal_error_vec(w.nom.xs[-1]), held)
        if found is None:
            return False
        w.k[:], predicted = found
        r_W, a = self._residual_W(w.nom.xs, held, Winv), 1.0
        # the fall the linear model promises (all of r_W where it cancels everything)
        gain = max(r_W - self._measure_W(predicted, held, Winv), 0.0)
        while a >= o.min_step and gain > 0.0:
            with np.errstate(over="ignore", invalid="ignore"):
                self.rollout(w.nom.us, a, with_feedback=True)
            # the residuals of this step's model only: a limit it newly passes is held
            # from the next step on
            if np.all(np.isfinite(w.trial.xs)) and (
                self._residual_W(w.trial.xs, held, Winv) <= r_W - 0.5 * a * gain
            ):
                return True
            a *= 0.5
        return False

    def _residual_W(self, xs: np.ndarray, held: np.ndarray, Winv: np.ndarray) -> float:
        """The goal error and the held limits' excursions past their bounds, in ``W^-1``.

        A held limit counts by how far it is out, not by its distance to the bound the
        correction aims at: a step that brings it inside is no worse than one that leaves
        it on the bound (measured on UR10: such steps were refused, 2.8e-6 from the goal).
        """
        lim = self.lim
        knots, bounds = np.nonzero(held)
        z = xs[knots + 1, lim.ix[bounds]]
        excess = np.maximum(0.0, np.maximum(z - lim.upper[bounds], lim.lower[bounds] - z))
        e = self.terminal_error_vec(xs[-1])
        return self._measure_W(np.concatenate([e, excess]), held, Winv)

    def _measure_W(self, residual: np.ndarray, held: np.ndarray, Winv: np.ndarray) -> float:
        """``sqrt(e' W^-1 e + sum_j (W^-1)_jj g_j^2)`` of residuals ``(e, g)`` (`_residual_W`)."""
        ndx = Winv.shape[0]
        e, gap = residual[:ndx], residual[ndx:]
        weight = np.diag(Winv)[self.lim.it[np.nonzero(held)[1]]]
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial: inf, refused
            value = float(np.sqrt(max(e @ Winv @ e, 0.0) + (weight * gap**2).sum()))
        return value if not np.isnan(value) else float("inf")

    def _least_correction(
        self, e: np.ndarray, held: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Feedforward ``dk`` (N, nv) of least energy that cancels e and the held limits.

        ``held`` (N, nb): the path limits (knot k+1, bound b) to bring onto their nearer
        bound. On the linear model of the nominal in closed loop, with the last backward
        pass's gains K (``du_k = dk_k + K_k dx_k``): through an arm whose path is unstable
        (Fx up to 4e3 in one step on a whipping Kinova wrist) the open-loop sensitivities
        of ``x_N`` to the early torques reach 1e18 and every row of the system points the
        same way; the feedback holds them to the size of the residuals' own. Energy is
        measured on ``dk`` (``|dk|_R``). A torque at a bound (within 1e-9 of its range)
        stays there where the correction would push it out (an active set, at most three
        passes). ``dk = R^-1 C' nu`` with ``(C R^-1 C') nu = -r``, least squares on that
        Gramian scaled to a unit diagonal (where all residuals can be cancelled the scaling
        changes nothing; where they cannot, every scaled row weighs alike). Returns ``dk``
        and the residuals the linear model predicts after it (zero where they can all be
        cancelled), or None (an overflowing system).
        """
        p, w, lim = self.p, self.w, self.lim
        Fx, Fu, K, us, xs = w.nom.Fx, w.nom.Fu, w.K, w.nom.us, w.nom.xs
        margin = 1e-9 * (p.u_max - p.u_min)
        at_upper, at_lower = us >= p.u_max - margin, us <= p.u_min + margin
        free = np.ones(us.shape, dtype=bool)
        knots, bounds = np.nonzero(held)
        z = xs[knots + 1, lim.ix[bounds]]
        up, lo = lim.upper[bounds], lim.lower[bounds]
        side = np.where(np.abs(z - up) <= np.abs(z - lo), up, lo)  # the nearer bound
        residual = np.concatenate([e, z - side])
        J = self.terminal_jacobian(xs[-1])
        ndx = e.size
        # rows d residual / d x_k+1, swept back along the closed loop Fx + Fu K (a limit's
        # row starts at its knot); C_k = d residual / d dk_k. Two sweeps per pass, the
        # sensitivities not stored (memory rows^2, not rows x N x nv)

        def sweep(visit) -> bool:
            G = np.zeros((residual.size, ndx))
            G[:ndx] = np.eye(ndx) if J is None else J
            for k in range(p.N - 1, -1, -1):
                rows = np.flatnonzero(knots == k) + ndx
                G[rows, lim.it[bounds[rows - ndx]]] = 1.0
                visit(k, (G @ Fu[k]) * free[k])  # held torques' columns zeroed
                G = G @ (Fx[k] + Fu[k] @ K[k])
                if not np.all(np.isfinite(G)):
                    return False
            return True

        W = np.zeros((residual.size, residual.size))
        predicted = np.empty_like(residual)
        dk, du, dx = np.zeros_like(us), np.empty_like(us), np.zeros(ndx)

        def gramian(k, C):
            W[:] += C @ self.Rinv @ C.T

        def correction(k, C):
            dk[k] = self.Rinv @ (C.T @ nu)
            predicted[:] += C @ dk[k]

        for _ in range(3):
            W[:] = 0.0
            with np.errstate(over="ignore", invalid="ignore"):
                if not sweep(gramian):
                    return None
                # rows and columns scaled to a unit diagonal: in closed loop the scaled
                # Gramian's condition number was 4e2-8e3 on the hard arms' paths
                d = np.sqrt(np.maximum(np.diag(W), 0.0))
                d = np.maximum(d, 1e-300 + 1e-12 * d.max())
                if not (np.all(np.isfinite(W)) and np.all(np.isfinite(d))):
                    return None  # overflowed: LAPACK would print DLASCL errors on stdout
                try:
                    y = np.linalg.lstsq(W / d[:, None] / d[None, :], -residual / d, rcond=None)[0]
                except np.linalg.LinAlgError:
                    return None
                nu = y / d
            if not np.all(np.isfinite(nu)):
                return None
            predicted[:] = residual
            sweep(correction)
            dx[:] = 0.0
            for k in range(p.N):  # the torques' change along the linear closed loop
                du[k] = dk[k] + K[k] @ dx
                dx = Fx[k] @ dx + Fu[k] @ du[k]
            out = free & ((at_upper & (du > 0)) | (at_lower & (du < 0)))
            if not out.any():
                break
            free &= ~out
        # the held limits' predicted excursions past their bounds (`_residual_W`)
        g = predicted[ndx:]
        predicted[ndx:] = np.where(side == up, np.maximum(g, 0.0), np.maximum(-g, 0.0))
        return dk, predicted

    # ------------------------------------------------------------------ inner DDP
    def inner(
        self,
        lam: np.ndarray,
        P: np.ndarray,
        c: float,
        final: bool,
        budget: int,
        min_iter: int = 0,
    ) -> str:
        """DDP iterations on ``L + lam' e + 1/2 e' P e``; returns why they stopped.

        ``solved``: the expected decrease is below the subproblem tolerance (while
        ``|e| > terminal_tol``: ``subproblem_tol e' P e``, what the next outer update is
        about; at the goal, or with ``final``: ``stationarity_tol`` relative to the merit,
        or the projected gradient below ``dual_tol``); ``budget``: ``budget`` iterations
        done; ``limit``: ``max_iter`` iterations in all; ``stalled``: the regularisation
        hit ``reg_max``.
        """
        o, p, w, dm = self.o, self.p, self.w, self.dm
        ndx = dm.ndx
        backward = _core.backward_pass if o.compiled else _BACKWARD_INTERPRETED
        Vx, Vxx = np.empty(ndx), np.empty((ndx, ndx))
        n_inner = 0
        while True:
            merit = self.merit(w.nom, lam, P, derivatives=True)
            # the compiled merit wrote the terminal error of the nominal into _e
            e = self._e.copy() if self.cm is not None else self.terminal_error_vec(w.nom.xs[-1])
            err = _core.abs_max(e)
            if not self.has_gaps:
                e_W = self.primal_error_W(e, self.Winv_now)
                if self.nearest is None or e_W < self.nearest[0]:
                    self.nearest = (e_W, w.nom.us.copy(), lam.copy())
            J = self.terminal_jacobian(w.nom.xs[-1])
            g_N = lam + P @ e
            self.Sreg = P if J is None else J.T @ P @ J
            Vx_N = g_N if J is None else J.T @ g_N  # the terminal merit's gradient
            dV1, dV2, ok = self.lq_pass(backward, Vx_N, Vx, Vxx)
            self.model_excess = 0.0
            if ok:
                # the stopping tests read this pass: the Gauss-Newton model of the nominal's
                # own active limits; the re-guessed model below only steers the step, once
                # a first subproblem is solved (before, the steps are long and the guesses
                # mostly wrong)
                expected = -(dV1 + dV2)
                self.dual = self.dual_residual(Vx)
            if ok and self.lim.it.size and not self.has_gaps and self.updates:
                for _ in range(LIMIT_GUESSES):
                    changed_to = self.guess_limits(expected)
                    if changed_to < 0:
                        break
                    dV1, dV2, ok = self.lq_pass(backward, Vx_N, Vx, Vxx, changed_to)
                    if not ok:
                        break
            if not ok:
                self.reg = max(self.reg * 10, REG_STEP)
                if self.reg > o.reg_max:
                    self.stall_reason = "backward pass failed at maximum regularisation"
                    return "stalled"
                continue
            at_goal = err <= o.terminal_tol and p.limit_violation(w.nom.xs) <= o.terminal_tol
            better = self.best is None or w.nom.cost < self.best[0]
            if at_goal and better and not self.has_gaps:
                self.best = (
                    w.nom.cost,
                    w.nom.xs.copy(),
                    w.nom.us.copy(),
                    lam.copy(),
                    len(self.history),
                )
            if not self.has_gaps:
                # a model that predicts a rise (an expected decrease below zero: rounding at
                # a huge multiplier, the tight chain's solve at c = 1e8 with a merit of
                # -3e13 and an expected decrease of -4.6e13) says nothing about stationarity
                if final or at_goal:
                    # at the goal, only an unregularised model's decrease: a regularisation
                    # shrinks the step, and with it the expected decrease, however far from
                    # a minimum (an so100 transfer of session 12's fuzz: line searches
                    # failing at c = 1e11, reg up to 0.1, "converged" with a projected
                    # gradient of 7.6e7, nothing of the energy's gradient explained by
                    # multipliers). Off the goal (the least-squares phase) a failing search
                    # under a growing regularisation is how its floor shows, and SciPy's
                    # search checks that floor (`search_goal`)
                    stationary = abs(expected) <= o.stationarity_tol * abs(merit)
                    trusted = self.reg <= REG_STEP or not at_goal
                    solved = (stationary and trusted) or self.dual <= o.dual_tol
                else:
                    solved = abs(expected) <= o.subproblem_tol * (
                        float(e @ P @ e) + self.limit_penalty(w.nom.xs)
                    )
                if solved and n_inner >= min_iter:
                    return "solved"
            if len(self.history) >= o.max_iter:
                return "limit"
            if n_inner >= budget:
                return "budget"
            n_inner += 1
            accepted, a, merit_t = self.line_search(lam, P, merit, dV1, dV2)
            if accepted:
                decrease = merit - merit_t
                self.accept()
                # a short step means the LQ model was trusted too far: damp the next one
                # (Crocoddyl's th_stepInc / th_stepDec rule)
                if a >= 0.5:
                    self.reg = o.reg0 if self.reg <= REG_STEP else self.reg / 10.0
                elif a < 0.1:
                    self.reg = max(self.reg * 10.0, REG_STEP)
            else:
                decrease = 0.0
                self.reg = max(self.reg * 10.0, REG_STEP)
            e = self.terminal_error_vec(w.nom.xs[-1])
            self.record(
                cost=w.nom.cost,
                merit=merit_t if accepted else merit,
                rho=a if accepted else 0.0,
                decrease=decrease,
                terminal_error=_core.abs_max(e),
                bound_violation=self.bound_violation(w.nom.us),
                regularization=self.reg,
                penalty=c,
                step=_core.abs_max(w.k),
                updates=self.updates,
                dual_residual=self.dual,
                gap=_core.abs_max(self.gaps) if self.has_gaps else 0.0,
                newton=self.newton_step,
            )
            if not accepted and self.reg > o.reg_max:
                self.stall_reason = "line search failed at maximum regularisation"
                return "stalled"

    def primal_error_W(
        self, e: np.ndarray, Winv: np.ndarray, xs: np.ndarray | None = None
    ) -> float:
        """The primal error in the energy metric (``|e|_W``, with ``xs``'s limit excursions)."""
        excess = 0.0 if xs is None else self.limit_excess(xs, Winv)
        return float(np.sqrt(max(e @ Winv @ e, 0.0) + excess))

    def budget_outcome(
        self, outcome: str, lam: np.ndarray, Winv: np.ndarray, c: float, e_W: float, e_ref: float
    ) -> tuple[bool, bool]:
        """Whether a subproblem that ``outcome`` ended moves the multiplier as a spent budget.

        A spent budget moves the multiplier (bounded work before each dual step), unless
        the multiplier prices the goal beyond any nearby optimum (``priced_out``: its
        energy ``1/2 lam' W lam`` above MULTIPLIER_ENERGY_MAX times the path's) or the
        penalty is at its ceiling without a new best ``|e|_W``: the goal is then likely
        out of reach, and the penalty grows on, up to the least-squares evidence.
        Returns ``(spent, priced_out)``.
        """
        if outcome != "budget":
            return False, False
        try:
            lam_energy = 0.5 * float(lam @ np.linalg.solve(Winv, lam))
        except np.linalg.LinAlgError:  # W^-1 is floored positive definite: not expected
            lam_energy = 0.0
        priced_out = lam_energy > MULTIPLIER_ENERGY_MAX * self.w.nom.cost
        stuck = c >= self.o.penalty_max and e_W >= e_ref
        return not (priced_out or stuck), priced_out

    def restore_nearest(self, e: np.ndarray, Winv: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Make the iterate nearest the goal the nominal again, if it is nearer than ``e``.

        Nearer in ``|e|_W``, the terminal error's least correcting energy (the path limits
        left out: a first full step may cross them far, and still be the nearest start).
        Returns its multiplier (or ``lam``, unchanged, when the nominal is the nearest).
        """
        e_W = self.primal_error_W(e, Winv)
        if self.nearest is None or not self.nearest[0] < e_W:
            return lam
        _, us, lam_near = self.nearest
        self.set_nominal(us)
        return lam_near.copy()

    def init_second_order(self) -> None:
        """The second-derivative tensors of the dynamics along the nominal (Newton steps)."""
        self.newton_step = False
        self._tensors_of = -1  # the nominal (version) the tensors belong to
        self._tensors_from = 0  # they are there for knots _tensors_from .. N-1
        self._newton_failed = False  # a Newton pass has failed in this solve
        self._probes = (0, 0)  # probed tries, and how many of them a probe found failing
        self._tensor_scales: tuple[np.ndarray, np.ndarray] | None = None
        # after n failed Newton passes in a row (negative curvature), the next try waits
        # 2^(n-1) nominals (at most NEWTON_WAIT_MAX): the tensors cost 2nv Jacobian sweeps
        self._newton_fails = 0
        self._newton_next = 0  # the first nominal (version) to try Newton on
        # the value function of the last compiled pass at every knot, to resume a pass
        # whose model changed at the first knots only (`lq_pass`: the limit guesses)
        N, ndx = self.p.N, self.dm.ndx
        self._Vs, self._Vxxs = np.empty((N + 1, ndx)), np.empty((N + 1, ndx, ndx))
        self._dVs = np.empty((N + 1, 2))
        # what made them: (Newton?, reg, the tensors' nominal, the nominal)
        self._stored: tuple | None = None
        if not self.o.second_order:
            return
        N, ndx, nv = self.p.N, self.dm.ndx, self.dm.nv
        self.Txx = np.zeros((N, ndx, ndx, ndx))
        self.Tux = np.zeros((N, ndx, nv, ndx))
        # both Euler steps are linear in u
        self.Tuu = np.zeros((N, ndx, nv, nv)) if self.dm.integrator == "rk4" else _NO_TENSOR

    def lq_pass(
        self,
        backward,
        Vx_N: np.ndarray,
        Vx: np.ndarray,
        Vxx: np.ndarray,
        changed_to: int | None = None,
    ) -> tuple[float, float, bool]:
        """One backward pass of the LQ model at the nominal: gains into ``w.k``, ``w.K``.

        The terminal value is the merit's (``Vx_N``, curvature ``Sreg``) plus the limits'
        terms at knot N, written into ``Vx`` (ndx,) and ``Vxx`` (ndx, ndx). With
        ``second_order``, the Newton pass first (`_core.newton_backward_pass`); where a
        ``Quu`` of it is not positive definite (negative curvature), the Gauss-Newton pass
        at the same regularisation. ``newton_step`` says which one made the gains.
        ``changed_to``: the model changed since the last pass at knots 0 .. changed_to only
        (the same nominal, terminal value and regularisation): a compiled pass of the same
        kind then resumes at that knot from the values it stored. Returns the
        expected-change coefficients and whether every ``Quu`` was positive definite.
        """
        w, p, dm = self.w, self.p, self.dm
        Vx[:] = Vx_N + self.lx[-1]
        Vxx[:] = self.Sreg
        Vxx.flat[:: Vxx.shape[0] + 1] += self.lxx[-1]
        args = (
            w.nom.Fx,
            w.nom.Fu,
            w.nom.us,
            p.R,
            p.u_min,
            p.u_max,
            Vx,
            Vxx,
            self.reg,
            w.k,
            w.K,
            self.gaps,
            self.Sreg,
            self.lx,
            self.lxx,
        )
        self.newton_step = False
        stored, self._stored = self._stored, None
        top = p.N
        if changed_to is not None and changed_to < p.N - 1 and self.o.compiled:
            top = changed_to + 1
        if self.o.second_order and self.version >= self._newton_next:
            newton = _core.newton_backward_pass if self.o.compiled else _NEWTON_INTERPRETED
            if top < p.N and stored == (True, self.reg, self._tensors_of, self.version):
                # the tensors of the last (Newton) pass serve its resumption
                dV1, dV2, ok = self._stored_pass(top, args, True)
                if ok:
                    self.newton_step = True
                    return dV1, dV2, ok
                self._newton_failure()
                return self._stored_pass(p.N, args, False)
            if self._tensors_of < 0 or self.version - self._tensors_of >= NEWTON_TENSOR_AGE:
                self._tensor_scales = dm.second_derivative_scales(w.nom.xs, w.nom.us)
                self._tensors_from, self._tensors_of = p.N, self.version
            # the tensors from the last knots back, in growing parts, each part probed:
            # the recursion starts at knot N, and a Quu that is not positive definite
            # there fails the whole pass before the other knots' tensors are computed
            # (measured, where failures start: within the last tenth of the knots for 44 of
            # 53 on UR10, spread evenly on Panda)
            ok = True
            # once a pass has failed in this solve, and while the probes catch failures
            # (after 3 tries, at least one): where they do not, their extra calls only
            # cost (MA23 in 0.4 s, N = 40: 14 % of its solve)
            probing = self._newton_failed and (self._probes[0] < 3 or self._probes[1] > 0)
            for share in NEWTON_PROBES if probing else ():
                start = min(p.N - 1, int((1.0 - share) * p.N))
                if start < self._tensors_from:
                    self._tensors(start, self._tensors_from)
                    self._tensors_from = start
                    ok = self._newton_probe(newton, args)
                    if not ok:
                        break
            if probing:
                self._probes = (self._probes[0] + 1, self._probes[1] + (not ok))
            if ok:
                if self._tensors_from > 0:
                    self._tensors(0, self._tensors_from)
                    self._tensors_from = 0
                if self.o.compiled:
                    dV1, dV2, ok = self._stored_pass(p.N, args, True)
                else:
                    dV1, dV2, ok = newton(*args, self.Txx, self.Tux, self.Tuu)
            if ok:
                self.newton_step = True
                self._newton_fails = 0
                return dV1, dV2, ok
            self._newton_failure()
            top = p.N
        if not self.o.compiled:
            return backward(*args)
        if stored != (False, self.reg, None, self.version):
            top = p.N
        return self._stored_pass(top, args, False)

    def _newton_failure(self) -> None:
        """A Newton pass failed: the next try waits 2^(fails - 1) nominals (at most 16)."""
        self._newton_fails += 1
        self._newton_failed = True
        wait = min(2 ** (self._newton_fails - 1), NEWTON_WAIT_MAX)
        self._newton_next = self.version + wait

    def _stored_pass(self, top: int, args: tuple, newton: bool) -> tuple[float, float, bool]:
        """The compiled pass over knots top-1 .. 0 (`_core.stored_backward_pass`), storing.

        ``newton``: with the second-derivative tensors. A pass that succeeds leaves its
        values for the next one to resume from (``_stored`` says how they were made).
        """
        tensors = (self.Txx, self.Tux, self.Tuu) if newton else (_NO_TENSOR,) * 3
        kernel: Callable[..., tuple[float, float, bool]] = _core.stored_backward_pass
        out = kernel(top, *args, *tensors, self._Vs, self._Vxxs, self._dVs)
        if out[2]:
            tensors_of = self._tensors_of if newton else None
            self._stored = (newton, self.reg, tensors_of, self.version)
        return out

    def _tensors(self, start: int, stop: int) -> None:
        """The second-derivative tensors of knots start .. stop-1 along the nominal."""
        w, k = self.w, slice(start, stop)
        tuu = self.Tuu[k] if self.Tuu.shape[0] else None
        self.dm.second_derivatives(
            w.nom.xs[start : stop + 1],
            w.nom.us[k],
            w.nom.Fx[k],
            w.nom.Fu[k],
            self.Txx[k],
            self.Tux[k],
            tuu,
            scales=self._tensor_scales,
        )

    def _newton_probe(self, newton, args: tuple) -> bool:
        """The Newton recursion over the knots whose tensors are there (the last ones).

        The backward pass from N down to ``_tensors_from`` reads those knots only, so a
        ``Quu`` that is not positive definite there fails the whole pass: then the other
        knots' tensors are not worth computing. Runs on copies of the gains.
        """
        s = slice(self._tensors_from, None)
        (Fx, Fu, us, R, lo, hi, Vx, Vxx, reg, kff, K, gaps, Sreg, lx, lxx) = args
        tuu = self.Tuu[s] if self.Tuu.shape[0] else self.Tuu
        _, _, ok = newton(
            Fx[s], Fu[s], us[s], R, lo, hi, Vx, Vxx, reg, kff[s].copy(), K[s].copy(),
            gaps[s], Sreg, lx[s], lxx[s], self.Txx[s], self.Tux[s], tuu,
        )  # fmt: skip
        return bool(ok)

    def line_search(
        self, lam: np.ndarray, P: np.ndarray, merit: float, dV1: float, dV2: float
    ) -> tuple[bool, float, float]:
        """Backtracking on the step a (1, 1/2, ...); returns (accepted, a, trial merit).

        With gaps (the first iterations of a multiple-shooting start), the largest step
        whose rollout stays finite is taken, as FDDP does: it closes the fraction a of
        every gap. Without gaps, a step is taken when the merit falls by at least
        ``line_search_fraction`` of the decrease the LQ model predicts.
        """
        o, w = self.o, self.w
        a = 1.0
        gapped = self.has_gaps
        if gapped:
            # Two candidates close the gaps: the full LQ step (the optimum in one iteration
            # on a linear model), and tracking the nominal with the LQ feedback alone (the
            # feedforward of a multiple-shooting nominal can be large, and under gravity a
            # rollout that follows it drifts far from where the LQ model holds). The one
            # with the lower merit is taken.
            merit_full = self.trial_merit(lam, P, 1.0)
            stashed = self.cm is not None  # the compiled trial is its states alone
            if stashed:
                w.swap_trial_states()
            k_full = w.k.copy()
            w.k[:] = 0.0
            merit_track = self.trial_merit(lam, P, 1.0)
            if np.isfinite(merit_full) and merit_full <= merit_track:
                w.k[:] = k_full
                if stashed:
                    w.swap_trial_states()
                    return True, 1.0, merit_full
                return True, 1.0, self.trial_merit(lam, P, 1.0)
            if np.isfinite(merit_track):
                return True, 1.0, merit_track
            w.k[:] = k_full
        if not gapped and self.cm is not None:
            # the whole backtracking in one compiled call (`ddp_pin._trial`)
            self.gaps_t[:] = 0.0
            p = self.p
            accepted, a, merit_t, cost = _trial.backtrack(
                *self.cm.args,
                p.x0,
                w.nom.us,
                w.k,
                w.K,
                w.nom.xs,
                p.u_min,
                p.u_max,
                self.dm.scheme,
                self.dm.dt,
                p.R,
                self._no_gaps,
                self.x_end,
                lam,
                P,
                *self._limit_state(),
                self.lx,
                self.lxx,
                merit,
                dV1,
                dV2,
                self.model_excess,
                o.line_search_fraction,
                o.min_step,
                w.trial.xs,
                w.trial.us,
                self._e,
            )
            w.trial.cost, w.trial.linearized = cost, False
            return accepted, a, merit_t
        # a merit that can only change by rounding: accept what does not make it worse
        roundoff = 1e-13 * abs(merit)
        while a >= o.min_step:
            with np.errstate(over="ignore", invalid="ignore"):
                # a diverging trial gives a non-finite merit: rejected below
                self.rollout(w.nom.us, a, with_feedback=True)
                merit_t = self.merit(w.trial, lam, P)
            if np.isfinite(merit_t) and np.all(np.isfinite(w.trial.xs)):
                if gapped:
                    return True, a, merit_t
                # the guessed limits add model_excess to the model at the nominal, not to
                # the merit
                expected = max(-(a * dV1 + a * a * dV2) - self.model_excess, 0.0)
                if expected > roundoff:
                    if merit - merit_t >= o.line_search_fraction * expected:
                        return True, a, merit_t
                elif merit_t <= merit + roundoff:
                    return True, a, merit_t
            a *= 0.5
        return False, a, merit

    def trial_merit(self, lam: np.ndarray, P: np.ndarray, a: float) -> float:
        """Roll out the step a into the trial trajectory; its merit (inf if it diverged)."""
        w = self.w
        with np.errstate(over="ignore", invalid="ignore"):
            self.rollout(w.nom.us, a, with_feedback=True)
            merit_t = self.merit(w.trial, lam, P)
        ok = np.isfinite(merit_t) and np.all(np.isfinite(w.trial.xs))
        return float(merit_t) if ok else float("inf")

    # ------------------------------------------------------------------ merit
    def merit(
        self, traj: _Trajectory, lam: np.ndarray, P: np.ndarray, derivatives: bool = False
    ) -> float:
        """``L + lam' e + 1/2 e' P e`` plus the limits' augmented Lagrangian of a trajectory.

        With ``derivatives``, the limits' gradient and Gauss-Newton Hessian in x at every
        knot go into ``lx``, ``lxx`` for the backward pass.
        """
        if self.cm is not None:
            cm = self.cm
            return _trial.merit(
                cm.jtype,
                cm.idx_q,
                cm.idx_v,
                traj.xs,
                traj.cost,
                self.x_end,
                lam,
                P,
                *self._limit_state(),
                derivatives,
                self.lx,
                self.lxx,
                self._e,
            )
        e = self.terminal_error_vec(traj.xs[-1])
        return (
            traj.cost
            + float(lam @ e)
            + 0.5 * float(e @ P @ e)
            + self.limit_terms(traj.xs, derivatives)
        )

    # ------------------------------------------------------------------ joint limits
    def init_limits(self) -> None:
        """Multipliers, penalties and derivative buffers of the path bounds.

        Each bounded state entry i (`TransferProblem.path_bounds`: positions, velocities)
        and knot k = 1..N has two inequalities, ``z - upper <= 0`` and ``lower - z <= 0``,
        held by the same augmented Lagrangian as the terminal state (Powell-Hestenes-
        Rockafellar for inequalities): the term ``(max(0, mu + rho g)^2 - mu^2) / (2 rho)``,
        ``mu <- max(0, mu + rho g)`` at an outer update, ``rho_i = c (W^-1)_ii``: the
        penalty of entry i measured in the energy it takes to move it, as the terminal one.
        """
        p, ndx = self.p, self.dm.ndx
        self.lim = p.path_bounds
        nb = self.lim.it.size
        self.mu_up = np.zeros((p.N, nb))
        self.mu_lo = np.zeros((p.N, nb))
        self.rho = np.ones(nb)
        self.lx = np.zeros((p.N + 1, ndx))
        self.lxx = np.zeros((p.N + 1, ndx))
        self._pred = np.empty((p.N, nb))  # the step's predicted bounded entries (guess_limits)

    def set_penalty(self, c: float, Winv: np.ndarray) -> np.ndarray:
        """The terminal penalty ``P = c W^-1``; the limits' ``rho = c diag(W^-1)``."""
        self.rho[:] = c * np.diag(Winv)[self.lim.it]
        return c * Winv

    def _limit_parts(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``max(0, mu + rho g)`` of the upper and of the lower limits, (N, nb) each."""
        b = self.lim
        z = xs[1:, b.ix]
        up = np.maximum(0.0, self.mu_up + self.rho * (z - b.upper))
        down = np.maximum(0.0, self.mu_lo + self.rho * (b.lower - z))
        return up, down

    def _limit_state(self) -> _LimitState:
        """The bounds and multipliers, as the kernels take them (ix ... rho)."""
        b = self.lim
        return b.ix, b.it, b.upper, b.lower, self.mu_up, self.mu_lo, self.rho

    def limit_terms(self, xs: np.ndarray, derivatives: bool = False) -> float:
        """The limits' augmented Lagrangian at xs; optionally its derivatives into lx, lxx."""
        if self.lim.it.size == 0:
            return 0.0
        return _core.limit_terms(xs, *self._limit_state(), derivatives, self.lx, self.lxx)

    def guess_limits(self, expected: float) -> int:
        """Add to the LQ model the limits the step is predicted to reach; the last knot.

        Returns the last knot (0 .. N) whose model changed, -1 when none did.

        The limits' Gauss-Newton model holds only the knots where a limit is active at
        the nominal. An iterate that converges onto a limit sits at the kink of
        ``max(0, mu + rho g)``, where the model is flat: the next step crosses it, meets a
        penalty ``rho/2 dg^2`` the model did not see, and the line search cuts it to
        ``2^-9``, iteration after iteration. So the step's linear prediction
        ``dx+ = Fx dx + Fu clip(k + K dx) + gap`` is rolled forward, and each limit it
        crosses joins the model as active, ``(mu + rho g)^2 / (2 rho)`` with its gradient
        and curvature (an active-set guess, as semismooth Newton takes), if the error this
        makes at the nominal, ``(mu + rho g)^2 / (2 rho)`` where the true term is flat, is
        at most `LIMIT_GUESS_ERROR` of the step's expected decrease: a knot far inside
        its range would otherwise pull the joint towards the limit. ``model_excess`` sums
        those errors; the line search discounts it.
        """
        p, w, b = self.p, self.w, self.lim
        it = b.it
        pred = self._pred
        _core.predict_step(
            w.nom.Fx, w.nom.Fu, w.nom.us, w.k, w.K, self.gaps, p.u_min, p.u_max, it, pred
        )
        grown, excess, last = _core.guess_limits(
            w.nom.xs,
            pred,
            *self._limit_state(),
            LIMIT_GUESS_ERROR * max(expected, 0.0),
            self.lx,
            self.lxx,
        )
        self.model_excess += excess
        return last if grown else -1

    def limit_penalty(self, xs: np.ndarray) -> float:
        """``sum rho max(0, g)^2``: the limits' share of what an outer update is about."""
        g = self._excess(xs)
        return float((self.rho * g**2).sum()) if g.size else 0.0

    def _excess(self, xs: np.ndarray) -> np.ndarray:
        """``max(0, g)`` of the path bounds at knots 1..N, (N, nb)."""
        b = self.lim
        z = xs[1:, b.ix]
        return np.maximum(0.0, np.maximum(z - b.upper, b.lower - z))

    def limit_excess(self, xs: np.ndarray, Winv: np.ndarray) -> float:
        """``sum_k sum_i (W^-1)_ii max(0, g)^2``: the excursions in the energy metric."""
        g = self._excess(xs)
        return float((np.diag(Winv)[self.lim.it] * g**2).sum()) if g.size else 0.0

    def update_limit_multipliers(self, xs: np.ndarray) -> None:
        """``mu <- max(0, mu + rho g)`` for every limit and knot."""
        if self.lim.it.size:
            self.mu_up, self.mu_lo = self._limit_parts(xs)

    def active_limits(self, xs: np.ndarray) -> list[dict]:
        """The bounds the path touches: joint and quantity, side, knots, largest multiplier."""
        lim = self.lim
        out: list[dict] = []
        if lim.it.size == 0:
            return out
        z, tol = xs[1:, lim.ix], max(self.o.terminal_tol, 1e-12)
        sides = (("upper", self.mu_up, lim.upper), ("lower", self.mu_lo, lim.lower))
        # (N, nb) each: the knots where a limit's multiplier is positive or the path on it
        hits = [(mu > 0) | (np.abs(z - value) <= tol) for _, mu, value in sides]
        for b in np.flatnonzero(hits[0].any(axis=0) | hits[1].any(axis=0)):
            for (side, mu, value), hit in zip(sides, hits):
                knots = np.flatnonzero(hit[:, b]) + 1
                if knots.size:
                    out.append(
                        {
                            "limit": lim.labels[b],
                            "bound": side,
                            "value": float(value[b]),
                            "knots": knots.tolist(),
                            "multiplier": float(mu[:, b].max()),
                        }
                    )
        return out

    # ------------------------------------------------------------------ helpers
    def dual_residual(self, Vx_N: np.ndarray) -> float:
        """Projected gradient of the merit in u over the torque scale (unit-free)."""
        p, w = self.p, self.w
        g, u = _core.projected_gradient(
            w.nom.Fx, w.nom.Fu, w.nom.us, p.R, self.Rinv, p.u_min, p.u_max, Vx_N, self.lx
        )
        # torques all ~0 (a move without gravity that needs none): measure against a
        # billionth of the first nominal's torques instead, so the ratio stays finite and
        # unit-free. Not against the bounds: they may be infinite or far from the torques
        # the move needs (at +-1e20 N m a MA23 solve stopped at its fourth iteration, 44 %
        # above the optimum), and they are not in the metric of R (Python floats: an
        # overflow is inf, without a warning)
        if self.u_floor is None:
            self.u_floor = max(1e-9 * float(u), _TINY)
        return float(g) / max(float(u), self.u_floor)

    def least_squares_multiplier(self, Winv: np.ndarray) -> np.ndarray:
        """The terminal multiplier that best explains the nominal torques as optimal.

        Stationarity of the Lagrangian in u is ``R u_k + Fu_k' Phi(N, k+1)' lam = 0``;
        its least-squares solution in the metric of ``R^-1`` is ``lam = -W^-1 y`` with
        ``y = sum_k Phi(N, k+1) Fu_k u_k`` (the SQP multiplier estimate). Started from
        it, the first subproblems ask the torques to change little, instead of trading
        the goal for energy and wandering where the linear model no longer holds.
        """
        w = self.w
        y = np.zeros(self.dm.ndx)
        for k in range(self.p.N):
            y = w.nom.Fx[k] @ y + w.nom.Fu[k] @ w.nom.us[k]
        J = self.terminal_jacobian(w.nom.xs[-1])
        if J is not None:
            y = J @ y
        return -Winv @ y

    def inverse_gramian(self) -> np.ndarray:
        """``W^-1`` of the terminal error along the nominal (``e`` moves by ``J dx_N``).

        ``1/2 e' W^-1 e`` is the least energy that moves the goal error by e on the
        linearised model: the curvature the energy gives the terminal state. The
        penalty ``c W^-1`` is thus the same for the problem in any units, and equally
        stiff along every joint (the per-joint spread of control authority, 1e2-1e4 on
        common arms, is preconditioned away). Inverted after a symmetric diagonal scaling,
        eigenvalues floored at 1e-14 of the largest (an uncontrollable direction).
        """
        ndx = self.dm.ndx
        W = np.empty((ndx, ndx))
        _core.reachability_gramian(self.w.nom.Fx, self.w.nom.Fu, self.Rinv, W)
        J = self.terminal_jacobian(self.w.nom.xs[-1])
        if J is not None:
            W = J @ W @ J.T
        floor = np.diag(self.error_floor())
        if not np.all(np.isfinite(W)):
            # a long horizon on an arm that gravity destabilises: the transition matrices
            # overflow (Panda over 40 s: e^260); the floor alone measures the error then
            return floor
        d = np.sqrt(np.maximum(np.diag(W), 0.0))
        # a direction the torques cannot move in N steps (a position after one explicit
        # Euler step) has d = 0: floor it so that W^-1 stays finite (very stiff, as it is)
        d = np.maximum(d, 1e-7 * max(d.max(), np.finfo(float).tiny))
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            Ws = W / np.outer(d, d)
            try:
                lam, V = np.linalg.eigh(0.5 * (Ws + Ws.T))
            except np.linalg.LinAlgError:
                return floor
            lam = np.maximum(lam, 1e-14 * max(lam.max(), np.finfo(float).tiny))
            Winv = (V / lam) @ V.T / np.outer(d, d)
        if not np.all(np.isfinite(Winv)):
            return floor
        return 0.5 * (Winv + Winv.T) + floor

    def move_scale(self) -> float:
        """Largest displacement of the transfer [m or rad] (1 for a pure velocity change)."""
        dq = np.abs(self.dm.difference_q(self.p.q0, self.p.q_end))
        return float(dq.max()) if dq.max() > 0 else 1.0

    def error_floor(self) -> np.ndarray:
        """A floor under the metric W^-1, shape (2nv,): FLOOR x the start's energy per move.

        W^-1 says what an error costs on the linearised model; along a light wrist it is
        nearly free (W^-1 ~ 1e-4 on UR10), and the subproblem then trades large wrist
        excursions for energy elsewhere, where the linear model no longer holds. The
        floor ``L_0 / s_i^2`` on positions and ``L_0 t_sim^2 / s_i^2`` on velocities
        (s_i the joint's displacement, at least a tenth of the largest of its kind) keeps
        every direction at least as stiff as that, in the problem's own units.
        """
        if self._floor is None:
            p = self.p
            s = p.joint_scales
            L0 = max(p.cost(self.w.nom.us), np.finfo(float).tiny)
            self._floor = FLOOR * np.concatenate([L0 / s**2, L0 * p.duration**2 / s**2])
        return self._floor


class _PaperSolver(_SolverBase):
    """Bestaoui 1991, eqns 14-33: multipliers on bounds, penalty on the goal, frozen E."""

    def run(self, us0: np.ndarray, guessed: bool = True) -> SolveResult:
        o, p, w, dm = self.o, self.p, self.w, self.dm
        ndx, nv, T, N = dm.ndx, dm.nv, p.dt, p.N
        R = p.R
        P = o.penalty
        E = np.eye(ndx)
        E[:nv, nv:] = T * np.eye(nv)  # eqn 9, frozen
        v1 = np.zeros((N, nv))
        v2 = np.zeros((N, nv))

        def merit_of(us, xN):
            e = self.terminal_error_vec(xN)
            with np.errstate(over="ignore"):  # a diverged trial's merit is inf: rejected
                return (
                    p.cost(us)
                    + float(np.sum(v1 * (p.u_min - us)) + np.sum(v2 * (us - p.u_max)))
                    + P * float(e @ e)
                )

        w.nom.us[:] = us0
        with np.errstate(over="ignore", invalid="ignore"):
            self.rollout(w.nom.us, 0.0, with_feedback=False, clip=False)
        w.swap()
        self.refuse_overflow(w.nom.xs, guessed)
        J_old = merit_of(w.nom.us, w.nom.xs[-1])
        self.record(
            cost=p.cost(w.nom.us),
            merit=J_old,
            rho=1.0,
            decrease=float("nan"),
            terminal_error=float(np.abs(self.terminal_error_vec(w.nom.xs[-1])).max()),
            bound_violation=self.bound_violation(w.nom.us),
            regularization=0.0,
            penalty=P,
            step=0.0,
        )
        status, message = Status.ITERATION_LIMIT, ""
        # The backward run (eqns 18-30) is the unconstrained LQ recursion with the frozen E
        # for Fx and G^k = T [0; D^-1(q^k)] for Fu: the solver's compiled kernel, without
        # bounds, gaps, running cost or regularisation. The multipliers enter the torque
        # gradient R u - v1 + v2, passed as R (u + R^-1 (v2 - v1)).
        Es = np.ascontiguousarray(np.broadcast_to(E, (N, ndx, ndx)))
        Rinv = np.linalg.inv(R)
        free = np.full(nv, np.inf)
        zeros_x = np.zeros((N + 1, ndx))
        no_reg = np.zeros((ndx, ndx))
        backward = _core.backward_pass if o.compiled else _BACKWARD_INTERPRETED
        for _ in range(o.max_iter):
            e = self.terminal_error_vec(w.nom.xs[-1])
            u_eff = w.nom.us + (v2 - v1) @ Rinv.T
            dV1, dV2, ok = backward(
                Es,
                w.nom.Fu,
                u_eff,
                R,
                -free,
                free,
                2.0 * P * e,
                2.0 * P * np.eye(ndx),
                0.0,
                w.k,
                w.K,
                zeros_x,
                no_reg,
                zeros_x,
                zeros_x,
            )
            if not ok:
                status = Status.STALLED
                message = "R + G' Q G is not positive definite in the backward run"
                break
            # forward run with rho halving, eqns 31-33
            rho = 1.0
            while True:
                self.rollout(w.nom.us, rho, with_feedback=True, clip=False)
                J_new = merit_of(w.trial.us, w.trial.xs[-1])
                if J_new - J_old < o.paper_c * rho or rho < 1e-6:
                    break
                rho *= 0.5
            if J_new - J_old >= o.paper_c * rho:
                # no decrease along the direction even at rho < 1e-6. At so short a step any
                # direction changes J by less than paper_tol, so only the model can say
                # whether this is a minimum: converged when the decrease it predicts for
                # the full step is below paper_tol (the Cartesian arm, whose model is
                # exact: 1e-28 of J); else stalled (MA23: the frozen E of eqn 9 predicts
                # 1e-3 of J and more, ending 21 % above the default method's J on the same
                # objective; it was called converged)
                expected = dV1 + dV2
                if abs(expected) <= o.paper_tol * abs(J_old):
                    status = Status.CONVERGED
                else:
                    status = Status.STALLED
                    message = (
                        "no decrease of J along the paper's direction even at rho < 1e-6, "
                        f"where its model (E frozen, eqn 9) predicts {-expected:.3g} for the "
                        "full step: the model is not the robot's here; method='default' "
                        "with terminal='penalty' minimises the same J"
                    )
                break
            w.swap()
            decrease = J_old - J_new
            # projected-gradient update of the multipliers (step 1: the Hessian in u is R)
            np.maximum(0.0, v1 + (p.u_min - w.nom.us), out=v1)
            np.maximum(0.0, v2 + (w.nom.us - p.u_max), out=v2)
            J_upd = merit_of(w.nom.us, w.nom.xs[-1])
            self.record(
                cost=p.cost(w.nom.us),
                merit=J_new,
                rho=rho,
                decrease=decrease,
                terminal_error=float(np.abs(self.terminal_error_vec(w.nom.xs[-1])).max()),
                bound_violation=self.bound_violation(w.nom.us),
                regularization=0.0,
                penalty=P,
                step=float(np.abs(w.k).max()),
            )
            tol = o.paper_tol * abs(J_new)
            if decrease <= tol and abs(J_upd - J_new) <= tol:
                status = Status.CONVERGED
                break
            J_old = J_upd
        err = float(np.abs(self.terminal_error_vec(w.nom.xs[-1])).max())
        viol = self.bound_violation(w.nom.us)
        # eqn 14 bounds the torques only: a path it finds may leave the joint limits the
        # problem holds, and then it has not solved the problem
        limits = p.limit_violation(w.nom.xs)
        outside = limits > o.terminal_tol
        if outside and status is Status.CONVERGED:
            status = Status.STALLED
        base = (
            f"paper method {status.value} after {len(self.history) - 1} iterations: "
            f"L = {p.cost(w.nom.us):.10g}, max|x_N - x_end| = {err:.3g} with penalty p = {P:g}, "
            f"largest bound violation {viol:.3g}"
        )
        message = base + (f" ({message})" if message else "")
        if outside:
            velocity = "velocity" in p.worst_limit(w.nom.xs)
            message += (
                f"; the path leaves its limits by {limits:.3g} ({p.worst_limit(w.nom.xs)}): "
                "the paper's method does not hold them (the default method does; "
                + (
                    "velocity_limits=None drops them)"
                    if velocity
                    else "position_limits=False drops them)"
                )
            )
        return self.make_result(w.nom.xs, w.nom.us, status, message, np.zeros(ndx))
