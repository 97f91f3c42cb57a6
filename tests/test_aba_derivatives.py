"""The compiled dynamics derivatives and integrators (ddp_pin._aba_derivatives) against
Pinocchio and against central differences."""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DiscreteModel, load_robot
from ddp_pin import _aba_derivatives as ad
from ddp_pin._aba import compile_model, rollout
from ddp_pin.dynamics import INTEGRATORS

PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]
#: the bundled arms, the example-robot-data arms of benchmarks/arms.py (the Panda without
#: its fingers) and one with continuous joints (kinova's RUBZ; double_pendulum's RUBX)
ARMS = [
    "cartesian",
    "ma23",
    "ur3",
    "ur5",
    "ur10",
    "panda",
    "kinova",
    "z1",
    "xarm7",
    "double_pendulum_continuous",
]


def branching_model(seed: int = 0) -> pin.Model:
    """A branching tree of every joint type the kernels compile, from a numpy seed.

    Principal-axis revolute, prismatic and continuous joints, unaligned revolute,
    prismatic and continuous ones, random placements, inertias and armature.
    """
    rng = np.random.default_rng(seed)

    def axis():
        a = rng.normal(size=3)
        return a / np.linalg.norm(a)

    makers = [
        pin.JointModelRX,
        pin.JointModelRY,
        pin.JointModelRZ,
        pin.JointModelPX,
        pin.JointModelPY,
        pin.JointModelPZ,
        pin.JointModelRUBX,
        pin.JointModelRUBY,
        pin.JointModelRUBZ,
        lambda: pin.JointModelRevoluteUnaligned(axis()),
        lambda: pin.JointModelPrismaticUnaligned(axis()),
        # the bindings construct it only with its default axis; the placement turns it
        pin.JointModelRevoluteUnboundedUnaligned,
    ]
    model = pin.Model()
    for i, make in enumerate(makers):
        # the parent on the path from the universe to the last joint: ids stay in depth-first
        # order, as a URDF's are (Pinocchio's own derivatives assume it; the kernels do not)
        path = [i]
        while path[-1] > 0:
            path.append(model.parents[path[-1]])
        parent = int(path[rng.integers(0, len(path))])
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.uniform(-0.3, 0.3, 3))
        jid = model.addJoint(parent, make(), placement, f"j{i}")
        A = rng.normal(size=(3, 3))
        inertia = pin.Inertia(
            rng.uniform(0.5, 3.0), rng.uniform(-0.2, 0.2, 3), A @ A.T * 0.05 + 0.01 * np.eye(3)
        )
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.3, model.nv)
    return model


_MODELS: dict[str, pin.Model] = {}


def arm_model(name: str) -> pin.Model:
    if name not in _MODELS:
        if name == "branching":
            _MODELS[name] = branching_model()
        else:
            _MODELS[name] = load_robot(name, joints=PANDA_ARM if name == "panda" else None).model
    return _MODELS[name]


def random_state(model: pin.Model, rng: np.random.Generator):
    """(q, v, tau) from the numpy generator: q = neutral (+) a tangent vector in
    [-pi, pi] (unit (cos, sin) for continuous joints), v and tau normal."""
    q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
    return q, rng.normal(scale=2.0, size=model.nv), rng.normal(scale=10.0, size=model.nv)


def full_minv(M: np.ndarray) -> np.ndarray:
    """Pinocchio 4 may fill only the upper triangle of Minv."""
    return np.triu(M) + np.triu(M, 1).T


def rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    """Largest entry error relative to the matrix scale (its largest entry, at least 1)."""
    return float(np.abs(a - ref).max() / max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("damped", [False, True])
@pytest.mark.parametrize("armature", [False, True])
@pytest.mark.parametrize("name", ARMS + ["branching"])
def test_aba_derivatives_match_pinocchio(name, armature, damped):
    """ddq, d ddq/dq, d ddq/dv and M^-1 equal pin.computeABADerivatives.

    Tolerance 1e-10 of each matrix's scale: both are exact algorithms in double precision;
    their difference is rounding, ~cond(M) eps ~ 1e-13 on these arms (measured <= 1e-14).
    With viscous damping d (which Pinocchio's ABA leaves out): Pinocchio at the torque
    ``tau - d v``, its ``d ddq/dv`` less ``M^-1 diag(d)``.
    """
    model = arm_model(name).copy()
    if armature:
        model.armature = np.linspace(0.05, 0.4, model.nv)
    elif name == "branching":
        model.armature = np.zeros(model.nv)
    damping = np.linspace(0.3, 2.0, model.nv) if damped else np.zeros(model.nv)
    cm = compile_model(model, damping if damped else None)
    assert cm is not None
    data = model.createData()
    nv = model.nv
    dw = ad.make_derivatives_work(cm.njoints, nv, model.nq)
    a, dq, dv, minv = np.zeros(nv), np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, nv))
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, v, tau = random_state(model, rng)
        assert ad.aba_derivatives(*cm.dargs, q, v, tau, a, dq, dv, minv, *dw)
        pin.computeABADerivatives(model, data, q, v, tau - damping * v)
        assert rel_err(a, data.ddq) < 1e-10
        assert rel_err(cm.aba(q, v, tau), data.ddq) < 1e-10
        assert rel_err(dq, data.ddq_dq) < 1e-10
        assert rel_err(dv, data.ddq_dv - full_minv(data.Minv) * damping) < 1e-10
        assert rel_err(minv, full_minv(data.Minv)) < 1e-10
        assert np.array_equal(minv, minv.T)


def state_difference(model: pin.Model, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
    """``x1 (-) x0`` with a continuous joint's angle as atan2(cross, dot) of its pairs.

    Not pin.difference: its SO(2) log returns 0 when the trace of R0' R1 rounds above 2,
    so angles below ~1e-8 between two (cos, sin) pairs of norm 1 + 1 ulp vanish, and a
    central difference with eps = 1e-6 loses whole entries.
    """
    nv = model.nv
    d = np.empty(2 * nv)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        iq, iv = jm.idx_q, jm.idx_v
        if jm.nq == 2:
            (c0, s0), (c1, s1) = x0[iq : iq + 2], x1[iq : iq + 2]
            d[iv] = np.arctan2(c0 * s1 - s0 * c1, c0 * c1 + s0 * s1)
        else:
            d[iv] = x1[iq] - x0[iq]
    d[nv:] = x1[model.nq :] - x0[model.nq :]
    return d


def fd_jacobians(dm: DiscreteModel, x: np.ndarray, u: np.ndarray, eps: float = 1e-6):
    """Central differences of dm.step in the tangent spaces, both measured from f(x, u)."""
    Fx, Fu = np.zeros((dm.ndx, dm.ndx)), np.zeros((dm.ndx, dm.nv))
    fx = dm.step(x, u)

    def diff(x1):
        return state_difference(dm.model, fx, x1)

    for i in range(dm.ndx):
        e = np.zeros(dm.ndx)
        e[i] = eps
        xp, xm = dm.step(dm.state_integrate(x, e), u), dm.step(dm.state_integrate(x, -e), u)
        Fx[:, i] = (diff(xp) - diff(xm)) / (2 * eps)
    for i in range(dm.nv):
        e = np.zeros(dm.nv)
        e[i] = eps
        Fu[:, i] = (diff(dm.step(x, u + e)) - diff(dm.step(x, u - e))) / (2 * eps)
    return Fx, Fu


def small_state(model, rng):
    q, v, _ = random_state(model, rng)
    return np.concatenate([q, 0.5 * v])


@pytest.mark.parametrize("damped", [False, True])
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name", ["ma23", "ur5", "kinova", "branching"])
def test_integrator_jacobians(name, integrator, damped):
    """The compiled step and Jacobians against the Pinocchio path and central differences.

    Against Pinocchio (same maths, other code): 1e-10 of the matrix scale. Against central
    differences (eps = 1e-6; truncation ~eps^2 ~ 1e-12, round-off ~1e-16 / eps ~ 1e-10 on
    O(1) states; entries O(1)): 1e-7, while a missing term is O(T) = 1e-2 or O(T^2).
    ``damped``: viscous damping on every joint, in both paths (`DiscreteModel.damping`).
    """
    model = arm_model(name)
    # time constants of 0.2 s (RK4 takes the damping explicitly: stable while T is small)
    M0 = pin.crba(model, model.createData(), pin.neutral(model))
    damping = 5.0 * np.diag(M0) if damped else None
    dm = DiscreteModel(model, 0.01, integrator, damping=damping)
    ref = DiscreteModel(model, 0.01, integrator, compiled=False, damping=damping)
    assert (dm.derivatives_path, ref.derivatives_path) == ("compiled", "pinocchio")
    rng = np.random.default_rng(5)
    nv = dm.nv
    Fx, Fu, Gx, Gu = (
        np.zeros((2 * nv, 2 * nv)),
        np.zeros((2 * nv, nv)),
        np.zeros((2 * nv, 2 * nv)),
        np.zeros((2 * nv, nv)),
    )
    xn, yn = np.zeros(dm.nx), np.zeros(dm.nx)
    for _ in range(3):
        x = small_state(model, rng)
        u = rng.normal(scale=2.0, size=nv)
        dm.derivatives(x, u, Fx, Fu, xnext=xn)
        ref.derivatives(x, u, Gx, Gu, xnext=yn)
        assert np.array_equal(xn, dm.step(x, u))  # one kernel, the same numbers
        assert rel_err(xn, ref.step(x, u)) < 1e-12
        assert rel_err(yn, xn) < 1e-12
        assert rel_err(Fx, Gx) < 1e-10
        assert rel_err(Fu, Gu) < 1e-10
        Fx_fd, Fu_fd = fd_jacobians(dm, x, u)
        assert np.abs(Fx - Fx_fd).max() < 1e-7
        assert np.abs(Fu - Fu_fd).max() < 1e-7
        if damped:  # the damping acts: a state moving the other way decelerates less
            undamped = DiscreteModel(model, 0.01, integrator).step(x, u)
            assert np.abs(undamped - xn).max() > 1e-6
    # Pinocchio's batch path (one computeABADerivatives per knot, one compiled assembly)
    xs = np.array([small_state(model, rng) for _ in range(4)])
    us = rng.normal(size=(3, nv))
    Hx, Hu = np.zeros((3, 2 * nv, 2 * nv)), np.zeros((3, 2 * nv, nv))
    ref.linearize(xs, us, Hx, Hu)
    for k in range(3):
        dm.derivatives(xs[k], us[k], Fx, Fu)
        assert rel_err(Hx[k], Fx) < 1e-10 and rel_err(Hu[k], Fu) < 1e-10


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name", ["ur5", "kinova"])
def test_linearize_is_derivatives_at_every_knot(name, integrator):
    """The batched kernel gives each knot's derivatives exactly (the same kernel code)."""
    model = arm_model(name)
    dm = DiscreteModel(model, 0.01, integrator)
    rng = np.random.default_rng(2)
    N, nv = 6, dm.nv
    xs = np.array([small_state(model, rng) for _ in range(N + 1)])
    us = rng.normal(size=(N, nv))
    Fx, Fu = np.zeros((N, 2 * nv, 2 * nv)), np.zeros((N, 2 * nv, nv))
    dm.linearize(xs, us, Fx, Fu)
    Gx, Gu = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, nv))
    for k in range(N):
        dm.derivatives(xs[k], us[k], Gx, Gu)
        assert np.array_equal(Fx[k], Gx) and np.array_equal(Fu[k], Gu)


@pytest.mark.parametrize("gapped", [False, True])
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_compiled_rollout_matches_the_steps(integrator, gapped):
    """`_aba.rollout` (all three schemes, with and without FDDP gaps) equals the feedback law
    and dm.step knot by knot, the gaps applied by dm.state_integrate."""
    model = arm_model("kinova")
    dm = DiscreteModel(model, 0.01, integrator)
    cm = dm.compiled_model
    rng = np.random.default_rng(4)
    N, nv = 10, dm.nv
    x0 = small_state(model, rng)
    ubar, kff = rng.normal(size=(N, nv)), rng.normal(size=(N, nv))
    K = rng.uniform(-0.2, 0.2, (N, nv, 2 * nv))
    xbar = np.array([small_state(model, rng) for _ in range(N + 1)])
    lo, hi = -2.0 * np.ones(nv), 2.0 * np.ones(nv)
    R = np.eye(nv)
    gaps = rng.normal(scale=1e-2, size=(N + 1, 2 * nv)) if gapped else np.zeros((0, 2 * nv))
    xs, us = np.zeros((N + 1, dm.nx)), np.zeros((N, nv))
    cost = rollout(*cm.args, x0, ubar, kff, K, xbar, 0.5, lo, hi, dm.scheme, dm.dt, R, gaps, xs, us)
    x = x0
    for k in range(N):
        u = np.clip(ubar[k] + 0.5 * kff[k] + K[k] @ dm.state_difference(xbar[k], x), lo, hi)
        assert np.allclose(us[k], u, atol=1e-12, rtol=0)
        x = dm.step(x, us[k])
        xn = dm.step(xs[k], us[k])
        if gapped:
            x = dm.state_integrate(x, -gaps[k + 1])
            xn = dm.state_integrate(xn, -gaps[k + 1])
            assert np.allclose(xs[k + 1], xn, atol=1e-14, rtol=0)
        else:
            assert np.array_equal(xs[k + 1], xn)
    assert np.allclose(xs[-1], x, atol=1e-10, rtol=0)
    assert cost == pytest.approx(0.5 * np.sum(us**2), rel=1e-13)


def test_derivatives_path_falls_back_to_pinocchio():
    """A joint the kernels do not compile (spherical) keeps the Pinocchio path; so does
    compiled=False."""
    m = pin.Model()
    jid = m.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    m.appendBodyToJoint(
        jid, pin.Inertia(1.0, np.array([0.0, 0.0, 0.3]), np.eye(3) * 0.01), pin.SE3.Identity()
    )
    assert DiscreteModel(m, 0.01, "rk4").derivatives_path == "pinocchio"
    ma23 = arm_model("ma23")
    assert DiscreteModel(ma23, 0.01).derivatives_path == "compiled"
    assert DiscreteModel(ma23, 0.01, compiled=False).derivatives_path == "pinocchio"


def test_kernels_release_the_gil():
    """Every kernel is compiled nogil, and two threads computing at once get the same
    numbers as one (each model has its own work arrays)."""
    for kernel in (ad.aba_derivatives, ad.linearize_euler, ad.linearize_rk4, rollout):
        assert kernel.targetoptions.get("nogil") is True
    model = arm_model("ur5")
    rng = np.random.default_rng(9)
    N = 50
    xs = np.array([small_state(model, rng) for _ in range(N + 1)])
    us = rng.normal(size=(N, 6))
    out = {}

    def run(tag):
        dm = DiscreteModel(model, 0.01, "rk4")
        Fx, Fu = np.zeros((N, 12, 12)), np.zeros((N, 12, 6))
        for _ in range(20):
            dm.linearize(xs, us, Fx, Fu)
        out[tag] = Fx.copy()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    run("alone")
    assert np.array_equal(out[0], out["alone"]) and np.array_equal(out[1], out["alone"])


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_euler_steps_take_the_damping_implicitly(integrator, compiled):
    """Both Euler steps solve ``M(q) (v+ - v) / T = u - b(q, v) - d v+`` (Pinocchio's crba
    and nonLinearEffects, no aba), stable for damping whose time constant is far below T:
    xArm7's URDF gives its wrist 2 N m s/rad on ~1e-4 kg m^2 (70 us), where an explicit
    step at 10 ms grows the velocity 150-fold per step."""
    robot = load_robot("xarm7")
    model = robot.model
    damping = np.asarray(model.damping, dtype=float)
    dm = DiscreteModel(model, 0.01, integrator, compiled=compiled, damping=damping)
    assert dm.derivatives_path == ("compiled" if compiled else "pinocchio")
    data = model.createData()
    rng = np.random.default_rng(3)
    nq, T = model.nq, 0.01
    for _ in range(3):
        q = pin.randomConfiguration(model)
        v = rng.normal(size=model.nv)
        u = rng.normal(scale=5.0, size=model.nv)
        xn = dm.step(np.concatenate([q, v]), u)
        vn = xn[nq:]
        M = full_minv(pin.crba(model, data, q))
        b = pin.nonLinearEffects(model, data, q, v)
        lhs = M @ (vn - v) / T
        assert rel_err(lhs, u - b - damping * vn) < 1e-10
        qn = pin.integrate(model, q, T * (vn if integrator == "semi-implicit" else v))
        assert rel_err(xn[:nq], qn) < 1e-12
    # held at rest by gravity compensation, then let go with a spinning wrist: it stops
    x = np.concatenate([pin.neutral(model), np.zeros(model.nv)])
    x[nq + 6] = 10.0
    g = pin.computeGeneralizedGravity(model, data, x[:nq])
    for _ in range(20):
        x = dm.step(x, g)
    assert abs(x[nq + 6]) < 1e-3 and np.all(np.isfinite(x))
