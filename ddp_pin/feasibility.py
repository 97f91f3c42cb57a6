"""A second search for the goal inside the torque bounds, before a transfer is called infeasible.

The default solver's evidence of infeasibility is its least-squares phase: DDP on the
goal error at the ceiling penalty, which ends at a local minimum. On tight-bound chains
that is weak evidence: on 92 infeasible verdicts of session 11's fuzz one was wrong
(SciPy reached the goal to 2e-13 inside the bounds), and on 17 an independent search
ended less than half as far from the goal. So before the verdict the solver runs
`nearest_to_goal`: SciPy's trust-region reflective least squares
(``scipy.optimize.least_squares(method="trf")``, bounds on every torque) on the single
shooting goal error and path-limit excursions, in the phase's own metric (the energy
metric ``W^-1``), from the phase's end and from the solve's start. Where it reaches the
goal, the solve goes on from there; where not, its end is the evidence, if nearer.

TRF stops far from a goal whose bounds are active along most of the path: on a
finger_edu transfer at 0.41 of its free optimum's torques it ended 1.2 from the goal after
its 30 evaluations (0.22 after 300), and the solve was reported infeasible, while SLSQP on
the same residual's square, from the same start, reached the goal to 6e-14 in 75
iterations (1.8 s). So on small problems (`SLSQP_MAX_SIZE` torques) SLSQP continues from
the nearest end TRF found before the verdict.

Single shooting, so the Jacobian of the states in the torques comes from one forward
sweep of the step Jacobians (`DiscreteModel.linearize`); the torques are scaled by half
each bound range (unit-free).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.optimize
import threadpoolctl

from . import _core
from .dynamics import DiscreteModel
from .problem import TransferProblem

#: residual evaluations (each a rollout; most also a linearisation) per start at most
MAX_EVALUATIONS = 30
#: SLSQP iterations at most after TRF has not reached the goal from any start
SLSQP_MAX_ITER = 150
#: the most torques (N nv) for which SLSQP runs (its dense QP grows as their cube)
SLSQP_MAX_SIZE = 300


class _GoalResidual:
    """The goal error and the path limits' excursions in a metric, as functions of u.

    ``r(u) = [C' (x_N (-) x_end), w_j exc_kj]`` with ``C C' = M`` the metric (2nv, 2nv),
    ``w_j = sqrt(M_ii)`` of entry j's tangent index i, and ``exc_kj`` its excursion past
    its bounds at knot k = 1..N (signed, 0 inside): shape (2nv + N nb,); so ``|r|^2 =
    e' M e + sum_kj M_ii exc_kj^2``. The Jacobian (same rows, N nv columns) by one forward
    sweep of the state sensitivities ``S_k+1 = Fx_k S_k + [.. Fu_k ..]``. The last
    rollout is kept.
    """

    def __init__(
        self,
        problem: TransferProblem,
        dm: DiscreteModel,
        error: Callable[[np.ndarray], np.ndarray],
        error_jacobian: Callable[[np.ndarray], np.ndarray | None],
        metric: np.ndarray,
    ):
        self.p, self.dm, self.error, self.error_jacobian = problem, dm, error, error_jacobian
        try:
            self.Ct = np.linalg.cholesky(metric).T
        except np.linalg.LinAlgError:  # positive definite, but too badly conditioned
            lam, V = np.linalg.eigh(metric)
            self.Ct = (V * np.sqrt(np.maximum(lam, 0.0))).T
        self.b = problem.path_bounds
        self.wb = np.sqrt(np.diag(metric)[self.b.it])
        self.shape = (problem.N, dm.nv)
        self.rows = dm.ndx + problem.N * self.b.it.size
        self.Fx = np.zeros((problem.N, dm.ndx, dm.ndx))
        self.Fu = np.zeros((problem.N, dm.ndx, dm.nv))
        self._u: np.ndarray | None = None
        self.xs = np.zeros((problem.N + 1, dm.nx))

    def rollout(self, u_flat: np.ndarray) -> np.ndarray:
        """The states of the torques u_flat (N nv,) from x0 (cached for the last u)."""
        if self._u is None or not np.array_equal(u_flat, self._u):
            with np.errstate(all="ignore"):
                self.xs = self.dm.rollout(self.p.x0, u_flat.reshape(self.shape))
            self._u = u_flat.copy()
        return self.xs

    def excursions(self, xs: np.ndarray) -> np.ndarray:
        """Signed excursions of the bounded entries at knots 1..N past their bounds (N, nb)."""
        z = xs[1:, self.b.ix]
        return np.where(z > self.b.upper, z - self.b.upper, 0.0) + np.where(
            z < self.b.lower, z - self.b.lower, 0.0
        )

    def __call__(self, u_flat: np.ndarray) -> np.ndarray:
        xs = self.rollout(u_flat)
        if not np.all(np.isfinite(xs)):
            return np.full(self.rows, np.nan)  # TRF then shrinks its trust region
        exc = self.excursions(xs) * self.wb
        return np.concatenate([self.Ct @ self.error(xs[-1]), exc.ravel()])

    def distance(self, u_flat: np.ndarray) -> float:
        """``max(max |x_N (-) x_end|, the largest excursion past a path limit)`` (inf if none)."""
        xs = self.rollout(u_flat)
        if not np.all(np.isfinite(xs)):
            return np.inf
        return max(_core.abs_max(self.error(xs[-1])), _core.abs_max(self.excursions(xs)))

    def jacobian(self, u_flat: np.ndarray) -> np.ndarray:
        xs = self.rollout(u_flat)
        self.dm.linearize(xs, u_flat.reshape(self.shape), self.Fx, self.Fu)
        N, nv = self.shape
        ndx, nb = self.dm.ndx, self.b.it.size
        J = np.zeros((self.rows, N * nv))
        S = np.zeros((ndx, N * nv))  # d x_k / d u (tangent)
        outside = self.excursions(xs) != 0.0
        for k in range(N):
            c = k * nv
            S[:, :c] = self.Fx[k] @ S[:, :c]
            S[:, c : c + nv] = self.Fu[k]
            rows = ndx + k * nb + np.flatnonzero(outside[k])
            J[rows, : c + nv] = S[self.b.it[outside[k]], : c + nv] * self.wb[outside[k], None]
        Je = self.error_jacobian(xs[-1])
        J[:ndx] = self.Ct @ (S if Je is None else Je @ S)
        return J


def nearest_to_goal(
    problem: TransferProblem,
    dm: DiscreteModel,
    starts: Sequence[np.ndarray],
    error: Callable[[np.ndarray], np.ndarray],
    error_jacobian: Callable[[np.ndarray], np.ndarray | None],
    metric: np.ndarray,
    goal: float,
) -> tuple[np.ndarray, float, float] | None:
    """The torques inside the bounds whose rollout ends nearest x_end, by SciPy's TRF.

    ``starts``: torque sequences (N, nv) to start from (clipped to the bounds); ``error``
    the goal error ``x_N (-) x_end`` (2nv,) of a final state, ``error_jacobian`` its
    Jacobian in x_N (None for the identity); ``metric`` (2nv, 2nv, positive definite) the
    metric of the distance minimised (`_GoalResidual`: the goal error and the path
    limits' excursions); ``goal``: the distance ``max(max |x_N (-) x_end|, the largest
    excursion)`` at which a start's search stops, the goal met. Returns ``(us, distance,
    |r|)`` of the end found with the least ``|r|`` (the first at the goal), or None when
    no start has a finite rollout or a torque's bounds are equal (no search).
    """
    lo = np.broadcast_to(problem.u_min, (problem.N, dm.nv)).ravel()
    hi = np.broadcast_to(problem.u_max, (problem.N, dm.nv)).ravel()
    if not np.all(hi > lo):
        return None  # a torque held fixed (u_min = u_max): SciPy needs open boxes
    scale = 0.5 * (hi - lo)  # the problem's bounds are finite
    residual = _GoalResidual(problem, dm, error, error_jacobian, metric)
    # one BLAS thread for the trust-region SVDs: on these sizes (a few hundred columns) a
    # second thread gains nothing, and beside other busy processes multithreaded OpenBLAS
    # took 16-60 times longer (1.46 s against 0.09 s for one SVD of 474 x 234, measured
    # on 2 cores with three other processes running)
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        return _search(residual, starts, lo, hi, scale, goal)


def _search(
    residual: _GoalResidual,
    starts: Sequence[np.ndarray],
    lo: np.ndarray,
    hi: np.ndarray,
    scale: np.ndarray,
    goal: float,
) -> tuple[np.ndarray, float, float] | None:
    """`nearest_to_goal`'s loop over the starts (its arguments flattened, in N nv)."""

    def at_goal(u_flat: np.ndarray) -> None:
        if residual.distance(u_flat) <= goal:
            raise StopIteration  # SciPy >= 1.16: the search returns here

    best: tuple[np.ndarray, float, float] | None = None
    for start in starts:
        u0 = np.clip(np.asarray(start, float).ravel(), lo, hi)
        if not np.all(np.isfinite(residual(u0))):
            continue
        fit = scipy.optimize.least_squares(
            residual,
            u0,
            jac=residual.jacobian,
            bounds=(lo, hi),
            method="trf",
            x_scale=scale,
            # SVD of the Jacobian while small; LSMR past 2e5 entries (7 joints, N = 100)
            tr_solver="exact" if residual.rows * u0.size <= 200_000 else "lsmr",
            # a local minimum when the squared distance changes by 1e-10 of itself
            ftol=1e-10,
            xtol=1e-12,
            gtol=1e-12,
            max_nfev=MAX_EVALUATIONS,
            callback=at_goal,
        )
        u_end = np.clip(fit.x, lo, hi)
        r = residual(u_end)
        if not np.all(np.isfinite(r)):
            continue
        found = (u_end.reshape(residual.shape), residual.distance(u_end), float(np.linalg.norm(r)))
        if found[1] <= goal:
            return found
        if best is None or found[2] < best[2]:
            best = found
    if best is not None and best[0].size <= SLSQP_MAX_SIZE:
        # in the plain metric: the question is only whether the goal is reached (in the
        # energy metric, whose eigenvalues were 4e-4 .. 0.07 there, SLSQP stopped at its
        # iteration limit 1e-2 from the goal)
        plain = _GoalResidual(
            residual.p,
            residual.dm,
            residual.error,
            residual.error_jacobian,
            np.eye(residual.dm.ndx),
        )
        polished = _slsqp(plain, best[0].ravel(), lo, hi, scale)
        if polished is not None and polished[1] <= goal:
            u_end = polished[0]
            return u_end, polished[1], float(np.linalg.norm(residual(u_end.ravel())))
    return best


def _slsqp(
    residual: _GoalResidual, u0: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray
) -> tuple[np.ndarray, float, float] | None:
    """SLSQP on ``1/2 |r(u)|^2`` inside the bounds from u0 (torques scaled by ``scale``)."""

    def f(z: np.ndarray) -> float:
        r = residual(z * scale)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial: inf
            value = 0.5 * float(r @ r)
        return value if np.isfinite(value) else np.inf

    def g(z: np.ndarray) -> np.ndarray:
        u = z * scale
        with np.errstate(over="ignore", invalid="ignore"):
            return (residual(u) @ residual.jacobian(u)) * scale

    fit = scipy.optimize.minimize(
        f,
        u0 / scale,
        jac=g,
        bounds=scipy.optimize.Bounds(lo / scale, hi / scale),
        method="SLSQP",
        options={"maxiter": SLSQP_MAX_ITER, "ftol": 1e-30},
    )
    u_end = np.clip(fit.x * scale, lo, hi)
    r = residual(u_end)
    if not np.all(np.isfinite(r)):
        return None
    return u_end.reshape(residual.shape), residual.distance(u_end), float(np.linalg.norm(r))
