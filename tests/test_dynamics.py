import os

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DiscreteModel, ProblemError, load_robot
from ddp_pin.dynamics import INTEGRATORS

#: both paths of DiscreteModel: the compiled kernels and Pinocchio (the reference)
PATHS = [True, False]


def random_state(model, rng):
    """A state drawn from the numpy generator only (pin.randomConfiguration draws from libc's
    rand(), whose state depends on whatever ran before: not reproducible).

    The configuration is neutral (+) a tangent vector in [-2, 2] per joint, kept inside
    the finite joint limits; works for continuous joints (nq != nv) too.
    """
    dq = rng.uniform(-2.0, 2.0, model.nv)
    q = pin.integrate(model, pin.neutral(model), dq)
    if model.nq == model.nv:
        lo, hi = model.lowerPositionLimit, model.upperPositionLimit
        q = np.clip(q, lo, hi)  # +-inf limits clip nothing
    return np.concatenate([q, rng.normal(size=model.nv)])


def test_cartesian_euler_step_is_the_papers_linear_model(cartesian):
    """Eqns 6-9: x+ = E x + G u + d with E, G, d constant for the Cartesian arm (1e-12)."""
    T = 0.01
    dm = DiscreteModel(cartesian.model, T, "euler")
    D = np.diag([8.0, 6.0, 4.0])
    g = np.array([0.0, 0.0, 4 * 9.81])
    E = np.block([[np.eye(3), T * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    G = np.vstack([np.zeros((3, 3)), T * np.linalg.inv(D)])
    d = np.concatenate([np.zeros(3), -T * np.linalg.solve(D, g)])
    rng = np.random.default_rng(2)
    Fx, Fu = np.zeros((6, 6)), np.zeros((6, 3))
    for _ in range(10):
        x = np.concatenate([rng.uniform(0, 1.5, 3), rng.normal(size=3)])
        u = rng.uniform(-100, 100, 3)
        assert np.allclose(dm.step(x, u), E @ x + G @ u + d, atol=1e-12, rtol=0)
        dm.derivatives(x, u, Fx, Fu)
        assert np.allclose(Fx, E, atol=1e-12, rtol=0)
        assert np.allclose(Fu, G, atol=1e-12, rtol=0)
        assert np.allclose(dm.mass_matrix(x[:3]), D, atol=1e-12)
        assert np.allclose(dm.bias(x[:3], x[3:]), g, atol=1e-12)


def fd_jacobians(dm, x, u, eps=1e-6):
    """Central differences in the tangent spaces at x and at f(x, u).

    Both perturbed steps are measured from the nominal next state ``f(x, u)``:
    ``(f(x (+) e) (-) f(x)  -  f(x (-) e) (-) f(x)) / 2 eps``. Differencing the two
    perturbed states directly (``f(x (+) e) (-) f(x (-) e)``) loses the small entries on
    continuous joints: two (cos, sin) pairs 1e-10 rad apart can round to the same floats.
    """
    Fx = np.zeros((dm.ndx, dm.ndx))
    Fu = np.zeros((dm.ndx, dm.nv))
    fx = dm.step(x, u)
    for i in range(dm.ndx):
        e = np.zeros(dm.ndx)
        e[i] = eps
        xp, xm = dm.step(dm.state_integrate(x, e), u), dm.step(dm.state_integrate(x, -e), u)
        Fx[:, i] = (dm.state_difference(fx, xp) - dm.state_difference(fx, xm)) / (2 * eps)
    for i in range(dm.nv):
        e = np.zeros(dm.nv)
        e[i] = eps
        up, um = dm.step(x, u + e), dm.step(x, u - e)
        Fu[:, i] = (dm.state_difference(fx, up) - dm.state_difference(fx, um)) / (2 * eps)
    return Fx, Fu


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name", ["ma23", "ur5", "double_pendulum"])
def test_jacobians_against_central_differences(name, integrator, compiled):
    """Analytic Fx, Fu equal central differences.

    The continuous-joint model is checked through its revolute twin
    (`test_continuous_jacobians_equal_the_revolute_ones`): its (cos, sin) coordinates
    go through pin.integrate, whose rounding (~1e-9 on some draws) is amplified by
    1/eps in a finite difference, so a direct check there flakes with the draw.

    Tolerance: central differences with eps = 1e-6 have truncation error
    ~ eps^2 |f'''| ~ 1e-12 and round-off ~ 1e-16 |x| / eps ~ 1e-10 (states of order 1);
    Jacobian entries are O(1), so 1e-7 absolute leaves a wide margin over both while
    still catching any missing term (which would be O(T) = 1e-2 or O(T^2) = 1e-4).
    """
    robot = load_robot(name)
    dm = DiscreteModel(robot.model, 0.01, integrator, compiled=compiled)
    assert dm.derivatives_path == ("compiled" if compiled else "pinocchio")
    rng = np.random.default_rng(3)
    Fx, Fu = np.zeros((dm.ndx, dm.ndx)), np.zeros((dm.ndx, dm.nv))
    xnext = np.zeros(dm.nx)
    for _ in range(3):
        x = random_state(robot.model, rng)
        u = rng.normal(scale=5.0, size=dm.nv)
        dm.derivatives(x, u, Fx, Fu, xnext=xnext)
        assert np.allclose(xnext, dm.step(x, u), atol=1e-14)
        Fx_fd, Fu_fd = fd_jacobians(dm, x, u)
        assert np.abs(Fx - Fx_fd).max() < 1e-7
        assert np.abs(Fu - Fu_fd).max() < 1e-7


def fd_hessians(dm, x, u, h=1e-4):
    """``d2 f / dz2`` (2nv, nz, nz), z = (dx, du) in the tangent space, by central second
    differences of the step itself (not of any Jacobian)."""
    ndx, nz = dm.ndx, dm.ndx + dm.nv
    fx = dm.step(x, u)

    def f(dz):
        xz = dm.state_integrate(x, dz[:ndx])
        return dm.state_difference(fx, dm.step(xz, u + dz[ndx:]))

    T = np.zeros((ndx, nz, nz))
    for a in range(nz):
        for b in range(a, nz):
            ea, eb = np.zeros(nz), np.zeros(nz)
            ea[a], eb[b] = h, h
            d2 = (f(ea + eb) - f(ea - eb) - f(eb - ea) + f(-ea - eb)) / (4 * h * h)
            T[:, a, b] = T[:, b, a] = d2
    return T


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name", ["ma23", "ur5"])
def test_second_derivatives_against_second_differences_of_the_step(name, integrator, compiled):
    """`second_derivatives` (forward differences of the Jacobians) equals central second
    differences of `step`.

    Tolerance: the forward difference's truncation, h times the third derivative with
    h = sqrt(eps) times the variable's size (~1e-8), and the second difference's
    round-off, eps |f| / h^2 with h = 1e-4 (~1e-8), on entries up to ~10: 1e-5 relative
    to the largest entry, while a missing term (a factor T = 1e-2 or more) is far above
    it. Both Euler steps are linear in u: their d2 f / du2 is zero, and not computed.
    """
    robot = load_robot(name)
    dm = DiscreteModel(robot.model, 0.01, integrator, compiled=compiled)
    rng = np.random.default_rng(8)
    N, ndx, nv = 2, dm.ndx, dm.nv
    xs = np.array([random_state(robot.model, rng) for _ in range(N + 1)])
    us = rng.normal(scale=5.0, size=(N, nv))
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
    dm.linearize(xs, us, Fx, Fu)
    Txx, Tux = np.zeros((N, ndx, ndx, ndx)), np.zeros((N, ndx, nv, ndx))
    Tuu = np.zeros((N, ndx, nv, nv)) if integrator == "rk4" else None
    dm.second_derivatives(xs, us, Fx, Fu, Txx, Tux, Tuu)
    for k in range(N):
        T = fd_hessians(dm, xs[k], us[k])
        scale = np.abs(T).max()
        assert scale > 1e-3  # the dynamics are curved: the check checks something
        assert np.abs(Txx[k] - T[:, :ndx, :ndx]).max() < 1e-5 * scale
        assert np.abs(Tux[k] - T[:, ndx:, :ndx]).max() < 1e-5 * scale
        if Tuu is None:
            assert np.abs(T[:, ndx:, ndx:]).max() < 1e-6 * scale
        else:
            assert np.abs(Tuu[k] - T[:, ndx:, ndx:]).max() < 1e-5 * scale


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_continuous_second_derivatives_equal_the_revolute_ones(integrator):
    """Continuous joints perturb their angle through pin.integrate: the same tensors as the
    revolute twin's (1e-5 of the largest entry: forward differences through cos, sin)."""
    cont, rev = load_robot("double_pendulum_continuous"), load_robot("double_pendulum")
    dc = DiscreteModel(cont.model, 0.01, integrator)
    dr = DiscreteModel(rev.model, 0.01, integrator)
    rng = np.random.default_rng(12)
    th, v = rng.uniform(-3, 3, (3, 2)), rng.normal(size=(3, 2))
    us = rng.normal(scale=5.0, size=(2, 2))
    cs = [np.cos(th[:, 0]), np.sin(th[:, 0]), np.cos(th[:, 1]), np.sin(th[:, 1])]
    xc = np.column_stack([*cs, v])
    xr = np.column_stack([th, v])
    out = []
    for dm, xs in ((dc, xc), (dr, xr)):
        Fx, Fu = np.zeros((2, 4, 4)), np.zeros((2, 4, 2))
        dm.linearize(xs, us, Fx, Fu)
        Txx, Tux = np.zeros((2, 4, 4, 4)), np.zeros((2, 4, 2, 4))
        dm.second_derivatives(xs, us, Fx, Fu, Txx, Tux)
        out.append((Txx, Tux))
    (a, b), (c, d) = out
    assert np.abs(a - c).max() < 1e-5 * np.abs(c).max()
    assert np.abs(b - d).max() < 1e-5 * np.abs(d).max()


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_continuous_jacobians_equal_the_revolute_ones(integrator, compiled):
    """A continuous joint at angle th is the revolute joint at th: the same step and the same
    tangent-space Jacobians (1e-12: the two models run the same ABA on the same numbers)."""
    cont, rev = load_robot("double_pendulum_continuous"), load_robot("double_pendulum")
    dc = DiscreteModel(cont.model, 0.01, integrator, compiled=compiled)
    dr = DiscreteModel(rev.model, 0.01, integrator, compiled=compiled)
    rng = np.random.default_rng(11)
    Fc, Gc = np.zeros((4, 4)), np.zeros((4, 2))
    Fr, Gr = np.zeros((4, 4)), np.zeros((4, 2))
    for _ in range(5):
        th, v, u = rng.uniform(-3, 3, 2), rng.normal(size=2), rng.normal(scale=5.0, size=2)
        xc = np.concatenate([np.column_stack([np.cos(th), np.sin(th)]).ravel(), v])
        xr = np.concatenate([th, v])
        dc.derivatives(xc, u, Fc, Gc)
        dr.derivatives(xr, u, Fr, Gr)
        assert np.abs(Fc - Fr).max() < 1e-12
        assert np.abs(Gc - Gr).max() < 1e-12
        q_next = dc.step(xc, u)[:4].reshape(2, 2)
        th_next = dr.step(xr, u)[:2]
        assert np.allclose(q_next, np.column_stack([np.cos(th_next), np.sin(th_next)]), atol=1e-12)


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("name", ["ur5", "double_pendulum_continuous"])
def test_linearize_equals_derivatives_knot_by_knot(name, integrator, compiled):
    """The batch call the solver uses gives each knot's Jacobians and next state (1e-12: the
    Pinocchio path assembles Euler's in a compiled kernel, the same sums in another order)."""
    robot = load_robot(name)
    dm = DiscreteModel(robot.model, 0.01, integrator, compiled=compiled)
    rng = np.random.default_rng(8)
    N, nv = 5, dm.nv
    xs = np.array([random_state(robot.model, rng) for _ in range(N + 1)])
    us = rng.normal(scale=3.0, size=(N, nv))
    Fx, Fu, xn = np.zeros((N, 2 * nv, 2 * nv)), np.zeros((N, 2 * nv, nv)), np.zeros((N, dm.nx))
    dm.linearize(xs, us, Fx, Fu)
    Gx, Gu = np.zeros_like(Fx), np.zeros_like(Fu)
    dm.linearize(xs, us, Gx, Gu, xnext=xn)
    assert np.array_equal(Fx, Gx) and np.array_equal(Fu, Gu)
    A, B, x1 = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, nv)), np.zeros(dm.nx)
    for k in range(N):
        dm.derivatives(xs[k], us[k], A, B, xnext=x1)
        assert np.abs(Fx[k] - A).max() <= 1e-12 * max(1.0, np.abs(A).max())
        assert np.abs(Fu[k] - B).max() <= 1e-12 * max(1.0, np.abs(B).max())
        assert np.allclose(xn[k], x1, atol=1e-14, rtol=0)


def test_random_states_do_not_depend_on_libc_rand():
    """The test states come from the numpy seed alone: reseeding Pinocchio changes nothing."""
    model = load_robot("double_pendulum_continuous").model
    pin.seed(1)
    a = random_state(model, np.random.default_rng(3))
    pin.seed(2)
    pin.randomConfiguration(model)
    b = random_state(model, np.random.default_rng(3))
    assert np.array_equal(a, b)


def test_continuous_joint_stays_on_the_circle():
    robot = load_robot("double_pendulum_continuous")
    dm = DiscreteModel(robot.model, 0.01, "rk4")
    x = np.concatenate([pin.neutral(robot.model), [1.0, -2.0]])
    xs = dm.rollout(x, np.zeros((50, 2)))
    for q in xs[:, : robot.nq]:
        assert np.allclose(np.linalg.norm(q.reshape(-1, 2), axis=1), 1.0, atol=1e-12)


def test_integrators_converge_to_each_other_as_T_shrinks(ma23):
    """Euler (first order) approaches RK4 linearly in T: halving T halves the gap."""
    x0 = np.array([0.1, 0.1, 0.1, 0.0, 0.0, 0.0])
    u = np.array([5.0, 60.0, 20.0])
    gaps = []
    for T in (0.01, 0.005):
        n = int(round(0.2 / T))
        ends = {
            i: DiscreteModel(ma23.model, T, i).rollout(x0, np.tile(u, (n, 1)))[-1]
            for i in INTEGRATORS
        }
        gaps.append(np.abs(ends["euler"] - ends["rk4"]).max())
    assert 1.7 < gaps[0] / gaps[1] < 2.3


def test_rk4_step_is_fourth_order(ma23):
    """One RK4 period against SciPy's DOP853 on the continuous MA23 (rtol 1e-13): the local
    error of a fourth-order step falls as T^5, so halving T divides it by about 32 (measured
    40 for this pair, 5e-7 at 10 ms); a stage at the wrong node or weight leaves a lower
    order (its last stage at mid-period: a ratio of 4 and 2e-3)."""
    from scipy.integrate import solve_ivp

    m, d = ma23.model, ma23.model.createData()
    x0 = np.array([0.1, 0.3, -0.4, 1.0, -2.0, 3.0])
    u = np.array([5.0, 60.0, 20.0])

    def rhs(_t, x):
        return np.concatenate([x[3:], pin.aba(m, d, x[:3], x[3:], u)])

    errors = []
    for T in (0.02, 0.01):
        exact = solve_ivp(rhs, (0.0, T), x0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
        errors.append(np.abs(DiscreteModel(m, T, "rk4").step(x0, u) - exact).max())
    assert 20 < errors[0] / errors[1] < 64 and errors[1] < 1e-5, errors


@pytest.mark.parametrize(
    ("integrator", "sign"), [("euler", 0.5), ("semi-implicit", -0.5), ("rk4", 0)]
)
def test_local_errors_of_the_cartesian_robot_are_the_closed_form(cartesian, integrator, sign):
    """Under a constant force the Cartesian axes accelerate uniformly, so the exact step is
    ``q + T v + T^2 a / 2`` (RK4 is exact on it): explicit Euler (``q + T v``) misses
    ``+T^2 a / 2``, semi-implicit Euler (``q + T (v + T a)``) ``-T^2 a / 2``, RK4 nothing;
    the velocity ``v + T a`` is exact in all three."""
    dm = DiscreteModel(cartesian.model, 0.01, integrator)
    rng = np.random.default_rng(3)
    N = 5
    us = rng.uniform(-50, 50, size=(N, 3))
    xs = np.zeros((N + 1, 6))
    xs[:, :3] = rng.uniform(0.2, 1.0, size=(N + 1, 3))
    xs[:, 3:] = rng.uniform(-1, 1, size=(N + 1, 3))
    e = dm.local_errors(xs, us)
    assert e.shape == (N, 6)
    for k in range(N):
        a = pin.aba(cartesian.model, cartesian.model.createData(), xs[k, :3], xs[k, 3:], us[k])
        np.testing.assert_allclose(e[k, :3], sign * 0.01**2 * a, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(e[k, 3:], 0.0, atol=1e-12)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_local_errors_compiled_equal_pinocchio(integrator):
    """The compiled path (`_aba.held_steps`, two calls for the whole path) against
    Pinocchio's steps one by one, on UR5 at random states and torques."""
    r = load_robot("ur5")
    rng = np.random.default_rng(5)
    xs = np.hstack([rng.uniform(-1.5, 1.5, (8, 6)), rng.uniform(-2, 2, (8, 6))])
    us = rng.uniform(-20, 20, (7, 6))
    fast = DiscreteModel(r.model, 0.01, integrator).local_errors(xs, us)
    slow = DiscreteModel(r.model, 0.01, integrator, compiled=False).local_errors(xs, us)
    assert np.abs(fast).max() > 1e-6  # a real error to compare
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_local_errors_of_a_rollout_from_its_own_steps(compiled):
    """Given the model's steps (``xs[1:]`` of a rollout, as the solver passes them), the
    errors are those it computes itself; given other steps, they measure against those."""
    r = load_robot("ur5")
    dm = DiscreteModel(r.model, 0.01, "semi-implicit", compiled=compiled)
    rng = np.random.default_rng(8)
    us = rng.uniform(-20, 20, (6, 6))
    xs = dm.rollout(np.concatenate([r.neutral(), np.zeros(6)]), us)
    np.testing.assert_allclose(
        dm.local_errors(xs, us, steps=xs[1:]), dm.local_errors(xs, us), atol=1e-14
    )
    shifted = xs[1:] + 1e-3
    shifted[:, :6] = xs[1:, :6]  # velocities off by 1e-3: the errors' velocity part moves
    e = dm.local_errors(xs, us, steps=shifted) - dm.local_errors(xs, us)
    np.testing.assert_allclose(e[:, 6:], -1e-3, rtol=1e-9)
    np.testing.assert_allclose(e[:, :6], 0.0, atol=1e-14)


def test_bad_model_arguments(ma23):
    with pytest.raises(ProblemError, match="unknown integrator 'leapfrog'"):
        DiscreteModel(ma23.model, 0.01, "leapfrog")
    with pytest.raises(ProblemError, match="dt must be > 0"):
        DiscreteModel(ma23.model, 0.0)


def test_compile_pending_tells_a_cold_cache_from_a_warm_one(tmp_path):
    """After a solve the kernels are cached (False); with an empty cache directory, as on a
    new install, a solve would compile them first (True)."""
    import subprocess
    import sys

    from ddp_pin import load_robot, make_problem, solve
    from ddp_pin.dynamics import compile_pending

    solve(make_problem(load_robot("cartesian"), [0.1] * 3, [0.2] * 3, 0.1), max_iter=2)
    assert compile_pending("euler") is False
    code = (
        "from ddp_pin.dynamics import compile_pending; "
        "print(compile_pending('euler'), compile_pending('euler', position_space=True))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.split() == ["True", "True"], out.stderr
    # numba's own freshness test, a hash of the source: a kernel file touched, as a git
    # checkout does, stays cached (an mtime test said "compiling" where nothing compiled)
    import ddp_pin._core

    os.utime(ddp_pin._core.__file__)
    code = "from ddp_pin.dynamics import compile_pending; print(compile_pending('euler'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.split() == ["False"], out.stderr


def test_small_angle_differences_of_continuous_joints_are_not_rounded_to_zero():
    """``pin.difference`` (Pinocchio 4.1) gives exactly 0 for about one angle difference in
    200 below 1e-7 (the pairs' dot product rounds to 1): a terminal error just above
    ``terminal_tol`` would read 0. `DiscreteModel`'s differences take atan2 of the cross
    and dot products, equal to the angle to rounding."""
    robot = load_robot("double_pendulum_continuous")
    dm = DiscreteModel(robot.model, 0.01)
    rng = np.random.default_rng(0)
    a = rng.uniform(-np.pi, np.pi, 2000)
    d = 10.0 ** rng.uniform(-10, -7, 2000)
    for ak, dk in zip(a, d, strict=True):
        x0 = np.array([np.cos(ak), np.sin(ak), 1.0, 0.0, 0.1, -0.2])
        x1 = np.array([np.cos(ak + dk), np.sin(ak + dk), 1.0, 0.0, 0.3, -0.2])
        exact = np.arctan2(x0[0] * x1[1] - x0[1] * x1[0], x0[0] * x1[0] + x0[1] * x1[1])
        dx = dm.state_difference(x0, x1)
        assert dx[0] == pytest.approx(exact, rel=1e-6) and dx[0] != 0.0
        assert dx[1] == 0.0 and np.allclose(dx[2:], [0.2, 0.0])
        assert dm.difference_q(x0[:4], x1[:4])[0] == dx[0]
        assert dm.state_differences(x0[None], x1[None])[0, 0] == dx[0]
