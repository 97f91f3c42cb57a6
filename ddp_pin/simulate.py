"""Closed-loop simulation of a "real" robot under the sampled PD regulator (paper section 4).

The regulator is designed on the nominal model; the real robot is a second `Robot` whose
masses or inertias differ (`Robot.with_body_mass`, `with_body_scaled`, `with_payload`).
It is integrated in continuous time with Pinocchio's ``aba`` on the real model, never
with the controller's Euler step:

- DAC (eqn 5): the torque ``u^k = regulator.torque(k, x^k)`` is held over ``[kT, (k+1)T)``;
- ADC: the state is read at each sampling instant ``kT``;
- ``method="rk4"``: classical Runge-Kutta with ``substeps`` steps per period (error
  O((T/substeps)^4)); ``method="solve_ivp"``: SciPy's DOP853 with tight tolerances, one
  call per period (the torque jumps at the sampling instants, so no call crosses one).

Within a period the configuration is written ``q(t) = q^k (+) dq(t)`` and ``(dq, q')`` is
integrated with ``dq' = q'``. This is exact for the joints of fixed-base arms (revolute,
prismatic, continuous: one-dof joints whose configuration groups are abelian), so
continuous joints (``nq != nv``) need no special care.

The run goes on past the transfer for ``settle_time`` (hold phase), where the regulator
holds the goal. Errors are measured against the reference ``x*`` during the transfer and
against the goal after it.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Literal, get_args

import numpy as np
import pinocchio as pin

from .dynamics import RK4_DAMPING_STEPS, DiscreteModel, damping_time_constant
from .errors import ProblemError, RobotError, SimulationError
from .regulator import Regulator, _is_real, _is_whole
from .robot import Robot, joint_units

#: The integrators of the real robot in `simulate_closed_loop` (module docstring).
SimMethod = Literal["rk4", "solve_ivp"]
SIM_METHODS: tuple[SimMethod, ...] = get_args(SimMethod)
#: RK4 steps per sampling period of the real robot by default (more where damping needs)
SUBSTEPS = 20
#: most sampling periods of one `simulate_closed_loop` run (transfer and hold)
MAX_SIM_PERIODS = 1_000_000


@dataclasses.dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """A closed-loop run of the real robot.

    Attributes:
        t: sampling instants [s], shape (K+1,), K = N + hold periods.
        x: measured states (q, q') at those instants, shape (K+1, nq+nv).
        u: torques applied (saturated) [N or N m], shape (K, nv).
        u_requested: torques before saturation, shape (K, nv).
        x_ref: what x is compared with: x* during the transfer, the goal after it,
            shape (K+1, nq+nv).
        position_error: ``q (-) q_ref`` [m or rad], shape (K+1, nv).
        velocity_error: ``q' - q'_ref`` [m/s or rad/s], shape (K+1, nv).
        tool_error: distance between the real tool and the reference tool [m], (K+1,).
        n_transfer: number of periods of the transfer, N (``t[N] = t_sim``).
        u_min: lower torque bounds, shape (nv,).
        u_max: upper torque bounds, shape (nv,).
        joint_names: the joints, in the order of q and u.
        joint_units: each joint's position unit, ``m`` or ``rad``, in that order (the
            plots' labels).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_requested: np.ndarray
    x_ref: np.ndarray
    position_error: np.ndarray
    velocity_error: np.ndarray
    tool_error: np.ndarray
    n_transfer: int
    u_min: np.ndarray
    u_max: np.ndarray
    joint_names: tuple[str, ...]
    joint_units: tuple[str, ...] = ()

    @property
    def error_norm(self) -> np.ndarray:
        """Euclidean norm of the position error at each sample [m or rad], shape (K+1,)."""
        return np.linalg.norm(self.position_error, axis=1)

    @property
    def static_error(self) -> np.ndarray:
        """Position error at the last sample (the end of the hold), shape (nv,)."""
        return self.position_error[-1].copy()

    @property
    def final_velocity_error(self) -> np.ndarray:
        """Velocity at the last sample minus the goal's (0), shape (nv,)."""
        return self.velocity_error[-1].copy()

    @property
    def transfer_end_error(self) -> np.ndarray:
        """Position error at t_sim, shape (nv,)."""
        return self.position_error[self.n_transfer].copy()

    @property
    def max_tracking_error(self) -> float:
        """Largest position error norm during the transfer (samples 0 .. N)."""
        return float(self.error_norm[: self.n_transfer + 1].max())

    @property
    def max_torque(self) -> np.ndarray:
        """Largest |u| per joint over the run [N or N m], shape (nv,)."""
        return np.abs(self.u).max(axis=0)

    @property
    def saturated_fraction(self) -> np.ndarray:
        """Fraction of periods where the requested torque was clipped, per joint (nv,)."""
        clipped = (self.u_requested > self.u_max) | (self.u_requested < self.u_min)
        return clipped.mean(axis=0)

    @property
    def bounds_respected(self) -> bool:
        """True when every applied torque lies within [u_min, u_max]."""
        return bool(np.all(self.u >= self.u_min) and np.all(self.u <= self.u_max))

    def summary(self) -> dict:
        """JSON-ready digest of the run."""
        return {
            "joints": list(self.joint_names),
            "max_tracking_error": self.max_tracking_error,
            "transfer_end_error": self.transfer_end_error.tolist(),
            "static_error": self.static_error.tolist(),
            "final_velocity_error": self.final_velocity_error.tolist(),
            "max_torque": self.max_torque.tolist(),
            "saturated_fraction": self.saturated_fraction.tolist(),
            "bounds_respected": self.bounds_respected,
        }


def _check_real_robot(regulator: Regulator, real_robot: Robot, caller: str) -> None:
    if not isinstance(regulator, Regulator):
        raise ProblemError(
            f"{caller} needs a Regulator (design_regulator(result)), got {type(regulator).__name__}"
        )
    if not isinstance(real_robot, Robot):
        simple = real_robot is None or isinstance(real_robot, (str, int, float))
        given = f"real_robot = {real_robot!r} is a" if simple else "real_robot is a"
        raise ProblemError(
            f"{given} {type(real_robot).__name__}, not a Robot (load_robot(...), then "
            "with_body_mass / with_payload for a wrong load)"
        )
    m = regulator.model
    if (real_robot.nq, real_robot.nv) != (m.nq, m.nv):
        raise ProblemError(
            f"real robot {real_robot.name!r} has nq = {real_robot.nq}, nv = {real_robot.nv} "
            f"(joints {list(real_robot.joint_names)}); the regulator was designed for "
            f"nq = {m.nq}, nv = {m.nv} (joints {list(regulator.joint_names)})"
        )
    if tuple(real_robot.joint_names) != tuple(regulator.joint_names):
        raise ProblemError(
            f"real robot {real_robot.name!r} has joints {list(real_robot.joint_names)}; the "
            f"regulator was designed for {list(regulator.joint_names)} (same order needed)"
        )


def _initial_state(x0, robot: Robot) -> np.ndarray:
    """``x0`` as (q, q') in Pinocchio's form, shape (nq + nv,), checked.

    Its configuration goes through `Robot.q_from_angles`, as ``q0`` and ``q_end`` of a
    problem do: one angle per continuous joint (nv + nv values), or a unit (cos, sin)
    pair (nq + nv values).
    """
    nq, nv = robot.nq, robot.nv
    forms = f"{nq + nv} = nq + nv"
    if nq != nv:
        forms = (
            f"{nv + nv} (one angle per continuous joint, then q') or {forms} (a (cos, sin) pair)"
        )
    try:
        arr = np.atleast_1d(np.asarray(x0, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ProblemError(f"x0 = {x0!r}: give {forms} numbers (q, q')") from None
    if arr.size not in (nq + nv, nv + nv):
        raise ProblemError(
            f"x0 has {arr.size} entries; expected {forms} values (q, q') for joints "
            f"{', '.join(robot.joint_names)}"
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"x0 = {arr.tolist()} has non-finite entries")
    n = arr.size - nv
    try:
        q = robot.q_from_angles(arr[:n], "x0's q")
    except RobotError as exc:
        then = f", then the {nv} velocities" if "instead" in str(exc) else ""
        raise ProblemError(f"{exc}{then}") from None
    return np.concatenate([q, arr[n:]])


class _Plant:
    """Continuous dynamics of the real robot over one sampling period, torque held.

    ``damping`` (nv,) or None: the joints' viscous damping, the torque ``-damping q'``
    (the nominal model's, `DiscreteModel.damping`).
    """

    def __init__(self, model: pin.Model, damping: np.ndarray | None = None):
        self.model = model
        self.damping = damping
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.euclidean = model.nq == model.nv
        self._rk4: DiscreteModel | None = None
        self._rk4_key: tuple[float, int] | None = None

    def q_of(self, q0: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return q0 + dq if self.euclidean else pin.integrate(self.model, q0, dq)

    def rhs(self, q0: np.ndarray, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        nv = self.nv
        v = y[nv:]
        if self.damping is not None:
            u = u - self.damping * v
        a = pin.aba(self.model, self.data, self.q_of(q0, y[:nv]), v, u)
        return np.concatenate([v, a])

    def period(self, x: np.ndarray, u: np.ndarray, T: float, method: SimMethod, substeps: int):
        nq, nv = self.nq, self.nv
        q0 = x[:nq]
        y = np.concatenate([np.zeros(nv), x[nq:]])
        if method == "rk4":
            # the toolkit's own RK4 step (compiled where the model allows), h = T / substeps
            key = (T, substeps)
            if self._rk4 is None or self._rk4_key != key:
                self._rk4 = DiscreteModel(self.model, T / substeps, "rk4", damping=self.damping)
                self._rk4_key = key
            step = self._rk4.step
            xk = np.array(x, dtype=float)
            for _ in range(substeps):
                xk = step(xk, u)
            return xk
        else:
            from scipy.integrate import solve_ivp

            sol = solve_ivp(
                lambda _t, yy: self.rhs(q0, yy, u),
                (0.0, T),
                y,
                method="DOP853",
                rtol=1e-10,
                atol=1e-12,
            )
            if not sol.success:
                raise SimulationError(f"solve_ivp failed over a period: {sol.message}")
            y = sol.y[:, -1]
        return np.concatenate([self.q_of(q0, y[:nv]), y[nv:]])


def simulate_closed_loop(
    regulator: Regulator,
    real_robot: Robot,
    *,
    settle_time: float = 0.5,
    method: SimMethod = "rk4",
    substeps: int | None = None,
    x0: np.ndarray | None = None,
) -> ClosedLoopResult:
    """Run the real robot under the regulator: the transfer, then ``settle_time`` of hold.

    Args:
        regulator: the `Regulator` (designed on the nominal model).
        real_robot: the robot that is actually driven; same joints as the nominal one.
        settle_time: hold time after the transfer [s], >= 0, rounded to whole periods.
        method: ``rk4`` (fixed step, ``substeps`` per period) or ``solve_ivp`` (DOP853).
        substeps: RK4 steps per sampling period (``rk4`` only), >= 1; default 20, or
            as many as the joints' damping needs to be stable (`SUBSTEPS`).
        x0: initial state (q, q') of the real robot [m or rad, m/s or rad/s]; default the
            reference's. ``q`` as for ``q0`` of a problem: one value per joint (an angle for
            a continuous joint), shape (nv + nv,), or Pinocchio's form with a unit
            (cos, sin) pair per continuous joint, shape (nq + nv,).

    Returns:
        The `ClosedLoopResult`.

    Raises:
        ProblemError: not a `Regulator` or not a `Robot`, a real robot with other joints,
            a bad method, substeps, time (more than `MAX_SIM_PERIODS` periods) or state.
    """
    _check_real_robot(regulator, real_robot, "simulate_closed_loop")
    if method not in SIM_METHODS:
        raise ProblemError(f"unknown simulation method {method!r}; valid: {', '.join(SIM_METHODS)}")
    given = substeps is not None
    if given and method != "rk4":
        raise ProblemError(
            f"substeps = {substeps!r} is for method='rk4'; method={method!r} chooses its own "
            "steps: leave substeps out"
        )
    if substeps is not None and not (_is_whole(substeps) and substeps >= 1):
        raise ProblemError(f"substeps = {substeps!r} must be a whole number >= 1")
    substeps = SUBSTEPS if substeps is None else int(substeps)
    if not (_is_real(settle_time) and np.isfinite(settle_time) and settle_time >= 0):  # no bool
        raise ProblemError(f"settle_time = {settle_time!r} s must be a number >= 0")
    dm = regulator.model
    T, N, nq, nv = dm.dt, regulator.N, dm.nq, dm.nv
    K = N + int(round(settle_time / T))
    if K > MAX_SIM_PERIODS:
        raise ProblemError(
            f"settle_time = {settle_time:g} s makes {K} periods of {T} s with the transfer, "
            f"more than {MAX_SIM_PERIODS}: give a shorter one"
        )
    x = np.empty((K + 1, dm.nx))
    x[0] = regulator.x_ref[0] if x0 is None else _initial_state(x0, real_robot)
    u = np.empty((K, nv))
    u_req = np.empty((K, nv))
    if dm.damping is not None and method == "rk4":
        # RK4 takes the damping explicitly: stable only on substeps of < 2.5 time constants
        # along the whole reference (a path may fold the arm on the way), and the start
        qs = np.vstack([x[0, :nq], regulator.x_ref[:, :nq]])
        tau, _ = damping_time_constant(real_robot.model, dm.damping, qs)
        need = math.ceil(T / (RK4_DAMPING_STEPS * tau)) if tau < math.inf else 1
        if not given:
            substeps = max(substeps, need)
        elif substeps < need:
            raise ProblemError(
                f"substeps = {substeps}: the joints' damping has time constants down to "
                f"{tau:.3g} s, and RK4 on T / substeps = {T / substeps:.3g} s is unstable "
                f"above {RK4_DAMPING_STEPS:g} of them: give substeps >= {need}"
            )
    plant = _Plant(real_robot.model, dm.damping)
    for k in range(K):
        u_req[k] = regulator.torque(k, x[k], saturate=False)
        u[k] = np.clip(u_req[k], regulator.u_min, regulator.u_max)
        x[k + 1] = plant.period(x[k], u[k], T, method, substeps)
        if not np.all(np.isfinite(x[k + 1])):
            raise SimulationError(
                f"the closed loop diverged at t = {(k + 1) * T:.4g} s (non-finite state)"
            )
    x_ref = np.empty_like(x)
    x_ref[: N + 1] = regulator.x_ref
    x_ref[N + 1 :] = regulator.x_goal
    perr = np.array([dm.difference_q(x_ref[k, :nq], x[k, :nq]) for k in range(K + 1)])
    verr = x[:, nq:] - x_ref[:, nq:]
    tool = np.array(
        [
            np.linalg.norm(
                real_robot.tool_position(x[k, :nq]) - real_robot.tool_position(x_ref[k, :nq])
            )
            for k in range(K + 1)
        ]
    )
    return ClosedLoopResult(
        t=np.arange(K + 1) * T,
        x=x,
        u=u,
        u_requested=u_req,
        x_ref=x_ref,
        position_error=perr,
        velocity_error=verr,
        tool_error=tool,
        n_transfer=N,
        u_min=regulator.u_min.copy(),
        u_max=regulator.u_max.copy(),
        joint_names=tuple(regulator.joint_names),
        joint_units=joint_units(dm.model),
    )


def _rest_spectral_radius(
    regulator: Regulator, real_robot: Robot, q: np.ndarray, u: np.ndarray
) -> float:
    """Spectral radius of the sampled hold linearised at the rest point (q, 0), torque u.

    The real robot's continuous dynamics at rest, ``d(dx)/dt = A dx + B du`` (Pinocchio's
    ABA derivatives, the joints' damping), sampled exactly with the torque held over each
    period (``expm``, as `simulate_closed_loop` holds it), in closed loop with the hold
    gains ``du = -(Kp_hold dq + Kv_hold dq')``. Below 1: the rest point is stable. An
    audit found the symmetric part of ``Kp_hold + dg/dq`` (the test before) not positive
    definite where the simulation rested there (UR5, full LQR gains).
    """
    from scipy.linalg import expm

    m = real_robot.model
    nv, T = m.nv, regulator.dt
    d = m.createData()
    pin.computeABADerivatives(m, d, q, np.zeros(nv), u)
    Minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
    da_dv = d.ddq_dv.copy()
    if regulator.model.damping is not None:
        da_dv -= Minv * regulator.model.damping  # the torque -damping q'
    block = np.zeros((3 * nv, 3 * nv))
    block[:nv, nv : 2 * nv] = np.eye(nv)
    block[nv : 2 * nv, :nv] = d.ddq_dq
    block[nv : 2 * nv, nv : 2 * nv] = da_dv
    block[nv : 2 * nv, 2 * nv :] = Minv
    F = expm(T * block)
    A, B = F[: 2 * nv, : 2 * nv], F[: 2 * nv, 2 * nv :]
    closed = A - B @ np.hstack([regulator.Kp_hold, regulator.Kv_hold])
    return float(np.abs(np.linalg.eigvals(closed)).max())


def predicted_static_error(
    regulator: Regulator, real_robot: Robot, iterations: int = 20
) -> np.ndarray:
    """Static error of the hold on the real robot, ``q_f (-) q_end``, shape (nv,).

    At rest the hold law balances the real gravity: ``g_real(q_f) = u_hold - Kp_hold e``
    with ``e = q_f (-) q_end`` and ``u_hold = g_nominal(q_end)``; solved by Newton from
    ``e = 0``. For a prismatic vertical axis ``g`` does not depend on q and this is the
    closed form ``e = -(m_real - m_nominal) g0 / Kp_hold``: a heavier real load sags
    (e < 0). Saturation is not modelled (compare the result with the bounds).

    Args:
        regulator: the `Regulator`.
        real_robot: the real robot (same joints).
        iterations: Newton iterations at most.

    Raises:
        ProblemError: a real robot with other joints, bad ``iterations``, or a hold with no
            isolated rest point (``Kp_hold + dg/dq`` singular).
        SimulationError: Newton did not converge within ``iterations``.

    Warns:
        RuntimeWarning: the rest torque ``u_hold - Kp_hold e`` is outside the torque
            bounds: the saturated real hold does not rest at the value returned; or the
            rest point is unstable (the sampled hold linearised there has a spectral
            radius >= 1, `_rest_spectral_radius`: Newton finds the nearest rest point,
            stable or not).
    """
    _check_real_robot(regulator, real_robot, "predicted_static_error")
    if not (_is_whole(iterations) and iterations >= 1):
        raise ProblemError(f"iterations = {iterations!r} must be a whole number >= 1")
    m, d = real_robot.model, real_robot.model.createData()
    nq = regulator.model.nq
    q_end = regulator.x_goal[:nq]
    Kp = regulator.Kp_hold

    def residual(e):
        q = q_end + e if nq == m.nv else pin.integrate(m, q_end, e)
        g = pin.computeGeneralizedGravity(m, d, q).copy()
        F = g - regulator.u_hold + Kp @ e
        return q, F, g

    e = np.zeros(regulator.nv)
    for _ in range(int(iterations)):
        q, F, _ = residual(e)
        J = pin.computeGeneralizedGravityDerivatives(m, d, q) + Kp
        try:
            step = np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            step = np.full_like(e, np.nan)
        if not np.all(np.isfinite(step)):
            raise ProblemError(
                f"Kp_hold + dg/dq is singular at e = {e.tolist()} (hold Kp diagonal "
                f"{np.diag(Kp).tolist()}): the hold has no isolated rest point"
            )
        e = e - step
        if np.abs(step).max() <= 1e-14 * (1.0 + np.abs(e).max()):
            break
    _, F, g = residual(e)
    scale = 1.0 + np.abs(g).max() + np.abs(regulator.u_hold).max() + np.abs(Kp @ e).max()
    if not np.abs(F).max() <= 1e-9 * scale:
        n = int(iterations)
        raise SimulationError(
            f"predicted_static_error: Newton did not converge in {n} iteration"
            f"{'s' * (n != 1)} (torque residual {np.abs(F).max():.3g} N or N m at e = "
            f"{e.tolist()}): give more iterations, or the hold has no rest point near the goal"
        )
    # a rest point the hold can keep (Newton finds the nearest rest point, stable or not:
    # on a 4-joint arm with a 0.5 kg payload one where the simulation settles elsewhere)
    u_rest = regulator.u_hold - Kp @ e
    rho = _rest_spectral_radius(regulator, real_robot, residual(e)[0], u_rest)
    if not rho < 1.0:
        warnings.warn(
            f"predicted_static_error: the rest point e = {np.round(e, 6).tolist()} is "
            f"unstable (the sampled hold linearised there has spectral radius {rho:.4g} >= 1): "
            "the real hold does not stay there; simulate_closed_loop shows where it settles",
            RuntimeWarning,
            stacklevel=2,
        )
    out = (u_rest < regulator.u_min) | (u_rest > regulator.u_max)
    if np.any(out):
        joints = [regulator.joint_names[j] for j in np.flatnonzero(out)]
        warnings.warn(
            f"predicted_static_error: the rest torque {np.round(u_rest, 4).tolist()} is "
            f"outside the bounds on {', '.join(joints)} ([{regulator.u_min.tolist()}, "
            f"{regulator.u_max.tolist()}]): the saturated real hold does not rest at "
            f"e = {np.round(e, 6).tolist()}",
            RuntimeWarning,
            stacklevel=2,
        )
    return e
