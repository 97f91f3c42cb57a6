"""The default method's first phase: the transfer solved with the positions as unknowns.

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

The method (`solve_position_space`): Newton's method on the augmented Lagrangian of the
bounds (Powell-Hestenes-Rockafellar, as the torque-space solver's path limits), the
Hessian with the second derivatives of inverse dynamics weighted by the torques'
multipliers (central differences of the compiled RNEA derivatives of
`ddp_pin._inverse_dynamics`, batched over the knots; Pinocchio's
`computeRNEADerivatives` for a model those kernels do not cover), its
block-banded system factorised by `scipy.linalg.cholesky_banded` (a Riccati recursion in
all but name: each knot couples to the two on either side), Levenberg-Marquardt damping
on the diagonal of the Gauss-Newton Hessian for the steps where that Hessian is
indefinite or the model poor. Every constant is relative: the penalties in the energy
the problem gives each unknown, the tolerances in the start's energy and the joints'
moves.

Works on models whose joints are all one-dimensional (revolute, prismatic, continuous:
the tangent displacement from ``q0`` then adds). It does not apply
(RK4, whose step is not invertible; a penalty on the terminal state; ``N < 3``): `applies`.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin
import scipy.linalg
import scipy.sparse

from ._inverse_dynamics import compiled_inverse_dynamics
from .problem import TransferProblem

#: Newton iterations of one subproblem before the multipliers move anyway
INNER_MAX_ITER = 30
#: the penalty of a bound, in the energy its own unknowns carry: starts at, grows by, stops at
PENALTY0, PENALTY_GROWTH, PENALTY_MAX = 10.0, 10.0, 1e8
#: stationarity: the Lagrangian's gradient times each unknown's scale, over the energy
DUAL_TOL = 1e-9
#: a Newton model predicting less than this fraction of the merit: stationary
STATIONARITY_TOL = 1e-20
#: a predicted decrease below this fraction of the merit is not checked against it
UNMEASURABLE = 1e-10
#: the schedule's first violation and stationarity targets (relative, as the tolerances)
ETA0, OMEGA0 = 0.1, 1e-2
#: bounds: torque excess over the torque range, limit excess over the joint's move
VIOLATION_TOL = 1e-10
#: Levenberg-Marquardt damping: first value (relative to the Gauss-Newton diagonal), limits
LM0, LM_MIN, LM_MAX = 1e-8, 1e-14, 1e8


@dataclasses.dataclass
class PositionSpaceResult:
    """What the position-space phase found.

    Attributes:
        converged: the bounds met to `VIOLATION_TOL` and the Lagrangian stationary to
            `DUAL_TOL`.
        x: states (q, q') of the knots, shape (N+1, nq+nv); ``x_N = x_end`` exactly.
        u: inverse-dynamics torques, shape (N, nv), clipped to the bounds.
        cost: L(u) = 1/2 sum u' R u.
        iterations: Newton iterations taken.
        dual_residual: the last stationarity measure (unit-free).
        violation: the largest relative bound excess before clipping.
        log: per iteration: (iteration, cost, merit and its decrease, largest step [rad or
            m], largest torque excess over its bounds after it [N or N m], the dual
            residual before it, penalty, damping, multiplier updates).
        message: why it stopped.
        active_limits: the path bounds the states touch, as `SolveResult.active_limits`.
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


def applies(problem: TransferProblem) -> bool:
    """Whether the phase can solve ``problem`` (Euler steps, 1-dof joints, N >= 3, exact goal)."""
    m = problem.robot.model
    one_dof = all(m.joints[j].nv == 1 for j in range(1, m.njoints))
    return (
        problem.integrator in ("euler", "semi-implicit")
        and problem.terminal_penalty is None
        and problem.N >= 3
        and one_dof
    )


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

        Central differences of the gradient ``(Gq' w, Gv' w, Ga' w)`` along q and v (u is
        affine in a; the damping is linear and adds nothing).
        """
        if self.compiled and self.inverse_dynamics is not None:
            return self.inverse_dynamics.weighted_hessians(qs, vs[: self.N], acc, w)
        m, d = self.pin_model, self.data
        N, nv = self.N, self.nv
        H = np.zeros((N, 3 * nv, 3 * nv))
        scale_v = np.maximum(np.abs(vs[:N]).max(axis=0), 1.0)
        eps = np.finfo(float).eps ** (1 / 3)
        for k in range(N):
            q, v, a = qs[k], vs[k], acc[k]
            for i in range(nv):
                for block, h in ((0, eps), (1, eps * scale_v[i])):
                    grads = []
                    for sgn in (1.0, -1.0):
                        dz = np.zeros(nv)
                        dz[i] = sgn * h
                        if block == 0:
                            qq, vv = pin.integrate(m, q, dz), v
                        else:
                            qq, vv = q, v + dz
                        dq, dv, da = pin.computeRNEADerivatives(m, d, qq, vv, a)
                        M = _symmetric(da)
                        grads.append(np.concatenate([dq.T @ w[k], dv.T @ w[k], M @ w[k]]))
                    H[k, :, block * nv + i] = (grads[0] - grads[1]) / (2 * h)
            Hk = H[k]
            # the a-columns by symmetry (d2u/da2 = 0, d2u/dv da = 0)
            Hk[:, 2 * nv :] = 0.0
            Hk[: 2 * nv, 2 * nv :] = Hk[2 * nv :, : 2 * nv].T
            H[k] = 0.5 * (Hk + Hk.T)
        return H


class _Merit:
    """The augmented Lagrangian of the bounds over the free knots, its gradient and Hessian.

    The torque bounds and the path limits (on ``q_k`` and ``q'_k``, steps k = 0..N-1; the
    fixed knots are the problem's own feasible states) each hold by a
    Powell-Hestenes-Rockafellar term with multiplier ``mu`` and penalty ``c`` times a unit:
    ``R_ii`` for a torque, the energy's mean Gauss-Newton curvature per knot for a
    position (and ``T^2`` that for a velocity).
    """

    def __init__(self, problem: TransferProblem, tr: _Transcription):
        self.p, self.tr = problem, tr
        nv, N = tr.nv, tr.N
        self.R = np.asarray(problem.R, float)
        self.u_lo, self.u_hi = np.asarray(problem.u_min, float), np.asarray(problem.u_max, float)
        self.u_range = self.u_hi - self.u_lo  # inf for an unbounded torque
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
        self.mu_u = [np.zeros((N, nv)), np.zeros((N, nv))]  # upper, lower
        self.mu_l = [np.zeros((N, self.nl)), np.zeros((N, self.nl))]
        self.c = PENALTY0
        self.rho_u_unit = np.diag(self.R)[None, :] * np.ones((N, nv))
        self.rho_l_unit = np.zeros(self.nl)
        # z_k's dependence on the free knots
        self.Lq, self.Lv, self.La = (Lz[:, tr.free].tocsr() for Lz in (tr.Lq, tr.Lv, tr.La))
        self.windows = _windows(self.Lq, self.Lv, self.La)

    def set_limit_units(self, Ga: np.ndarray) -> None:
        """The limits' penalty units from the mass matrices ``Ga`` (N, nv, nv) of the start."""
        T = self.tr.T
        curv = np.einsum("kij,i,kij->kj", Ga, np.diag(self.R), Ga).mean(axis=0) / T**4
        curv = np.maximum(curv, 1e-300)
        self.rho_l_unit = np.where(self.velocity, curv[self.joint] * T**2, curv[self.joint])

    def limited(self, th: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """The limited entries at steps 0..N-1, (N, n_lim)."""
        N = self.tr.N
        return np.where(self.velocity, vs[:N][:, self.joint], th[:N][:, self.joint])

    def terms(self, us: np.ndarray, zl: np.ndarray):
        """Energy, merit, d merit/du (N, nv), d merit/d zl (N, n_lim), active sets."""
        R, c = self.R, self.c
        L = 0.5 * float(np.einsum("ki,ij,kj->", us, R, us))
        rho_u = c * self.rho_u_unit
        g_hi = np.maximum(0.0, self.mu_u[0] + rho_u * (us - self.u_hi))
        g_lo = np.maximum(0.0, self.mu_u[1] + rho_u * (self.u_lo - us))
        phr = np.sum((g_hi**2 - self.mu_u[0] ** 2 + g_lo**2 - self.mu_u[1] ** 2) / (2 * rho_u))
        du = us @ R.T + g_hi - g_lo
        act_u = (g_hi > 0) | (g_lo > 0)
        rho_l = c * self.rho_l_unit
        l_hi = np.maximum(0.0, self.mu_l[0] + rho_l * (zl - self.lim_hi))
        l_lo = np.maximum(0.0, self.mu_l[1] + rho_l * (self.lim_lo - zl))
        if self.nl:
            phr += np.sum((l_hi**2 - self.mu_l[0] ** 2 + l_lo**2 - self.mu_l[1] ** 2) / (2 * rho_l))
        act_l = (l_hi > 0) | (l_lo > 0)
        return L, L + float(phr), du, l_hi - l_lo, act_u, act_l

    def violation(self, us: np.ndarray, zl: np.ndarray) -> float:
        """Largest bound excess: torques over their range, limits over the joint's move."""
        v_u = np.max(np.maximum(us - self.u_hi, self.u_lo - us) / self.u_range, initial=0.0)
        v_l = np.max(np.maximum(zl - self.lim_hi, self.lim_lo - zl) / self.lim_scale, initial=0.0)
        return float(max(v_u, v_l, 0.0))

    def update(self, us: np.ndarray, zl: np.ndarray) -> None:
        """The multipliers' first-order update ``mu <- max(0, mu + rho g)``."""
        rho_u, rho_l = self.c * self.rho_u_unit, self.c * self.rho_l_unit
        self.mu_u[0] = np.maximum(0.0, self.mu_u[0] + rho_u * (us - self.u_hi))
        self.mu_u[1] = np.maximum(0.0, self.mu_u[1] + rho_u * (self.u_lo - us))
        self.mu_l[0] = np.maximum(0.0, self.mu_l[0] + rho_l * (zl - self.lim_hi))
        self.mu_l[1] = np.maximum(0.0, self.mu_l[1] + rho_l * (self.lim_lo - zl))

    def any_multiplier(self) -> bool:
        """Whether some bound has a positive multiplier."""
        return any(bool(np.any(mu > 0)) for mu in self.mu_u + self.mu_l)

    def gradient(self, G: tuple, du: np.ndarray, dl: np.ndarray) -> np.ndarray:
        """Over the free knots (n_free, nv), from the Jacobians G = (Gq, Gv, Ga)."""
        gq, gv, ga = (np.einsum("kji,kj->ki", g, du) for g in G)
        for idx in range(self.nl):
            (gv if self.velocity[idx] else gq)[:, self.joint[idx]] += dl[:, idx]
        return self.Lq.T @ gq + self.Lv.T @ gv + self.La.T @ ga

    def hessians(self, state, G: tuple, du, act_u, act_l) -> tuple[np.ndarray, np.ndarray]:
        """Newton's and Gauss-Newton's Hessians over the free knots, upper banded."""
        tr, nv = self.tr, self.tr.nv
        Hz = tr.weighted_hessians(state[1], state[2], state[3], du)
        Gz = np.concatenate(G, axis=2)  # (N, nv, 3nv)
        W = self.R[None, :, :] + np.einsum(
            "ki,ij->kij", act_u * self.c * self.rho_u_unit, np.eye(nv)
        )
        Hgn = np.einsum("kai,kab,kbj->kij", Gz, W, Gz)
        for idx in range(self.nl):
            j = self.joint[idx] + (nv if self.velocity[idx] else 0)
            Hgn[:, j, j] += act_l[:, idx] * self.c * self.rho_l_unit[idx]
        nf = self.tr.free.size
        return _assemble(Hz + Hgn, self.windows, nf, nv), _assemble(Hgn, self.windows, nf, nv)

    def active_limits(self, zl: np.ndarray) -> list[dict]:
        """The path bounds the states touch, as `SolveResult.active_limits`."""
        out = []
        for b in range(self.nl):
            for i, (side, value) in enumerate((("upper", self.lim_hi), ("lower", self.lim_lo))):
                mu = self.mu_l[i][:, b]
                hit = (mu > 0) | (np.abs(zl[:, b] - value[b]) <= VIOLATION_TOL * self.lim_scale[b])
                hit[0] = False  # knot 0 is x0, not an unknown
                knots = np.flatnonzero(hit)
                if knots.size:
                    bounds = self.p.path_bounds
                    out.append(
                        {
                            "limit": self.labels[b],
                            "bound": side,
                            "value": float((bounds.upper if i == 0 else bounds.lower)[b]),
                            "knots": knots.tolist(),
                            "multiplier": float(mu.max()),
                        }
                    )
        return out


def unwrapped_displacements(problem: TransferProblem, xs: np.ndarray):
    """Each knot's displacement from q0 along the path xs, and the goal's as it reaches it.

    Unwrapped: a continuous joint that turns past pi between q0 and a knot (a whipping
    wrist of a previous result: Kinova's paths turn 7 rad in a period) does not jump by
    2 pi there, and the goal (the same state whatever its number of turns) is taken with
    the turns the path makes. Returns theta (N+1, nv) [rad or m] and delta (nv,).
    """
    dm = problem.model
    steps = [dm.difference_q(a[: dm.nq], b[: dm.nq]) for a, b in zip(xs[:-1], xs[1:])]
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


def _newton_step(tr, merit: _Merit, y, value: float, g, H, H_gn, lm: float):
    """A damped Newton step that decreases the merit, and whether the point is stationary.

    Returns (step, stationary): step is (new point, its state, merit, largest move,
    damping) or None; stationary, that the first Newton model, positive definite at a
    damping of at most `LM0`, predicts a decrease below `STATIONARITY_TOL` of the merit
    (a safety net: the stationarity test `DUAL_TOL` normally ends the solve first).

    Levenberg-Marquardt damping, the same for every unknown in its joint's scale (the
    Gauss-Newton diagonal instead leaves a light wrist, nearly free in energy, almost
    undamped: UR10 transfer 1 in 1 s of benchmarks/arms.py ended at L = 18893 after 300
    iterations, against 8245 with this damping and 8231 from IPOPT). Raised where the
    Hessian is indefinite or the step's decrease falls short of a 1e-4 of the model's.
    """
    n = g.size
    s2 = merit.y_scale.reshape(n) ** 2
    damp = np.full(n, np.mean(H_gn[-1] * s2)) / s2
    stationary = False
    for attempt in range(60):
        ab = H.copy()
        ab[-1] += lm * damp
        try:
            cf = scipy.linalg.cholesky_banded(ab, lower=False)
        except np.linalg.LinAlgError:
            lm = min(max(lm * 10, 1e-8), LM_MAX)
            continue
        p = -scipy.linalg.cho_solve_banded((cf, False), g)
        pred = -(g @ p + 0.5 * p @ _banded_matvec(H, p))
        if attempt == 0 and lm <= LM0 and pred <= STATIONARITY_TOL * abs(value):
            stationary = True
        y_new = y + p.reshape(y.shape)
        state = _evaluate(tr, y_new)
        if np.all(np.isfinite(state[4])):
            _, value_new, *_ = merit.terms(state[4], merit.limited(state[0], state[2]))
            ared = value - value_new
            ratio = ared / pred if pred > 0 else -1.0
            # a decrease below the merit's rounding cannot be measured: a positive
            # definite model with little damping is trusted there (the Cartesian arm with
            # a bound active stalled at a relative gradient of 1e-8 without this)
            unmeasurable = pred <= UNMEASURABLE * abs(value) and lm <= LM0
            if ratio > 1e-4 or unmeasurable:
                if ratio > 0.75:
                    lm = max(lm / 10, LM_MIN)
                elif ratio < 0.25:
                    lm = min(lm * 4, LM_MAX)
                return (y_new, state, value_new, float(np.max(np.abs(p))), lm), stationary
        if lm >= LM_MAX:
            return None, stationary
        lm = min(max(lm * 10, 1e-10), LM_MAX)
    return None, stationary


def solve_position_space(
    problem: TransferProblem,
    max_iter: int = 500,
    start: np.ndarray | None = None,
) -> PositionSpaceResult:
    """Minimum-energy transfer with the knots' positions as unknowns (module docstring).

    The outer loop ends a subproblem when it is stationary to its target ``omega`` or has
    had `INNER_MAX_ITER` iterations; then it moves the multipliers if the bounds' excess
    is below its target ``eta`` (both targets then tighten), else raises the penalty
    `PENALTY_GROWTH` times (the targets reset from `ETA0`, `OMEGA0`).

    Args:
        problem: the transfer (`applies` must hold).
        max_iter: Newton iterations at most.
        start: states (N+1, nq+nv) whose positions start the free knots (their velocities
            are not used); default the rest-to-rest quintic (`start.quintic_states`).

    Returns:
        The `PositionSpaceResult` (converged or not).
    """
    from .start import quintic_states

    xs0 = quintic_states(problem) if start is None else np.asarray(start, float)
    th0, delta = unwrapped_displacements(problem, xs0)
    tr = _Transcription(problem, delta)
    merit = _Merit(problem, tr)
    y = th0[tr.free].copy()
    state = _evaluate(tr, y)
    L0 = max(problem.cost(state[4]), 1e-300)
    merit.set_limit_units(tr.jacobians(*state[1:4])[2])
    log: list = []
    lm, iters, inner, updates = LM0, 0, 0, 0
    stationary = False
    eta, omega = ETA0 / merit.c**0.1, OMEGA0 / merit.c
    converged, message = False, ""
    while True:
        th, qs, vs, acc, us = state
        zl = merit.limited(th, vs)
        _, value, du, dl, act_u, act_l = merit.terms(us, zl)
        G = tr.jacobians(qs, vs, acc)
        grad = merit.gradient(G, du, dl)
        dual = float(np.max(np.abs(grad) * merit.y_scale)) / L0
        viol = merit.violation(us, zl)
        # no bound touched and no multiplier yet: the subproblem is the problem
        free = viol == 0.0 and not merit.any_multiplier()
        solved = dual <= (DUAL_TOL if free else max(omega, DUAL_TOL)) or stationary
        if solved or inner >= INNER_MAX_ITER:
            # a subproblem solved (or its budget spent): the bound-constrained Lagrangian
            # schedule of Conn, Gould and Toint (LANCELOT), as ProxDDP's
            if viol <= VIOLATION_TOL and (dual <= DUAL_TOL or stationary):
                converged, message = True, f"converged in {iters} position-space iterations"
                break
            if viol <= max(eta, VIOLATION_TOL) or merit.c >= PENALTY_MAX:
                merit.update(us, zl)
                updates += 1
                eta, omega = eta / merit.c**0.9, omega / merit.c
            else:
                merit.c = min(merit.c * PENALTY_GROWTH, PENALTY_MAX)
                eta, omega = ETA0 / merit.c**0.1, OMEGA0 / merit.c
            inner, lm, stationary = 0, LM0, False
            continue
        if iters >= max_iter:
            message = f"position space: iteration limit ({max_iter})"
            break
        H, H_gn = merit.hessians(state, G, du, act_u, act_l)
        step, stationary = _newton_step(tr, merit, y, value, grad.reshape(-1), H, H_gn, lm)
        if stationary and viol <= VIOLATION_TOL:
            continue  # converged or a subproblem solved, without a step of rounding size
        iters += 1
        inner += 1
        if step is None:
            message = "position space: no damped Newton step decreases the merit"
            break
        y, state, value_new, size, lm = step
        cost = problem.cost(state[4])
        excess = float(max(np.max(state[4] - merit.u_hi), np.max(merit.u_lo - state[4]), 0.0))
        log.append(
            (iters, cost, value_new, value - value_new, size, excess, dual, merit.c, lm, updates)
        )

    th, qs, vs, acc, us = state
    zl = merit.limited(th, vs)
    xs = np.concatenate([qs, vs], axis=1)
    u_out = np.clip(us, merit.u_lo, merit.u_hi)
    return PositionSpaceResult(
        converged,
        xs,
        u_out,
        problem.cost(u_out),
        iters,
        dual,
        merit.violation(us, zl),
        log,
        message,
        merit.active_limits(zl),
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


def _assemble(Hz: np.ndarray, windows: tuple, nf: int, nv: int) -> np.ndarray:
    """sum_k L_k' Hz_k L_k over the free knots, in upper banded storage (bandwidth 3 knots).

    ``L_k`` maps the free knots' displacements to z_k = (q_k, v_k, a_k) (`_windows`: each
    is a combination of three consecutive knots), so the result couples knots at most two
    apart. ``Hz`` (N, 3nv, 3nv); ``nf`` free knots of ``nv`` joints.
    """
    start, C = windows
    N = Hz.shape[0]
    n = nf * nv
    bw = 3 * nv - 1  # superdiagonals: knots two apart, all joints
    Hk = Hz.reshape(N, 3, nv, 3, nv)
    B = np.einsum("ksa,ktb,ksitj->kaibj", C, C, Hk)  # (N, 3, nv, 3, nv)
    band = np.zeros((nf + 3, 3, nv, nv))  # band[f, d]: the block of knots (f, f + d)
    for a in range(3):
        for b in range(a, 3):
            np.add.at(band[:, b - a], start + a, B[:, a, :, b, :])
    rows, cols, src = _band_indices(nf, nv)
    ab = np.zeros((bw + 1, n))
    ab[bw + rows - cols, cols] = band[src]
    return ab


@functools.lru_cache(maxsize=16)
def _band_indices(nf: int, nv: int) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Rows, columns and block indices (f, d, i, j) of the upper band's entries."""
    f, d, i, j = np.meshgrid(
        np.arange(nf), np.arange(3), np.arange(nv), np.arange(nv), indexing="ij"
    )
    r, c = f * nv + i, (f + d) * nv + j
    keep = (c >= r) & (f + d < nf)
    return r[keep], c[keep], (f[keep], d[keep], i[keep], j[keep])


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
