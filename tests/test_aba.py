"""The compiled articulated-body algorithm (ddp_pin._aba) against Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DiscreteModel, load_robot
from ddp_pin._aba import compile_model, rollout_euler

ROBOTS = {
    "cartesian": ("cartesian", None),
    "ma23": ("ma23", None),
    "ur5": ("ur5", None),
    "ur5_reduced": ("ur5", ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]),
    "panda": ("panda", [f"panda_joint{i}" for i in range(1, 8)]),
    # continuous joints, q = (cos, sin): nq != nv
    "double_pendulum_continuous": ("double_pendulum_continuous", None),
    "kinova": ("kinova", None),
}


@pytest.fixture(scope="module", params=list(ROBOTS))
def model(request) -> pin.Model:
    spec, joints = ROBOTS[request.param]
    return load_robot(spec, joints=joints).model


def _configuration(model, rng):
    """A configuration from the numpy generator (unit (cos, sin) for continuous joints)."""
    return pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))


def _states(model, rng, n):
    for _ in range(n):
        q = _configuration(model, rng)
        v = rng.uniform(-3.0, 3.0, model.nv)
        tau = rng.uniform(-30.0, 30.0, model.nv)
        yield q, v, tau


def test_aba_matches_pinocchio(model):
    cm = compile_model(model)
    assert cm is not None and cm.nv == model.nv
    data = model.createData()
    rng = np.random.default_rng(1)
    for q, v, tau in _states(model, rng, 50):
        ref = pin.aba(model, data, q, v, tau)
        a = cm.aba(q, v, tau)
        scale = max(1.0, np.abs(ref).max())
        assert np.abs(a - ref).max() <= 1e-12 * scale


def test_aba_zero_velocity_and_armature(model):
    """Gravity alone (v = 0, tau = 0), and the armature is taken into account."""
    m = model.copy()
    m.armature = np.linspace(0.1, 0.5, m.nv)
    cm = compile_model(m)
    data = m.createData()
    q = _configuration(m, np.random.default_rng(2))
    z = np.zeros(m.nv)
    for v in (z, np.ones(m.nv)):
        ref = pin.aba(m, data, q, v, z)
        assert np.abs(cm.aba(q, v, z) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())


def test_compiled_model_arrays(model):
    cm = compile_model(model)
    nj = model.njoints
    assert cm.parents.dtype == np.int64 and cm.parents.shape == (nj,)
    assert cm.axis.shape == (nj, 3) and cm.rot.shape == (nj, 3, 3) and cm.trans.shape == (nj, 3)
    assert cm.gravity.shape == (6,) and np.allclose(cm.gravity[:3], [0.0, 0.0, -9.81])
    assert np.allclose(np.linalg.norm(cm.axis[1:], axis=1), 1.0)
    assert sorted(cm.idx_v[1:]) == list(range(model.nv))


def test_continuous_joints_compile_and_other_joints_fall_back():
    cm = compile_model(load_robot("double_pendulum_continuous").model)
    assert cm is not None and (cm.nq, cm.nv) == (4, 2) and cm.idx_q.tolist() == [-1, 0, 2]
    # a free-flyer / spherical joint: not one-dof
    m = pin.Model()
    m.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert compile_model(m) is None


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_rollout_euler_matches_discrete_model(model, integrator):
    rng = np.random.default_rng(3)
    # continuous-joint arms here are light and chaotic: 10 knots keep the random closed
    # loop finite and its rounding unamplified
    nv, N, dt = model.nv, (40 if model.nq == model.nv else 10), 0.01
    dm = DiscreteModel(model, dt, integrator)
    cm = compile_model(model)
    x0 = np.concatenate([_configuration(model, rng), rng.uniform(-1, 1, nv)])
    # torques on the arm's own scale (its effort limits), so that light arms stay finite
    scale = np.where(model.effortLimit > 0, model.effortLimit, 10.0) / 8.0
    if model.nq != model.nv:
        scale /= 10.0  # kinova's wrists at 40 N m: explicit Euler diverges in 5 steps
    ubar = rng.uniform(-10, 10, (N, nv)) * scale
    kff = rng.uniform(-5, 5, (N, nv)) * scale
    K = rng.uniform(-0.2, 0.2, (N, nv, 2 * nv)) * scale[:, None]
    xbar = np.array(
        [np.concatenate([_configuration(model, rng), rng.uniform(-1, 1, nv)]) for _ in range(N + 1)]
    )
    u_min, u_max = -8.0 * scale, 8.0 * scale
    A = rng.standard_normal((nv, nv))
    R = A @ A.T + np.eye(nv)
    alpha = 0.5
    xs_ref = np.empty((N + 1, model.nq + nv))
    us_ref = np.empty((N, nv))
    xs_ref[0] = x0
    for k in range(N):
        u = ubar[k] + alpha * kff[k] + K[k] @ dm.state_difference(xbar[k], xs_ref[k])
        us_ref[k] = np.clip(u, u_min, u_max)
        dm.step(xs_ref[k], us_ref[k], out=xs_ref[k + 1])
    assert np.all(np.isfinite(xs_ref))
    cost_ref = 0.5 * np.einsum("ki,ij,kj->", us_ref, R, us_ref)
    xs, us = np.empty_like(xs_ref), np.empty_like(us_ref)
    cost = rollout_euler(
        *cm.args,
        x0,
        ubar,
        kff,
        K,
        xbar,
        alpha,
        u_min,
        u_max,
        integrator == "semi-implicit",
        dt,
        R,
        xs,
        us,
    )
    # continuous joints: Pinocchio's integrate of (cos, sin) rounds to ~1e-9 on some
    # states (noted in test_dynamics), where the kernel turns the pair exactly
    tol = 1e-12 if model.nq == model.nv else 1e-8
    assert np.abs(us - us_ref).max() <= tol * np.abs(us_ref).max()
    assert np.abs(xs - xs_ref).max() <= tol * max(1.0, np.abs(xs_ref).max())
    assert abs(cost - cost_ref) <= tol * cost_ref
    assert np.any(us == u_max) or np.any(us == u_min)  # the clipping was exercised
