"""The shortest feasible duration of a transfer (issue 13 item 2).

``min_duration`` finds the smallest number of periods N such that the transfer
``q0 -> q_end`` in ``N dt`` seconds is feasible under the torque bounds and the path
bounds in force: it brackets N from a lower estimate, then bisects. Each solve starts
from the solver's own quintic (``warm_start=True`` starts it from the nearest feasible
solve's torques, resampled in normalised time: measured on six transfers of the
cartesian, ma23, ur5 and panda arms, that saved nothing, 2078 iterations against 1870).
The answer comes with a certificate on both sides: the solve at ``t_min`` reached the goal
inside the bounds (converged, or cut short with torques that reach it: `reaches_goal`), the
one at ``t_min - dt`` is ``infeasible`` with its evidence (the smallest terminal error
inside the bounds that the solver's least-squares phase and SciPy's search after it found).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .errors import ProblemError
from .problem import MAX_STEPS, TransferProblem, make_problem
from .result import SolveResult, Status
from .robot import Robot
from .solver import SolverOptions, checked_options, solve

#: the upward search stops when the duration has grown NO_NEARER_SPAN times since a solve
#: last came NEARER (a share of the best terminal error) the goal, infeasible verdicts
#: among them: a 1-joint pendulum that cannot hold its goal ran 49 minutes at dt = 10 ms,
#: N doubled to 12041 periods
NEARER = 0.9
NO_NEARER_SPAN = 4.0


@dataclasses.dataclass(frozen=True)
class DurationSolve:
    """One solve of the search: N periods, its status, terminal error [m, rad], time [s]."""

    N: int
    duration: float
    status: str
    terminal_error: float
    iterations: int
    solve_time: float
    warm: bool


@dataclasses.dataclass
class MinDurationResult:
    """What `min_duration` found.

    Attributes:
        t_min: shortest feasible duration [s], ``N_min dt``; nan if none was found.
        N_min: its number of periods (0 if none).
        dt: the sampling period [s].
        certified: True when the solve at N_min reached the goal (`reaches_goal`) and the
            one at N_min - 1 is infeasible (or N_min = 1).
        result: the solve at N_min (None if none was feasible).
        below: the solve at N_min - 1 (None when N_min = 1 or nothing was found).
        solves: every solve of the search, in order.
        elapsed: wall time of the search [s].
        message: one line: what was found and why it is (not) certified.
    """

    t_min: float
    N_min: int
    dt: float
    certified: bool
    result: SolveResult | None
    below: SolveResult | None
    solves: list[DurationSolve]
    elapsed: float
    message: str

    def to_dict(self) -> dict:
        """JSON-ready: the figures, the search, and both results of the certificate."""
        return {
            "t_min": self.t_min,
            "N_min": self.N_min,
            "dt": self.dt,
            "certified": self.certified,
            "message": self.message,
            "elapsed": self.elapsed,
            "solves": [dataclasses.asdict(s) for s in self.solves],
            "result": None if self.result is None else self.result.to_dict(),
            "below": None
            if self.below is None
            else {
                "status": self.below.status.value,
                "terminal_error": self.below.terminal_error,
                "message": self.below.message,
            },
        }


def lower_estimate(
    robot: Robot, q0: np.ndarray, q_end: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
) -> float:
    """A guess of t_min [s]: each joint alone, as a double integrator at q0, bang-bang.

    With the inertia ``D_ii(q0)`` and gravity ``g_i(q0)`` frozen, joint i accelerates at
    most ``a_i = min(u_max - g, g - u_min) / D_ii`` both ways and needs ``2 sqrt(d_i / a_i)``
    to move d_i from rest to rest. Only a starting point for the bracket: coupling and
    the change of D and g along the way may make the true t_min larger or smaller.
    """
    m = robot.model
    data = m.createData()
    g = pin.computeGeneralizedGravity(m, data, q0)
    return _bang_bang(robot, q0, q_end, np.minimum(u_max - g, g - u_min))


def _bang_bang(robot: Robot, q0: np.ndarray, q_end: np.ndarray, push: np.ndarray) -> float:
    """The slowest joint's rest-to-rest bang-bang time [s], ``2 sqrt(d_i D_ii(q0) / push_i)``.

    ``push`` (nv,): the torque [N or N m] each joint may accelerate with both ways; inf
    where a joint that moves has none (> 0), 0 when nothing moves.
    """
    m = robot.model
    D = pin.crba(m, m.createData(), q0)
    d = np.abs(pin.difference(m, q0, q_end))
    a = np.asarray(push, float) / np.maximum(np.diag(D), np.finfo(float).tiny)
    if np.any(~(a > 0) & (d > 0)):
        return math.inf  # a joint that moves cannot be accelerated both ways
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > 0, 2.0 * np.sqrt(d / np.where(a > 0, a, 1.0)), 0.0)
    return float(t.max()) if t.size else 0.0


def free_time_scale(
    robot: Robot, q0: np.ndarray, q_end: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
) -> float:
    """The transfer's own time scale [s]: `lower_estimate` without gravity.

    Each joint alone at q0, accelerated both ways by half its torque range over
    ``D_ii(q0)``, bang-bang from rest to rest: finite wherever a torque range is, also
    when gravity at q0 takes more than the bounds allow (where `lower_estimate` is inf).
    The minimum-duration search does not stop early below NO_NEARER_SPAN times it (an
    audit's pendulum, which cannot be held at q0, was given up at 0.04 s; its t_min, 0.6 s,
    is certified now).
    """
    half = 0.5 * (np.asarray(u_max, float) - np.asarray(u_min, float))
    # a joint without a torque range sets no time scale (the others do)
    return _bang_bang(robot, q0, q_end, np.where(half > 0, half, np.inf))


def reaches_goal(result: SolveResult, tol: float) -> bool:
    """True when a solve shows its duration feasible: converged, or its torques reach it.

    A solve cut short (iteration limit, stalled) proves it too when its torques, rolled
    out again from x0, end within ``tol`` of the goal [m, rad, /s] inside the torque
    bounds and the path bounds: a minimum duration asks for a feasible transfer, not for
    the least energy along it.
    """
    if result.status is Status.CONVERGED:
        return True
    if result.status is Status.INFEASIBLE or result.bound_violation > 0.0:
        return False
    p = result.problem
    with np.errstate(all="ignore"):
        xs = p.model.rollout(p.x0, result.u)
    if not np.isfinite(xs).all():
        return False
    err = float(np.abs(p.model.state_difference(p.x_end, xs[-1])).max())
    return err <= tol and p.limit_violation(xs) <= tol


def require_exact(options: SolverOptions) -> None:
    """Refuse options whose solves converge off the goal: the paper's, a terminal penalty.

    A penalty solve converges to its relaxation, whose end misses the goal by what the
    penalty allows: an audit had "t_min = 0.32 s at most" from the paper method 0.078 from
    the goal, where the exact terminal state proves 0.35 s infeasible.
    """
    if options.method == "paper" or options.terminal == "penalty":
        raise ProblemError(
            "min_duration needs the goal reached exactly: "
            + ("method='paper'" if options.method == "paper" else "a terminal penalty")
            + " solves a relaxation whose end misses the goal by what its penalty allows; "
            "use the default method (the exact terminal state)"
        )


def resample(us: np.ndarray, N: int) -> np.ndarray:
    """Torques (M, nv) held on M periods, resampled to N periods in normalised time."""
    M = us.shape[0]
    s_old = (np.arange(M) + 0.5) / M
    s_new = (np.arange(N) + 0.5) / N
    return np.column_stack([np.interp(s_new, s_old, us[:, i]) for i in range(us.shape[1])])


def _check_max_duration(max_duration, dt: float) -> None:
    """Refuse a max_duration [s] that is no finite number >= dt, or too many periods."""
    number = isinstance(max_duration, (int, float, np.number)) and not isinstance(
        max_duration, bool
    )
    if not (number and np.isfinite(max_duration) and max_duration >= dt):
        shown = f"{float(max_duration)} s" if number else repr(max_duration)
        raise ProblemError(
            f"max_duration = {shown}: need a finite number of seconds >= dt = {dt} s"
        )
    if not max_duration / dt <= MAX_STEPS:
        raise ProblemError(
            f"max_duration {max_duration:g} s / dt {dt:g} s = {max_duration / dt:.3g} steps, "
            f"more than {MAX_STEPS:.0e}: use a larger dt"
        )


def _search_up(
    ok: Callable[[int], bool],
    results: dict[int, SolveResult],
    start: int,
    N_max: int,
    N_floor: float,
) -> tuple[int, int | None, tuple[float, int] | None]:
    """The upward bracket from an infeasible ``start``: N doubles its step to N_max.

    Returns (lo, hi, stopped): the last N without the goal, the first with it (None: not
    found), and, when the search stopped early (`NO_NEARER_SPAN`, never below ``N_floor``
    periods: inf when the caller gave max_duration), the best infeasible terminal error
    and its N.
    """
    lo, step = start, 1
    # the nearest the goal any solve came so far, and where: an iteration limit nearer the
    # goal is progress too; a stop needs an infeasible verdict among them (evidence)
    nearest = (results[start].terminal_error, start)
    verdict = results[start].status is Status.INFEASIBLE
    while True:
        cand = min(N_max, lo + step)
        if ok(cand):
            return lo, cand, None
        if cand >= N_max:
            return lo, None, None
        lo = cand
        step *= 2
        res = results[cand]
        verdict = verdict or res.status is Status.INFEASIBLE
        if res.terminal_error < NEARER * nearest[0]:
            nearest = (res.terminal_error, cand)
        elif verdict and cand >= max(NO_NEARER_SPAN * nearest[1], N_floor):
            return lo, None, nearest


def _how_far(stopped: tuple[float, int] | None, lo: int, N_max: int, dt: float) -> str:
    """How far the search went without a feasible duration, for the message."""
    if stopped is None:
        return f"up to {N_max * dt:g} s"
    return (
        f"found: the search stopped at {lo * dt:g} s, since none of the durations it tried "
        f"from {stopped[1] * dt:g} s on ({lo / stopped[1]:.3g} times longer) came nearer the "
        f"goal than {stopped[0]:.3g}, infeasible verdicts among them: a longer transfer does "
        f"not seem to help (not a proof; a max_duration given searches on to it, past "
        f"{N_max * dt:g} s, the default here, if longer)"
    )


def min_duration(
    robot: Robot | str,
    q0,
    q_end,
    dt: float = 0.01,
    *,
    max_duration: float | None = None,
    options: SolverOptions | None = None,
    warm_start: bool = False,
    progress: Callable[[DurationSolve], None] | None = None,
    **problem_kwargs,
) -> MinDurationResult:
    """The shortest duration, a whole number of periods dt, for a feasible transfer.

    Args:
        robot: the robot, or a robot name or URDF path (`load_robot`).
        q0: start configuration, one value per joint (an angle for a continuous joint),
            shape (nv,), or Pinocchio's form, shape (nq,).
        q_end: goal configuration, as ``q0``.
        dt: sampling period [s].
        max_duration: give up above this [s] (default: 100 times the lower estimate, at
            least 10 s). Without one, the search without a feasible duration also stops
            once the duration has grown `NO_NEARER_SPAN` times since a solve last came
            nearer the goal, with an infeasible verdict among them, and past
            `NO_NEARER_SPAN` times the transfer's own time scale (`free_time_scale`); its
            message says so (not a proof). Given, the search goes on to it.
        options: solver options of every solve.
        warm_start: start each solve from the nearest feasible one's torques, resampled
            (default False: the solver's own start, which did as well or better).
        progress: called with each `DurationSolve` as it ends.
        **problem_kwargs: the other `TransferProblem` arguments (``u_min``, ``u_max``,
            ``integrator``, ``velocity_limits``, ``position_limits``, ...).

    Returns:
        The `MinDurationResult`, with its certificate.
    """
    if "duration" in problem_kwargs:
        raise ProblemError("min_duration finds the duration: do not give one")
    t0 = time.perf_counter()
    # validate everything once, on a one-period problem (a robot name or URDF path loaded)
    probe = make_problem(robot, q0, q_end, dt, dt=dt, **problem_kwargs)
    robot = probe.robot
    options = options or SolverOptions()
    require_exact(checked_options(probe, options))
    guess = lower_estimate(robot, probe.q0, probe.q_end, probe.u_min, probe.u_max)
    # the early stop of the upward search: off when the user asks for a max_duration
    # (the search then goes on to it), never before the transfer's own time scale
    scale = free_time_scale(robot, probe.q0, probe.q_end, probe.u_min, probe.u_max)
    N_floor = math.inf if max_duration is not None else NO_NEARER_SPAN * scale / dt
    if max_duration is None:
        max_duration = max(10.0, 100.0 * guess) if math.isfinite(guess) else 10.0
    _check_max_duration(max_duration, dt)
    N_max = max(1, int(math.floor(max_duration / dt + 1e-9)))
    solves: list[DurationSolve] = []
    results: dict[int, SolveResult] = {}

    def run(N: int) -> SolveResult:
        if N in results:
            return results[N]
        problem: TransferProblem = make_problem(robot, q0, q_end, N * dt, dt=dt, **problem_kwargs)
        feasible = [n for n, r in results.items() if reaches_goal(r, options.terminal_tol)]
        guess_u = None
        if warm_start and feasible:
            nearest = min(feasible, key=lambda n: abs(n - N))
            guess_u = resample(results[nearest].u, N)
            guess_u = np.clip(guess_u, problem.u_min, problem.u_max)
        res = solve(problem, options, initial_guess=guess_u)
        results[N] = res
        rec = DurationSolve(
            N,
            round(N * dt, 12),
            res.status.value,
            res.terminal_error,
            res.iterations_done,
            res.solve_time,
            guess_u is not None,
        )
        solves.append(rec)
        if progress is not None:
            progress(rec)
        return res

    def ok(N: int) -> bool:
        return reaches_goal(run(N), options.terminal_tol)

    # ---- bracket: lo infeasible (or 0), hi feasible
    start = min(N_max, max(1, int(math.ceil(guess / dt)) if math.isfinite(guess) else 1))
    hi: int | None
    stopped = None
    if ok(start):
        hi, lo = start, 0
        step = 1
        while True:
            cand = hi - step
            if cand < 1:
                lo = 0
                break
            if ok(cand):
                hi = cand
                step *= 2
            elif results[cand].status is Status.INFEASIBLE:
                lo = cand
                break
            else:
                # stalled or cut short: no verdict, and a shorter duration may still be
                # feasible (MA23: 0.64 s stalled where 0.45 s converges); look further down
                step *= 2
    else:
        lo, hi, stopped = _search_up(ok, results, start, N_max, N_floor)
    elapsed = time.perf_counter() - t0
    if hi is None:
        best = min(results.values(), key=lambda r: r.terminal_error)
        longest = results[max(results)]
        if stopped is None and longest.status is not Status.INFEASIBLE:
            # no verdict at the longest duration: nothing says the transfer is infeasible
            # (an audit: one solve at N_max, cut short 7.6e-4 from the goal, was reported
            # "no feasible duration"; it converges with more iterations)
            return MinDurationResult(
                math.nan, 0, dt, False, None, None, solves, elapsed,
                f"no duration up to {N_max * dt:g} s shown feasible ({len(solves)} solves): "
                f"the solve at {max(results) * dt:g} s ended {longest.status.value} "
                f"{longest.terminal_error:.3g} from the goal, without a verdict (not a proof "
                "of infeasibility: a larger max_iter or max_duration may find one)",
            )  # fmt: skip
        return MinDurationResult(
            math.nan,
            0,
            dt,
            False,
            None,
            None,
            solves,
            elapsed,
            f"no feasible duration {_how_far(stopped, lo, N_max, dt)} ({len(solves)} "
            f"solves); the ends their searches found nearest the goal (in the energy "
            f"metric) are at max|x_N - x_end| >= {best.terminal_error:.3g}",
        )
    # ---- bisect: lo infeasible (or 0), hi feasible
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    result = results[hi]
    below = results.get(hi - 1) if hi > 1 else None
    if hi == 1:
        certified, why = True, "one period suffices"
    elif below is not None and below.status is Status.INFEASIBLE:
        certified = True
        why = (
            f"{(hi - 1) * dt:g} s is infeasible: the end nearest the goal (in the energy "
            f"metric) its searches found inside the bounds is at max|x_N - x_end| = "
            f"{below.terminal_error:.3g}"
        )
    else:
        status = below.status.value if below is not None else "not solved"
        certified = False
        why = f"{(hi - 1) * dt:g} s ended {status}, not a proof of infeasibility"
    nq = probe.model.nq
    if certified and hi > 1 and (np.any(probe.x0[nq:] != 0) or np.any(probe.x_end[nq:] != 0)):
        # moving ends: feasibility need not grow with the duration (an audit: a Cartesian
        # axis with v0 = v_end = 2 m/s is feasible at N = 9..12 and from 52 on), so an
        # infeasible t_min - dt rules out nothing below it
        certified = False
        why += (
            " (v0 or v_end not zero: feasibility need not grow with the duration, and the "
            "durations below were not all solved)"
        )
    if result.status is not Status.CONVERGED:
        # feasible, not optimal: its torques reach the goal inside the bounds
        why += (
            f"; the solve at {hi * dt:g} s ended {result.status.value}, its torques at the "
            f"goal inside the bounds (max|x_N - x_end| = {result.terminal_error:.3g}): "
            "feasible, their energy not a minimum"
        )
    elapsed = time.perf_counter() - t0
    if certified:
        head = f"t_min = {hi * dt:.6g} s (N = {hi} periods of {dt:g} s; certified: {why})"
    else:
        head = (
            f"t_min = {hi * dt:.6g} s at most (N = {hi} periods of {dt:g} s; NOT certified: "
            f"{why}: a shorter duration may be feasible)"
        )
    message = f"{head}; {len(solves)} solves in {elapsed:.2f} s"
    return MinDurationResult(
        round(hi * dt, 12), hi, dt, certified, result, below, solves, elapsed, message
    )
