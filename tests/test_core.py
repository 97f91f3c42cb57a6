"""The compiled kernels against the plain numpy reference (Crocoddyl-style: fast vs plain)."""

import numpy as np
import pinocchio as pin
import pytest
from reference import backward_pass_reference, newton_backward_pass_reference

from ddp_pin import DiscreteModel, Status, _core, load_robot, solver, start
from ddp_pin.problem import make_problem
from ddp_pin.solver import solve


@pytest.mark.parametrize("gapped", [False, True])
@pytest.mark.parametrize("nv, active", [(3, False), (3, True), (6, True), (7, True)])
def test_backward_pass_matches_numpy_reference(nv, active, gapped):
    rng = np.random.default_rng(nv)
    N, ndx = 25, 2 * nv
    Fx = np.eye(ndx) + 0.05 * rng.normal(size=(N, ndx, ndx))
    Fu = 0.05 * rng.normal(size=(N, ndx, nv))
    us = rng.normal(scale=5.0, size=(N, nv))
    R = np.eye(nv) + 0.1 * np.diag(rng.random(nv))
    bound = 1.0 if active else 1e6  # |u| ~ 5: with 1, most knots have active bounds
    u_min, u_max = -bound * np.ones(nv), bound * np.ones(nv)
    us = np.clip(us, u_min, u_max)
    Vx = rng.normal(scale=100.0, size=ndx)
    M = rng.normal(size=(ndx, ndx))
    Vxx = 1e3 * (M @ M.T + np.eye(ndx))
    gaps = rng.normal(scale=0.01, size=(N + 1, ndx)) if gapped else np.zeros((N + 1, ndx))
    # running state terms (the path bounds' augmented Lagrangian) on some knots and entries
    lx = np.where(rng.random((N + 1, ndx)) < 0.2, rng.normal(scale=10.0, size=(N + 1, ndx)), 0)
    lxx = np.where(lx != 0, 1e2 * rng.random((N + 1, ndx)), 0.0)
    head, tail = (Fx, Fu, us, R, u_min, u_max, Vx, Vxx, 1e-3), (gaps, Vxx / 1e3, lx, lxx)
    fast = run_pass(_core.backward_pass, head, tail)
    plain = run_pass(backward_pass_reference, head, tail)
    # both solve the same small QPs to 1e-13 relative: 1e-9 leaves room for the
    # different operation order of the recursion over 25 knots
    assert_same_pass(fast, plain)
    if active:
        assert np.any(np.all(plain[1] == 0.0, axis=2))  # some clamped rows


def run_pass(fn, head, tail):
    """(k, K, dV1, dV2) of the backward pass fn on ``head + (k, K) + tail``; it must succeed."""
    N, ndx, nv = head[1].shape
    k, K = np.zeros((N, nv)), np.zeros((N, nv, ndx))
    dV1, dV2, ok = fn(*head, k, K, *tail)
    assert ok
    return k, K, dV1, dV2


def assert_same_pass(a, b):
    """Two passes' gains and expected change equal to 1e-9 (relative to their size)."""
    (k1, K1, a1, b1), (k2, K2, a2, b2) = a, b
    assert np.allclose(k1, k2, rtol=1e-9, atol=1e-9 * np.abs(k2).max())
    assert np.allclose(K1, K2, rtol=1e-9, atol=1e-9 * np.abs(K2).max())
    assert np.isclose(a1, a2, rtol=1e-9) and np.isclose(b1, b2, rtol=1e-9)


@pytest.mark.parametrize("second", [False, True])
def test_a_pass_resumed_from_its_stored_values_equals_a_full_pass(second):
    """`stored_backward_pass` from knot ``top``, after a change of the running terms at
    knots 0 .. top - 1 only (what a limit guess does), equals the full pass on the changed
    model; the knots above keep the first pass's gains, and the store is the full pass's."""
    rng = np.random.default_rng(3)
    nv, N = 3, 30
    ndx = 2 * nv
    Fx = np.eye(ndx) + 0.05 * rng.normal(size=(N, ndx, ndx))
    Fu = 0.05 * rng.normal(size=(N, ndx, nv))
    us = np.clip(rng.normal(scale=5.0, size=(N, nv)), -1.0, 1.0)  # bounds active
    R, lo, hi = np.eye(nv), -np.ones(nv), np.ones(nv)
    Vx = rng.normal(scale=100.0, size=ndx)
    M = rng.normal(size=(ndx, ndx))
    Vxx = 1e3 * (M @ M.T + np.eye(ndx))
    gaps = rng.normal(scale=0.01, size=(N + 1, ndx))
    lx, lxx = np.zeros((N + 1, ndx)), np.zeros((N + 1, ndx))
    if second:
        Txx = 1e-3 * rng.normal(size=(N, ndx, ndx, ndx))
        Txx += Txx.transpose(0, 1, 3, 2)
        tensors = (Txx, 1e-3 * rng.normal(size=(N, ndx, nv, ndx)), np.zeros((0, 1, 1, 1)))
    else:
        tensors = (np.zeros((0, 1, 1, 1)),) * 3

    def stored(top, k, K, store):
        args = (Fx, Fu, us, R, lo, hi, Vx, Vxx, 1e-3, k, K, gaps, Vxx / 1e3, lx, lxx)
        dV1, dV2, ok = _core.stored_backward_pass(top, *args, *tensors, *store)
        assert ok
        return dV1, dV2

    def new_store():
        return np.zeros((N + 1, ndx)), np.zeros((N + 1, ndx, ndx)), np.zeros((N + 1, 2))

    k, K, store = np.zeros((N, nv)), np.zeros((N, nv, ndx)), new_store()
    first = stored(N, k, K, store)
    assert np.allclose(store[0][N], Vx) and store[2][0] == pytest.approx(first)
    top = 18  # the guess changes knots 3 and 17
    lx[[3, top - 1], :2], lxx[[3, top - 1], :2] = 50.0, 1e2
    k_first = k.copy()
    resumed = stored(top, k, K, store)
    kf, Kf, full_store = np.zeros((N, nv)), np.zeros((N, nv, ndx)), new_store()
    full = stored(N, kf, Kf, full_store)
    assert np.array_equal(k[top:], k_first[top:])
    assert np.allclose(k, kf, rtol=1e-12, atol=1e-12 * np.abs(kf).max())
    assert np.allclose(K, Kf, rtol=1e-12, atol=1e-12 * np.abs(Kf).max())
    assert resumed == pytest.approx(full, rel=1e-12)
    for a, b in zip(store, full_store, strict=True):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    assert np.abs(k[:top] - k_first[:top]).max() > 1e-6  # the change moved the early gains
    # nothing stored: the full pass, whatever top says
    k2, K2 = np.zeros((N, nv)), np.zeros((N, nv, ndx))
    empty = np.zeros((0, ndx)), np.zeros((0, ndx, ndx)), np.zeros((0, 2))
    assert stored(5, k2, K2, empty) == pytest.approx(full, rel=1e-12)


@pytest.mark.parametrize("with_uu", [False, True])
@pytest.mark.parametrize("nv, active", [(3, False), (3, True), (7, True)])
def test_newton_backward_pass_matches_numpy_reference(nv, active, with_uu):
    """The second-order terms: the kernel against numpy's einsum over random tensors (small
    enough that every Quu stays positive definite), and a zero tensor changes nothing."""
    rng = np.random.default_rng(10 + nv)
    N, ndx = 20, 2 * nv
    Fx = np.eye(ndx) + 0.05 * rng.normal(size=(N, ndx, ndx))
    Fu = 0.05 * rng.normal(size=(N, ndx, nv))
    bound = 1.0 if active else 1e6
    us = np.clip(rng.normal(scale=5.0, size=(N, nv)), -bound, bound)
    R = np.eye(nv)
    u_min, u_max = -bound * np.ones(nv), bound * np.ones(nv)
    Vx = rng.normal(scale=10.0, size=ndx)
    M = rng.normal(size=(ndx, ndx))
    Vxx = 1e2 * (M @ M.T + np.eye(ndx))
    gaps = np.zeros((N + 1, ndx))
    lx, lxx = np.zeros((N + 1, ndx)), np.zeros((N + 1, ndx))
    Txx = 1e-3 * rng.normal(size=(N, ndx, ndx, ndx))
    Txx += Txx.transpose(0, 1, 3, 2)
    Tux = 1e-3 * rng.normal(size=(N, ndx, nv, ndx))
    if with_uu:
        Tuu = 1e-4 * rng.normal(size=(N, ndx, nv, nv))
        Tuu += Tuu.transpose(0, 1, 3, 2)
    else:
        Tuu = np.zeros((0, 1, 1, 1))
    head, tail = (Fx, Fu, us, R, u_min, u_max, Vx, Vxx, 0.0), (gaps, Vxx, lx, lxx)
    fast = run_pass(_core.newton_backward_pass, head, (*tail, Txx, Tux, Tuu))
    assert_same_pass(fast, run_pass(newton_backward_pass_reference, head, (*tail, Txx, Tux, Tuu)))
    # the tensors matter (else the comparison above proves nothing about them) ...
    gauss_newton = run_pass(_core.backward_pass, head, tail)
    assert np.abs(gauss_newton[1] - fast[1]).max() > 1e-6 * np.abs(fast[1]).max()
    # ... and zero tensors give the Gauss-Newton pass
    zero = np.zeros_like(Txx), np.zeros_like(Tux), np.zeros_like(Tuu)
    k0, K0, _, _ = run_pass(_core.newton_backward_pass, head, (*tail, *zero))
    assert np.array_equal(k0, gauss_newton[0]) and np.array_equal(K0, gauss_newton[1])


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_assembled_jacobians_match_derivatives(ma23, integrator):
    dm = DiscreteModel(ma23.model, 0.01, integrator)
    rng = np.random.default_rng(4)
    N = 5
    xs = np.concatenate([rng.uniform(-1, 1, (N + 1, 3)), rng.normal(size=(N + 1, 3))], axis=1)
    us = rng.normal(scale=10, size=(N, 3))
    Fx, Fu = np.zeros((N, 6, 6)), np.zeros((N, 6, 3))
    assert dm.fast
    dm.linearize(xs, us, Fx, Fu)  # the compiled path
    Fx_ref, Fu_ref = np.zeros((6, 6)), np.zeros((6, 3))
    for k in range(N):
        dm.derivatives(xs[k], us[k], Fx_ref, Fu_ref)
        assert np.allclose(Fx[k], Fx_ref, atol=1e-13) and np.allclose(Fu[k], Fu_ref, atol=1e-13)


@pytest.mark.parametrize("name, bound", [("cartesian", 100.0), ("ma23", 50.0)])
def test_compiled_solver_equals_reference_solver(name, bound, monkeypatch):
    """The compiled solve against one with Python rollouts through Pinocchio and the numpy
    reference backward pass (``compiled=False`` with the reference swapped in)."""
    p = make_problem(load_robot(name), [0.1] * 3, [0.5] * 3, 0.4, u_min=-bound, u_max=bound)
    fast = solve(p, compiled=True)
    monkeypatch.setattr(solver, "_BACKWARD_INTERPRETED", backward_pass_reference)
    monkeypatch.setattr(solver, "_NEWTON_INTERPRETED", newton_backward_pass_reference)
    plain = solve(p, compiled=False)
    assert fast.status is plain.status
    assert len(fast.iterations) == len(plain.iterations)
    assert abs(fast.cost - plain.cost) <= 1e-9 * plain.cost
    assert np.allclose(fast.u, plain.u, atol=1e-6)


def test_compiled_solver_on_continuous_joints_equals_the_pinocchio_path(monkeypatch):
    """Continuous joints (q = (cos, sin)) take the compiled rollouts too: the solve equals
    the one through Pinocchio's bindings and the numpy backward pass. 1e-8 relative: the
    kernel turns (cos, sin) exactly where Pinocchio's integrate rounds to ~1e-9."""
    robot = load_robot("double_pendulum_continuous")
    q0 = np.array([np.cos(0.2), np.sin(0.2), np.cos(-0.3), np.sin(-0.3)])
    q_end = np.array([np.cos(0.6), np.sin(0.6), np.cos(0.1), np.sin(0.1)])
    p = make_problem(robot, q0, q_end, 0.5, u_min=-5.0, u_max=5.0)
    solver_ = solver._BoxDdpSolver(p, solver.SolverOptions(), None)
    assert solver_.cm is not None and solver_.cm.nq == 4  # the compiled path is taken
    fast = solve(p, compiled=True)
    monkeypatch.setattr(solver, "_BACKWARD_INTERPRETED", backward_pass_reference)
    monkeypatch.setattr(solver, "_NEWTON_INTERPRETED", newton_backward_pass_reference)
    plain = solve(p, compiled=False)
    assert fast.status is plain.status is Status.CONVERGED
    assert abs(fast.cost - plain.cost) <= 1e-8 * plain.cost
    assert np.allclose(fast.u, plain.u, rtol=1e-6, atol=1e-6 * np.abs(plain.u).max())


def test_linearize_on_continuous_joints_equals_derivatives():
    """The compiled assembly serves continuous joints: their integration has identity
    tangent Jacobians, as a vector space's."""
    robot = load_robot("double_pendulum_continuous")
    m = robot.model
    dm = DiscreteModel(m, 0.01, "semi-implicit")
    assert dm.fast and not dm.euclidean
    rng = np.random.default_rng(5)
    N = 4
    xs = np.array(
        [
            np.concatenate(
                [pin.integrate(m, pin.neutral(m), rng.uniform(-3, 3, 2)), rng.normal(size=2)]
            )
            for _ in range(N + 1)
        ]
    )
    us = rng.normal(scale=3, size=(N, 2))
    Fx, Fu = np.zeros((N, 4, 4)), np.zeros((N, 4, 2))
    dm.linearize(xs, us, Fx, Fu)
    Fx_ref, Fu_ref = np.zeros((4, 4)), np.zeros((4, 2))
    for k in range(N):
        dm.derivatives(xs[k], us[k], Fx_ref, Fu_ref)
        assert np.allclose(Fx[k], Fx_ref, atol=1e-12) and np.allclose(Fu[k], Fu_ref, atol=1e-12)


def test_predict_step_equals_the_linear_rollout_in_numpy():
    """The limits' step prediction: the clipped affine law on the LQ model, as numpy does it."""
    from ddp_pin import _core

    rng = np.random.default_rng(3)
    N, ndx, nv = 30, 6, 3
    Fx = np.eye(ndx) + 0.1 * rng.standard_normal((N, ndx, ndx))
    Fu = 0.2 * rng.standard_normal((N, ndx, nv))
    us = rng.standard_normal((N, nv))
    kff = 2.0 * rng.standard_normal((N, nv))
    K = 0.5 * rng.standard_normal((N, nv, ndx))
    gaps = 0.01 * rng.standard_normal((N + 1, ndx))
    u_min, u_max = -np.ones(nv), np.ones(nv)
    it = np.array([0, 2, 4])
    out = np.empty((N, it.size))
    _core.predict_step(Fx, Fu, us, kff, K, gaps, u_min, u_max, it, out)
    dx, ref, clipped = np.zeros(ndx), np.empty((N, it.size)), 0
    for k in range(N):
        free = kff[k] + K[k] @ dx
        du = np.clip(free, u_min - us[k], u_max - us[k])
        clipped += int(np.any(du != free))
        dx = Fx[k] @ dx + Fu[k] @ du + gaps[k + 1]
        ref[k] = dx[it]
    assert clipped > 0  # the clipped branch is exercised
    assert np.allclose(out, ref, rtol=1e-13, atol=1e-13)


def test_limit_terms_kernel_equals_the_phr_formula_in_numpy():
    """The compiled path-bound term: value, gradient and Gauss-Newton Hessian of
    ``sum (max(0, mu + rho g)^2 - mu^2) / (2 rho)`` against numpy, on knots inside, at and
    past both bounds, with and without multipliers."""
    rng = np.random.default_rng(5)
    N, nq, ndx = 30, 4, 8
    ix, it = np.array([0, 2, 5]), np.array([0, 2, 5])
    lower, upper = np.array([-1.0, -0.5, -2.0]), np.array([1.0, 0.5, 2.0])
    xs = rng.normal(scale=1.2, size=(N + 1, nq + 4))
    mu_up = np.where(rng.random((N, 3)) < 0.3, rng.random((N, 3)), 0.0)
    mu_lo = np.where(rng.random((N, 3)) < 0.3, rng.random((N, 3)), 0.0)
    rho = np.array([10.0, 1e3, 0.5])
    lx, lxx = np.zeros((N + 1, ndx)), np.zeros((N + 1, ndx))
    value = _core.limit_terms(xs, ix, it, upper, lower, mu_up, mu_lo, rho, True, lx, lxx)
    z = xs[1:, ix]
    up = np.maximum(0.0, mu_up + rho * (z - upper))
    down = np.maximum(0.0, mu_lo + rho * (lower - z))
    expected = (((up**2 - mu_up**2) + (down**2 - mu_lo**2)) / (2 * rho)).sum()
    assert (up > 0).any() and (down > 0).any() and ((up == 0) & (down == 0)).any()
    assert value == pytest.approx(expected, rel=1e-13)
    np.testing.assert_allclose(lx[1:, it], up - down, rtol=1e-14)
    np.testing.assert_array_equal(lxx[1:, it], rho * ((up > 0) | (down > 0)))
    assert not lx[0].any() and not np.delete(lx, it, axis=1).any()
    # the value alone leaves the derivative buffers as they are
    lx2 = np.full_like(lx, 7.0)
    again = _core.limit_terms(xs, ix, it, upper, lower, mu_up, mu_lo, rho, False, lx2, lxx)
    assert again == value and (lx2 == 7.0).all()


def test_model_copy_shares_the_compiled_model_not_the_scratch():
    """`DiscreteModel.copy`: the same steps and Jacobians, its own Pinocchio Data and work."""
    dm = DiscreteModel(load_robot("double_pendulum_continuous").model, 0.01, "rk4")
    twin = dm.copy()
    assert twin.compiled_model is dm.compiled_model
    assert twin.data is not dm.data and twin._dw[0] is not dm._dw[0]
    rng = np.random.default_rng(0)
    th = rng.uniform(-3, 3, size=2)
    q = np.array([np.cos(th[0]), np.sin(th[0]), np.cos(th[1]), np.sin(th[1])])
    x, u = np.concatenate([q, rng.normal(size=2)]), rng.normal(size=2)
    out = [np.zeros((4, 4)), np.zeros((4, 2)), np.zeros(dm.nx)]
    out2 = [np.zeros((4, 4)), np.zeros((4, 2)), np.zeros(dm.nx)]
    dm.derivatives(x, u, *out[:2], xnext=out[2])
    twin.derivatives(x, u, *out2[:2], xnext=out2[2])
    for a, b in zip(out, out2):
        np.testing.assert_array_equal(a, b)
    # batch differences equal the one-by-one ones, continuous joints included
    xs = np.array([dm.step(x, u * k) for k in range(5)])
    ref = np.array([dm.state_difference(xs[0], xk) for xk in xs])
    np.testing.assert_allclose(dm.state_differences(np.tile(xs[0], (5, 1)), xs), ref, atol=1e-15)


def test_compiled_merit_equals_the_python_merit_on_continuous_joints():
    """`_trial.merit` (terminal error by angle differences, the bounds' term) against the
    solver's numpy merit, on a model with continuous joints and limits active."""
    robot = load_robot("double_pendulum_continuous")
    q0 = np.array([np.cos(0.2), np.sin(0.2), np.cos(-0.3), np.sin(-0.3)])
    q_end = np.array([np.cos(3.0), np.sin(3.0), np.cos(0.1), np.sin(0.1)])
    p = make_problem(robot, q0, q_end, 0.5, u_min=-5.0, u_max=5.0, velocity_limits=[0.5, 0.5])
    s = solver._BoxDdpSolver(p, solver.SolverOptions(), None)
    s.init_limits()
    s.rollout(start.initial_torques(p) + 3.0, 0.0, with_feedback=False)
    s.accept()
    rng = np.random.default_rng(2)
    lam, M = rng.normal(size=4), rng.normal(size=(4, 4))
    P = M @ M.T
    s.mu_up[:] = np.where(rng.random(s.mu_up.shape) < 0.3, 1.0, 0.0)
    s.rho[:] = 7.0
    fast = s.merit(s.w.nom, lam, P, derivatives=True)
    lx_fast = s.lx.copy()
    s.cm = None  # the numpy merit
    plain = s.merit(s.w.nom, lam, P, derivatives=True)
    assert p.limit_violation(s.w.nom.xs) > 0 and abs(s._e).max() > 1.0
    assert fast == pytest.approx(plain, rel=1e-13)
    np.testing.assert_allclose(lx_fast, s.lx, rtol=1e-14)
    np.testing.assert_allclose(s._e, s.terminal_error_vec(s.w.nom.xs[-1]), atol=1e-14)


def test_abs_max_and_box_excess_are_numpy_s():
    """The compiled bookkeeping reductions equal numpy's, and a NaN is not hidden."""
    rng = np.random.default_rng(4)
    for shape in ((7,), (5, 3), (4, 3, 2)):
        a = rng.standard_normal(shape)
        assert _core.abs_max(a) == np.abs(a).max()
    assert _core.abs_max(np.zeros((0, 3))) == 0.0
    us = rng.uniform(-2, 2, (6, 3))
    lo, hi = np.array([-1.0, -3.0, -1.5]), np.array([1.0, 3.0, 1.5])
    assert _core.box_excess(us, lo, hi) == max(0.0, (us - hi).max(), (lo - us).max()) > 0
    assert _core.box_excess(np.clip(us, lo, hi), lo, hi) == 0.0
    a[1, 0, 1] = np.nan
    us[2, 1] = np.nan
    assert np.isnan(_core.abs_max(a)) and np.isnan(_core.box_excess(us, lo, hi))
