import dataclasses
import warnings

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DdpPinError, ProblemError, load_robot
from ddp_pin.problem import make_problem
from ddp_pin.regulator import design_regulator, fit_gains, riccati_gains
from ddp_pin.solver import solve

G0 = 9.81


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
    ``Gram_k = sum_{j>=k} A^(N-1-j) B R^-1 B' A'^(N-1-j)`` (REFERENCE.md 4 written as a
    feedback). Rounding of matrix powers and an inverse: 1e-7 relative.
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


def test_sign_convention_is_stabilising(small):
    """beta_zz < 0 from the solver; Kp = -beta > 0; z below its reference gets more force."""
    p, res = small
    assert np.all(res.beta[:-1, 2, 2] < 0) and np.all(res.beta[:, 2, 5] < 0)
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


@pytest.mark.parametrize("diagonal", [True, False])
def test_ddp_gains_are_minus_beta(small, diagonal):
    """gains="ddp": (Kp, Kv) = -beta split per state (eqn 35), diagonal parts (eqn 36)."""
    p, res = small
    reg = design_regulator(p, res, gains="ddp", diagonal=diagonal)
    Kp, Kv = -res.beta[:, :, :3], -res.beta[:, :, 3:]
    if diagonal:
        Kp, Kv = Kp * np.eye(3), Kv * np.eye(3)
        assert np.count_nonzero(reg.Kp - np.einsum("kii->ki", reg.Kp)[:, :, None] * np.eye(3)) == 0
    assert np.array_equal(reg.Kp, Kp) and np.array_equal(reg.Kv, Kv)


def test_exact_terminal_ddp_gains_blow_up_riccati_gains_stay_finite(small):
    """The design question, measured: -beta of the exact-terminal solve grows by > 20x
    towards t_sim (the remaining Gramian vanishes), while the Riccati gains with the
    default finite weight stay below m / T^2 = 4e4 N/m (a dead-beat gain) everywhere.
    """
    p, res = small
    kp_ddp = -res.beta[:, 2, 2]
    assert kp_ddp[-5:].max() > 20 * kp_ddp[0]
    reg = design_regulator(p, res)
    assert np.all(np.isfinite(reg.Kp)) and reg.Kp[:, 2, 2].max() < 4.0 / p.dt**2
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
    assert reg.hold_spectral_radius < 1.0
    assert np.allclose(reg.torque(p.N, reg.x_goal), reg.u_hold)
    assert np.allclose(reg.torque(p.N + 50, reg.x_goal), reg.u_hold)
    x = reg.x_goal.copy()
    x[2] += 0.001
    assert reg.torque(p.N + 1, x)[2] == pytest.approx(4 * G0 - reg.Kp_hold[2, 2] * 0.001)
    assert reg.summary()["kp_hold"][2] == pytest.approx(reg.Kp_hold[2, 2])
    shorter = design_regulator(p, res, hold_horizon=0.2)
    assert shorter.Kp_hold[2, 2] > reg.Kp_hold[2, 2]  # shorter horizon, stiffer hold


def test_torque_is_saturated(small):
    p, res = small
    reg = design_regulator(p, res)
    x = reg.x_ref[5].copy()
    x[:3] -= 1.0  # a metre below/behind the reference on every axis
    raw = reg.torque(5, x, saturate=False)
    assert np.any(raw > reg.u_max)
    u = reg.torque(5, x)
    assert np.all(u <= reg.u_max) and np.all(u >= reg.u_min)
    assert np.allclose(u, np.clip(raw, reg.u_min, reg.u_max))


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
    p, res = small
    reg = design_regulator(p, res, use_fit=True)
    for k in (0, 13, p.N - 1):
        Kp, Kv = reg.gains(k)
        Kp_f, Kv_f = reg.fit.gains(k / p.N)
        assert np.allclose(Kp, Kp_f) and np.allclose(Kv, Kv_f)
    assert reg.gains(p.N)[0] is reg.Kp_hold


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
