"""The compiled inverse dynamics (ddp_pin._inverse_dynamics) against Pinocchio's RNEA and its
derivatives, the weighted Hessians against the Pinocchio path of the position-space
transcription and against central differences of the compiled gradient, and the fallback
to Pinocchio where the kernels do not compile a joint."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from test_aba_derivatives import ARMS, arm_model, random_state, rel_err

from ddp_pin import _aba, load_robot, position_space
from ddp_pin import _inverse_dynamics as idyn
from ddp_pin.problem import make_problem

#: (armature, damping) of the dynamics model, as the transcription sees it (armature
#: including T d, `ddp_pin.dynamics.DiscreteModel.dynamics_model`)
VARIANTS = [(False, False), (True, False), (False, True), (True, True)]


def knots(model: pin.Model, rng: np.random.Generator, N: int):
    """N+1 random configurations and velocities, N accelerations (`random_state`)."""
    states = [random_state(model, rng) for _ in range(N + 1)]
    qs = np.array([s[0] for s in states])
    vs = np.array([s[1] for s in states])
    acc = np.array([s[2] for s in states[:N]])
    return qs, vs, acc


def variant(name: str, armature: bool, damped: bool):
    """The model (its armature set or cleared) and its damping (None when undamped)."""
    model = arm_model(name).copy()
    model.armature = np.linspace(0.05, 0.4, model.nv) if armature else np.zeros(model.nv)
    damping = np.linspace(0.3, 2.0, model.nv) if damped else None
    return model, damping


def pinocchio_reference(model, damping, qs, vs, acc):
    """(us, Gq, Gv, Ga) knot by knot by pin.rnea and pin.computeRNEADerivatives."""
    data = model.createData()
    d = np.zeros(model.nv) if damping is None else damping
    us, Gq, Gv, Ga = [], [], [], []
    for k in range(acc.shape[0]):
        us.append(pin.rnea(model, data, qs[k], vs[k], acc[k]) + d * vs[k])
        dq, dv, da = pin.computeRNEADerivatives(model, data, qs[k], vs[k], acc[k])
        Gq.append(np.array(dq))
        Gv.append(dv + np.diag(d))
        Ga.append(np.triu(da) + np.triu(da, 1).T)  # Pinocchio may fill only the upper triangle
    return np.array(us), np.array(Gq), np.array(Gv), np.array(Ga)


@pytest.mark.parametrize("armature,damped", VARIANTS)
@pytest.mark.parametrize("name", ARMS + ["branching"])
def test_torques_and_jacobians_match_pinocchio(name, armature, damped):
    """us, du/dq, du/dv, du/da = M equal pin.rnea / pin.computeRNEADerivatives (+ d v).

    Tolerance 1e-10 of each array's scale (its largest entry, at least 1): both are exact
    algorithms in double precision (measured <= 1e-14).
    """
    model, damping = variant(name, armature, damped)
    ind = idyn.compiled_inverse_dynamics(None, model, damping)
    assert ind is not None
    qs, vs, acc = knots(model, np.random.default_rng(11), 8)
    us_ref, Gq_ref, Gv_ref, Ga_ref = pinocchio_reference(model, damping, qs, vs, acc)
    assert rel_err(ind.torques(qs, vs, acc), us_ref) < 1e-10
    us, Gq, Gv, Ga = ind.jacobians(qs, vs, acc)
    assert rel_err(us, us_ref) < 1e-10
    assert rel_err(Gq, Gq_ref) < 1e-10
    assert rel_err(Gv, Gv_ref) < 1e-10
    assert rel_err(Ga, Ga_ref) < 1e-10
    assert np.array_equal(Ga, Ga.transpose(0, 2, 1))
    # the configurations of tangent displacements, as pin.integrate
    th = np.random.default_rng(12).uniform(-4.0, 4.0, (5, model.nv))
    q0 = qs[0]
    ref = np.array([pin.integrate(model, q0, t) for t in th])
    assert np.abs(ind.integrate(q0, th) - ref).max() < 1e-14


def compiled_gradient(ind: idyn.InverseDynamics, q, v, a, w) -> np.ndarray:
    """(du/dq' w, du/dv' w, M w) of one knot, from the compiled Jacobians."""
    _, Gq, Gv, Ga = ind.jacobians(q[None], v[None], a[None])
    return np.concatenate([Gq[0].T @ w, Gv[0].T @ w, Ga[0] @ w])


@pytest.mark.parametrize("name", ["ur5", "kinova", "branching"])
def test_weighted_hessian_is_the_derivative_of_the_compiled_gradient(name):
    """Every column of H (q, v and a, both blocks by symmetry) against central differences
    of the compiled gradient (eps = 1e-5: truncation ~1e-10, round-off ~1e-16 / eps ~1e-11
    of the scale). H's own q-columns are forward differences, step eps^(1/2) (truncation
    and round-off both ~1e-8 of the scale; measured 1e-8-1.8e-7), its v-v block exact but
    for rounding (u is quadratic in v); the a-a block is 0 (u is affine in a); H
    symmetric exactly."""
    model, damping = variant(name, True, True)
    ind = idyn.compiled_inverse_dynamics(None, model, damping)
    assert ind is not None
    nv = model.nv
    rng = np.random.default_rng(5)
    qs, vs, acc = knots(model, rng, 3)
    w = rng.normal(scale=5.0, size=acc.shape)
    H = ind.weighted_hessians(qs, vs, acc, w)
    assert H.shape == (3, 3 * nv, 3 * nv)
    assert np.array_equal(H, H.transpose(0, 2, 1))
    assert not np.any(H[:, 2 * nv :, 2 * nv :])
    eps = 1e-5
    for k in range(acc.shape[0]):
        q, v, a = qs[k], vs[k], acc[k]
        fd = np.empty((3 * nv, 3 * nv))
        for i in range(3 * nv):
            e = np.zeros(3 * nv)
            e[i] = eps
            grads = []
            for s in (e, -e):
                qq = pin.integrate(model, q, s[:nv])
                grads.append(compiled_gradient(ind, qq, v + s[nv : 2 * nv], a + s[2 * nv :], w[k]))
            fd[:, i] = (grads[0] - grads[1]) / (2 * eps)
        assert rel_err(H[k], fd) < 1e-6, (k, rel_err(H[k], fd))
        vv = slice(nv, 2 * nv)
        assert rel_err(H[k][vv, vv], fd[vv, vv]) < 1e-9, (k, rel_err(H[k][vv, vv], fd[vv, vv]))


def ur_like_problem(name: str, damping=None, integrator="semi-implicit"):
    """A short transfer of the arm (N = 12) about the middle of its joint limits."""
    robot = load_robot(name)
    m = robot.model
    centre = np.zeros(m.nv)  # tangent offset of each limited joint's mid-range
    for j in range(1, m.njoints):
        jm = m.joints[j]
        lo, hi = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
        if jm.nq == 1 and np.isfinite(lo) and np.isfinite(hi):
            centre[jm.idx_v] = 0.5 * (lo + hi)
    q0 = pin.integrate(m, pin.neutral(m), centre + np.linspace(-0.3, 0.4, m.nv))
    q1 = pin.integrate(m, q0, np.linspace(0.3, -0.25, m.nv))
    if isinstance(damping, float):
        damping = np.full(m.nv, damping)
    return make_problem(robot, q0, q1, 0.12, integrator=integrator, damping=damping)


def transcription_outputs(tr, rng):
    y = rng.normal(size=(tr.free.size, tr.nv)) * 0.05 + tr.theta_fixed[tr.free]
    qs, vs, acc = tr.kinematics(tr.theta(y))
    us = tr.torques(qs, vs, acc)
    G = tr.jacobians(qs, vs, acc)
    w = rng.normal(scale=np.abs(us).max(), size=us.shape)
    return qs, vs, acc, us, G, tr.weighted_hessians(qs, vs, acc, w)


@pytest.mark.parametrize(
    "name,damping,integrator",
    [("ur5", None, "semi-implicit"), ("kinova", 0.8, "euler"), ("xarm7", "urdf", "semi-implicit")],
)
def test_transcription_matches_its_pinocchio_path(name, damping, integrator):
    """`_Transcription` compiled against itself on Pinocchio (``compiled = False``): the
    kinematics 1e-13, torques and Jacobians 1e-10 of their scale, the weighted Hessians
    1e-6 (both forward differences of the same steps, which turn the gradients' rounding
    differences of ~1e-16 into ~1e-8: measured 2e-8-4e-8). The model's own
    compiled arrays are reused (damping: T d in the armature, d in dof_terms)."""
    p = ur_like_problem(name, damping, integrator)
    fast = position_space._Transcription(p)
    slow = position_space._Transcription(p)
    slow.compiled = False
    assert fast.compiled and p.model.compiled_model is not None
    assert fast.inverse_dynamics is not None
    assert fast.inverse_dynamics.cm is p.model.compiled_model
    a = transcription_outputs(fast, np.random.default_rng(2))
    b = transcription_outputs(slow, np.random.default_rng(2))
    assert np.abs(a[0] - b[0]).max() < 1e-13
    assert rel_err(a[3], b[3]) < 1e-10
    for Ga, Gb in zip(a[4], b[4]):
        assert rel_err(Ga, Gb) < 1e-10
    assert rel_err(a[5], b[5]) < 1e-6, rel_err(a[5], b[5])


def helical_robot():
    """MA23 with its model replaced by a two-joint arm whose second joint is helical (one
    dof, nq = nv = 1, which `ddp_pin._aba.compile_model` does not compile)."""
    m = pin.Model()
    j1 = m.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    m.appendBodyToJoint(
        j1, pin.Inertia(2.0, np.array([0.3, 0, 0]), np.eye(3) * 0.02), pin.SE3.Identity()
    )
    placement = pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0]))
    j2 = m.addJoint(j1, pin.JointModelHY(0.05), placement, "j2")
    m.appendBodyToJoint(
        j2, pin.Inertia(1.0, np.array([0.2, 0.0, 0.1]), np.eye(3) * 0.01), pin.SE3.Identity()
    )
    m.effortLimit[:] = 100.0
    m.velocityLimit[:] = 10.0
    m.lowerPositionLimit[:] = -3.0
    m.upperPositionLimit[:] = 3.0
    return dataclasses.replace(load_robot("ma23"), model=m, joint_names=("j1", "j2"))


def test_a_model_the_kernels_refuse_keeps_the_pinocchio_path():
    """A helical joint: no compiled model, the transcription on Pinocchio, its torques
    those of pin.rnea (+ d v) exactly."""
    p = make_problem(
        helical_robot(), np.zeros(2), np.array([0.5, -0.4]), 0.1, damping=np.full(2, 0.3)
    )
    assert _aba.compile_model(p.model.dynamics_model) is None
    assert idyn.compiled_inverse_dynamics(None, p.model.dynamics_model, p.model.damping) is None
    tr = position_space._Transcription(p)
    assert not tr.compiled and tr.inverse_dynamics is None
    qs, vs, acc, us, G, H = transcription_outputs(tr, np.random.default_rng(4))
    m = p.model.dynamics_model
    m_data = m.createData()
    ref = np.array([pin.rnea(m, m_data, qs[k], vs[k], acc[k]) for k in range(p.N)])
    assert np.array_equal(us, ref + 0.3 * vs[:-1])
    assert H.shape == (p.N, 6, 6) and np.all(np.isfinite(H))


def test_a_refused_model_gives_the_compiled_numbers(monkeypatch):
    """UR5 with `compile_model` refusing (as for an unsupported joint): the Pinocchio path
    gives the compiled path's numbers, and the phase the same transfer."""
    q0 = np.array([0.3, -1.2, 1.0, -0.8, 0.5, 0.2])
    q1 = q0 + np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.2])
    damping = np.full(6, 0.5)

    def problem():
        return make_problem("ur5", q0, q1, 0.2, integrator="semi-implicit", damping=damping)

    p_fast = problem()
    fast = position_space._Transcription(p_fast)
    monkeypatch.setattr(_aba, "compile_model", lambda *args, **kwargs: None)
    monkeypatch.setattr(idyn, "compile_model", lambda *args, **kwargs: None)
    p_slow = problem()
    assert p_slow.model.compiled_model is None
    slow = position_space._Transcription(p_slow)
    assert fast.compiled and not slow.compiled
    a = transcription_outputs(fast, np.random.default_rng(8))
    b = transcription_outputs(slow, np.random.default_rng(8))
    assert rel_err(a[3], b[3]) < 1e-10
    for Ga, Gb in zip(a[4], b[4]):
        assert rel_err(Ga, Gb) < 1e-10
    assert rel_err(a[5], b[5]) < 1e-6
    ra = position_space.solve_position_space(p_fast)
    rb = position_space.solve_position_space(p_slow)
    assert ra.converged and rb.converged
    assert ra.cost == pytest.approx(rb.cost, rel=1e-9)
    assert np.abs(ra.x - rb.x).max() < 1e-8


def test_kernels_release_the_gil():
    for kernel in (
        idyn.torques_batch,
        idyn.jacobians_batch,
        idyn.weighted_hessians_batch,
        idyn.integrate_batch,
    ):
        assert kernel.targetoptions.get("nogil") is True
