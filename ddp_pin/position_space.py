"""The transfer solved with the knots' positions as unknowns: the fallback, or a first phase.

Both Euler steps are invertible. Given the configurations of the knots, the velocities
are their differences over ``T`` and each step's torque is inverse dynamics:

- semi-implicit Euler: ``q'_k = (q_k (-) q_{k-1}) / T``, ``u_k = rnea(q_k, q'_k, (q'_{k+1} -
  q'_k) / T)``;
- explicit Euler: ``q'_k = (q_{k+1} (-) q_k) / T``, the same ``u_k``;

with the joint damping, when there is some, ``+ d q'_{k+1}`` (both steps take it
implicitly: ``rnea`` of the model with ``T d`` in its armature, plus ``d q'_k``). The
boundary states fix two knots at each end (``q_0``, ``q_N`` and the one set by ``q'_0``
or ``q'_N``), so the problem is

    min over q_1..q_{N-2} (semi-implicit; q_2..q_{N-1} explicit):  L = 1/2 sum_k u_k' R u_k
    s.t.  u_min <= u_k <= u_max,  the path limits on q_k and q'_k

with ``x_N = x_end`` met by construction: no terminal constraint, and no propagation of
the dynamics along the horizon. This is the inverse-dynamics transcription (Ferrolho et
al., "Inverse dynamics vs. forward dynamics in direct transcription formulations for
trajectory optimization", ICRA 2021): the same discrete problem as the torque-space DDP,
whose unknowns are the torques, but without its hypersensitivity. On the gravity-unstable
arms of issue 10 the torque-space solve crawls where the goal's response to the light
wrists is this curved (`docs/findings.md`); here the wrists' positions are unknowns of
their own, each felt only by the three torques it enters.

The method (`solve_position_space`): a primal-dual interior point after IPOPT (Waechter
and Biegler, "On the implementation of an interior-point filter line-search algorithm",
2006). The bounds are scaled inequalities ``c >= 0`` (`_Bounds`) with slacks and
multipliers; each iteration takes the Newton step of the barrier problem's KKT
conditions, the slacks and multipliers eliminated: a block-banded system (each knot
couples to the two on either side) with the second derivatives of inverse dynamics
weighted by the Lagrangian's gradient in u (forward differences of the compiled RNEA
derivatives of `ddp_pin._inverse_dynamics`, batched over the knots; Pinocchio's
`computeRNEADerivatives` for a model those kernels do not cover), factorised by
`scipy.linalg.cholesky_banded` with the least damping that makes it positive definite.
The fraction to the boundary keeps slacks and multipliers positive, a filter line search
accepts the step, and the barrier parameter falls by IPOPT's rule. Every constant is
relative: the objective scaled by the start's gradient, the bounds by their ranges, the
unknowns by the joints' moves. `ddp_pin.solver` runs it after a box DDP cut short
(`SolverOptions.position_space_fallback`) or first (`SolverOptions.position_space`).

Works on models whose joints are all one-dimensional (revolute, prismatic, continuous:
the tangent displacement from ``q0`` then adds). It does not apply
(RK4, whose step is not invertible; a penalty on the terminal state; ``N < 3``): `applies`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np
import pinocchio as pin
import scipy.linalg
import scipy.sparse
import threadpoolctl

from ._inverse_dynamics import _f64, compiled_inverse_dynamics
from ._newton_band import newton_band
from .dynamics import announce_compile
from .problem import TransferProblem

#: the barrier parameter: first value, lowest value (scaled objective units)
MU0, MU_MIN = 0.1, 1e-10
#: its decrease once its subproblem is solved to KAPPA_EPS mu: to min(KAPPA_MU mu, mu^THETA_MU)
KAPPA_EPS, KAPPA_MU, THETA_MU = 10.0, 0.2, 1.5
#: the objective's scale: the start's largest gradient entry (in the joints' scales) becomes
OBJECTIVE_GRADIENT = 100.0
#: slacks start at least PUSH inside their bound (relative to its scale), multipliers at Z0
PUSH, Z0 = 1e-2, 1.0
#: from given states within the bounds (a warm start, to WARM_VIOLATION of a bound's
#: scale), the barrier parameter starts at WARM_MU0: MU0 would push a path that is
#: nearly optimal well inside its bounds first (docs/findings.md#warm-starts-of-the-interior-point)
WARM_MU0, WARM_VIOLATION = 1e-3, 1e-6
#: converged: stationarity (scaled objective per joint scale), the sides' residual,
#: complementarity
DUAL_TOL, PRIMAL_TOL, COMPL_TOL = 1e-8, 1e-10, 1e-9
#: fraction to the boundary: at least TAU_MIN; the multipliers within KAPPA_SIGMA of mu / s
TAU_MIN, KAPPA_SIGMA = 0.99, 1e10
#: the filter: margins, the switching condition's exponents, Armijo's constant, halvings
GAMMA_THETA, GAMMA_PHI, S_PHI, S_THETA, ETA_ARMIJO = 1e-5, 1e-8, 2.3, 1.1, 1e-4
LINE_SEARCH_STEPS = 40
#: damping of an indefinite Newton system (relative to the mean Gauss-Newton curvature):
#: first value, growth, limit; after a failed line search at least FAILED_SEARCH_DELTA
DELTA_FIRST, DELTA_GROWTH, DELTA_MAX, FAILED_SEARCH_DELTA = 1e-14, 8.0, 1e10, 1e-8
#: a predicted change of the merit below this fraction of it is not checked against it
UNMEASURABLE = 1e-10
#: an undamped Newton step below this fraction of every unknown (or of its joint's move,
#: if larger): stationary to rounding
STEP_TOL = 1e-12


@dataclasses.dataclass
class PositionSpaceResult:
    """What the position-space phase found.

    Attributes:
        converged: stationary to `DUAL_TOL`, the sides' residual below `PRIMAL_TOL` and
            complementarity below `COMPL_TOL` (or an undamped Newton step below
            `STEP_TOL` of every joint's move).
        x: states (q, q') of the knots, shape (N+1, nq+nv); ``x_N = x_end`` exactly.
        u: inverse-dynamics torques, shape (N, nv), clipped to the bounds.
        cost: L(u) = 1/2 sum u' R u.
        iterations: interior-point iterations taken.
        dual_residual: the last stationarity measure (unit-free).
        violation: the largest relative bound excess before clipping.
        log: per iteration, a rejected one (no step passed the line search) included:
            (iteration, cost, merit and its decrease, the step length taken (0: rejected),
            the largest step [rad or m], largest torque excess over its bounds after it [N
            or N m], the dual residual before it, the barrier parameter, damping, barrier
            decreases).
        message: why it stopped.
        active_limits: the path bounds the states touch, as `SolveResult.active_limits`.
        derivatives_path: ``"compiled"`` (`ddp_pin._inverse_dynamics`) or ``"pinocchio"``.
    """

    converged: bool
    x: np.ndarray
    u: np.ndarray
    cost: float
    iterations: int
    dual_residual: float
    violation: float
    log: list
    message: str
    active_limits: list = dataclasses.field(default_factory=list)
    derivatives_path: str = "pinocchio"


def applies(problem: TransferProblem) -> bool:
    """Whether the phase can solve ``problem`` (Euler steps, 1-dof joints, N >= 3, exact goal)."""
    return why_not(problem) is None


def why_not(problem: TransferProblem, penalty: bool = False) -> str | None:
    """Why the phase cannot solve ``problem``, as "rk4 steps" and the like; None if it can.

    ``penalty``: the solve has a terminal penalty whatever the problem says (the options'
    ``terminal="penalty"``).
    """
    m = problem.robot.model
    if problem.integrator not in ("euler", "semi-implicit"):
        return f"{problem.integrator} steps (the transcription needs an Euler step)"
    if penalty or problem.terminal_penalty is not None:
        return "a terminal penalty (the transcription meets x_N exactly)"
    if problem.N < 3:
        return f"N = {problem.N} periods (it needs 3 or more)"
    several = [m.names[j] for j in range(1, m.njoints) if m.joints[j].nv != 1]
    if several:
        return f"joints of several degrees of freedom ({', '.join(several)})"
    return None


class _Transcription:
    """The map from the free knots' displacements to velocities, accelerations and torques.

    ``theta`` (N+1, nv): the tangent displacement of each knot from ``q0``. ``v = Dv theta
    + cv`` (N+1 knots), ``a = Da theta + ca`` (N steps), with ``Dv``, ``Da`` acting on the
    knot index (the same for every joint).
    """

    def __init__(self, problem: TransferProblem, delta: np.ndarray | None = None):
        self.problem = problem
        dm = problem.model
        self.pin_model = dm.dynamics_model
        self.data = self.pin_model.createData()
        self.damping = None if dm.damping is None else np.asarray(dm.damping, float)
        # the compiled inverse dynamics, batched over the knots (`ddp_pin._inverse_dynamics`:
        # the model's compiled arrays, or the dynamics model's own); None, a joint the
        # kernels do not cover: Pinocchio, knot by knot
        self.inverse_dynamics = compiled_inverse_dynamics(
            dm.compiled_model, self.pin_model, self.damping
        )
        #: whether `kinematics`, `torques`, `jacobians` and `weighted_hessians` run compiled
        self.compiled: bool = self.inverse_dynamics is not None
        N, nv, T = problem.N, dm.nv, problem.dt
        self.N, self.nv, self.T = N, nv, T
        if delta is None:  # the goal's displacement: a continuous joint's shortest turn
            delta = dm.difference_q(problem.q0, problem.q_end)
        theta_fixed = np.full((N + 1, nv), np.nan)
        theta_fixed[0] = 0.0
        theta_fixed[N] = delta
        Dv = scipy.sparse.lil_matrix((N + 1, N + 1))
        cv = np.zeros((N + 1, nv))
        if problem.integrator == "semi-implicit":
            cv[0] = problem.v0
            for k in range(1, N + 1):
                Dv[k, k], Dv[k, k - 1] = 1 / T, -1 / T
            theta_fixed[N - 1] = delta - T * problem.v_end
        else:  # explicit Euler: q_{k+1} = q_k (+) T q'_k
            for k in range(N):
                Dv[k, k + 1], Dv[k, k] = 1 / T, -1 / T
            cv[N] = problem.v_end
            theta_fixed[1] = T * problem.v0
        # sparse: a long horizon's N x N maps would not fit (N = 10^4: 800 MB each)
        self.Dv, self.cv = Dv.tocsr(), cv
        self.Da = ((self.Dv[1:] - self.Dv[:-1]) / T).tocsr()
        self.ca = (cv[1:] - cv[:-1]) / T
        self.fixed = np.isfinite(theta_fixed[:, 0])
        self.theta_fixed = np.where(np.isfinite(theta_fixed), theta_fixed, 0.0)
        self.free = np.flatnonzero(~self.fixed)  # the free knots
        # z_k = (q_k, v_k, a_k) of step k = 0..N-1 as rows over the knots' theta:
        # coefficient of knot j in q_k, v_k, a_k
        self.Lq = scipy.sparse.eye(N, N + 1, format="csr")
        self.Lv = self.Dv[:N]
        self.La = self.Da

    def theta(self, y: np.ndarray) -> np.ndarray:
        """All knots' displacements (N+1, nv) from the free ones ``y`` (n_free, nv)."""
        th = self.theta_fixed.copy()
        th[self.free] = y
        return th

    def kinematics(self, th: np.ndarray):
        """Configurations (N+1, nq), velocities (N+1, nv), accelerations (N, nv)."""
        q0 = self.problem.q0
        if self.compiled and self.inverse_dynamics is not None:
            qs = self.inverse_dynamics.integrate(q0, th)
        else:
            qs = np.array([pin.integrate(self.pin_model, q0, t) for t in th])
        vs = self.Dv @ th + self.cv
        acc = self.Da @ th + self.ca
        return qs, vs, acc

    def torques(self, qs, vs, acc) -> np.ndarray:
        """Inverse dynamics of every step, (N, nv).

        With damping ``d`` the model's ``rnea`` has ``T d`` in its armature, so
        ``rnea + d q'_k`` is ``M a + b + d q'_{k+1}``: the implicit damping of both steps.
        """
        if self.compiled and self.inverse_dynamics is not None:
            return self.inverse_dynamics.torques(qs, vs[: self.N], acc)
        m, d = self.pin_model, self.data
        us = np.array([pin.rnea(m, d, qs[k], vs[k], acc[k]) for k in range(self.N)])
        if self.damping is not None:
            us += self.damping * vs[:-1]
        return us

    def jacobians(self, qs, vs, acc):
        """Jacobians of u_k over (q_k, v_k, a_k): three arrays (N, nv, nv)."""
        if self.compiled and self.inverse_dynamics is not None:
            _, Gq, Gv, Ga = self.inverse_dynamics.jacobians(qs, vs[: self.N], acc)
            return Gq, Gv, Ga
        m, d = self.pin_model, self.data
        N, nv = self.N, self.nv
        Gq, Gv, Ga = np.empty((N, nv, nv)), np.empty((N, nv, nv)), np.empty((N, nv, nv))
        for k in range(N):
            dq, dv, da = pin.computeRNEADerivatives(m, d, qs[k], vs[k], acc[k])
            Gq[k], Gv[k] = dq, dv
            Ga[k] = _symmetric(da)
        if self.damping is not None:
            Gv += np.diag(self.damping)  # (T d in the armature: inside Ga already)
        return Gq, Gv, Ga

    def weighted_hessians(self, qs, vs, acc, w: np.ndarray) -> np.ndarray:
        """Hessian of ``w_k' u_k`` over z_k = (q_k, v_k, a_k), shape (N, 3nv, 3nv).

        Differences of the gradient ``(Gq' w, Gv' w, Ga' w)``: forward along q (step
        ``eps^(1/2)``); along v, one forward difference of the v-rows (``Gv`` is linear
        in v: exact but for rounding, at the velocity's scale), the q-rows from the
        q-columns. u is affine in a (and M does not depend on v); the damping is linear
        and adds nothing. As `ddp_pin._inverse_dynamics.weighted_hessians_batch`.
        """
        if self.compiled and self.inverse_dynamics is not None:
            return self.inverse_dynamics.weighted_hessians(qs, vs[: self.N], acc, w)
        m, d = self.pin_model, self.data
        N, nv = self.N, self.nv
        H = np.zeros((N, 3 * nv, 3 * nv))
        scale_v = np.maximum(np.abs(vs[:N]).max(axis=0), 1.0)
        eps = np.finfo(float).eps ** (1 / 2)

        def gradient(qq, vv, k):
            dq, dv, da = pin.computeRNEADerivatives(m, d, qq, vv, acc[k])
            return np.concatenate([dq.T @ w[k], dv.T @ w[k], _symmetric(da) @ w[k]])

        for k in range(N):
            q, v = qs[k], vs[k]
            Hk = H[k]
            g0 = gradient(q, v, k)
            for i in range(nv):
                dz = np.zeros(nv)
                dz[i] = eps
                Hk[:, i] = (gradient(pin.integrate(m, q, dz), v, k) - g0) / eps
            for i in range(nv):
                vv = v.copy()
                vv[i] += scale_v[i]
                Hk[nv : 2 * nv, nv + i] = (gradient(q, vv, k)[nv : 2 * nv] - g0[nv : 2 * nv]) / (
                    scale_v[i]
                )
            Hk[:nv, nv : 2 * nv] = Hk[nv : 2 * nv, :nv].T
            # the a-columns by symmetry (d2u/da2 = 0, d2u/dv da = 0)
            Hk[:, 2 * nv :] = 0.0
            Hk[: 2 * nv, 2 * nv :] = Hk[2 * nv :, : 2 * nv].T
            H[k] = 0.5 * (Hk + Hk.T)
        return H


class _Bounds:
    """The torque bounds and path limits as scaled inequalities ``c >= 0``, per step.

    Four sides, each (N, m) over the steps k = 0..N-1 and masked where the bound is
    infinite: ``(u_max - u_k) / s_u``, ``(u_k - u_min) / s_u``, ``(q_hi - z_k) / s_l``,
    ``(z_k - q_lo) / s_l``, with ``z_k`` the limited entries (a position ``q_k`` or a velocity
    ``q'_k``; the fixed knots are the problem's own feasible states), ``s_u`` the torque
    range [N m] and ``s_l`` the joint's move [rad or m] (over the duration, a velocity).
    Also the free knots' maps to z_k = (q_k, v_k, a_k) and the gradient over the knots.
    """

    def __init__(self, problem: TransferProblem, tr: _Transcription):
        self.p, self.tr = problem, tr
        nv, N = tr.nv, tr.N
        self.R = np.asarray(problem.R, float)
        self.u_lo, self.u_hi = np.asarray(problem.u_min, float), np.asarray(problem.u_max, float)
        rng = self.u_hi - self.u_lo  # inf for a torque bounded on one side or none
        one_side = np.maximum(
            np.abs(np.where(np.isfinite(self.u_hi), self.u_hi, 0.0)),
            np.abs(np.where(np.isfinite(self.u_lo), self.u_lo, 0.0)),
        )
        self.u_scale = np.where(np.isfinite(rng), rng, one_side)
        self.u_scale = np.where(self.u_scale > 0, self.u_scale, 1.0)
        move = problem.joint_scales  # [rad or m] per joint
        self.y_scale = np.tile(move, (tr.free.size, 1))
        pb = problem.path_bounds
        self.labels = pb.labels
        self.velocity = np.asarray(pb.it) >= nv  # a velocity limit, else a position limit
        self.joint = np.asarray(pb.it, int) % nv
        # a position limit is felt in theta: q = q0 + theta (1-dof joints)
        ix = np.where(self.velocity, 0, np.asarray(pb.ix, int))  # a velocity's entry unused
        off = np.where(self.velocity, 0.0, problem.q0[ix] if ix.size else 0.0)
        self.lim_lo, self.lim_hi = np.asarray(pb.lower) - off, np.asarray(pb.upper) - off
        self.lim_scale = np.where(
            self.velocity, move[self.joint] / problem.duration, move[self.joint]
        )
        self.nl = self.joint.size
        self.masks = [
            np.broadcast_to(np.isfinite(self.u_hi), (N, nv)).copy(),
            np.broadcast_to(np.isfinite(self.u_lo), (N, nv)).copy(),
            np.broadcast_to(np.isfinite(self.lim_hi), (N, self.nl)).copy(),
            np.broadcast_to(np.isfinite(self.lim_lo), (N, self.nl)).copy(),
        ]
        # z_k's dependence on the free knots
        self.Lq, self.Lv, self.La = (Lz[:, tr.free].tocsr() for Lz in (tr.Lq, tr.Lv, tr.La))
        self.windows = _windows(self.Lq, self.Lv, self.La)
        self._transposed = (self.Lq.T, self.Lv.T, self.La.T)  # (a transpose per call: 7 %)

    def limited(self, th: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """The limited entries at steps 0..N-1, (N, n_lim)."""
        N = self.tr.N
        return np.where(self.velocity, vs[:N][:, self.joint], th[:N][:, self.joint])

    def values(self, us: np.ndarray, zl: np.ndarray) -> list[np.ndarray]:
        """The four sides' ``c`` (0 where masked)."""
        with np.errstate(invalid="ignore"):  # inf - inf where a side is masked
            c = [
                (self.u_hi - us) / self.u_scale,
                (us - self.u_lo) / self.u_scale,
                (self.lim_hi - zl) / self.lim_scale,
                (zl - self.lim_lo) / self.lim_scale,
            ]
        return [np.where(m, ci, 0.0) for ci, m in zip(c, self.masks)]

    def weights(self, v: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """d(sum v c)/du (N, nv) and d/dz_l (N, n_lim) for weights v on the four sides."""
        du = (v[1] - v[0]) / self.u_scale
        dl = (v[3] - v[2]) / self.lim_scale
        return du, dl

    def change(self, dus: np.ndarray, dzl: np.ndarray) -> list[np.ndarray]:
        """The sides' change for a change of the torques (N, nv) and limited entries."""
        cu, cl = dus / self.u_scale, dzl / self.lim_scale
        return [np.where(m, c, 0.0) for c, m in zip((-cu, cu, -cl, cl), self.masks)]

    def gradient(self, G: tuple, du: np.ndarray, dl: np.ndarray) -> np.ndarray:
        """Over the free knots (n_free, nv), from the Jacobians G = (Gq, Gv, Ga)."""
        gq, gv, ga = (np.einsum("kji,kj->ki", g, du) for g in G)
        for idx in range(self.nl):
            (gv if self.velocity[idx] else gq)[:, self.joint[idx]] += dl[:, idx]
        LqT, LvT, LaT = self._transposed
        return LqT @ gq + LvT @ gv + LaT @ ga

    def linear_change(self, G: tuple, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The torques' and the limited entries' first-order change along dy (n_free, nv)."""
        dq, dv, da = self.Lq @ dy, self.Lv @ dy, self.La @ dy
        Gq, Gv, Ga = G
        dus = (
            np.einsum("kij,kj->ki", Gq, dq)
            + np.einsum("kij,kj->ki", Gv, dv)
            + np.einsum("kij,kj->ki", Ga, da)
        )
        return dus, np.where(self.velocity, dv[:, self.joint], dq[:, self.joint])

    def hessian(self, state, G: tuple, w: np.ndarray, W: np.ndarray, wl: np.ndarray):
        """Newton's Hessian over the free knots, upper banded, and Gauss-Newton's diagonal.

        ``w`` (N, nv): the weights of the torques' second derivatives (the Lagrangian's
        gradient in u); ``W`` (N, nv, nv) the torques' Gauss-Newton weight; ``wl`` (N,
        n_lim) the limited entries' (all in the scaled objective's units).
        """
        tr, nv = self.tr, self.tr.nv
        Hz = tr.weighted_hessians(state[1], state[2], state[3], w)
        extra = np.zeros((tr.N, 3 * nv))  # the limited entries' weights, on z_k's diagonal
        for idx in range(self.nl):
            extra[:, self.joint[idx] + (nv if self.velocity[idx] else 0)] += wl[:, idx]
        nf = tr.free.size
        ab, gn_diagonal = np.empty((3 * nv, nf * nv)), np.empty(nf * nv)
        start, C = self.windows
        Gq, Gv, Ga = (_f64(g) for g in G)
        newton_band(Hz, Gq, Gv, Ga, _f64(W), extra, start, C, nf, ab, gn_diagonal)
        return ab, gn_diagonal

    def violation(self, us: np.ndarray, zl: np.ndarray) -> float:
        """Largest bound excess, relative: torques over their scale, limits over the move."""
        return float(max(0.0, *(float(np.max(-c, initial=0.0)) for c in self.values(us, zl))))

    def active_limits(self, zl: np.ndarray, z: list[np.ndarray], s: list[np.ndarray], unit):
        """The path bounds the states touch, as `SolveResult.active_limits`.

        A limit is active at a knot where its multiplier exceeds its slack (both scaled);
        ``unit`` turns a scaled multiplier into energy per unit of the limit.
        """
        out = []
        bounds = self.p.path_bounds
        for b in range(self.nl):
            for side, (i, value) in (("upper", (2, bounds.upper)), ("lower", (3, bounds.lower))):
                hit = self.masks[i][:, b] & (z[i][:, b] > s[i][:, b])
                hit[0] = False  # knot 0 is x0, not an unknown
                knots = np.flatnonzero(hit)
                if knots.size:
                    out.append(
                        {
                            "limit": self.labels[b],
                            "bound": side,
                            "value": float(value[b]),
                            "knots": knots.tolist(),
                            "multiplier": float(z[i][knots, b].max() * unit / self.lim_scale[b]),
                        }
                    )
        return out


def unwrapped_displacements(problem: TransferProblem, xs: np.ndarray):
    """Each knot's displacement from q0 along the path xs, and the goal's as it reaches it.

    Unwrapped: a continuous joint that turns past pi between q0 and a knot (a whipping
    wrist of a previous result: Kinova's paths turn 7 rad in a period) does not jump by
    2 pi there, and the goal (the same state whatever its number of turns) is taken with
    the turns the path makes. A step is the shortest turn between the knots plus the
    whole turns that bring it nearest to what the knots' velocities say it is (``T
    q'_{k+1}`` for semi-implicit Euler, ``T q'_k`` for explicit): a wrist that turns more
    than pi in one period (7.8 rad on Kinova) keeps its turns. Returns theta (N+1, nv)
    [rad or m] and delta (nv,).
    """
    dm = problem.model
    steps = np.array([dm.difference_q(a[: dm.nq], b[: dm.nq]) for a, b in zip(xs[:-1], xs[1:])])
    vs = xs[1:, dm.nq :] if problem.integrator == "semi-implicit" else xs[:-1, dm.nq :]
    with np.errstate(invalid="ignore", over="ignore"):
        turns = np.round((problem.dt * vs - steps) / (2 * np.pi))
    # (no turns where a velocity is not finite, nor on a joint that is not continuous)
    turns = np.where(np.isfinite(turns) & (_continuous(dm) > 0), turns, 0.0)
    steps = steps + 2 * np.pi * turns
    theta = np.concatenate([np.zeros((1, dm.nv)), np.cumsum(steps, axis=0)])
    goal = dm.difference_q(problem.q0, problem.q_end)
    delta = goal + np.round((theta[-1] - goal) / (2 * np.pi)) * 2 * np.pi * _continuous(dm)
    return theta, delta


def _continuous(dm) -> np.ndarray:
    """1.0 for each continuous joint's tangent entry (cos, sin configuration), else 0.0."""
    out = np.zeros(dm.nv)
    m = dm.model
    for j in range(1, m.njoints):
        if m.joints[j].nq == 2 and m.joints[j].nv == 1:
            out[m.joints[j].idx_v] = 1.0
    return out


def _evaluate(tr: _Transcription, y: np.ndarray):
    """(theta, q, q', a, u) of the free knots' displacements ``y``."""
    th = tr.theta(y)
    qs, vs, acc = tr.kinematics(th)
    return th, qs, vs, acc, tr.torques(qs, vs, acc)


def _sum(parts, masks) -> float:
    """The sum of the masked entries of the four sides."""
    return sum(float(np.sum(p[m])) for p, m in zip(parts, masks))


def _largest(parts, masks) -> float:
    """The largest masked entry of the four sides (0 when none)."""
    return max(float(np.max(p[m], initial=0.0)) for p, m in zip(parts, masks))


def _to_boundary(v, dv, masks, tau: float) -> float:
    """The largest step in (0, 1] that keeps every ``v + a dv >= (1 - tau) v``."""
    a = 1.0
    for vi, dvi, m in zip(v, dv, masks):
        neg = m & (dvi < 0)
        if np.any(neg):
            a = min(a, float(np.min(-tau * vi[neg] / dvi[neg])))
    return a


def _factorise(H, gn_diagonal, y_scale, delta: float, floor: float):
    """The banded Cholesky factor of ``H + delta D`` with the least ``delta`` that works.

    ``D`` is uniform in the joints' scales (the mean Gauss-Newton curvature per unknown);
    ``delta`` is tried at 0 (or ``floor``, after a failed search), then from
    ``max(DELTA_FIRST, delta / 3)`` up by `DELTA_GROWTH` (IPOPT's inertia correction).
    Returns (factor, damped matrix, delta), or None past `DELTA_MAX`.
    """
    s2 = y_scale.reshape(-1) ** 2
    damp = np.full(s2.size, np.mean(gn_diagonal * s2)) / s2
    lm = floor
    while lm <= DELTA_MAX:
        ab = H.copy()
        if lm > 0:
            ab[-1] += lm * damp
        try:
            return scipy.linalg.cholesky_banded(ab, lower=False), ab, lm
        except np.linalg.LinAlgError:
            lm = max(DELTA_FIRST, delta / 3) if lm == 0.0 else lm * DELTA_GROWTH
    return None


def solve_position_space(
    problem: TransferProblem,
    max_iter: int = 500,
    start: np.ndarray | None = None,
    progress: Callable[[tuple], None] | None = None,
) -> PositionSpaceResult:
    """Minimum-energy transfer with the knots' positions as unknowns (module docstring).

    Runs with one BLAS thread (the banded factorisations are small; more threads only
    contend on a busy machine).

    Args:
        problem: the transfer (`applies` must hold).
        max_iter: interior-point iterations at most.
        start: states (N+1, nq+nv) whose positions start the free knots (their velocities
            are not used); default the rest-to-rest quintic (`start.quintic_states`).
        progress: called with each entry of `PositionSpaceResult.log` as it is made.

    Returns:
        The `PositionSpaceResult` (converged or not).
    """
    announce_compile(problem.integrator, position_space=True)
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        return _interior_point(problem, max_iter, start, progress)


def _objective_unit(problem: TransferProblem, tr, bd, state, G) -> float:
    """Energy per unit of the scaled objective, from the energy's gradient at ``state``.

    Its largest entry (in the joints' scales; at least 1e-2 of the energy) over
    `OBJECTIVE_GRADIENT`.
    """
    g0 = bd.gradient(G, state[4] @ bd.R.T, np.zeros((tr.N, bd.nl)))
    L0 = problem.cost(state[4])
    return max(float(np.max(np.abs(g0) * bd.y_scale)), 1e-2 * L0, 1e-300) / OBJECTIVE_GRADIENT


def _quintic_unit(problem: TransferProblem) -> float:
    """`_objective_unit` at the rest-to-rest quintic, in its own transcription."""
    from .start import quintic_states

    th, delta = unwrapped_displacements(problem, quintic_states(problem))
    tr = _Transcription(problem, delta)
    bd = _Bounds(problem, tr)
    state = _evaluate(tr, th[tr.free])
    return _objective_unit(problem, tr, bd, state, tr.jacobians(*state[1:4]))


def _interior_point(
    problem: TransferProblem, max_iter: int, start, progress: Callable[[tuple], None] | None
) -> PositionSpaceResult:
    """The primal-dual interior-point iterations of `solve_position_space`."""
    from .start import quintic_states

    xs0 = quintic_states(problem) if start is None else np.asarray(start, float)
    th0, delta_goal = unwrapped_displacements(problem, xs0)
    tr = _Transcription(problem, delta_goal)
    bd = _Bounds(problem, tr)
    R, masks, eps = bd.R, bd.masks, np.finfo(float).eps
    y = th0[tr.free].copy()
    state = _evaluate(tr, y)
    G = tr.jacobians(*state[1:4])
    # the objective's scale: the quintic's largest gradient entry becomes OBJECTIVE_GRADIENT
    # (also from given states: near an optimum the gradient is small, and scaling by it
    # would put the stationarity test below the gradient's rounding)
    unit = _objective_unit(problem, tr, bd, state, G) if start is None else _quintic_unit(problem)

    def barrier_objective(us, s) -> float:
        """phi: the scaled energy minus mu times the slacks' logarithms."""
        logs = [np.log(np.where(m, si, 1.0)) for si, m in zip(s, masks)]
        return 0.5 * float(np.einsum("ki,ij,kj->", us, R, us)) / unit - mu * _sum(logs, masks)

    def residuals(c, s) -> list[np.ndarray]:
        """|c - s| on the four sides."""
        return [np.abs(ci - si) for ci, si in zip(c, s)]

    def record(us, phi, decrease, alpha) -> None:
        """One `PositionSpaceResult.log` entry for iteration ``iters`` (alpha 0: rejected)."""
        excess = float(max(np.max(us - bd.u_hi), np.max(bd.u_lo - us), 0.0))
        step = float(np.max(np.abs(alpha * dy)))
        entry = (iters, problem.cost(us), phi * unit, decrease * unit, alpha, step, excess)
        log.append(entry + (dual, mu, delta, updates))
        if progress is not None:
            progress(log[-1])

    zl = bd.limited(state[0], state[2])
    c = bd.values(state[4], zl)
    # a warm start: given states whose torques are within their bounds and limits held (to
    # WARM_VIOLATION: a path clipped to its bounds comes back out of inverse dynamics with
    # rounding errors, but a whipping path that turns past pi in a period does not)
    warm = start is not None and bd.violation(state[4], zl) <= WARM_VIOLATION
    mu = WARM_MU0 if warm else MU0
    s = [np.where(m, np.maximum(ci, PUSH), 1.0) for ci, m in zip(c, masks)]
    z = [np.where(m, Z0, 0.0) for m in masks]
    filt: list[tuple[float, float]] = []
    theta_max, theta_min = -1.0, 0.0  # set from the first theta
    delta, floor = 0.0, 0.0
    log: list = []
    iters, updates = 0, 0
    converged, message = False, ""
    dual = np.inf
    at_rounding = False  # the last undamped Newton step was below STEP_TOL
    n_sides = sum(int(m.sum()) for m in masks)
    while True:
        us = state[4]
        df = us @ R.T / unit  # d objective / du
        zu, zlim = bd.weights(z)
        w = df - zu  # the Lagrangian's gradient in u
        grad = bd.gradient(G, w, -zlim)
        dual = float(np.max(np.abs(grad) * bd.y_scale))
        primal = _largest(residuals(c, s), masks)
        compl = _largest([si * zi for si, zi in zip(s, z)], masks)
        if dual <= DUAL_TOL and primal <= PRIMAL_TOL and compl <= COMPL_TOL:
            converged, message = True, f"converged in {iters} position-space iterations"
            break
        # the barrier parameter: lowered while its subproblem is solved (IPOPT's rule)
        sd = max(100.0, _sum([np.abs(zi) for zi in z], masks) / max(n_sides, 1)) / 100.0
        while mu > MU_MIN:
            centred = _largest([np.abs(si * zi - mu) for si, zi in zip(s, z)], masks)
            # (or solved to rounding: the last undamped Newton step below STEP_TOL, while
            # the stationarity sits at the gradient's rounding above KAPPA_EPS mu)
            if max(dual / sd, primal, centred / sd) > KAPPA_EPS * mu and not at_rounding:
                break
            at_rounding = False
            mu = max(MU_MIN, min(KAPPA_MU * mu, mu**THETA_MU))
            filt, updates = [], updates + 1
        if iters >= max_iter:
            message = f"position space: iteration limit ({max_iter})"
            break
        # the primal-dual Newton step, the slacks and multipliers eliminated
        sig = [np.where(m, zi / si, 0.0) for zi, si, m in zip(z, s, masks)]
        target = [
            np.where(m, mu / si + sg * (si - ci), 0.0) for si, sg, ci, m in zip(s, sig, c, masks)
        ]
        tu, tl = bd.weights(target)
        rhs = -bd.gradient(G, df - tu, -tl).reshape(-1)
        W = R[None] / unit + np.einsum(
            "ki,ij->kij", (sig[0] + sig[1]) / bd.u_scale**2, np.eye(tr.nv)
        )
        H, gn_diagonal = bd.hessian(state, G, w, W, (sig[2] + sig[3]) / bd.lim_scale**2)
        fact = _factorise(H, gn_diagonal, bd.y_scale, delta, floor)
        if fact is None:
            message = "position space: no damping makes the Newton system positive definite"
            break
        cf, ab, delta = fact
        dy = scipy.linalg.cho_solve_banded((cf, False), rhs).reshape(y.shape)
        # (relative to each unknown's size or its joint's move, the larger: a whipping
        # wrist's knots are tens of radians from q0 for a move of tenths)
        size = np.maximum(bd.y_scale, np.abs(y))
        at_rounding = delta == 0.0 and float(np.max(np.abs(dy) / size)) <= STEP_TOL
        if at_rounding and mu <= COMPL_TOL and primal <= PRIMAL_TOL and compl <= COMPL_TOL:
            # the undamped Newton step to the stationary point is below the unknowns'
            # rounding: the gradient's own rounding is what is left of ``dual`` (long
            # horizons: 2e-8 on MA23 in 3 s, 300 knots)
            converged = True
            message = f"converged in {iters} position-space iterations (stationary to rounding)"
            break
        dc = bd.change(*bd.linear_change(G, dy))
        ds = [np.where(m, dci + ci - si, 0.0) for dci, ci, si, m in zip(dc, c, s, masks)]
        dz = [
            np.where(m, mu / si - zi - sg * dsi, 0.0)
            for si, zi, sg, dsi, m in zip(s, z, sig, ds, masks)
        ]
        tau = max(TAU_MIN, 1.0 - mu)
        a_s, a_z = _to_boundary(s, ds, masks, tau), _to_boundary(z, dz, masks, tau)
        # the filter line search (Waechter and Biegler 2006) on the barrier objective phi
        # and the constraints' residual theta
        phi0 = barrier_objective(us, s)
        theta0 = _sum(residuals(c, s), masks)
        if theta_max < 0:
            theta_max, theta_min = 1e4 * max(1.0, theta0), 1e-4 * max(1.0, theta0)
        gf = bd.gradient(G, df, np.zeros((tr.N, bd.nl))).reshape(-1)
        D = float(gf @ dy.reshape(-1)) - mu * _sum([dsi / si for dsi, si in zip(ds, s)], masks)
        slack = 10 * eps * abs(phi0)  # the merit's rounding
        trusted = delta == 0.0 and abs(D) <= UNMEASURABLE * abs(phi0)
        alpha, accepted = a_s, None
        for _ in range(LINE_SEARCH_STEPS):
            y_new = y + alpha * dy
            st = _evaluate(tr, y_new)
            if np.all(np.isfinite(st[4])):
                s_new = [si + alpha * dsi for si, dsi in zip(s, ds)]
                zl_new = bd.limited(st[0], st[2])
                c_new = bd.values(st[4], zl_new)
                # (alpha <= a_s: the fraction to the boundary keeps s_new positive)
                phi = barrier_objective(st[4], s_new)
                theta = _sum(residuals(c_new, s_new), masks)
                if trusted:  # a decrease below rounding: the positive definite model
                    accepted = "f"
                    break
                fresh = theta <= theta_max and all(theta < t or phi < p for t, p in filt)
                switching = D < 0 and alpha * (-D) ** S_PHI > theta0**S_THETA
                armijo = phi <= phi0 + ETA_ARMIJO * alpha * D + slack
                smaller = theta <= (1 - GAMMA_THETA) * theta0 or (
                    phi <= phi0 - GAMMA_PHI * theta0 + slack
                )
                if fresh and switching and (armijo or (theta0 > theta_min and smaller)):
                    accepted = "f" if armijo else "h"
                    break
                if fresh and not switching and smaller:
                    accepted = "h"
                    break
            alpha *= 0.5
        iters += 1
        if accepted is None:  # more damping: shorter, steeper steps
            floor = max(delta * 10, FAILED_SEARCH_DELTA)
            record(us, phi0, 0.0, 0.0)  # the iterate unchanged, as the box DDP logs it
            if floor > DELTA_MAX:
                message = "position space: no step passes the filter line search"
                break
            continue
        if accepted == "h":
            filt.append(((1 - GAMMA_THETA) * theta0, phi0 - GAMMA_PHI * theta0))
        floor = 0.0
        y, state, zl = y_new, st, zl_new
        # a slack below its constraint's value moves up to it (lowers theta and phi)
        c = c_new
        s = [np.where(m, np.maximum(si, ci), 1.0) for si, ci, m in zip(s_new, c, masks)]
        z = [np.where(m, zi + a_z * dzi, 0.0) for zi, dzi, m in zip(z, dz, masks)]
        # the multipliers kept within a factor KAPPA_SIGMA of mu / s
        z = [
            np.where(m, np.clip(zi, mu / (KAPPA_SIGMA * si), KAPPA_SIGMA * mu / si), 0.0)
            for zi, si, m in zip(z, s, masks)
        ]
        G = tr.jacobians(*state[1:4])
        record(state[4], phi, phi0 - phi, alpha)

    th, qs, vs, acc, us = state
    xs = np.concatenate([qs, vs], axis=1)
    u_out = np.clip(us, bd.u_lo, bd.u_hi)
    return PositionSpaceResult(
        converged,
        xs,
        u_out,
        problem.cost(u_out),
        iters,
        dual,
        bd.violation(us, zl),
        log,
        message,
        bd.active_limits(zl, z, s, unit),
        "compiled" if tr.compiled else "pinocchio",
    )


def _symmetric(upper: np.ndarray) -> np.ndarray:
    """The symmetric matrix of which ``upper`` holds the upper triangle (Pinocchio's M)."""
    M = np.array(upper)
    low = _lower(M.shape[0])
    M[low] = M.T[low]
    return M


@functools.lru_cache(maxsize=16)
def _lower(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The strictly lower triangle's indices of an (n, n) matrix."""
    return np.tril_indices(n, -1)


def _windows(Lq, Lv, La) -> tuple[np.ndarray, np.ndarray]:
    """Each step's window of three consecutive free knots: (first knot (N,), C (N, 3, 3)).

    ``C[k, b, i]`` is the coefficient of free knot ``start[k] + i`` in block ``b`` (q, v,
    a) of z_k; every block of z_k is a combination of at most three consecutive knots.
    """
    N = Lq.shape[0]
    rows, cols, vals, blocks = [], [], [], []
    for block, Lz in enumerate((Lq, Lv, La)):
        coo = scipy.sparse.coo_matrix(Lz)
        keep = coo.data != 0.0
        rows.append(coo.row[keep])
        cols.append(coo.col[keep])
        vals.append(coo.data[keep])
        blocks.append(np.full(int(keep.sum()), block))
    r, c, v, b = (np.concatenate(a) for a in (rows, cols, vals, blocks))
    start = np.full(N, np.iinfo(np.int64).max)
    np.minimum.at(start, r, c)
    start[start == np.iinfo(np.int64).max] = 0  # a step no free knot enters
    offset = c - start[r]
    if offset.size and offset.max() > 2:
        raise AssertionError("a step spans more than three consecutive free knots")
    C = np.zeros((N, 3, 3))
    np.add.at(C, (r, b, offset), v)
    return start, C


def _banded_matvec(ab: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The symmetric upper-banded matrix ``ab`` times ``x``."""
    bw = ab.shape[0] - 1
    n = x.size
    y = ab[bw] * x
    for d in range(1, min(bw, n - 1) + 1):  # (a band wider than the matrix: n - 1)
        diag = ab[bw - d, d:]
        y[: n - d] += diag * x[d:]
        y[d:] += diag * x[: n - d]
    return y
