"""The PD regulator of the paper (eqns 34-38), built from a solved transfer.

Law and sign convention
-----------------------
Our solver's feedback is ``du = alpha + beta dx`` with ``dx = x (-) x*`` (`SolveResult`),
and ``beta`` is the usual LQR gain with a minus sign folded in: on the Cartesian arm
``beta[k, 2, 2] < 0`` (a vertical axis below its reference must get more upward force).
The paper writes ``u = u* + Kp (q - q*) + Kv (q' - q'*)`` with ``(Kp, Kv)' = -beta``;
taken literally the two statements together give ``du = -beta dx``, positive feedback,
which is unstable. The paper's figures plot the gains as positive numbers, so we keep
``(Kp, Kv) = -beta`` and write the law with the minus sign that makes it stabilising::

    u = sat( u* - Kp (q (-) q*) - Kv (q' - q'*) ),   Kp = -beta[:, :, :nv],  Kv = -beta[:, :, nv:]

which is exactly ``u = u* + beta dx``. ``q (-) q*`` is the tangent difference
(`DiscreteModel.difference_q`), so continuous joints work; ``sat`` clips to
``[u_min, u_max]``. Gains are reported positive (a stiffness [N/m or N m/rad] and a
damping [N s/m or N m s/rad]).

Design question: where the gains come from
------------------------------------------
The reference ``(u*, x*)`` is the solver's optimum. With the exact terminal state
(``method="default"``, augmented Lagrangian) the DDP feedback is the gain of its last
subproblem, whose terminal weight is the penalty ``P = c (W^-1 + F)`` (docs/algorithm.md;
c = 100 at the end of the small transfer's solve): as ``k -> N`` the Gramian of the
remaining horizon vanishes and the gains must cancel a deviation in the few steps left.
On the Cartesian small transfer ``-beta`` for z goes from 145 N/m at t = 0 to 957 N/m at
t = 0.30 s, then falls and changes sign (-1191 N/m at the last step), while Kv grows
from 40 to 356 N s/m at the last step (Kv T / m = 0.89: nearly dead-beat).
Worse, rows of ``beta`` on steps where a torque bound is active are zero (the box QP
clamps them), so axis x has no feedback at all at the start and the end of the small
transfer. The paper's finite penalty ``p`` keeps the gains finite and close to linear,
but then the reference misses the goal (docs/findings.md#a-penalty-does-not-reach-the-goal).

We keep the exact optimum as the reference and compute the gains separately, by a
time-varying LQR (Riccati) pass along it (``gains="riccati"``, the default): the
linearisation ``Fx, Fu`` of the nominal discrete model at ``(x*_k, u*_k)``
(`DiscreteModel.derivatives`), stage cost ``1/2 du' R du`` (the problem's ``R``, as in the
energy criterion) and a finite terminal cost ``1/2 dx_N' W dx_N``, ``W = terminal_weight``
(a scalar times I, a diagonal, or a full matrix). Bounds are ignored in the design and
enforced online by the saturation. This is the paper's own backward run (eqns 22-28)
with ``Q^{N+1} = W`` and ``c^{N+1} = 0`` (the paper notes that the choice of ``Q^{N+1}``
matters for tracking): for the penalty-only problem on the linear Cartesian model it
reproduces ``-beta`` of ``solve(method="paper", penalty=p)`` with ``W = 2 p I`` to 1e-8
(tests/test_regulator.py). ``gains="ddp"`` takes ``-beta`` of the result as it is.

The default ``terminal_weight`` (`DEFAULT_TERMINAL_WEIGHT`, ``W = 2e7 I``, i.e. the
paper's penalty ``p = 1e7``) comes from a sweep on the Cartesian small transfer
(0.1 -> 0.5 m in 0.4 s, T = 10 ms, real z mass 2 / 4 / 6 kg against a nominal 4 kg,
RK4 plant; max position-error norm during the transfer, and at t_sim):

=========  ==========  =================  =====================  ==========  ==========
W          peak Kp_z   max err 2 / 6 kg   err at t_sim 2 / 6 kg  noise dU_z  R^2 Kp_z
=========  ==========  =================  =====================  ==========  ==========
2e4        10 N/m      0.48 / 0.29 m      0.48 / 0.29 m          0.8 N       0.99
2e5        59          0.28 / 0.21        0.27 / 0.21            3.8         0.92
2e6        265         0.13 / 0.11        0.07 / 0.10            6.7         0.04
2e7        1148        0.098 / 0.073      0.021 / 0.026          5.7         0.48
2e8        4616        0.096 / 0.069      0.012 / 0.009          11          0.58
2e10       34483       0.095 / 0.069      0.003 / 0.007          37          0.29
=========  ==========  =================  =====================  ==========  ==========

("noise dU_z": largest |u_z - u*_z| on the exact model with 1 mm and 1 cm/s Gaussian
measurement noise.) Up to 2e7 each decade of W cuts the tracking error; beyond it the
tracking error stays within 5 % of its limit for W -> inf (14 % at T = 2.5 ms) while
the peak gains and the noise-driven torque grow by 4x to 30x (at T = 2.5 ms, 2e10 gives
78 N of noise torque against 13 N at 2e7). The same knee shows on the large transfer, at T = 2.5 and
25 ms and on the MA23 arm. The paper's near-linear gains (R^2 of Kp_z 0.99) appear only
for ``W <~ 2e4`` (``p <~ 1e4``; the paper suggests p = 10, 100, 1000), where a +-50 % load
error costs decimetres: pass ``terminal_weight=2 * p`` to reproduce them.

Holding after the transfer
--------------------------
For any finite ``W`` and the Euler model the last proportional gain is exactly zero
(``u_{N-1}`` moves only ``q'_N``), so "the final gains" cannot be the last per-step gains:
a PD with Kp = 0 does not hold a load. The regulator holds ``(q_end, 0)`` with the
nominal gravity torque ``g(q_end)`` and the receding-horizon gains of the same design:
the first gain of a Riccati pass of ``hold_horizon`` seconds (default the transfer time)
on the model linearised at the goal. On a linear model (the Cartesian arm) these are the
gains at t = 0 of the transfer. The closed-loop spectral radius of the nominal hold is
stored (`Regulator.hold_spectral_radius`; < 1 when the nominal hold is stable, 0.95 for
the Cartesian arm with the default weight) and `design_regulator` warns
(``RuntimeWarning``) when it is not: on a strongly coupled arm (the double pendulum of
example-robot-data) the diagonal gains of eqn 36 can lose stability that the full
matrices have (``diagonal=False``). The hold gains are set by the horizon more
than by W (Kp_z 144 N/m for W = 2e7, 146 for W -> inf): a stiffer hold, hence a smaller
static error under a wrong load, needs a shorter ``hold_horizon``.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Literal, get_args

import numpy as np

from . import _core
from .dynamics import DiscreteModel
from .errors import ProblemError, SimulationError
from .problem import TransferProblem
from .result import SolveResult

#: Default terminal weight of the Riccati design: W = 2e7 I (the paper's penalty p = 1e7).
DEFAULT_TERMINAL_WEIGHT = 2.0e7

#: Where `design_regulator` takes the transfer's gains from (its ``gains``).
GainSource = Literal["riccati", "ddp"]
GAIN_SOURCES: tuple[GainSource, ...] = get_args(GainSource)


# --------------------------------------------------------------------------- linear fit
@dataclasses.dataclass(frozen=True, eq=False)
class GainFit:
    """Linear fit in normalised time of every gain entry (paper eqns 37-38).

    ``K(tau) = K0 + (K1 - K0) tau`` with ``tau = t / t_sim``, fitted by least squares on
    the N samples ``tau_k = t_k / t_sim`` (k = 0 .. N-1). The gains are stacked as
    ``G = [Kp | Kv]``, shape (nv, 2nv) per sample. The paper's version (eqn 38 with the
    names swapped back, docs/regulator.md#gain-fit) takes ``K0`` = first and ``K1`` = last
    sample.

    Attributes:
        tau: sample instants in normalised time, shape (N,).
        K0: least-squares value at tau = 0, shape (nv, 2nv).
        K1: least-squares value at tau = 1, shape (nv, 2nv).
        r2: coefficient of determination of each entry, shape (nv, 2nv); 1 for an
            entry that is constant (a line fits it exactly).
        max_error: worst |K_k - K(tau_k)| of the least-squares fit, shape (nv, 2nv).
        paper_K0: first sample, shape (nv, 2nv).
        paper_K1: last sample, shape (nv, 2nv).
        paper_max_error: worst error of the paper's line through those two values.
    """

    tau: np.ndarray
    K0: np.ndarray
    K1: np.ndarray
    r2: np.ndarray
    max_error: np.ndarray
    paper_K0: np.ndarray
    paper_K1: np.ndarray
    paper_max_error: np.ndarray

    @property
    def nv(self) -> int:
        """Number of joints."""
        return self.K0.shape[0]

    def gains(self, tau: float, paper: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``(Kp, Kv)`` at normalised time tau, each shape (nv, nv).

        Args:
            tau: normalised time t / t_sim (not clipped: 0 .. 1 during the transfer).
            paper: use the paper's line (first and last values) instead of least squares.
        """
        if not _is_real(tau) or not np.isfinite(tau):
            raise ProblemError(f"tau = {tau!r} must be a finite number (t / t_sim)")
        K0, K1 = (self.paper_K0, self.paper_K1) if paper else (self.K0, self.K1)
        G = K0 + (K1 - K0) * tau
        return G[:, : self.nv], G[:, self.nv :]

    def summary(self) -> dict:
        """JSON-ready digest: per joint, R^2 and worst error of the diagonal Kp and Kv."""
        n = self.nv
        d = np.arange(n)
        return {
            "r2_kp": self.r2[d, d].tolist(),
            "r2_kv": self.r2[d, n + d].tolist(),
            "max_error_kp": self.max_error[d, d].tolist(),
            "max_error_kv": self.max_error[d, n + d].tolist(),
            "paper_max_error_kp": self.paper_max_error[d, d].tolist(),
            "paper_max_error_kv": self.paper_max_error[d, n + d].tolist(),
            "K0_kp": self.K0[d, d].tolist(),
            "K1_kp": self.K1[d, d].tolist(),
            "K0_kv": self.K0[d, n + d].tolist(),
            "K1_kv": self.K1[d, n + d].tolist(),
        }


#: most periods of the hold phase's Riccati pass (`design_regulator`'s hold_horizon)
MAX_HOLD_STEPS = 100_000

#: `design_regulator` runs its regulator on the nominal robot through the transfer and a
#: hold of NOMINAL_CHECK_HOLDS transfer durations (or hold horizons, the longer), and warns
#: when a joint then ends more than NOMINAL_CHECK_SHARE of its move
#: (`TransferProblem.joint_scales`) from the goal: the linear test of the hold (its spectral
#: radius) misses a tracking lost during the transfer and a basin narrower than the
#: transfer's end error (UR5, diagonal gains: radius 0.989, yet 3.5 rad off after 10 s)
NOMINAL_CHECK_HOLDS = 5.0
NOMINAL_CHECK_SHARE = 0.1
#: `design_regulator` warns when a converged reference itself ends farther than this
#: share of a joint's move from the goal (a penalty solve's relaxation)
REFERENCE_GOAL_SHARE = 1e-3


def _is_real(value) -> bool:
    """True for a real number (int, float, NumPy scalar), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _is_whole(value) -> bool:
    """True for a finite real number with an integer value (``3``, ``3.0``), not a bool."""
    return _is_real(value) and bool(np.isfinite(value)) and value == int(value)


def _sample_index(k) -> int:
    """The sample index k as an int; a whole number >= 0, else `ProblemError`."""
    if not (_is_whole(k) and k >= 0):
        raise ProblemError(f"sample index k = {k!r} must be a whole number >= 0")
    return int(k)


def fit_gains(tau: np.ndarray, Kp: np.ndarray, Kv: np.ndarray) -> GainFit:
    """Least-squares line through each gain entry against normalised time.

    Args:
        tau: normalised sample instants, shape (N,), N >= 2 for a line (N = 1 gives a
            constant).
        Kp: proportional gains, shape (N, nv, nv).
        Kv: derivative gains, shape (N, nv, nv).

    Returns:
        The `GainFit`.
    """
    tau = np.asarray(tau, float)
    G = np.concatenate([Kp, Kv], axis=2)  # (N, nv, 2nv)
    N = len(tau)
    flat = G.reshape(N, -1)
    if N >= 2:
        A = np.column_stack([np.ones(N), tau])
        coef, *_ = np.linalg.lstsq(A, flat, rcond=None)
    else:
        coef = np.vstack([flat[0], np.zeros_like(flat[0])])
    pred = coef[0] + np.outer(tau, coef[1])
    ss_res = ((flat - pred) ** 2).sum(axis=0)
    ss_tot = ((flat - flat.mean(axis=0)) ** 2).sum(axis=0)
    scale = np.maximum(np.abs(flat).max(axis=0), 1.0)
    const = ss_tot <= (1e-12 * scale) ** 2 * N
    r2 = np.where(const, 1.0, 1.0 - ss_res / np.where(const, 1.0, ss_tot))
    paper0, paper1 = flat[0], flat[-1]
    paper_pred = paper0 + np.outer(tau, paper1 - paper0)
    shape = G.shape[1:]
    return GainFit(
        tau=tau,
        K0=coef[0].reshape(shape),
        K1=(coef[0] + coef[1]).reshape(shape),
        r2=r2.reshape(shape),
        max_error=np.abs(flat - pred).max(axis=0).reshape(shape),
        paper_K0=paper0.reshape(shape),
        paper_K1=paper1.reshape(shape),
        paper_max_error=np.abs(flat - paper_pred).max(axis=0).reshape(shape),
    )


# --------------------------------------------------------------------------- regulator
@dataclasses.dataclass(frozen=True, eq=False)
class Regulator:
    """The sampled PD regulator ``u = sat(u* - Kp (q (-) q*) - Kv (q' - q'*))``.

    See the module docstring for the sign convention and where the gains come from.

    Attributes:
        model: the nominal discrete model (for ``q (-) q*`` and the period T).
        joint_names: the controlled joints, in the order of q and u.
        t: sampling instants of the transfer [s], shape (N+1,).
        x_ref: reference states (q*, q'*), shape (N+1, nq+nv).
        u_ref: reference torques u* [N or N m], shape (N, nv).
        Kp: proportional gains [N/m or N m/rad] per step, shape (N, nv, nv).
        Kv: derivative gains [N s/m or N m s/rad] per step, shape (N, nv, nv).
        u_min: lower torque bounds, shape (nv,).
        u_max: upper torque bounds, shape (nv,).
        x_goal: the state held after the transfer, (q_end, 0), shape (nq+nv,).
        u_hold: holding torque, the nominal gravity torque at q_end, shape (nv,).
        Kp_hold: proportional gains of the hold, shape (nv, nv).
        Kv_hold: derivative gains of the hold, shape (nv, nv).
        fit: linear fit of the per-step gains (`GainFit`).
        use_fit: use the least-squares line instead of the per-step gains.
        gains_source: ``riccati`` or ``ddp``.
        terminal_weight: W of the Riccati design, shape (2nv, 2nv).
        hold_spectral_radius: spectral radius of the nominal discrete hold loop.
        nominal_error: ``q (-) q_end`` [m or rad] of the nominal robot (the design model,
            RK4) under this regulator, `NOMINAL_CHECK_HOLDS` durations into the hold, shape
            (nv,); inf where that run diverged, None when not checked (a `Regulator`
            built by hand, or a hold too long to simulate).
    """

    model: DiscreteModel
    joint_names: tuple[str, ...]
    t: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    Kp: np.ndarray
    Kv: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    x_goal: np.ndarray
    u_hold: np.ndarray
    Kp_hold: np.ndarray
    Kv_hold: np.ndarray
    fit: GainFit
    use_fit: bool = False
    gains_source: str = "riccati"
    terminal_weight: np.ndarray | None = None
    hold_spectral_radius: float = float("nan")
    nominal_error: np.ndarray | None = None

    def __post_init__(self):
        N, nv, nx = len(self.u_ref), self.model.nv, self.model.nx
        expected = {
            "t": (N + 1,),
            "x_ref": (N + 1, nx),
            "u_ref": (N, nv),
            "Kp": (N, nv, nv),
            "Kv": (N, nv, nv),
            "u_min": (nv,),
            "u_max": (nv,),
            "x_goal": (nx,),
            "u_hold": (nv,),
            "Kp_hold": (nv, nv),
            "Kv_hold": (nv, nv),
        }
        for name, shape in expected.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise ProblemError(
                    f"Regulator.{name} has shape {got}; expected {shape} (N = {N}, nv = {nv}, "
                    f"nq + nv = {nx})"
                )
            try:
                value = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise ProblemError(f"Regulator.{name} must hold numbers") from None
            bounds = name in ("u_min", "u_max")  # +-inf: no saturation on that side
            if np.any(np.isnan(value)) if bounds else not np.all(np.isfinite(value)):
                raise ProblemError(
                    f"Regulator.{name} has {'NaN' if bounds else 'non-finite'} entries"
                )
            object.__setattr__(self, name, value)  # frozen: lists stored as arrays
        if np.any(self.u_min > self.u_max):
            raise ProblemError(f"u_min {self.u_min.tolist()} > u_max {self.u_max.tolist()}")

    @property
    def N(self) -> int:
        """Number of torque steps of the transfer."""
        return len(self.u_ref)

    @property
    def nv(self) -> int:
        """Number of controlled joints."""
        return self.u_ref.shape[1]

    @property
    def dt(self) -> float:
        """Sampling period T [s]."""
        return self.model.dt

    @property
    def t_sim(self) -> float:
        """Duration of the transfer [s]."""
        return float(self.t[-1])

    def gains(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(Kp, Kv)`` used at sample k, each (nv, nv): per step, fitted, or the hold's."""
        k = _sample_index(k)
        if k >= self.N:
            return self.Kp_hold, self.Kv_hold
        if self.use_fit:
            return self.fit.gains(self.t[k] / self.t_sim)
        return self.Kp[k], self.Kv[k]

    def reference(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference ``(x*, u*)`` at sample k; the goal and the holding torque for k >= N."""
        k = _sample_index(k)
        if k >= self.N:
            return self.x_goal, self.u_hold
        return self.x_ref[k], self.u_ref[k]

    def torque(self, k: int, x: np.ndarray, saturate: bool = True) -> np.ndarray:
        """Torque at sample k (a whole number >= 0) for the finite state x (nq+nv,), shape (nv,).

        For ``k < N`` it tracks ``(x*_k, u*_k)`` with the step's gains; for ``k >= N`` it
        holds the goal with the hold gains and the nominal gravity torque.
        """
        k = _sample_index(k)
        nx = self.model.nx
        try:
            x = np.asarray(x, float)
        except (TypeError, ValueError):
            raise ProblemError(f"state = {x!r}: give {nx} = nq + nv numbers (q, q')") from None
        if x.shape != (nx,):
            raise ProblemError(f"state has shape {x.shape}; expected ({nx},) = (nq + nv,)")
        if not np.all(np.isfinite(x)):
            raise ProblemError(f"state = {x.tolist()} has non-finite entries")
        xr, ur = self.reference(k)
        Kp, Kv = self.gains(k)
        nq = self.model.nq
        dq = self.model.difference_q(xr[:nq], x[:nq])
        u = ur - Kp @ dq - Kv @ (x[nq:] - xr[nq:])
        return np.clip(u, self.u_min, self.u_max) if saturate else u

    def summary(self) -> dict:
        """JSON-ready description: source, weights, peak and hold gains, fit quality."""
        d = np.arange(self.nv)
        return {
            "gains_source": self.gains_source,
            "use_fit": self.use_fit,
            "terminal_weight_diag": (
                None if self.terminal_weight is None else np.diag(self.terminal_weight).tolist()
            ),
            "peak_kp": np.abs(self.Kp[:, d, d]).max(axis=0).tolist(),
            "peak_kv": np.abs(self.Kv[:, d, d]).max(axis=0).tolist(),
            "kp_hold": self.Kp_hold[d, d].tolist(),
            "kv_hold": self.Kv_hold[d, d].tolist(),
            "u_hold": self.u_hold.tolist(),
            "hold_spectral_radius": self.hold_spectral_radius,
            "nominal_error": (
                None
                if self.nominal_error is None
                else [float(e) if np.isfinite(e) else None for e in self.nominal_error]
            ),
            "fit": self.fit.summary(),
        }


def riccati_gains(Fx: np.ndarray, Fu: np.ndarray, R: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Time-varying LQR gains ``K_k`` (``du_k = -K_k dx_k``) for a terminal cost only.

    Minimises ``sum_k 1/2 du_k' R du_k + 1/2 dx_N' W dx_N`` subject to
    ``dx_{k+1} = Fx_k dx_k + Fu_k du_k``. Backward: ``K = (R + Fu' P Fu)^-1 Fu' P Fx``,
    ``P <- Fx' P Fx - Fx' P Fu K``, from ``P_N = W``: `ddp_pin._core.backward_pass`, the
    solver's own recursion, without bounds or running cost.

    Args:
        Fx: state Jacobians, shape (N, 2nv, 2nv).
        Fu: control Jacobians, shape (N, 2nv, nv).
        R: control weight, shape (nv, nv).
        W: terminal weight, shape (2nv, 2nv), symmetric positive semidefinite.

    Returns:
        K, shape (N, nv, 2nv).
    """
    N, ndx, nv = Fu.shape
    # the solver's compiled LQ backward pass (one recursion for both): no torque box, no
    # running cost, no regularisation, a nominal at rest (no gradient), terminal Hessian W
    Fx = np.ascontiguousarray(Fx, dtype=float)
    Fu = np.ascontiguousarray(Fu, dtype=float)
    R = np.ascontiguousarray(R, dtype=float)
    free = np.full(nv, np.inf)
    kff, K = np.zeros((N, nv)), np.empty((N, nv, ndx))
    zeros_x = np.zeros((N + 1, ndx))
    _, _, ok = _core.backward_pass(
        Fx,
        Fu,
        np.zeros((N, nv)),
        R,
        -free,
        free,
        np.zeros(ndx),
        np.array(W, dtype=float),
        0.0,
        kff,
        K,
        zeros_x,
        np.zeros((ndx, ndx)),
        zeros_x,
        zeros_x,
    )
    if not ok:
        raise ProblemError("Riccati pass failed: R + Fu' P Fu is not positive definite")
    return -K


def _weight_matrix(w, ndx: int) -> np.ndarray:
    forms = f"a scalar, a ({ndx},) diagonal or a ({ndx}, {ndx}) matrix"
    try:
        W = np.asarray(w, float)
    except (TypeError, ValueError):
        raise ProblemError(
            f"terminal_weight = {w!r}: give a number or numbers ({forms}); {w!r} is not a number"
        ) from None
    if isinstance(w, (bool, np.bool_)) or w is None:
        raise ProblemError(f"terminal_weight = {w!r}: give a number or numbers ({forms})")
    if W.shape not in ((), (ndx,), (ndx, ndx)) or not np.all(np.isfinite(W)):
        got = np.atleast_1d(W).ravel()
        shown = got.tolist() if got.size <= 2 * ndx else f"shape {W.shape}"
        raise ProblemError(
            f"terminal_weight must be {forms} of finite numbers; got {shown}"
            + (f" (shape {W.shape})" if got.size <= 2 * ndx and W.ndim else "")
        )
    if W.ndim == 0:
        W = W * np.eye(ndx)
    elif W.ndim == 1:
        W = np.diag(W)
    scale = np.abs(W).max()
    if not np.allclose(W, W.T):
        raise ProblemError(
            "terminal_weight must be symmetric positive semidefinite; |W - W'| reaches "
            f"{np.abs(W - W.T).max():.3g}"
        )
    W = 0.5 * (W + W.T)
    # eigenvalues of a singular W come out at about -eps |W|: not a negative direction
    low = np.linalg.eigvalsh(W).min()
    if low < -1e-12 * ndx * scale:
        raise ProblemError(
            f"terminal_weight must be symmetric positive semidefinite; its smallest "
            f"eigenvalue {low:.3g} < 0"
        )
    if not np.any(W):
        raise ProblemError("terminal_weight is zero: the gains would all be zero")
    return W


def _own_problem(result, problem) -> tuple[SolveResult, TransferProblem]:
    """The result and the problem it solved; a second problem must be that same one.

    Accepts the old argument order ``(problem, result)``.
    """
    if isinstance(result, TransferProblem) and isinstance(problem, SolveResult):
        result, problem = problem, result
    if not isinstance(result, SolveResult):
        raise ProblemError(
            f"design_regulator needs the SolveResult of a solve, got {type(result).__name__}"
        )
    own = result.problem
    if problem is not None and not own.same_as(problem):
        if not isinstance(problem, TransferProblem):
            raise ProblemError(
                f"design_regulator(result, problem): problem is a {type(problem).__name__}, "
                "not a TransferProblem; leave it out, the result carries its problem"
            )
        differ = own.differences(problem)
        raise ProblemError(
            f"result was solved for robot {own.robot.name!r} with dt = {own.dt} s; the problem "
            f"is robot {problem.robot.name!r} with dt = {problem.dt} s (they differ in "
            f"{', '.join(differ)}): was the result solved for another problem? "
            "design_regulator(result) uses the result's own problem"
        )
    return result, own


def _check_result(problem: TransferProblem, result: SolveResult) -> None:
    misfit = result.misfit()
    if misfit:
        raise ProblemError(f"result.{misfit}: was the result solved for another problem?")
    if not (np.all(np.isfinite(result.x)) and np.all(np.isfinite(result.u))):
        raise ProblemError("result has non-finite states or torques; cannot design a regulator")
    if not result.converged:
        # its path is a reference all the same, but not the transfer asked for: the hold
        # target (the goal) is then not where the reference ends
        warnings.warn(
            f"designing a regulator on a result that is {result.status.value}, not converged: "
            f"its reference ends {result.terminal_error:.3g} from the goal "
            f"({result.message[:120]})",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    dm = problem.model
    off = np.abs(dm.difference_q(problem.q_end, np.asarray(result.x[-1][: dm.nq], float)))
    share = off / problem.joint_scales
    if share.max() > REFERENCE_GOAL_SHARE:
        i = int(np.argmax(share))
        # a penalty solve (the paper's method, terminal="penalty") converges to its
        # relaxation: the regulator then tracks a path to elsewhere and holds the goal
        warnings.warn(
            f"the reference ends away from the goal: joint "
            f"{problem.robot.joint_names[i]!r} at {off[i]:.3g} {problem.robot.units()[i]} "
            f"from q_end (its move: {problem.joint_scales[i]:.3g} {problem.robot.units()[i]}; "
            "a penalty solve misses "
            "the goal by what its penalty allows: a larger penalty, or the default method, "
            "whose terminal state is exact)",
            RuntimeWarning,
            stacklevel=3,
        )


def _riccati_of_weight(Fx, Fu, R, W) -> np.ndarray:
    """`riccati_gains`, its failure (an overflow of a huge W) told as one of the weight."""
    K: np.ndarray | None = None
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            K = riccati_gains(Fx, Fu, R, W)
        except ProblemError:
            pass
    if K is None or not np.all(np.isfinite(K)):
        raise ProblemError(
            f"Riccati pass failed with terminal_weight up to {np.abs(W).max():.3g} (its "
            "values overflow or swamp R + Fu' P Fu): give a smaller one (default "
            f"{DEFAULT_TERMINAL_WEIGHT:g})"
        )
    return K


def _linearise(dm: DiscreteModel, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, ...]:
    N, ndx, nv = len(us), dm.ndx, dm.nv
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
    for k in range(N):
        dm.derivatives(xs[k], us[k], Fx[k], Fu[k])
    return Fx, Fu


def design_regulator(
    result: SolveResult,
    problem: TransferProblem | None = None,
    *,
    terminal_weight: float | np.ndarray = DEFAULT_TERMINAL_WEIGHT,
    diagonal: bool = True,
    gains: GainSource = "riccati",
    use_fit: bool = False,
    hold_horizon: float | None = None,
) -> Regulator:
    """Build the PD regulator of a solved transfer.

    Args:
        result: a solve (`ddp_pin.solve` or `ddp_pin.load_result`): its (x, u) is the
            reference, its ``problem`` the transfer (nominal robot, T, R, torque bounds).
        problem: optional, for the old call ``design_regulator(problem, result)`` (either
            order is accepted): it must be the result's own problem, else refused.
        terminal_weight: W of the Riccati design: a scalar (times I), a (2nv,) diagonal
            or a (2nv, 2nv) matrix, in the units of ``1/2 dx' W dx`` against ``1/2 u' R u``
            (W = 2 p I matches the paper's penalty p). Also sets the hold gains.
        diagonal: keep only the diagonal of Kp and Kv (paper eqn 36); False keeps the
            full matrices.
        gains: ``riccati`` (LQR along the reference, module docstring) or ``ddp``
            (``(Kp, Kv) = -beta`` of the result, paper eqn 35).
        use_fit: run online with the least-squares line in tau = t/t_sim (eqn 37).
        hold_horizon: horizon [s] of the receding-horizon Riccati pass that gives the
            hold gains; default the transfer duration. The hold keeps ``(q_end, 0)``
            (at rest, whatever ``v_end`` is) with the nominal ``g(q_end)``.

    Returns:
        The `Regulator`.

    Raises:
        ProblemError: unknown ``gains``, a bad weight (not numbers, not positive
            semidefinite, or so large that the Riccati pass overflows), flag or horizon, a
            non-finite ``beta`` for ``gains="ddp"``, or a ``problem`` that is not the
            result's.

    Warns:
        RuntimeWarning: the hold gains do not stabilise the nominal model at the goal; or
            the regulator, run on the nominal robot, leaves a joint more than
            `NOMINAL_CHECK_SHARE` of its move from the goal `NOMINAL_CHECK_HOLDS` durations
            after the transfer (`Regulator.nominal_error`); or the reference itself ends
            away from the goal.

    Note:
        ``gains="ddp"`` on a ``method="default"`` result inherits its zero rows where a
        bound was active and its dead-beat gains near t_sim (module docstring).
    """
    if gains not in GAIN_SOURCES:
        raise ProblemError(f"unknown gains {gains!r}; valid: {', '.join(GAIN_SOURCES)}")
    for name, flag in (("diagonal", diagonal), ("use_fit", use_fit)):
        if not isinstance(flag, (bool, np.bool_)):
            raise ProblemError(f"{name} = {flag!r} must be True or False")
    diagonal, use_fit = bool(diagonal), bool(use_fit)
    result, problem = _own_problem(result, problem)
    _check_result(problem, result)
    dm = problem.model
    nv, N, ndx = dm.nv, problem.N, dm.ndx
    W = _weight_matrix(terminal_weight, ndx)
    xs, us = np.asarray(result.x, float), np.asarray(result.u, float)
    if gains == "riccati":
        Fx, Fu = _linearise(dm, xs, us)
        K = _riccati_of_weight(Fx, Fu, problem.R, W)
    else:
        K = -np.asarray(result.beta, float)
        bad = np.flatnonzero(~np.isfinite(K).all(axis=(1, 2)))
        if bad.size:
            raise ProblemError(
                f"result.beta has non-finite entries (step {', '.join(map(str, bad[:5]))}"
                f"{', ...' if bad.size > 5 else ''}); gains='riccati' computes its own"
            )
    Kp, Kv = K[:, :, :nv].copy(), K[:, :, nv:].copy()

    # hold: receding-horizon gains on the model linearised at the goal, at rest
    x_goal = np.concatenate([problem.q_end, np.zeros(nv)])
    u_hold = dm.gravity(problem.q_end)
    if hold_horizon is not None and not _is_real(hold_horizon):
        # a bool was 1 s, a string "0.4" was read as 0.4 s (an audit)
        raise ProblemError(f"hold_horizon = {hold_horizon!r}: give a number of seconds")
    horizon = problem.duration if hold_horizon is None else float(hold_horizon)
    if not (np.isfinite(horizon) and round(horizon / problem.dt) >= 1):
        raise ProblemError(
            f"hold_horizon = {hold_horizon} s must be at least one period dt = {problem.dt} s"
        )
    n_hold = round(horizon / problem.dt)
    if n_hold > MAX_HOLD_STEPS:
        raise ProblemError(
            f"hold_horizon = {hold_horizon} s is {n_hold} periods, more than {MAX_HOLD_STEPS}: "
            "the hold gains settle long before (each period stores a gain), give a shorter one"
        )
    A, B = np.zeros((ndx, ndx)), np.zeros((ndx, nv))
    dm.derivatives(x_goal, u_hold, A, B)
    K_hold = _riccati_of_weight(
        np.broadcast_to(A, (n_hold, ndx, ndx)),
        np.broadcast_to(B, (n_hold, ndx, nv)),
        problem.R,
        W,
    )[0]
    Kp_hold, Kv_hold = K_hold[:, :nv].copy(), K_hold[:, nv:].copy()

    if diagonal:
        Kp = Kp * np.eye(nv)
        Kv = Kv * np.eye(nv)
        Kp_hold = np.diag(np.diag(Kp_hold))
        Kv_hold = np.diag(np.diag(Kv_hold))
    closed = A - B @ np.hstack([Kp_hold, Kv_hold])
    rho = float(np.abs(np.linalg.eigvals(closed)).max())
    if not rho < 1.0:
        rho_full = float(np.abs(np.linalg.eigvals(A - B @ K_hold)).max())
        if diagonal and rho_full < 1.0:
            hint = (
                ": the diagonal gains (eqn 36) drop a coupling that matters here, try "
                "diagonal=False"
            )
        else:
            hint = (
                (f"; nor do the full gains (spectral radius {rho_full:.4g})" if diagonal else "")
                + ": try another terminal_weight (one that weighs every joint's position) "
                "or hold_horizon"
            )
        warnings.warn(
            f"the hold gains do not stabilise the nominal model at the goal (spectral radius "
            f"{rho:.4g} >= 1)"
            + hint
            + f"; hold Kp diagonal {np.round(np.diag(Kp_hold), 4).tolist()}",
            RuntimeWarning,
            stacklevel=2,
        )
    tau = result.t[:N] / result.t[N]
    regulator = Regulator(
        model=dm,
        joint_names=tuple(problem.robot.joint_names),
        t=np.asarray(result.t, float).copy(),
        x_ref=xs.copy(),
        u_ref=us.copy(),
        Kp=Kp,
        Kv=Kv,
        u_min=problem.u_min.copy(),
        u_max=problem.u_max.copy(),
        x_goal=x_goal,
        u_hold=u_hold,
        Kp_hold=Kp_hold,
        Kv_hold=Kv_hold,
        fit=fit_gains(tau, Kp, Kv),
        use_fit=use_fit,
        gains_source=gains,
        terminal_weight=W,
        hold_spectral_radius=rho,
    )
    period = max(problem.duration, horizon)
    return _checked_on_nominal(regulator, problem, period, rho < 1.0, diagonal)


def _checked_on_nominal(
    regulator: Regulator, problem: TransferProblem, period: float, warn: bool, diagonal: bool
) -> Regulator:
    """The regulator with its `Regulator.nominal_error`, warned about when it is large.

    The nominal robot is driven through the transfer and NOMINAL_CHECK_HOLDS ``period``
    [s] of hold (`ddp_pin.simulate.simulate_closed_loop`, RK4); ``warn`` False when the hold
    test has warned already, ``diagonal`` as `design_regulator`'s (the hint).
    """
    from .simulate import simulate_closed_loop  # simulate builds on this module

    settle = NOMINAL_CHECK_HOLDS * period
    try_also = (
        "; try diagonal=False, gains='ddp'"
        if diagonal and regulator.nv > 1
        else "; try gains='ddp'"
    ) + " or another terminal_weight / hold_horizon"

    def warn_off_goal(why: str) -> None:
        if warn:
            warnings.warn(
                f"the regulator does not bring the nominal robot itself to the goal: {why}"
                + try_also,
                RuntimeWarning,
                stacklevel=4,
            )

    with np.errstate(all="ignore"):
        try:
            run = simulate_closed_loop(regulator, problem.robot, settle_time=settle)
        except ProblemError:  # too many periods to simulate: not checked
            return regulator
        except SimulationError as exc:  # the nominal closed loop diverged
            warn_off_goal(str(exc))
            return dataclasses.replace(regulator, nominal_error=np.full(regulator.nv, np.inf))
    error = run.static_error
    regulator = dataclasses.replace(regulator, nominal_error=error)
    scales = problem.joint_scales
    share = np.where(np.isfinite(error), np.abs(error) / scales, np.inf)
    worst = int(np.argmax(share))
    if share[worst] > NOMINAL_CHECK_SHARE:
        name, unit = problem.robot.joint_names[worst], problem.robot.units()[worst]
        lost = np.abs(run.transfer_end_error[worst]) / scales[worst] > NOMINAL_CHECK_SHARE
        warn_off_goal(
            f"{settle:g} s after the transfer joint {name!r} is {error[worst]:.3g} {unit} "
            f"from q_end (its move: {scales[worst]:.3g} {unit})"
            + ("; it lost the reference during the transfer" if lost else "")
        )
    return regulator
