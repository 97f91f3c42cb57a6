import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import DdpPinError, ProblemError, load_robot
from ddp_pin.problem import make_problem
from ddp_pin.regulator import design_regulator
from ddp_pin.simulate import predicted_static_error, simulate_closed_loop
from ddp_pin.solver import solve

G0 = 9.81


@pytest.fixture(scope="module")
def small(cartesian):
    """Test 1 of the paper at T = 10 ms and 2.5 ms: problem, solve, default regulator."""
    out = {}
    for T in (0.01, 0.0025):
        p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, dt=T)
        res = solve(p)
        out[T] = (p, res, design_regulator(p, res))
    return out


@pytest.mark.parametrize("T", [0.01, 0.0025])
def test_open_loop_matches_zero_order_hold_closed_form(small, cartesian, T):
    """With zero gains the real robot gets u* held over each period. For a double
    integrator the exact ZOH step is q+ = q + T v + T^2/2 a while the Euler reference
    has q+ = q + T v, so the sampled error is exactly q(kT) - q*_k = T/2 v*_k and the
    velocities agree. RK4 is exact on the quadratic motion within a period: 1e-12.
    """
    p, res, reg = small[T]
    assert res.converged
    zero = dataclasses.replace(reg, Kp=0 * reg.Kp, Kv=0 * reg.Kv)
    cl = simulate_closed_loop(zero, cartesian, settle_time=0.0)
    assert np.allclose(cl.u, res.u, rtol=0, atol=0)  # no saturation: u* is inside the box
    assert np.allclose(cl.position_error, T / 2 * res.v, rtol=0, atol=1e-12)
    assert np.allclose(cl.velocity_error, 0.0, atol=1e-12)


def test_exact_model_tracks_within_discretisation_error(small, cartesian):
    """No perturbation: the only mismatch is Euler (controller's model) vs the continuous
    robot, an open-loop error T/2 v* (test above). The closed loop must stay within that
    bound on every joint, and the error must shrink like T: 10 ms -> 2.5 ms divides it by
    4 for an O(T) error; we ask for at least 3 (measured 3.9).
    """
    worst = {}
    for T, (_p, res, reg) in small.items():
        cl = simulate_closed_loop(reg, cartesian, settle_time=0.0)
        bound = T / 2 * np.abs(res.v).max(axis=0)
        err = np.abs(cl.position_error).max(axis=0)
        assert np.all(err <= bound), (T, err, bound)
        assert np.all(err > 0.5 * bound)  # the error is the discretisation one, not noise
        worst[T] = cl.max_tracking_error
        assert cl.bounds_respected
    assert worst[0.0025] < worst[0.01] / 3.0


def test_exact_model_holds_the_goal(small, cartesian):
    """Hold with the exact gravity torque: the static error decays to zero. The nominal
    hold loop has rho = 0.953 per period, so after 3 s the residual is rho^300 = 5e-7 of
    the error at t_sim (about 1 cm): ~5e-9 m; we ask 1e-7 m (and 1e-6 m/s)."""
    p, res, reg = small[0.01]
    cl = simulate_closed_loop(reg, cartesian, settle_time=3.0)
    assert np.abs(cl.static_error).max() < 1e-7
    assert np.abs(cl.final_velocity_error).max() < 1e-6
    assert cl.t[-1] == pytest.approx(3.4)
    assert np.array_equal(cl.x_ref[-1], reg.x_goal)


@pytest.mark.parametrize("m_real", [2.0, 6.0])
def test_static_error_of_vertical_axis_matches_formula(small, cartesian, m_real):
    """Hold on a wrong load: at rest u_z = (4 kg) g - Kp e must carry (m_real) g, so
    e = -(m_real - 4) g / Kp_hold (the heavier load sags). At rest the formula is exact
    for the sampled loop too (constant torque, no discretisation error), so the only
    residual is the transient: the real sampled z loop (exact ZOH, mass m_real) has
    spectral radius rho <= 0.968 with the default gains, so after 4 s (400 periods)
    rho^400 < 3e-6 of an initial error < 0.3 m: 1e-6 m, and 1e-5 relative, is safe.
    """
    p, res, reg = small[0.01]
    real = cartesian.with_body_mass("z", m_real)
    Kp, Kv, T = reg.Kp_hold[2, 2], reg.Kv_hold[2, 2], p.dt
    A = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([[T * T / (2 * m_real)], [T / m_real]])
    rho = np.abs(np.linalg.eigvals(A - B @ np.array([[Kp, Kv]]))).max()
    assert rho**400 < 3e-6
    formula = -(m_real - 4.0) * G0 / Kp
    cl = simulate_closed_loop(reg, real, settle_time=4.0)
    assert cl.static_error[2] == pytest.approx(formula, rel=1e-5, abs=1e-6)
    assert np.abs(cl.static_error[:2]).max() < 1e-6  # no gravity on x and y
    assert predicted_static_error(reg, real) == pytest.approx([0.0, 0.0, formula], abs=1e-12)
    assert np.sign(cl.static_error[2]) == np.sign(4.0 - m_real)


def test_saturation_is_respected(small, cartesian):
    """Under the 6 kg load the regulator asks for more than the 100 N bound on z (and on x,
    where the optimum itself rides the bound); the applied torque never exceeds it."""
    p, res, reg = small[0.01]
    cl = simulate_closed_loop(reg, cartesian.with_body_mass("z", 6.0), settle_time=0.2)
    assert np.abs(cl.u_requested[:, 2]).max() > 100.0  # the bound is really tested
    assert cl.saturated_fraction[2] > 0 and cl.saturated_fraction[0] > 0
    assert cl.bounds_respected
    assert cl.max_torque.max() <= 100.0
    # tighter bounds on the regulator: still respected, and the loop still finishes
    tight = dataclasses.replace(reg, u_min=np.full(3, -60.0), u_max=np.full(3, 60.0))
    cl = simulate_closed_loop(tight, cartesian, settle_time=0.0)
    assert cl.bounds_respected and np.abs(cl.u).max() == pytest.approx(60.0)
    assert cl.summary()["bounds_respected"] is True


def test_rk4_and_solve_ivp_agree_on_ma23(ma23):
    """Two integrators of the nonlinear MA23 with a 1 kg payload: RK4 at T/20 has a local
    error ~ (0.5 ms)^5 * |d5x| and DOP853 runs at rtol 1e-10; they agree to 1e-7."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, dt=0.02)
    res = solve(p)
    reg = design_regulator(p, res)
    real = ma23.with_payload(1.0)
    a = simulate_closed_loop(reg, real, settle_time=0.1, method="rk4", substeps=20)
    b = simulate_closed_loop(reg, real, settle_time=0.1, method="solve_ivp")
    assert np.abs(a.x - b.x).max() < 1e-7
    assert a.max_tracking_error > 1e-3  # the payload matters: the test compares something
    assert np.all(a.tool_error >= 0) and a.tool_error[0] == pytest.approx(0.0, abs=1e-12)


def test_continuous_joints_stay_on_the_manifold():
    """Continuous joints (cos, sin) are integrated in the tangent space: they stay unit,
    and the exact model tracks its reference to the discretisation error.

    The pendulum's inertia matrix is strongly coupled, so the full gain matrices are
    used (the diagonal ones of eqn 36 do not stabilise it, test_regulator.py). The
    T/2 max|v*| bound of the double integrator is not exact for a nonlinear arm
    (gravity and coupling add O(T) terms of the same size): we allow twice it.
    """
    r = load_robot("double_pendulum_continuous")
    q0 = pin.integrate(r.model, r.neutral(), np.array([0.1, 0.1]))
    q1 = pin.integrate(r.model, r.neutral(), np.array([0.5, 0.5]))
    p = make_problem(r, q0, q1, 0.2, u_min=-50, u_max=50)
    res = solve(p)
    reg = design_regulator(p, res, diagonal=False)
    cl = simulate_closed_loop(reg, r, settle_time=0.3)
    norms = np.hypot(cl.x[:, [0, 2]], cl.x[:, [1, 3]])
    assert np.allclose(norms, 1.0, atol=1e-12)
    assert cl.max_tracking_error < 2 * p.dt / 2 * np.abs(res.v).max()
    assert np.abs(cl.static_error).max() < 0.01  # exact model: the hold converges
    b = simulate_closed_loop(reg, r, settle_time=0.3, method="solve_ivp")
    assert np.abs(cl.x - b.x).max() < 1e-7


def test_other_real_robot_is_a_clear_error(small, ma23):
    reg = small[0.01][2]
    two = load_robot("cartesian", joints=["x", "y"])
    with pytest.raises(ProblemError, match="nv = 2"):
        simulate_closed_loop(reg, two)
    with pytest.raises(DdpPinError, match="joints"):
        simulate_closed_loop(reg, ma23)  # three joints too, but other ones
    with pytest.raises(ProblemError, match="joints"):
        predicted_static_error(reg, ma23)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "euler"}, "method"),
        ({"settle_time": -1.0}, "settle_time"),
        ({"substeps": 0}, "substeps"),
        ({"x0": np.zeros(3)}, "x0"),
    ],
)
def test_bad_simulation_option_is_a_clear_error(small, cartesian, kwargs, match):
    with pytest.raises(ProblemError, match=match):
        simulate_closed_loop(small[0.01][2], cartesian, **kwargs)


def test_x0_takes_angles_or_unit_pairs_as_q0_does():
    """x0 = (q, q') with one angle per continuous joint (nv + nv values), as q0 and q_end
    take, gives the same run as Pinocchio's (cos, sin) form; a pair off the unit circle
    was simulated (a tracking error of 3.14) and is now refused, as q0's is."""
    r = load_robot("double_pendulum_continuous")
    p = make_problem(r, [0.1, 0.1], [0.5, 0.5], 0.2, u_min=-50, u_max=50)
    reg = design_regulator(p, solve(p), diagonal=False)
    angles = np.array([0.12, 0.09, 0.3, -0.2])  # off the reference's start: q, then q'
    pinocchio_form = np.r_[r.q_from_angles(angles[:2]), angles[2:]]
    a = simulate_closed_loop(reg, r, settle_time=0.0, x0=angles)
    b = simulate_closed_loop(reg, r, settle_time=0.0, x0=pinocchio_form)
    assert np.array_equal(a.x, b.x)
    assert np.allclose(a.x[0], [np.cos(0.12), np.sin(0.12), np.cos(0.09), np.sin(0.09), 0.3, -0.2])
    with pytest.raises(ProblemError, match=r"x0's q\[0:2\] = \(2, 0\) .* not a unit \(cos, sin\)"):
        simulate_closed_loop(reg, r, x0=[2.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ProblemError, match=r"x0 has 5 entries; expected 4 \(one angle per "):
        simulate_closed_loop(reg, r, x0=np.zeros(5))
    with pytest.raises(ProblemError, match=r"x0 = \[0.0, 0.0, 0.0, inf\] has non-finite"):
        simulate_closed_loop(reg, r, x0=[0.0, 0.0, 0.0, np.inf])


@pytest.mark.parametrize(
    "call, match",
    [
        (
            lambda reg, res, rob: simulate_closed_loop(res, rob),
            r"simulate_closed_loop needs a Regulator \(design_regulator\(result\)\), got "
            r"SolveResult",
        ),
        (
            lambda reg, res, rob: simulate_closed_loop(reg, "cartesian"),
            r"real_robot = 'cartesian' is a str, not a Robot",
        ),
        (
            lambda reg, res, rob: simulate_closed_loop(reg, rob.model),
            r"real_robot is a Model, not a Robot \(load_robot",
        ),
        (
            lambda reg, res, rob: predicted_static_error(res, rob),
            r"predicted_static_error needs a Regulator",
        ),
        (
            lambda reg, res, rob: predicted_static_error(reg, None),
            r"real_robot = None is a NoneType, not a Robot",
        ),
    ],
)
def test_wrong_kind_of_argument_is_a_clear_error(small, cartesian, call, match):
    """A SolveResult for the regulator, or a robot's name for the robot: AttributeError."""
    _, res, reg = small[0.01]
    with pytest.raises(ProblemError, match=match):
        call(reg, res, cartesian)


@pytest.mark.parametrize("substeps", ["a", np.nan, np.inf, True])
def test_substeps_that_is_not_a_whole_number_is_a_clear_error(small, cartesian, substeps):
    """int(substeps) raised ValueError / OverflowError / TypeError first (None: the
    default, 20 or what the damping needs)."""
    with pytest.raises(ProblemError, match=rf"substeps = {substeps!r} must be a whole number"):
        simulate_closed_loop(small[0.01][2], cartesian, substeps=substeps)


def test_settle_time_beyond_the_period_limit_is_a_clear_error(small, cartesian):
    """settle_time = 1e12 s: numpy's MemoryError for a 4 PiB array (or hours of run)."""
    from ddp_pin.simulate import MAX_SIM_PERIODS

    reg = small[0.01][2]
    with pytest.raises(ProblemError, match=r"settle_time = 1e\+12 s .* more than 1000000"):
        simulate_closed_loop(reg, cartesian, settle_time=1e12)
    assert MAX_SIM_PERIODS == 1_000_000


@pytest.mark.parametrize("iterations", [0, -1, "a", 2.5])
def test_predicted_static_error_iterations_is_checked(small, cartesian, iterations):
    """iterations = 0 or -1 returned e = 0 (no Newton step) as the prediction."""
    with pytest.raises(ProblemError, match=rf"iterations = {iterations!r} must be a whole"):
        predicted_static_error(small[0.01][2], cartesian.with_body_mass("z", 6.0), iterations)


def test_predicted_static_error_that_did_not_converge_is_refused(ma23):
    """One Newton step on MA23 (gravity depends on q) is not the rest point: it was
    returned as the prediction (0.4 % off here)."""
    from ddp_pin import SimulationError

    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    reg = design_regulator(solve(p))
    real = ma23.with_body_mass("elbow", 6.0)
    with pytest.raises(SimulationError, match=r"did not converge in 1 iteration"):
        predicted_static_error(reg, real, iterations=1)
    assert np.all(np.isfinite(predicted_static_error(reg, real, iterations=20)))


def test_predicted_static_error_of_a_hold_without_stiffness_is_a_clear_error(small, cartesian):
    """Kp_hold = 0 on a Cartesian arm: no rest point (numpy's LinAlgError: Singular matrix)."""
    reg = dataclasses.replace(small[0.01][2], Kp_hold=np.zeros((3, 3)))
    with pytest.raises(ProblemError, match=r"Kp_hold \+ dg/dq is singular"):
        predicted_static_error(reg, cartesian.with_body_mass("z", 6.0))


def test_predicted_static_error_warns_when_the_rest_torque_is_out_of_bounds(small, cartesian):
    """A 12 kg load needs 117.7 N at rest on z, over the 100 N bound: the prediction
    (-0.68 m) is where an unsaturated hold would rest; the saturated real one falls (the
    simulation: z keeps going down). Said, not silent."""
    reg = small[0.01][2]
    real = cartesian.with_body_mass("z", 12.0)
    with pytest.warns(RuntimeWarning, match=r"rest torque .* outside the bounds on z"):
        e = predicted_static_error(reg, real)
    assert e[2] == pytest.approx(-8.0 * G0 / reg.Kp_hold[2, 2], rel=1e-12)
    cl = simulate_closed_loop(reg, real, settle_time=2.0)
    assert cl.static_error[2] < 5 * e[2] and cl.u[-1, 2] == 100.0


def test_an_unstable_predicted_rest_point_is_warned_about():
    """Newton finds the nearest rest point of the hold, stable or not: on an arm of four
    joint types (continuous, prismatic, revolute) with a 0.5 kg payload it found one where
    Kp_hold + dg/dq has an eigenvalue of -0.47, and the simulation settled elsewhere
    (session 22's audit, its URDF in tests/data)."""
    import warnings
    from pathlib import Path

    path = Path(__file__).parent / "data" / "mixed_joint_types.urdf"
    p = make_problem(
        load_robot(path), [3.0, 0, 0.3, -0.2], [-3.0, 0.15, -0.5, 0.4], 0.5,
        velocity_limits="urdf", damping="urdf",
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the diagonal gains: a nominal-check warning
        reg = design_regulator(solve(p))
    heavy = p.robot.with_payload(0.5)
    with pytest.warns(RuntimeWarning, match=r"is unstable \(the sampled hold linearised there"):
        e = predicted_static_error(reg, heavy)
    settled = simulate_closed_loop(reg, heavy, settle_time=5.0).static_error
    assert np.abs(settled - e).max() > 0.1  # it does not rest there
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a light payload rests where predicted, stably
        predicted_static_error(reg, p.robot.with_payload(0.1))


def test_a_stable_rest_point_is_not_called_unstable(ur5):
    """UR5 with the full LQR hold gains: the rest point e = 0 is stable (the simulation
    rests there to 2e-9 after 10 s), but the test before (the symmetric part of Kp_hold +
    dg/dq positive definite) warned "unstable, eigenvalue -0.068" (an audit). The sampled
    hold's spectral radius decides now."""
    import warnings

    q0 = np.full(6, 0.1)
    q0[1] = -1.0
    res = solve(make_problem(ur5, q0, q0 + 0.3, 1.0, integrator="semi-implicit"))
    reg = design_regulator(res, diagonal=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = predicted_static_error(reg, ur5)
    assert np.abs(e).max() < 1e-12
    assert np.abs(simulate_closed_loop(reg, ur5, settle_time=10.0).static_error).max() < 1e-6
