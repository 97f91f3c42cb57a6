"""Where a solve starts: the quintic from x0 to x_end, driven by inverse dynamics.

The default start (`initial_trajectory`) is a rest-to-rest quintic in joint space
(`quintic_states`, through ``pin.integrate`` so that continuous joints stay right) and
the problem's own step driven along it by inverse dynamics (`tracking_rollout`, one
``pin.rnea`` per knot): a trajectory without gaps that ends at x_end. When its torques
would leave the bounds, the quintic's states with clipped torques and gaps
(`gapped_start`), which the solver closes. `initial_torques`, gravity compensation at q0,
is the paper's start and the solver's second one (docs/algorithm.md#start).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .dynamics import DiscreteModel
from .problem import TransferProblem

#: `tracking_rollout` checks the bounds every this many knots (and stops at a torque past them)
TRACK_CHECK = 16


def initial_torques(problem: TransferProblem) -> np.ndarray:
    """Gravity compensation at q0 for every step, clipped to the bounds: shape (N, nv)."""
    dm = DiscreteModel(problem.robot.model, problem.dt, problem.integrator)
    g = dm.gravity(problem.q0)
    return np.tile(np.clip(g, problem.u_min, problem.u_max), (problem.N, 1))


def quintic(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic Hermite basis on s in [0, 1]: ``(h, h', h'')`` for the rest-to-rest part.

    Returns arrays of shape (3, len(s)): rows for the start velocity, the displacement and
    the end velocity (times the duration); values, first and second derivatives in s.
    """
    powers = np.asarray(s, float)[None, :] ** np.arange(6)[:, None]  # s^0 .. s^5
    return _QUINTIC @ powers, _QUINTIC_D1 @ powers, _QUINTIC_D2 @ powers


# coefficients of s^0 .. s^5 of the quintic Hermite basis and of its two derivatives
_QUINTIC = np.array(
    [[0, 1, 0, -6, 8, -3], [0, 0, 0, 10, -15, 6], [0, 0, 0, -4, 7, -3]], dtype=float
)
_QUINTIC_D1 = np.hstack([_QUINTIC[:, 1:] * np.arange(1, 6), np.zeros((3, 1))])
_QUINTIC_D2 = np.hstack([_QUINTIC_D1[:, 1:] * np.arange(1, 6), np.zeros((3, 1))])


def initial_trajectory(
    problem: TransferProblem, dm: DiscreteModel | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The default start: a quintic from x0 to x_end (`quintic_states`) and its inverse dynamics.

    When the quintic's torques fit the bounds, the start is `tracking_rollout`: the
    problem's own step driven along the quintic by discrete inverse dynamics, a
    trajectory without gaps (ending at x_end for both Euler steps, within the step's
    O(T^3) of it for RK4). Otherwise `gapped_start`: the quintic's states themselves with
    clipped torques; the solver then closes the gaps in its first step. ``dm``: a model
    of the problem with scratch memory of its own (the solver's), for `tracking_rollout`.

    Returns:
        ``(xs, us)``: states (N+1, nq+nv) and torques (N, nv).
    """
    xs = quintic_states(problem)
    tracked = tracking_rollout(problem, xs[:, : problem.robot.nq], dm)
    if tracked is not None:
        return tracked
    return gapped_start(problem, xs)


def quintic_states(problem: TransferProblem) -> np.ndarray:
    """The quintic from x0 to x_end at the knots: states (N+1, nq+nv), ending at x_end.

    ``q(t) = q0 (+) p(t/t_sim)`` with p the quintic Hermite interpolation of the tangent
    displacement ``q_end (-) q0`` (zero acceleration at both ends, the given boundary
    velocities), through ``pin.integrate`` so that continuous joints stay on their circle.
    """
    model, N, D = problem.robot.model, problem.N, problem.duration
    dq = pin.difference(model, problem.q0, problem.q_end)
    h, d1, _ = quintic(np.arange(N + 1) / N)
    ps = np.outer(h[0], D * problem.v0) + np.outer(h[1], dq) + np.outer(h[2], D * problem.v_end)
    vs = (
        np.outer(d1[0], D * problem.v0) + np.outer(d1[1], dq) + np.outer(d1[2], D * problem.v_end)
    ) / D
    if model.nq == model.nv:  # a vector space: q0 (+) p = q0 + p
        qs = problem.q0 + ps
    else:
        qs = np.array([pin.integrate(model, problem.q0, p) for p in ps])
    qs[-1], vs[0], vs[-1] = problem.q_end, problem.v0, problem.v_end
    return np.hstack([qs, vs])


def gapped_start(problem: TransferProblem, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States xs (N+1, nq+nv) with their torques `quintic_torques`, clipped to the bounds.

    The pair is not dynamically consistent: a multiple-shooting start, with gaps. Returns
    ``(xs, us)``, us of shape (N, nv).
    """
    us = quintic_torques(problem, xs)
    np.clip(us, problem.u_min, problem.u_max, out=us)
    return xs, us


def quintic_torques(problem: TransferProblem, xs: np.ndarray) -> np.ndarray:
    """``pin.rnea(q_k, v_k, (v_{k+1} - v_k) / T)`` along states xs (N+1, nq+nv): (N, nv).

    Plus the damping torque (`damping_torques`).
    """
    model, N, T, nq = problem.robot.model, problem.N, problem.dt, problem.robot.nq
    acc = np.diff(xs[:, nq:], axis=0) / T
    data, rnea = model.createData(), pin.rnea
    us = np.empty((N, model.nv))
    for k in range(N):
        us[k] = rnea(model, data, xs[k, :nq], xs[k, nq:], acc[k])
    return us + damping_torques(problem, xs)


def damping_torques(problem: TransferProblem, xs: np.ndarray) -> np.ndarray:
    """What the damping takes from each step's torque along states xs (N+1, nq+nv).

    ``d q'_{k+1}`` for both Euler steps (the damping implicit), ``d q'_k`` for RK4 (an
    estimate: its start is rolled out); zeros without damping. Shape (N, nv).
    """
    v = xs[:, problem.robot.nq :]
    if problem.damping is None:
        return np.zeros_like(v[1:])
    return problem.damping * (v[:-1] if problem.integrator == "rk4" else v[1:])


def tracking_rollout(
    problem: TransferProblem, qs: np.ndarray, dm: DiscreteModel | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The problem's own step, driven along the positions ``qs`` (N+1, nq) by inverse dynamics.

    At each knot the torque is ``pin.rnea(q_k, v_k, (v_next - v_k) / T)`` from the state
    actually reached, with ``v_next`` the velocity that reaches the next reference
    position: ``(q_ref,k+1 (-) q_k) / T`` for semi-implicit Euler (``q+ = q (+) T v+``),
    and for RK4, where it corrects at each step what RK4 adds to that; for explicit Euler
    (``q+ = q (+) T v``: the torque sets the velocity one knot on) the velocity aimed at
    the reference two knots on. The last step aims at ``v_end``, and the reference's
    second-to-last position is moved so that it arrives at ``q_end`` (for explicit Euler
    its second one instead: ``q_1 = q_0 (+) T v0``, whatever the torque). Both Euler steps then
    follow the reference exactly, so their states are written in closed form (one
    ``pin.rnea`` per knot, no steps); RK4 is rolled out knot by knot.

    A gap-free start matters: closing gaps by feedback (the multiple-shooting start)
    drives the light wrists of a UR10 through its high-gain LQ feedback into the
    torque bounds: measured, 3.5-73 rad/s past their URDF velocity limits, from a
    quintic that stays inside them.

    ``dm`` is a `DiscreteModel` of the problem whose scratch memory (Pinocchio Data) this
    may use; by default a copy of the problem's where it is needed.

    Returns:
        ``(xs, us)``: states (N+1, nq+nv), exactly the reference for both Euler steps,
        and torques (N, nv); None when a torque would leave the bounds.
    """
    model, N, T = problem.robot.model, problem.N, problem.dt
    nq = model.nq
    if dm is None:
        # the shared model's state helpers use no scratch memory; RK4's steps do: a copy
        dm = problem.model.copy() if problem.integrator == "rk4" else problem.model
        data = model.createData()
    else:
        data = dm.data
    rnea = pin.rnea
    xs = np.empty((N + 1, nq + model.nv))
    us = np.empty((N, model.nv))
    qs = qs.copy()
    if problem.integrator == "euler":
        # q+ = q (+) T v: the first step moves by T v0, the others follow the reference
        qs[1] = dm.integrate_q(qs[0], T * problem.v0)
    elif N >= 2:
        qs[N - 1] = dm.integrate_q(qs[N], -T * problem.v_end)
    if problem.integrator != "rk4":
        # both Euler steps follow the reference exactly: its states in closed form
        dv = dm.difference_q
        steps = (
            (qs[1:] - qs[:-1])
            if dm.euclidean
            else np.array([dv(a, b) for a, b in zip(qs[:-1], qs[1:])])
        )
        xs[:, :nq] = qs
        if problem.integrator == "euler":  # v_k = (q_k+1 (-) q_k) / T, k = 1 .. N-1
            xs[1:N, nq:] = steps[1:] / T
        else:  # v_k+1 = (q_k+1 (-) q_k) / T, k = 0 .. N-2
            xs[1:N, nq:] = steps[:-1] / T
        xs[0, nq:], xs[N, nq:] = problem.v0, problem.v_end
        acc = np.diff(xs[:, nq:], axis=0) / T
        damp = damping_torques(problem, xs)
        for k in range(N):
            us[k] = rnea(model, data, qs[k], xs[k, nq:], acc[k]) + damp[k]
            # a torque out of the bounds ends the attempt; checked every TRACK_CHECK knots
            if (k + 1) % TRACK_CHECK == 0 and not _inside(us[k + 1 - TRACK_CHECK : k + 1], problem):
                return None
    else:
        xs[0] = problem.x0
        for k in range(N):
            q, v = xs[k, :nq], xs[k, nq:]
            v_next = problem.v_end if k == N - 1 else dm.difference_q(q, qs[k + 1]) / T
            us[k] = rnea(model, data, q, v, (v_next - v) / T)
            if problem.damping is not None:
                us[k] += problem.damping * v
            if (k + 1) % TRACK_CHECK == 0 and not _inside(us[k + 1 - TRACK_CHECK : k + 1], problem):
                return None
            dm.step(xs[k], us[k], out=xs[k + 1])
    if not _inside(us, problem) or not np.all(np.isfinite(xs)):
        return None
    return xs, us


def _inside(us: np.ndarray, problem: TransferProblem) -> bool:
    """Whether the torques us (K, nv) are inside the problem's bounds (False on NaN)."""
    return bool(np.all(us >= problem.u_min) and np.all(us <= problem.u_max))
