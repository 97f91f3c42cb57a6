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
}


@pytest.fixture(scope="module", params=list(ROBOTS))
def model(request) -> pin.Model:
    spec, joints = ROBOTS[request.param]
    return load_robot(spec, joints=joints).model


def _states(model, rng, n):
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, model.nq)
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
    q = np.random.default_rng(2).uniform(-1.0, 1.0, m.nq)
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


def test_unsupported_models_fall_back():
    # continuous joints: nq != nv
    assert compile_model(load_robot("double_pendulum_continuous").model) is None
    # a free-flyer / spherical joint: not one-dof
    m = pin.Model()
    m.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert compile_model(m) is None


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_rollout_euler_matches_discrete_model(model, integrator):
    rng = np.random.default_rng(3)
    nv, N, dt = model.nv, 40, 0.01
    dm = DiscreteModel(model, dt, integrator)
    cm = compile_model(model)
    x0 = np.concatenate([rng.uniform(-1, 1, nv), rng.uniform(-1, 1, nv)])
    ubar = rng.uniform(-10, 10, (N, nv))
    kff = rng.uniform(-5, 5, (N, nv))
    K = rng.uniform(-2, 2, (N, nv, 2 * nv))
    xbar = rng.uniform(-1, 1, (N + 1, 2 * nv))
    u_min, u_max = -8.0 * np.ones(nv), 8.0 * np.ones(nv)
    A = rng.standard_normal((nv, nv))
    R = A @ A.T + np.eye(nv)
    alpha = 0.5
    xs_ref = np.empty((N + 1, 2 * nv))
    us_ref = np.empty((N, nv))
    xs_ref[0] = x0
    for k in range(N):
        u = ubar[k] + alpha * kff[k] + K[k] @ (xs_ref[k] - xbar[k])
        us_ref[k] = np.clip(u, u_min, u_max)
        dm.step(xs_ref[k], us_ref[k], out=xs_ref[k + 1])
    cost_ref = 0.5 * np.einsum("ki,ij,kj->", us_ref, R, us_ref)
    xs, us = np.empty_like(xs_ref), np.empty_like(us_ref)
    cost = rollout_euler(*cm.args, x0, ubar, kff, K, xbar, alpha, u_min, u_max,
                         integrator == "semi-implicit", dt, R, xs, us)
    assert np.abs(us - us_ref).max() <= 1e-12 * np.abs(us_ref).max()
    assert np.abs(xs - xs_ref).max() <= 1e-12 * max(1.0, np.abs(xs_ref).max())
    assert abs(cost - cost_ref) <= 1e-12 * cost_ref
    assert np.any(us == u_max) or np.any(us == u_min)  # the clipping was exercised
