import dataclasses
import warnings

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DdpPinError, ProblemError, load_robot
from ddp_pin.problem import make_problem
from ddp_pin.regulator import (
    DEFAULT_TERMINAL_WEIGHT,
    design_regulator,
    fit_gains,
    riccati_gains,
)
from ddp_pin.simulate import simulate_closed_loop
from ddp_pin.solver import solve

G0 = 9.81


def cartesian_feedback(T, N, w):
    """The Cartesian arm's LQR feedback for a terminal weight w I, in closed form.

    For x+ = A x + B u, R = I, terminal cost only: ``K_k = B' A'^(N-1-k) (W^-1 + Gram_k)^-1
    A^(N-k)`` with ``Gram_k = sum_{j>=k} A^(N-1-j) B B' A'^(N-1-j)``
    (docs/closed_forms.md#lqr-feedback-of-the-linear-model), shape (N, 3, 6): no Riccati
    recursion involved.
    """
    A = np.block([[np.eye(3), T * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    B = np.vstack([np.zeros((3, 3)), T * np.diag([1 / 8, 1 / 6, 1 / 4])])
    powers = [np.linalg.matrix_power(A, i) for i in range(N + 1)]
    K = np.empty((N, 3, 6))
    for k in range(N):
        gram = sum(powers[N - 1 - j] @ B @ B.T @ powers[N - 1 - j].T for j in range(k, N))
        K[k] = B.T @ powers[N - 1 - k].T @ np.linalg.solve(np.eye(6) / w + gram, powers[N - k])
    return K


@pytest.fixture(scope="module")
def small(cartesian):
    """The paper's small transfer (test 1), solved with the exact terminal state."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    return p, solve(p)


@pytest.fixture(scope="module")
def pendulum():
    """example-robot-data's double pendulum with continuous joints (nq = 4, nv = 2)."""
    r = load_robot("double_pendulum_continuous")
    q0 = pin.integrate(r.model, r.neutral(), np.array([0.1, 0.1]))
    q1 = pin.integrate(r.model, r.neutral(), np.array([0.5, 0.5]))
    p = make_problem(r, q0, q1, 0.2, u_min=-50, u_max=50)
    return r, p, solve(p)


# the paper's method at a low penalty stops short of the goal (stalled): the gains are
# what is compared
@pytest.mark.filterwarnings("ignore:designing a regulator on a result that is stalled")
@pytest.mark.parametrize("penalty", [1e2, 1e4, 1e6])
def test_riccati_reproduces_paper_beta(cartesian, penalty):
    """Riccati gains with W = 2p I are -beta of the paper-method solve with penalty p.

    The paper's J has p |x_N - x_end|^2, whose Hessian is 2p I; on the Cartesian arm the
    frozen E of eqn 9 is the exact Jacobian, so both backward passes do the same algebra
    on the same matrices: agreement to rounding (1e-8 relative to the largest gain).
    """
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, method="paper", penalty=penalty)
    reg = design_regulator(p, res, terminal_weight=2.0 * penalty, diagonal=False)
    scale = max(1.0, np.abs(res.beta).max())
    assert np.abs(reg.Kp + res.beta[:, :, :3]).max() <= 1e-8 * scale
    assert np.abs(reg.Kv + res.beta[:, :, 3:]).max() <= 1e-8 * scale


def test_riccati_matches_closed_form_of_linear_model(small):
    """Independent check: for x+ = A x + B u, terminal cost only, the feedback is

    ``K_k = R^-1 B' A'^(N-1-k) (W^-1 + Gram_k)^-1 A^(N-k)`` with
    ``Gram_k = sum_{j>=k} A^(N-1-j) B R^-1 B' A'^(N-1-j)``
    (docs/closed_forms.md#lqr-feedback-of-the-linear-model). Rounding of matrix powers and
    an inverse: 1e-7 relative.
    """
    p, res = small
    reg = design_regulator(p, res, terminal_weight=2e5, diagonal=False)
    T, N = p.dt, p.N
    A = np.block([[np.eye(3), T * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    B = np.vstack([np.zeros((3, 3)), T * np.diag([1 / 8, 1 / 6, 1 / 4])])
    Winv = np.eye(6) / 2e5
    powers = [np.linalg.matrix_power(A, i) for i in range(N + 1)]
    for k in (0, 7, 20, 33, N - 2, N - 1):
        gram = sum(powers[N - 1 - j] @ B @ B.T @ powers[N - 1 - j].T for j in range(k, N))
        K = B.T @ powers[N - 1 - k].T @ np.linalg.solve(Winv + gram, powers[N - k])
        got = np.hstack([reg.Kp[k], reg.Kv[k]])
        assert np.allclose(got, K, rtol=1e-7, atol=1e-7 * np.abs(K).max())


def test_riccati_gains_function_scalar_system():
    """One step of a scalar system by hand: K = b w a / (r + b^2 w)."""
    a, b, r, w = 1.3, 0.2, 0.5, 7.0
    K = riccati_gains(np.full((1, 1, 1), a), np.full((1, 1, 1), b), np.eye(1) * r, np.eye(1) * w)
    assert K[0, 0, 0] == pytest.approx(b * w * a / (r + b * b * w), rel=1e-14)


@pytest.mark.parametrize("N", [2, 6])
def test_riccati_gains_equal_the_batch_least_squares_feedback(N):
    """Time-varying (Fx_k, Fu_k), several steps, so the P update runs: each K_k is the
    derivative of the optimal first control of the tail problem from k, solved as one
    least-squares problem ``u = -(R_bar + G' W G)^-1 G' W Phi x_k`` (G the stacked
    responses of x_N to u_k.., Phi the transition from k to N). Rounding: 1e-9 relative."""
    rng = np.random.default_rng(16)
    n, m = 3, 2
    Fx = np.eye(n) + 0.3 * rng.normal(size=(N, n, n))
    Fu = rng.normal(size=(N, n, m))
    L = rng.normal(size=(m, m))
    R = L @ L.T + np.eye(m)
    V = rng.normal(size=(n, n))
    W = V @ V.T + 0.1 * np.eye(n)
    K = riccati_gains(Fx, Fu, R, W)
    for k in range(N):
        phi, cols = np.eye(n), []
        for j in range(N - 1, k - 1, -1):  # x_N = Phi x_k + sum_j Phi_(N, j+1) Fu_j u_j
            cols.insert(0, phi @ Fu[j])
            phi = phi @ Fx[j]
        G = np.hstack(cols)
        H = np.kron(np.eye(N - k), R) + G.T @ W @ G
        gain = np.linalg.solve(H, G.T @ W @ phi)[:m]  # u_k = -gain x_k
        np.testing.assert_allclose(K[k], gain, rtol=1e-9, atol=1e-9 * np.abs(gain).max())


def test_sign_convention_is_stabilising(small):
    """beta_zz < 0 from the solver; Kp = -beta > 0; z below its reference gets more force.

    (Over the first 3/4 of the horizon: near t_sim the solver's feedback is that of the
    final penalty c W^-1, and at the default c = 100 the position gain turns negative in
    the last knots, where the velocity matters more; one reason `design_regulator`
    computes its own gains.)"""
    p, res = small
    assert np.all(res.beta[: 3 * p.N // 4, 2, 2] < 0) and np.all(res.beta[:, 2, 5] < 0)
    reg = design_regulator(p, res)
    assert np.all(reg.Kp[:-1, 2, 2] > 0) and np.all(reg.Kv[:, 2, 2] > 0)
    k = 10
    x = reg.x_ref[k].copy()
    x[2] -= 0.01  # 1 cm below the reference
    assert reg.torque(k, x, saturate=False)[2] > reg.u_ref[k, 2]
    # the law is exactly u* + beta dx with beta = -(Kp, Kv)
    rng = np.random.default_rng(0)
    dx = rng.normal(scale=1e-2, size=6)
    full = design_regulator(p, res, diagonal=False)
    beta = -np.hstack([full.Kp[k], full.Kv[k]])
    u = full.torque(k, reg.x_ref[k] + dx, saturate=False)
    assert np.allclose(u, reg.u_ref[k] + beta @ dx, rtol=0, atol=1e-12)


# the paper's method at a low penalty stops short of the goal (stalled): the gains are
# what is compared
@pytest.mark.filterwarnings("ignore:designing a regulator on a result that is stalled")
@pytest.mark.parametrize("penalty", [1e3, 1e5])
def test_ddp_gains_are_the_feedback_of_the_penalised_problem(cartesian, penalty):
    """gains="ddp" (eqn 35) of the paper-method solve with penalty p: on the linear
    Cartesian arm the DDP feedback is the LQR feedback of the terminal cost p |dx_N|^2,
    i.e. the closed form with W = 2p I (no Riccati pass). 1e-7 relative: rounding of the
    closed form's matrix powers and inverse."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, method="paper", penalty=penalty)
    reg = design_regulator(p, res, gains="ddp", diagonal=False)
    K = cartesian_feedback(p.dt, p.N, 2.0 * penalty)
    got = np.concatenate([reg.Kp, reg.Kv], axis=2)
    np.testing.assert_allclose(got, K, rtol=1e-7, atol=1e-7 * np.abs(K).max())
    # the regulator applies it: a 1 cm error on z at step 10 changes u_z by -Kp_zz 0.01
    x = reg.x_ref[10].copy()
    x[2] += 0.01
    du = reg.torque(10, x, saturate=False) - reg.u_ref[10]
    np.testing.assert_allclose(du, -K[10, :, 2] * 0.01, rtol=1e-7, atol=1e-12)


def test_diagonal_gains_ignore_the_other_joints_errors(ma23):
    """eqn 36 on a coupled arm (MA23): with diagonal=True an error of the elevation alone
    moves the elevation's torque only, by what the full design gives it; the full design
    also moves the elbow (the two joints swing one forearm)."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p)
    responses = {}
    for diagonal in (True, False):
        reg = design_regulator(p, res, gains="ddp", diagonal=diagonal)
        x = reg.x_ref[20].copy()
        x[1] += 1e-3  # elevation 1 mrad off
        responses[diagonal] = reg.torque(20, x, saturate=False) - reg.u_ref[20]
    diag, full = responses[True], responses[False]
    assert diag[0] == 0.0 and diag[2] == 0.0 and diag[1] < 0
    assert diag[1] == pytest.approx(full[1], rel=1e-12)
    assert abs(full[2]) > 0.1 * abs(full[1])


def test_exact_terminal_ddp_gains_blow_up_riccati_gains_stay_finite(small):
    """The design question, measured: -beta of the exact-terminal solve depends on the
    solver's final penalty c and grows with it towards t_sim (the remaining Gramian
    vanishes): peak over start 6x at c = 100 (the default), > 20x at c = 1e3. The Riccati
    gains with the default finite weight stay below m / T^2 = 4e4 N/m (a dead-beat gain)
    everywhere, whatever the solver's penalty.
    """
    p, res = small
    kp_ddp = -res.beta[:, 2, 2]
    stiff = solve(p, penalty0=1e3)
    kp_stiff = -stiff.beta[:, 2, 2]
    assert kp_stiff[-5:].max() > 20 * kp_stiff[0] and kp_stiff.max() > 2 * kp_ddp.max()
    assert abs(stiff.cost - res.cost) <= 1e-8 * res.cost  # the same optimum
    reg = design_regulator(p, res)
    assert np.all(np.isfinite(reg.Kp)) and reg.Kp[:, 2, 2].max() < 4.0 / p.dt**2
    # and they are the closed form with the default W = 2e7 I (peak 1148 N/m), to 1e-7
    K = cartesian_feedback(p.dt, p.N, DEFAULT_TERMINAL_WEIGHT)
    np.testing.assert_allclose(reg.Kp[:, 2, 2], K[:, 2, 2], rtol=1e-7)
    np.testing.assert_allclose(reg.Kv[:, 2, 2], K[:, 2, 5], rtol=1e-7)
    # with more weight the gains rise towards the exact-terminal ones
    peaks = [design_regulator(p, res, terminal_weight=w).Kp[:, 2, 2].max() for w in (2e3, 2e5, 2e7)]
    assert peaks[0] < peaks[1] < peaks[2]


def test_hold_gains_and_torque(small):
    """Hold: nominal gravity at the goal, receding-horizon gains (= gains at t = 0 on the
    linear Cartesian model, to rounding), and a stable nominal hold loop."""
    p, res = small
    reg = design_regulator(p, res)
    assert np.allclose(reg.u_hold, [0.0, 0.0, 4 * G0], atol=1e-12)
    assert np.allclose(reg.Kp_hold, reg.Kp[0], rtol=1e-10)
    assert np.allclose(reg.Kv_hold, reg.Kv[0], rtol=1e-10)
    # the hold loop x+ = (A - B K_0) x with K_0 in closed form: its spectral radius, from
    # the eigenvalues of each axis's 2 x 2 loop (0.953, the z axis's), to rounding
    K0 = cartesian_feedback(p.dt, p.N, DEFAULT_TERMINAL_WEIGHT)[0]
    rho = 0.0
    for j, m in enumerate((8.0, 6.0, 4.0)):
        kp, kv = K0[j, j], K0[j, 3 + j]
        loop = np.array([[1.0, p.dt], [-p.dt * kp / m, 1.0 - p.dt * kv / m]])
        rho = max(rho, np.abs(np.linalg.eigvals(loop)).max())
    assert reg.hold_spectral_radius == pytest.approx(rho, rel=1e-9)
    assert 0.9 < rho < 1.0
    assert np.allclose(reg.torque(p.N, reg.x_goal), reg.u_hold)
    assert np.allclose(reg.torque(p.N + 50, reg.x_goal), reg.u_hold)
    x = reg.x_goal.copy()
    x[2] += 0.001
    assert reg.torque(p.N + 1, x)[2] == pytest.approx(4 * G0 - reg.Kp_hold[2, 2] * 0.001)
    assert reg.summary()["kp_hold"][2] == pytest.approx(reg.Kp_hold[2, 2])
    shorter = design_regulator(p, res, hold_horizon=0.2)
    assert shorter.Kp_hold[2, 2] > reg.Kp_hold[2, 2]  # shorter horizon, stiffer hold


def test_torque_is_saturated(small):
    """A metre behind the reference on every axis: every axis pushes forward at its bound;
    a metre ahead: at the other bound; a millimetre off: the PD law, unchanged."""
    p, res = small
    reg = design_regulator(p, res)
    k = 5
    for offset, bound in ((-1.0, reg.u_max), (1.0, reg.u_min)):
        x = reg.x_ref[k].copy()
        x[:3] += offset
        assert np.array_equal(reg.torque(k, x), bound)
    x = reg.x_ref[k].copy()
    x[:3] -= 1e-3
    expected = reg.u_ref[k] + 1e-3 * np.diag(reg.Kp[k])
    assert np.all(expected < reg.u_max)
    np.testing.assert_allclose(reg.torque(k, x), expected, rtol=1e-12)


def test_fit_of_exactly_linear_gains_is_exact():
    rng = np.random.default_rng(3)
    N, nv = 25, 2
    tau = np.arange(N) / N
    a, b = rng.normal(size=(nv, 2 * nv)), rng.normal(size=(nv, 2 * nv))
    G = a + b * tau[:, None, None]
    f = fit_gains(tau, G[:, :, :nv], G[:, :, nv:])
    assert np.allclose(f.K0, a, atol=1e-12) and np.allclose(f.K1, a + b, atol=1e-12)
    assert np.allclose(f.r2, 1.0, atol=1e-12) and f.max_error.max() < 1e-12
    assert np.array_equal(f.paper_K0, G[0]) and np.array_equal(f.paper_K1, G[-1])
    Kp, Kv = f.gains(0.3)
    assert np.allclose(np.hstack([Kp, Kv]), a + 0.3 * b, atol=1e-12)


def test_fit_matches_polyfit_and_correlation(small):
    """Least squares vs numpy.polyfit; R^2 vs the squared correlation (simple regression)."""
    p, res = small
    reg = design_regulator(p, res, terminal_weight=2e4)
    f = reg.fit
    tau = np.arange(p.N) / p.N
    assert np.allclose(f.tau, tau)
    for i, j, series in ((2, 2, reg.Kp[:, 2, 2]), (0, 3, reg.Kv[:, 0, 0]), (1, 4, reg.Kv[:, 1, 1])):
        slope, icpt = np.polyfit(tau, series, 1)
        assert f.K0[i, j] == pytest.approx(icpt, rel=1e-9)
        assert f.K1[i, j] == pytest.approx(icpt + slope, rel=1e-9)
        assert f.r2[i, j] == pytest.approx(np.corrcoef(tau, series)[0, 1] ** 2, rel=1e-9)
        assert f.max_error[i, j] == pytest.approx(np.abs(series - icpt - slope * tau).max())
        line = series[0] + (series[-1] - series[0]) * tau
        assert f.paper_max_error[i, j] == pytest.approx(np.abs(series - line).max())
    # the paper's near-linear proportional gains at a paper-like penalty
    assert min(f.summary()["r2_kp"]) > 0.98
    # off-diagonal entries are zero: constant, R^2 = 1 by convention
    assert f.r2[0, 1] == 1.0


def test_regulator_can_run_on_the_fit(small):
    """use_fit=True: the torque law applies, at step k, the least-squares line of each gain
    at tau = k / N (here from numpy.polyfit of the per-step gains, 1e-9 relative), and the
    hold gains after the transfer; on the exact model the loop tracks the plan within its
    discretisation error (13 mm, as the per-step gains) and comes to rest near the goal
    (the soft hold of this weight, 2.5e-4 m after 2 s)."""
    p, res = small
    per_step = design_regulator(p, res, terminal_weight=2e4)  # near-linear gains
    line = design_regulator(p, res, terminal_weight=2e4, use_fit=True)
    tau = np.arange(p.N) / p.N
    rng = np.random.default_rng(7)
    for k in (0, 13, p.N - 1):
        dx = rng.normal(scale=1e-3, size=6)
        du = line.torque(k, line.x_ref[k] + dx, saturate=False) - line.u_ref[k]
        for j in range(3):
            kp = np.polyval(np.polyfit(tau, per_step.Kp[:, j, j], 1), k / p.N)
            kv = np.polyval(np.polyfit(tau, per_step.Kv[:, j, j], 1), k / p.N)
            assert du[j] == pytest.approx(-(kp * dx[j] + kv * dx[3 + j]), rel=1e-9)
        assert not np.allclose(
            du, per_step.torque(k, line.x_ref[k] + dx, saturate=False) - line.u_ref[k], rtol=1e-6
        )
    dx = rng.normal(scale=1e-3, size=6)
    du = line.torque(p.N, line.x_goal + dx, saturate=False) - line.u_hold
    np.testing.assert_allclose(
        du, -np.diag(per_step.Kp_hold) * dx[:3] - np.diag(per_step.Kv_hold) * dx[3:], rtol=1e-12
    )
    run = simulate_closed_loop(line, p.robot, settle_time=2.0)
    assert run.max_tracking_error < 0.015 and run.bounds_respected
    assert np.abs(run.static_error).max() < 1e-3 and np.abs(run.final_velocity_error).max() < 1e-3


def test_tangent_difference_for_continuous_joints(pendulum):
    """Continuous joints (nq = 4, nv = 2): the error is the tangent vector, not q - q*."""
    r, p, res = pendulum
    reg = design_regulator(p, res, diagonal=False)
    k = 4
    dq = np.array([0.03, -0.02])
    x = reg.x_ref[k].copy()
    x[:4] = pin.integrate(r.model, reg.x_ref[k, :4], dq)
    u = reg.torque(k, x, saturate=False)
    assert np.allclose(u, reg.u_ref[k] - reg.Kp[k] @ dq, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gains": "pid"}, "unknown gains"),
        ({"terminal_weight": -1.0}, "positive semidefinite"),
        ({"terminal_weight": 0.0}, "zero"),
        ({"terminal_weight": np.ones(4)}, "terminal_weight"),
        ({"hold_horizon": 0.0}, "hold_horizon"),
    ],
)
def test_bad_design_option_is_a_clear_error(small, kwargs, match):
    p, res = small
    with pytest.raises(ProblemError, match=match):
        design_regulator(p, res, **kwargs)


def test_bad_input_is_a_clear_error(small, cartesian):
    p, res = small
    other = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, dt=0.02)
    with pytest.raises(DdpPinError, match="another problem"):
        design_regulator(other, res)
    bad = dataclasses.replace(res, u=res.u * np.nan)
    with pytest.raises(ProblemError, match="non-finite"):
        design_regulator(p, bad)
    reg = design_regulator(p, res)
    with pytest.raises(ProblemError, match="expected"):
        reg.torque(0, np.zeros(5))
    with pytest.raises(ProblemError, match=">= 0"):
        reg.torque(-1, reg.x_goal)
    with pytest.raises(ProblemError, match="Regulator.Kp has shape"):
        dataclasses.replace(reg, Kp=reg.Kp[:-1])


def test_unstable_diagonal_hold_warns(pendulum):
    """Double pendulum, strongly coupled inertia, 0.2 s horizon: the diagonal hold gains
    lose the stability of the full ones (spectral radius 1.59 vs 0.90): a warning."""
    _, p, res = pendulum
    with pytest.warns(RuntimeWarning, match="diagonal=False"):
        diag = design_regulator(p, res)
    assert diag.hold_spectral_radius > 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        full = design_regulator(p, res, diagonal=False)
    assert full.hold_spectral_radius < 1.0


def test_a_regulator_that_loses_its_own_nominal_robot_warns():
    """UR5, 0.3 rad on each joint in 1 s: the diagonal gains (eqn 36) pass the linear
    hold test (spectral radius 0.99) but, run on the nominal robot itself, drift away
    from the goal (0.25 rad after 5 s, 3.5 rad after 10 s; an audit found it silent).
    The full gains bring the same robot to the goal (3e-6 rad after 5 s), silently; the
    nominal run is what `Regulator.nominal_error` says, checked by simulating again."""
    r = load_robot("ur5")
    q0 = np.full(6, 0.1)
    q0[1] = -1.0
    res = solve(make_problem(r, q0, q0 + 0.3, 1.0, integrator="semi-implicit"))
    assert res.converged
    with pytest.warns(RuntimeWarning, match="does not bring the nominal robot itself to the"):
        diag = design_regulator(res)
    assert diag.hold_spectral_radius < 1.0  # the linear test alone sees nothing
    assert np.abs(diag.nominal_error).max() > 0.1 * 0.3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        full = design_regulator(res, diagonal=False)
    again = simulate_closed_loop(full, r, settle_time=5.0)
    assert np.abs(full.nominal_error).max() < 1e-4  # still settling: 2e-9 after 10 s
    np.testing.assert_allclose(full.nominal_error, again.static_error, atol=1e-12)
    assert full.summary()["nominal_error"] == full.nominal_error.tolist()


def test_a_nominal_run_that_diverges_is_warned_about_not_raised(small, monkeypatch):
    """The nominal check's simulation may diverge (SimulationError): design_regulator then
    warns with its message and stores inf, instead of failing."""
    import ddp_pin.simulate as simulate
    from ddp_pin.errors import SimulationError

    _, res = small

    def diverges(*args, **kwargs):
        raise SimulationError("the closed loop diverged at t = 0.3 s (non-finite state)")

    monkeypatch.setattr(simulate, "simulate_closed_loop", diverges)
    with pytest.warns(RuntimeWarning, match="itself to the goal: the closed loop diverged at t"):
        reg = design_regulator(res)
    assert np.isinf(reg.nominal_error).all()
    assert reg.summary()["nominal_error"] == [None] * 3


def test_a_regulator_on_a_penalty_reference_off_the_goal_warns(cartesian):
    """The paper's method with p = 1e4 converges to its relaxation, 0.58 m from the goal:
    `converged`, so the status gave no warning, and the regulator tracked that path to
    elsewhere as if it were the transfer. It now says so (with p = 1e8 too: 2.6 mm, more
    than REFERENCE_GOAL_SHARE of the 0.4 m move); the exact terminal state does not."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    for penalty in (1e4, 1e8):
        far = solve(p, method="paper", penalty=penalty)
        assert far.converged and far.terminal_error > 1e-3
        with pytest.warns(RuntimeWarning, match="the reference ends away from the goal: joint"):
            design_regulator(far)
    near = solve(p)
    assert near.converged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        design_regulator(near)


def test_riccati_gains_equal_the_numpy_recursion_on_random_systems():
    """The regulator's gains come from the solver's compiled LQ kernel; a plain numpy
    Riccati recursion gives the same gains on random systems and weights."""
    from reference import riccati_gains_reference

    from ddp_pin.regulator import riccati_gains

    rng = np.random.default_rng(11)
    for N, ndx, nv in ((1, 2, 1), (40, 6, 3), (25, 14, 7)):
        Fx = np.eye(ndx) + 0.05 * rng.standard_normal((N, ndx, ndx))
        Fu = 0.1 * rng.standard_normal((N, ndx, nv))
        L = rng.standard_normal((nv, nv))
        R = L @ L.T + nv * np.eye(nv)
        M = rng.standard_normal((ndx, ndx))
        W = 1e3 * (M @ M.T)
        K = riccati_gains(Fx, Fu, R, W)
        K_ref = riccati_gains_reference(Fx, Fu, R, W)
        assert np.abs(K - K_ref).max() <= 1e-10 * np.abs(K_ref).max()


def test_a_regulator_on_a_result_that_did_not_converge_warns(cartesian):
    """An infeasible transfer's path ends short of the goal: a regulator on it is allowed
    (a reference all the same) but says what it stands on (an audit found it silent)."""
    from ddp_pin import make_problem, solve

    res = solve(make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.4))
    assert res.status.value == "infeasible"
    with pytest.warns(RuntimeWarning, match="result that is infeasible, not converged: its "):
        design_regulator(res)


@pytest.mark.parametrize(
    "weight, match",
    [
        ("abc", r"terminal_weight = 'abc': give a number .* not a number"),
        (1j, r"terminal_weight = 1j: give a number"),
        (None, r"terminal_weight = None: give a number"),
        (np.inf, r"terminal_weight .* of finite numbers; got \[inf\]"),
        (np.full(6, np.nan), r"terminal_weight .* of finite numbers; got \[nan, nan"),
    ],
)
def test_terminal_weight_that_is_not_numbers_is_a_clear_error(small, weight, match):
    """A string or complex weight raised numpy's ValueError / TypeError; inf went through
    inf * I (numpy's 'invalid value' warning) before being refused; the message now names
    the value given."""
    _, res = small
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ProblemError, match=match):
            design_regulator(res, terminal_weight=weight)


def test_rank_deficient_terminal_weight_is_positive_semidefinite(small):
    """W = 1e7 M M' with M 6 x 3 is positive semidefinite (three zero eigenvalues); its
    eigenvalues computed in floating point come out near -1e-9, and the check refused it
    as "not positive semidefinite". It is accepted now, and its gains are the plain numpy
    Riccati recursion's (tests/reference.py) on the same Jacobians, to 1e-10."""
    from reference import riccati_gains_reference

    p, res = small
    M = np.random.default_rng(5).normal(size=(6, 3))
    W = 1e7 * (M @ M.T)
    assert np.linalg.eigvalsh(W).min() < 0  # rounding: the refusal was real
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the hold may not be stable
        reg = design_regulator(res, terminal_weight=W, diagonal=False)
    Fx, Fu = np.zeros((p.N, 6, 6)), np.zeros((p.N, 6, 3))
    for k in range(p.N):
        p.model.derivatives(res.x[k], res.u[k], Fx[k], Fu[k])
    K = riccati_gains_reference(Fx, Fu, p.R, 0.5 * (W + W.T))
    got = np.concatenate([reg.Kp, reg.Kv], axis=2)
    assert np.abs(got - K).max() <= 1e-10 * np.abs(K).max()
    with pytest.raises(ProblemError, match=r"smallest eigenvalue -1e\+06"):
        design_regulator(res, terminal_weight=W - 1e6 * np.eye(6))


def test_overflowing_terminal_weight_names_the_weight(small):
    """W = 1e300 I overflows the Riccati pass; it said "R + Fu' P Fu is not positive
    definite", which points at R, not at the weight."""
    _, res = small
    with pytest.raises(ProblemError, match=r"terminal_weight up to 1e\+300 .* smaller"):
        design_regulator(res, terminal_weight=1e300)


@pytest.mark.parametrize("name", ["diagonal", "use_fit"])
@pytest.mark.parametrize("value", ["False", 0.5, None])
def test_design_flags_must_be_booleans(small, name, value):
    """``use_fit="False"`` ran on the fit (a non-empty string is true), silently."""
    _, res = small
    with pytest.raises(ProblemError, match=rf"{name} = {value!r} must be True or False"):
        design_regulator(res, **{name: value})
    assert design_regulator(res, **{name: np.bool_(True)}).use_fit is (name == "use_fit")


def test_ddp_gains_of_a_result_with_non_finite_beta_are_refused(small):
    """gains="ddp" copied a NaN feedback into the regulator (every torque NaN)."""
    _, res = small
    beta = res.beta.copy()
    beta[7, 1, 4] = np.nan
    with pytest.raises(ProblemError, match=r"result\.beta has non-finite entries \(step 7\)"):
        design_regulator(dataclasses.replace(res, beta=beta), gains="ddp")


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda r: r.gains(-1), r"sample index k = -1 must be a whole number >= 0"),
        (lambda r: r.reference(-1), r"sample index k = -1 must be a whole number >= 0"),
        (lambda r: r.torque(1.5, r.x_goal), r"k = 1.5 must be a whole number >= 0"),
        (lambda r: r.gains(np.nan), r"k = nan must be a whole number >= 0"),
        (lambda r: r.torque("3", r.x_goal), r"k = '3' must be a whole number >= 0"),
        (lambda r: r.torque(3, "abc"), r"state = 'abc': give 6 = nq \+ nv numbers"),
        (lambda r: r.torque(3, [0.0] * 5 + [np.nan]), r"state = \[0.0, .* non-finite"),
        (lambda r: r.fit.gains(np.inf), r"tau = inf must be a finite number"),
    ],
)
def test_regulator_methods_refuse_bad_samples_and_states(small, call, match):
    """gains(-1) and reference(-1) returned the last step's (numpy's negative index); a
    non-integer k was numpy's IndexError; a NaN state gave NaN torques."""
    _, res = small
    with pytest.raises(ProblemError, match=match):
        call(design_regulator(res))


def test_regulator_takes_a_whole_float_sample_index(small):
    _, res = small
    reg = design_regulator(res)
    x = reg.x_ref[3] + 1e-3
    assert np.array_equal(reg.torque(3.0, x), reg.torque(3, x))
    assert np.array_equal(reg.torque(np.int64(3), x), reg.torque(3, x))


def test_regulator_fields_are_checked(small):
    """Bounds given as lists were compared as lists (lexicographically: u_min above u_max
    on the second joint went through); NaN gains were stored."""
    _, res = small
    reg = design_regulator(res)
    with pytest.raises(ProblemError, match=r"u_min \[-100.0, 200.0, -100.0\] > u_max"):
        dataclasses.replace(reg, u_min=[-100.0, 200.0, -100.0], u_max=[100.0] * 3)
    with pytest.raises(ProblemError, match=r"Regulator\.Kv_hold has non-finite entries"):
        dataclasses.replace(reg, Kv_hold=reg.Kv_hold * np.nan)
    with pytest.raises(ProblemError, match=r"Regulator\.u_max has NaN entries"):
        dataclasses.replace(reg, u_max=np.array([100.0, np.nan, 100.0]))
    # no saturation at all is a regulator too; lists are stored as arrays
    free = dataclasses.replace(reg, u_min=[-np.inf] * 3, u_max=[np.inf] * 3)
    assert isinstance(free.u_max, np.ndarray) and np.all(free.torque(0, reg.x_ref[0]) < np.inf)


def test_unstable_hold_hint_does_not_blame_the_diagonal_when_full_gains_fail_too(small):
    """A weight on x's position only: the hold has no stiffness on y and z with the full
    gains as with the diagonal ones, and the warning said "try diagonal=False"."""
    _, res = small
    W = np.diag([2e7, 0, 0, 0, 0, 0])
    with pytest.warns(RuntimeWarning, match="nor do the full gains") as rec:
        design_regulator(res, terminal_weight=W)
    assert "try diagonal=False" not in str(rec[0].message)


@pytest.mark.parametrize("value", [True, "0.4"])
def test_hold_horizon_and_settle_time_take_numbers_only(small, value):
    """An audit: True was taken as 1 s, "0.4" as 0.4 s (substeps=True was refused)."""
    p, res = small
    with pytest.raises(ProblemError, match="hold_horizon = .*: give a number of seconds"):
        design_regulator(res, hold_horizon=value)
    reg = design_regulator(res)
    with pytest.raises(ProblemError, match="settle_time = .* s must be a number >= 0"):
        simulate_closed_loop(reg, p.robot, settle_time=value)
