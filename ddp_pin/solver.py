"""DDP for the minimum-energy transfer: exact torque bounds and an exact terminal state.

Default method (``method="default"``):

- Box-constrained DDP (Tassa, Mansard, Todorov 2014): Gauss-Newton backward pass, the box
  QP ``min 1/2 du' Quu du + Qu' du, u_min - u <= du <= u_max - u`` at every knot, feedback
  rows zero on clamped controls; the forward pass clips to the box, so no returned torque
  is ever outside the bounds.
- The terminal state ``x_N = x_end`` is an equality constraint handled by an augmented
  Lagrangian: terminal cost ``lam' e + mu/2 |e|^2`` with ``e = x_N (-) x_end``. Each time
  the DDP subproblem is stationary, ``lam <- lam + mu e`` (first-order multiplier update);
  ``mu`` is multiplied by 10 when ``|e|`` did not fall by 4x. A pure penalty needs
  ``mu -> inf`` and ill-conditioning to approach the goal (REFERENCE.md 2); with the
  multiplier the goal is met to ``terminal_tol`` at moderate ``mu``. We chose this over
  an exact constraint in the backward pass because it composes with the box QP without
  changing it, and its outer loop also measures infeasibility: if ``|e|`` stops falling
  while ``mu`` is at its ceiling, the bounds make the goal unreachable.

Stopping criteria (default method), checked after each backward pass:

1. converged: ``max |e| <= terminal_tol`` and the expected decrease of the subproblem is
   below ``stationarity_tol`` (relative to 1 + merit). While ``|e|`` is above the
   tolerance, a subproblem counts as solved (time to update the multiplier) once its
   expected decrease is below ``subproblem_tol mu |e|^2``;
2. infeasible: ``mu`` reached ``mu_max`` and ``max |e|`` fell by less than 1 % over the
   last three multiplier updates; the result is the iterate with the smallest terminal
   error, and the message says which joints fall short and by how much;
3. stalled: the line search fails with the regularisation at ``reg_max``;
4. iteration limit: ``max_iter`` forward passes.

The paper's method (``method="paper"``) is described in `solve` and implemented in
`_PaperSolver`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from . import _aba, _core
from .boxqp import box_qp
from .errors import ProblemError
from .problem import TransferProblem
from .result import IterationRecord, SolveResult, Status

METHODS = ("default", "paper")


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Options of `solve`.

    Args:
        method: ``default`` (box DDP + augmented Lagrangian) or ``paper`` (Bestaoui 1991).
        terminal: ``exact`` (x_N = x_end to terminal_tol, default) or ``penalty`` (the
            default method with the fixed penalty ``penalty |x_N - x_end|^2`` and no
            multiplier: the problem Crocoddyl and the paper solve).
        terminal_tol: required max |x_N - x_end| [m, rad, m/s, rad/s] (default method).
        stationarity_tol: relative expected decrease below which a subproblem is solved.
        max_iter: forward passes at most.
        mu0: initial augmented-Lagrangian penalty on the terminal state.
        mu_max: its ceiling.
        mu_growth: factor applied to mu at each multiplier update (> 1).
        subproblem_tol: while ``|e|`` is above the tolerance, a subproblem is solved once
            its expected decrease is below ``subproblem_tol mu |e|^2``.
        infeasible_tol: a terminal error that stops falling above this is called
            infeasible; below it, a floor of numerical precision (status stalled).
        reg0: initial regularisation added to Quu.
        reg_max: largest regularisation before the solve is declared stalled.
        penalty: the paper's terminal penalty p (paper method), J has ``p |x_N - x_end|^2``.
        paper_c: the constant c of the paper's step test (eqn 33), <= 0.
        paper_tol: the paper method stops when the relative decrease is below this.
        line_search_fraction: accept a step when the actual decrease is at least this
            fraction of the expected one (default method).
        min_step: smallest step of the line search (halving from 1); below it the
            regularisation is raised instead, as Crocoddyl does.
        compiled: use the numba kernels of `ddp_pin._core` (default when numba is
            installed); False runs the plain numpy reference implementation.
    """

    method: str = "default"
    terminal: str = "exact"
    terminal_tol: float = 1e-8
    stationarity_tol: float = 1e-12
    max_iter: int = 500
    mu0: float = 1e4
    mu_max: float = 1e10
    mu_growth: float = 10.0
    infeasible_tol: float = 1e-6
    subproblem_tol: float = 1e-3
    reg0: float = 1e-9
    reg_max: float = 1e8
    penalty: float = 1e8
    paper_c: float = 0.0
    paper_tol: float = 1e-7
    line_search_fraction: float = 0.1
    min_step: float = 2.0**-10
    compiled: bool = _core.HAVE_NUMBA

    def __post_init__(self):
        if self.terminal not in ("exact", "penalty"):
            raise ProblemError(f"unknown terminal {self.terminal!r}; valid: exact, penalty")
        if self.method not in METHODS:
            raise ProblemError(f"unknown method {self.method!r}; valid: {', '.join(METHODS)}")
        for name in ("terminal_tol", "stationarity_tol", "mu0", "mu_max", "penalty", "paper_tol"):
            if not getattr(self, name) > 0:
                raise ProblemError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.max_iter < 1:
            raise ProblemError(f"max_iter must be >= 1, got {self.max_iter}")
        if self.paper_c > 0:
            raise ProblemError(f"paper_c must be <= 0 (a decrease test), got {self.paper_c}")


Logger = Callable[[IterationRecord], None]


def print_log_header(file=None) -> None:
    """Print the header of the iteration table (the paper's Table 1 plus diagnostics)."""
    print(
        f"{'iter':>4} {'L(u)':>14} {'rho':>7} {'decrease':>11} {'|x_N-x_end|':>11} "
        f"{'bound viol':>10} {'reg':>8} {'penalty':>8}",
        file=file,
        flush=True,
    )


def print_log_row(rec: IterationRecord, file=None) -> None:
    """Print one row of the iteration table."""
    print(
        f"{rec.iteration:>4d} {rec.cost:>14.6f} {rec.rho:>7.4g} {rec.decrease:>11.4e} "
        f"{rec.terminal_error:>11.3e} {rec.bound_violation:>10.3e} "
        f"{rec.regularization:>8.1e} {rec.penalty:>8.1e}",
        file=file,
        flush=True,
    )


def initial_torques(problem: TransferProblem) -> np.ndarray:
    """Gravity compensation at q0 for every step, clipped to the bounds: shape (N, nv)."""
    g = problem.model.gravity(problem.q0)
    return np.tile(np.clip(g, problem.u_min, problem.u_max), (problem.N, 1))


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
            gravity compensation at q0.
        log: called with each `IterationRecord` as it is made (e.g. `print_log_row`).
        **option_overrides: fields of `SolverOptions` to change (``method="paper"``, ...).

    Returns:
        The `SolveResult`; its ``status`` says whether it converged.
    """
    options = dataclasses.replace(options or SolverOptions(), **option_overrides)
    if initial_guess is None:
        us0 = initial_torques(problem)
    else:
        us0 = initial_guess.u if isinstance(initial_guess, SolveResult) else initial_guess
        us0 = np.array(us0, dtype=float)
        if us0.shape != (problem.N, problem.robot.nv):
            raise ProblemError(
                f"initial guess has shape {us0.shape}; expected (N, nv) = "
                f"({problem.N}, {problem.robot.nv})"
            )
    solver = _BoxDdpSolver if options.method == "default" else _PaperSolver
    if isinstance(initial_guess, SolveResult) and initial_guess.iterations:
        if options.method == "default" and initial_guess.method == "default":
            # warm start the terminal multiplier and its penalty too
            return solver(problem, options, log).run(
                us0, initial_guess.terminal_multiplier, initial_guess.iterations[-1].penalty
            )
    return solver(problem, options, log).run(us0)


def _backward_pass_numpy(Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K):
    """Reference implementation of `ddp_pin._core.backward_pass` in plain numpy.

    Gauss-Newton Q terms, box QP per knot (unconstrained solve first), feedback rows zero
    on clamped controls, value update; returns ``(dV1, dV2, ok)``.
    """
    N, ndx, nv = Fu.shape
    Vx, Vxx = Vx_N.copy(), Vxx_N.copy()
    eye_nv = np.eye(nv)
    dV1 = dV2 = 0.0
    for k in range(N - 1, -1, -1):
        A, B, u = Fx[k], Fu[k], us[k]
        Qx = A.T @ Vx
        Qu = R @ u + B.T @ Vx
        FuV = B.T @ Vxx
        Quu = R + FuV @ B
        Qux = FuV @ A
        Qxx = A.T @ Vxx @ A
        H = Quu + reg * eye_nv
        lo, hi = u_min - u, u_max - u
        try:
            sol = np.linalg.solve(H, np.column_stack([Qu, Qux]))
        except np.linalg.LinAlgError:
            return dV1, dV2, False
        kk = -sol[:, 0]
        if np.all(kk >= lo) and np.all(kk <= hi):
            KK = -sol[:, 1:]
        else:
            kk, free, L = box_qp(H, Qu, lo, hi, x0=kff[k])
            KK = np.zeros((nv, ndx))
            if free.any():
                KK[free] = -np.linalg.solve(L @ L.T, Qux[free])
        kff[k] = kk
        K[k] = KK
        Vx = Qx + KK.T @ (Quu @ kk) + KK.T @ Qu + Qux.T @ kk
        Vxx = Qxx + KK.T @ Quu @ KK + KK.T @ Qux + Qux.T @ KK
        Vxx = 0.5 * (Vxx + Vxx.T)
        dV1 += kk @ Qu
        dV2 += 0.5 * kk @ Quu @ kk
    return dV1, dV2, True


class _Trajectory:
    """States, torques and Jacobians of one rollout, with per-knot views made once."""

    def __init__(self, N: int, nq: int, nv: int, ndx: int):
        # zeros, not empty: the first rollout reads the nominal states as 0 * (x - xbar),
        # and uninitialised memory may hold NaN (0 * NaN = NaN)
        self.xs = np.zeros((N + 1, nq + nv))
        self.us = np.zeros((N, nv))
        self.Fx = np.zeros((N, ndx, ndx))
        self.Fu = np.zeros((N, ndx, nv))
        self.x_rows = list(self.xs)
        self.q_rows = [x[:nq] for x in self.x_rows]
        self.v_rows = [x[nq:] for x in self.x_rows]
        self.u_rows = list(self.us)
        self.linearized = True  # Fx, Fu are those of xs, us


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
        self.dx_scratch = np.zeros(dm.nx)
        # raw ABA derivatives of the trial rollout (fast path), turned into its Fx, Fu
        self.raw = np.zeros((N, 3, nv, nv))

    xs = property(lambda self: self.nom.xs)
    us = property(lambda self: self.nom.us)
    Fx = property(lambda self: self.nom.Fx)
    Fu = property(lambda self: self.nom.Fu)
    xs_t = property(lambda self: self.trial.xs)
    us_t = property(lambda self: self.trial.us)
    Fx_t = property(lambda self: self.trial.Fx)
    Fu_t = property(lambda self: self.trial.Fu)

    def swap(self):
        """Make the trial trajectory the nominal one."""
        self.nom, self.trial = self.trial, self.nom


class _SolverBase:
    def __init__(self, problem: TransferProblem, options: SolverOptions, log: Logger | None):
        self.p = problem
        self.o = options
        self.log = log
        self.dm = problem.model
        self.w = _Workspace(problem)
        self.history: list[IterationRecord] = []
        self.x_end = problem.x_end
        self.nv = problem.robot.nv
        self.euclidean = self.dm.euclidean
        # compiled forward dynamics for the trials, where the model allows it
        fast = options.compiled and self.dm.fast and options.method == "default"
        self.cm = _aba.compile_model(self.dm.model) if fast else None
        self._zero_K = np.zeros_like(self.w.K)
        self._t0 = time.perf_counter()

    def rollout(
        self, us_src: np.ndarray, alpha: float, with_feedback: bool, clip: bool = True
    ) -> None:
        """Trial rollout ``u = clip(ubar + alpha k + K dx)`` into the trial trajectory.

        Compiled (`ddp_pin._aba`) for vector-space models with Euler steps, Jacobians
        left to `accept`; otherwise a Python loop with Pinocchio, Jacobians along. The
        paper's method rolls out without clipping (``clip=False``): it relaxes the bounds
        by multipliers.
        """
        w, dm, p = self.w, self.dm, self.p
        lo, hi = p.u_min, p.u_max
        w.xs_t[0] = p.x0
        if self.cm is not None and clip:
            # the whole trial in one compiled call (forward dynamics of `_aba`); its
            # Jacobians are computed by `accept` only if the line search takes it
            # without feedback, xbar is the trial itself: dx = 0 whatever the nominal holds
            a, K, xbar = (alpha, w.K, w.xs) if with_feedback else (0.0, self._zero_K, w.xs_t)
            _aba.rollout_euler(
                *self.cm.args, p.x0, us_src, w.k, K, xbar, a, lo, hi, dm.semi_implicit, dm.dt,
                p.R, w.xs_t, w.us_t,
            )
            w.trial.linearized = False
            return
        for k in range(p.N):
            u = us_src[k]
            if with_feedback:
                w.dx[:] = dm.state_difference(w.xs[k], w.xs_t[k])
                u = u + alpha * w.k[k] + w.K[k] @ w.dx
            if clip:
                np.clip(u, lo, hi, out=w.us_t[k])
            else:
                w.us_t[k] = u
            dm.derivatives(w.xs_t[k], w.us_t[k], w.Fx_t[k], w.Fu_t[k], xnext=w.xs_t[k + 1])

    def accept(self) -> None:
        """Make the trial the nominal trajectory, with its Jacobians."""
        w = self.w
        w.swap()
        nom = w.nom
        if not nom.linearized:
            # one Pinocchio call per knot: ABA derivatives along the accepted rollout
            step, raw, scratch = self.dm.derivatives_raw, w.raw, w.dx_scratch
            xr, qr, vr, ur = nom.x_rows, nom.q_rows, nom.v_rows, nom.u_rows
            for k in range(self.p.N):
                step(k, qr[k], vr[k], ur[k], xr[k], scratch, raw)
            self.dm.jacobians_from_raw(raw, nom.Fx, nom.Fu)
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
        return float(max(0.0, (us - self.p.u_max).max(), (self.p.u_min - us).max()))

    def record(self, **kw) -> IterationRecord:
        rec = IterationRecord(iteration=len(self.history) + 1, **kw)
        self.history.append(rec)
        if self.log is not None:
            self.log(rec)
        return rec

    def make_result(self, xs, us, status: Status, message: str, lam: np.ndarray) -> SolveResult:
        e = self.terminal_error_vec(xs[-1])
        return SolveResult(
            problem=self.p.summary(),
            method=self.o.method,
            t=self.p.times,
            x=xs.copy(),
            u=us.copy(),
            alpha=self.w.k.copy(),
            beta=self.w.K.copy(),
            cost=self.p.cost(us),
            terminal_error=float(np.abs(e).max()),
            status=status,
            message=message,
            iterations=list(self.history),
            solve_time=time.perf_counter() - self._t0,
            terminal_multiplier=np.asarray(lam, float).copy(),
        )

    def shortfall_message(self, xN: np.ndarray) -> str:
        """Which joints miss the goal and by how much (for an infeasible transfer)."""
        e = self.terminal_error_vec(xN)
        nv = self.dm.nv
        names = self.p.robot.joint_names
        units = self.p.robot.units()
        parts = []
        scale = max(np.abs(e).max(), 1e-300)
        for i in np.argsort(-np.maximum(np.abs(e[:nv]), np.abs(e[nv:]))):
            if max(abs(e[i]), abs(e[nv + i])) < 0.01 * scale:
                continue
            where = "short of" if _short(e[i], self.p, i) else "past"
            parts.append(
                f"joint {names[i]!r} ends {abs(e[i]):.4g} {units[i]} {where} its goal, "
                f"velocity off by {e[nv + i]:+.4g} {units[i]}/s"
            )
        return "; ".join(parts)


def _short(ei: float, p: TransferProblem, i: int) -> bool:
    """True when the joint stopped before its goal (moving towards it)."""
    if i >= p.q0.size or p.q0.size != p.q_end.size:
        return True
    direction = np.sign(p.q_end[i] - p.q0[i]) or 1.0
    return ei * direction < 0


class _BoxDdpSolver(_SolverBase):
    """Box-constrained DDP with an augmented Lagrangian on the terminal state."""

    def run(
        self, us0: np.ndarray, lam0: np.ndarray | None = None, mu0: float | None = None
    ) -> SolveResult:
        o, p, w, dm = self.o, self.p, self.w, self.dm
        ndx = dm.ndx
        R = p.R
        w.us[:] = us0
        self.rollout(w.us, 0.0, with_feedback=False)
        self.accept()
        penalty_only = o.terminal == "penalty"
        lam = np.zeros(ndx) if lam0 is None or penalty_only else np.array(lam0, float)
        mu = 2.0 * o.penalty if penalty_only else (o.mu0 if mu0 is None else float(mu0))
        reg = o.reg0
        e = self.terminal_error_vec(w.xs[-1])
        merit = p.cost(w.us) + lam @ e + 0.5 * mu * e @ e
        err_hist: list[float] = []  # max|e| at each multiplier update
        n_iter = 0
        Vx, Vxx = np.empty(ndx), np.empty((ndx, ndx))
        status, message = Status.ITERATION_LIMIT, ""
        least_squares = False  # set once the goal is found out of reach
        best = None  # (max|e|, xs, us, lam) of the best solved subproblem
        while True:
            # ---------------------------------------------------------- backward pass
            J = self.terminal_jacobian(w.xs[-1])
            if J is None:
                Vx[:] = lam + mu * e
                Vxx[:] = mu * np.eye(ndx)
            else:
                Vx[:] = J.T @ (lam + mu * e)
                Vxx[:] = mu * J.T @ J
            backward = _core.backward_pass if o.compiled else _backward_pass_numpy
            dV1, dV2, ok = backward(w.Fx, w.Fu, w.us, R, p.u_min, p.u_max, Vx, Vxx, reg, w.k, w.K)
            if not ok:
                reg = max(reg * 10, 1e-6)
                if reg > o.reg_max:
                    status = Status.STALLED
                    message = "backward pass failed at maximum regularisation"
                    break
                continue
            expected = -(dV1 + dV2)
            err = float(np.abs(e).max())
            if penalty_only or least_squares or err <= o.terminal_tol:
                solved = expected <= o.stationarity_tol * (1.0 + abs(merit))
            else:
                # Inexact subproblem: it is solved well enough once its remaining decrease
                # is small beside what the next multiplier update changes (~ mu |e|^2 / 2).
                # (A test relative to the merit would stop too early: after an update the
                # expected decrease is only ~ mu |e|^2 / 2, tiny beside L near the end.)
                solved = expected <= o.subproblem_tol * mu * float(e @ e)
            if solved:
                # subproblem solved: converged, or update the multiplier
                if penalty_only:
                    status = Status.CONVERGED
                    message = (
                        f"converged (penalty p = {o.penalty:g}): L = {p.cost(w.us):.10g}, "
                        f"max|x_N - x_end| = {err:.3g}"
                    )
                    break
                if err <= o.terminal_tol:
                    status = Status.CONVERGED
                    message = (
                        f"converged: L = {p.cost(w.us):.10g}, max|x_N - x_end| = {err:.2e}"
                    )
                    break
                err_hist.append(err)
                if least_squares:
                    status = Status.INFEASIBLE
                    break
                if best is None or err < best[0]:
                    best = (err, w.xs.copy(), w.us.copy(), lam.copy())
                stagnant = len(err_hist) >= 4 and err_hist[-1] > 0.99 * min(err_hist[-4:-1])
                if mu >= o.mu_max and stagnant and best[0] <= o.infeasible_tol:
                    # a floor of numerical precision, above the requested tolerance
                    status = Status.STALLED
                    message = f"terminal error stopped falling at {best[0]:.3g}"
                    break
                if mu >= o.mu_max and stagnant:
                    # The goal is out of reach: find the torques that get closest to it
                    # (min L + mu_max/2 |e|^2, no multiplier) and report those.
                    least_squares = True
                    lam = np.zeros(ndx)
                    merit = p.cost(w.us) + 0.5 * mu * e @ e
                    continue
                lam = lam + mu * e
                # The multiplier method converges linearly at the rate 1/(1 + mu sigma),
                # sigma the smallest eigenvalue of the reachability Gramian: raising mu at
                # every update makes that rate tend to 0, i.e. superlinear convergence.
                mu = min(mu * o.mu_growth, o.mu_max)
                merit = p.cost(w.us) + lam @ e + 0.5 * mu * e @ e
                continue
            if n_iter >= o.max_iter:
                status = Status.ITERATION_LIMIT
                break
            # ---------------------------------------------------------- forward pass
            n_iter += 1
            a = 1.0
            accepted = False
            while a >= o.min_step:
                with np.errstate(over="ignore", invalid="ignore"):
                    # a diverging trial gives a non-finite merit: rejected below
                    self.rollout(w.us, a, with_feedback=True)
                    e_t = self.terminal_error_vec(w.xs_t[-1])
                    merit_t = p.cost(w.us_t) + lam @ e_t + 0.5 * mu * e_t @ e_t
                if not np.isfinite(merit_t):
                    a *= 0.5
                    continue
                exp_a = -(a * dV1 + a * a * dV2)
                if merit - merit_t >= o.line_search_fraction * exp_a:
                    accepted = True
                    break
                a *= 0.5
            if accepted:
                decrease = merit - merit_t
                self.accept()
                e, merit = e_t, merit_t
                reg = max(reg / 10.0, 1e-12)
            else:
                decrease = 0.0
                reg = max(reg * 10.0, 1e-6)
            self.record(
                cost=p.cost(w.us), merit=merit, rho=a if accepted else 0.0, decrease=decrease,
                terminal_error=float(np.abs(e).max()), bound_violation=self.bound_violation(w.us),
                regularization=reg, penalty=mu, step=float(np.abs(w.k).max()),
                updates=len(err_hist),
            )
            if not accepted and reg > o.reg_max:
                status = Status.STALLED
                message = "line search failed at maximum regularisation"
                break
        xs, us = w.xs, w.us
        if status is Status.STALLED and best is not None:
            _, xs, us, lam = best
        if status is Status.INFEASIBLE:
            err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
            message = (
                f"infeasible: the torque bounds do not let the robot reach x_end in "
                f"{p.duration:g} s; smallest max|x_N - x_end| reached {err:.4g}: "
                + self.shortfall_message(xs[-1])
            )
        elif status is not Status.CONVERGED:
            err = float(np.abs(self.terminal_error_vec(xs[-1])).max())
            message = (
                f"{status.value} after {n_iter} iterations{': ' + message if message else ''}; "
                f"max|x_N - x_end| = {err:.3g} (tolerance {o.terminal_tol:g})"
            )
            saturated = np.isclose(us, p.u_min) | np.isclose(us, p.u_max)
            if err > o.infeasible_tol and saturated.mean(axis=0).max() > 0.5:
                j = int(saturated.mean(axis=0).argmax())
                message += (
                    f"; joint {p.robot.joint_names[j]!r} is at a torque bound "
                    f"{100 * saturated[:, j].mean():.0f} % of the time: the transfer may be "
                    f"infeasible in {p.duration:g} s ({self.shortfall_message(xs[-1])})"
                )
        return self.make_result(xs, us, status, message, lam)


class _PaperSolver(_SolverBase):
    """Bestaoui 1991, eqns 14-33: multipliers on bounds, penalty on the goal, frozen E."""

    def run(self, us0: np.ndarray) -> SolveResult:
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
            return (
                p.cost(us)
                + float(np.sum(v1 * (p.u_min - us)) + np.sum(v2 * (us - p.u_max)))
                + P * float(e @ e)
            )

        w.us[:] = us0
        self.rollout(w.us, 0.0, with_feedback=False, clip=False)
        w.swap()
        J_old = merit_of(w.us, w.xs[-1])
        self.record(
            cost=p.cost(w.us), merit=J_old, rho=1.0, decrease=float("nan"),
            terminal_error=float(np.abs(self.terminal_error_vec(w.xs[-1])).max()),
            bound_violation=self.bound_violation(w.us), regularization=0.0, penalty=P, step=0.0,
        )
        status, message = Status.ITERATION_LIMIT, ""
        c = np.empty(ndx)
        Q = np.empty((ndx, ndx))
        for _ in range(o.max_iter):
            # backward run, eqns 18-30
            e = self.terminal_error_vec(w.xs[-1])
            c[:] = 2.0 * P * e
            Q[:] = 2.0 * P * np.eye(ndx)
            for k in range(N - 1, -1, -1):
                G = w.Fu[k]  # T [0; D^-1(q^k)] for Euler
                u = w.us[k]
                GQ = G.T @ Q
                Quu = R + GQ @ G
                Qu = R @ u + G.T @ c - v1[k] + v2[k]
                Qux = GQ @ E
                sol = np.linalg.solve(Quu, np.column_stack([Qu, Qux]))
                alpha, beta = -sol[:, 0], -sol[:, 1:]
                w.k[k], w.K[k] = alpha, beta
                c[:] = E.T @ c + beta.T @ Qu
                Q[:] = E.T @ Q @ E + beta.T @ Qux
                Q[:] = 0.5 * (Q + Q.T)
            # forward run with rho halving, eqns 31-33
            rho = 1.0
            while True:
                self.rollout(w.us, rho, with_feedback=True, clip=False)
                J_new = merit_of(w.us_t, w.xs_t[-1])
                if J_new - J_old < o.paper_c * rho or rho < 1e-6:
                    break
                rho *= 0.5
            if J_new - J_old >= o.paper_c * rho:
                if J_new - J_old <= o.paper_tol * abs(J_old):
                    status = Status.CONVERGED  # no step changes J beyond the tolerance
                else:
                    status = Status.STALLED
                    message = "no decrease of J even at rho < 1e-6"
                break
            w.swap()
            decrease = J_old - J_new
            # projected-gradient update of the multipliers (step 1: the Hessian in u is R)
            np.maximum(0.0, v1 + (p.u_min - w.us), out=v1)
            np.maximum(0.0, v2 + (w.us - p.u_max), out=v2)
            J_upd = merit_of(w.us, w.xs[-1])
            self.record(
                cost=p.cost(w.us), merit=J_new, rho=rho, decrease=decrease,
                terminal_error=float(np.abs(self.terminal_error_vec(w.xs[-1])).max()),
                bound_violation=self.bound_violation(w.us), regularization=0.0, penalty=P,
                step=float(np.abs(w.k).max()),
            )
            tol = o.paper_tol * abs(J_new)
            if decrease <= tol and abs(J_upd - J_new) <= tol:
                status = Status.CONVERGED
                break
            J_old = J_upd
        err = float(np.abs(self.terminal_error_vec(w.xs[-1])).max())
        viol = self.bound_violation(w.us)
        base = (
            f"paper method {status.value} after {len(self.history) - 1} iterations: "
            f"L = {p.cost(w.us):.10g}, max|x_N - x_end| = {err:.3g} with penalty p = {P:g}, "
            f"largest bound violation {viol:.3g}"
        )
        message = base + (f" ({message})" if message else "")
        return self.make_result(w.xs, w.us, status, message, np.zeros(ndx))
