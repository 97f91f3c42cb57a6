"""The position-space phase (`ddp_pin.position_space`, `SolverOptions.position_space`).

Checked against the torque-space model it transcribes (its torques rolled out by the
problem's own step reproduce its states), central differences of its merit, the closed
forms of the Cartesian arm, and the torque-space solver's optimum on a UR5 transfer.
"""

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import reference
from test_solver import box_qp_by_dual_newton, closed_form_exact, linear_model, reachability

from ddp_pin import ProblemError, position_space
from ddp_pin._newton_band import newton_band
from ddp_pin.problem import make_problem
from ddp_pin.result import Status
from ddp_pin.solver import SolverOptions, _phase_record, solve

UR5_Q0 = np.array([0.3, -1.2, 1.0, -0.8, 0.5, 0.2])
UR5_MOVE = np.array([0.3, -0.2, 0.25, 0.3, -0.3, 0.2])


def _free_guess(tr, rng):
    return rng.normal(size=(tr.free.size, tr.nv)) * 0.05 + tr.theta_fixed[tr.free]


@pytest.mark.parametrize("integrator", ["semi-implicit", "euler"])
@pytest.mark.parametrize("damping", [None, 0.5])
def test_inverse_dynamics_torques_reproduce_the_states(ur5, integrator, damping):
    """Any positions of the free knots: the problem's step from x_k under u_k is x_{k+1}.

    With moving ends (v0, v_end not zero) and with joint damping (implicit in both steps).
    """
    p = make_problem(
        ur5,
        UR5_Q0,
        UR5_Q0 + UR5_MOVE,
        0.08,
        integrator=integrator,
        v0=np.full(6, 0.1),
        v_end=np.full(6, -0.05),
        damping=None if damping is None else np.full(6, damping),
    )
    tr = position_space._Transcription(p)
    y = _free_guess(tr, np.random.default_rng(3))
    qs, vs, acc = tr.kinematics(tr.theta(y))
    us = tr.torques(qs, vs, acc)
    xs = np.concatenate([qs, vs], axis=1)
    dm = p.model
    for k in range(p.N):
        assert np.abs(dm.step(xs[k], us[k]) - xs[k + 1]).max() < 1e-10
    assert np.abs(dm.state_difference(p.x_end, xs[-1])).max() < 1e-12
    assert np.abs(dm.state_difference(p.x0, xs[0])).max() < 1e-12


def test_gradient_and_hessian_against_central_differences():
    """The Newton model of the energy: gradient and Hessian over the free knots."""
    p = make_problem("ur5", UR5_Q0, UR5_Q0 + UR5_MOVE, 0.07, integrator="semi-implicit")
    tr = position_space._Transcription(p)
    y0 = _free_guess(tr, np.random.default_rng(0))
    Lq, Lv, La = (Lz[:, tr.free].tocsr() for Lz in (tr.Lq, tr.Lv, tr.La))

    def energy(y):
        qs, vs, acc = tr.kinematics(tr.theta(y))
        return 0.5 * np.sum(tr.torques(qs, vs, acc) ** 2)

    def gradient(y):
        qs, vs, acc = tr.kinematics(tr.theta(y))
        us = tr.torques(qs, vs, acc)
        Gq, Gv, Ga = tr.jacobians(qs, vs, acc)
        parts = [np.einsum("kji,kj->ki", G, us) for G in (Gq, Gv, Ga)]
        return Lq.T @ parts[0] + Lv.T @ parts[1] + La.T @ parts[2]

    n = y0.size
    h = 1e-6
    g = gradient(y0).ravel()
    g_fd = np.empty(n)
    H_fd = np.empty((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        E = e.reshape(y0.shape)
        g_fd[i] = (energy(y0 + E) - energy(y0 - E)) / (2 * h)
        H_fd[:, i] = (gradient(y0 + E) - gradient(y0 - E)).ravel() / (2 * h)
    assert np.abs(g - g_fd).max() <= 1e-7 * np.abs(g).max()
    qs, vs, acc = tr.kinematics(tr.theta(y0))
    us = tr.torques(qs, vs, acc)
    Gq, Gv, Ga = tr.jacobians(qs, vs, acc)
    Hz = tr.weighted_hessians(qs, vs, acc, us)
    start, C = position_space._windows(Lq, Lv, La)
    nf, nv = tr.free.size, tr.nv
    ab, _ = np.empty((3 * nv, nf * nv)), np.empty(nf * nv)
    W = np.broadcast_to(np.eye(nv), (tr.N, nv, nv)).copy()
    newton_band(Hz, Gq, Gv, Ga, W, np.zeros((tr.N, 3 * nv)), start, C, nf, ab, _)
    H = np.column_stack([position_space._banded_matvec(ab, col) for col in np.eye(n)])
    assert np.abs(H - H_fd).max() <= 1e-6 * np.abs(H_fd).max()
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()


def test_cartesian_arm_equals_its_closed_forms(cartesian):
    """Linear model: the free optimum and the box-QP optimum (bound active)."""
    p = make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.8, u_min=-75, u_max=75)
    res = solve(p, position_space=True)
    assert res.status is Status.CONVERGED, res.message
    assert "position-space" in res.message
    M, e = reachability(*linear_model(p.dt), p.x0, p.x_end, p.N)
    u_ref = closed_form_exact(M, e)
    L_ref = 0.5 * np.sum(u_ref**2)
    assert abs(res.cost - L_ref) <= 1e-9 * L_ref
    assert np.abs(res.u - u_ref).max() <= 1e-7 * np.abs(u_ref).max()
    assert res.terminal_error <= 1e-12
    # a quadratic problem: Newton steps, as many as the barrier parameter takes to fall
    # from MU0 to the tolerance with no bound near (six decreases)
    assert len(res.iterations) <= 10

    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, position_space=True)
    assert res.status is Status.CONVERGED, res.message
    M, e = reachability(*linear_model(p.dt), p.x0, p.x_end, p.N)
    u_ref = box_qp_by_dual_newton(M, e, p.u_min, p.u_max)
    L_ref = 0.5 * np.sum(u_ref**2)
    assert abs(res.cost - L_ref) <= 1e-8 * L_ref
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    assert np.isclose(np.abs(res.u[:, 0]).max(), 100.0)


def test_ur5_transfer_reaches_the_torque_space_optimum(ur5):
    """Two independent methods on a nonlinear arm: the same energy to 1e-8."""
    p = make_problem(ur5, UR5_Q0, UR5_Q0 + UR5_MOVE, 0.4, integrator="semi-implicit")
    ddp = solve(p)
    ps = solve(p, position_space=True)
    assert ddp.status is Status.CONVERGED and ps.status is Status.CONVERGED, ps.message
    assert abs(ps.cost - ddp.cost) <= 1e-8 * ddp.cost
    assert np.abs(ps.u - ddp.u).max() <= 1e-4 * np.abs(ddp.u).max()
    assert ps.terminal_error <= 1e-12
    # the regulator gets finite gains from it
    assert np.all(np.isfinite(ps.beta)) and ps.beta.shape == (p.N, 6, 12)
    # its log: accepted steps lower the merit; the torque excess is in N m, and vanishes
    recs = ps.iterations
    assert all(r.decrease >= -1e-12 * abs(r.merit) for r in recs) and recs[0].decrease > 0
    assert all(r.bound_violation >= 0.0 for r in recs)
    assert recs[-1].bound_violation <= 1e-8 * np.abs(p.u_max).max()
    assert abs(recs[-1].cost - ps.cost) <= 1e-8 * ps.cost


def test_started_from_a_converged_result_it_confirms_it(ur5):
    """`initial_guess=result` with the option: the phase starts from the result's states."""
    p = make_problem(ur5, UR5_Q0, UR5_Q0 + UR5_MOVE, 0.6, integrator="semi-implicit")
    ddp = solve(p)
    assert ddp.status is Status.CONVERGED
    again = solve(p, initial_guess=ddp, position_space=True)
    assert again.status is Status.CONVERGED and "position-space" in again.message
    assert abs(again.cost - ddp.cost) <= 1e-8 * ddp.cost
    assert len(again.iterations) < 15
    # a torque array as guess leaves the phase out
    plain = solve(p, initial_guess=ddp.u, position_space=True)
    assert "position-space" not in plain.message


def test_where_it_does_not_apply_the_box_ddp_solves(ur5):
    """RK4 (not invertible): the option changes nothing."""
    p = make_problem(ur5, UR5_Q0, UR5_Q0 + UR5_MOVE, 0.2, integrator="rk4")
    assert not position_space.applies(p)
    a, b = solve(p), solve(p, position_space=True)
    assert a.cost == b.cost and len(a.iterations) == len(b.iterations)


def test_the_option_is_checked():
    with pytest.raises(ProblemError, match="position_space must be True or False"):
        SolverOptions(position_space="yes")
    with pytest.raises(ProblemError, match="position_space"):
        SolverOptions(method="paper", position_space=True)


@pytest.mark.parametrize(
    "steps, extra",
    [
        (3, {}),  # one free knot: a band wider than the matrix
        (4, {"integrator": "euler"}),
        (20, {"velocity_limits": "urdf"}),  # velocity entries among the path bounds
        (20, {"velocity_limits": np.full(6, 0.8), "v0": np.full(6, 0.05)}),
    ],
)
def test_short_horizons_and_velocity_limits(ur5, steps, extra):
    """Found by fuzzing: these crashed the phase. Converged or not, the result is valid."""
    kw = {"integrator": "semi-implicit", **extra}
    p = make_problem(ur5, UR5_Q0, UR5_Q0 + 0.3 * UR5_MOVE, steps * 0.01, **kw)
    phase = position_space.solve_position_space(p, max_iter=100)
    assert np.all(np.isfinite(phase.x)) and np.all(np.isfinite(phase.u))
    res = solve(p, position_space=True, max_iter=100)
    if phase.converged:
        assert res.status is Status.CONVERGED and "position-space" in res.message
        assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
        assert p.limit_violation(res.x) <= 1e-9
        dm = p.model
        for k in range(p.N):
            assert (
                np.abs(dm.state_difference(dm.step(res.x[k], res.u[k]), res.x[k + 1])).max() < 1e-8
            )
    else:
        assert "position-space phase did not converge" in res.message


def test_a_path_that_winds_a_continuous_joint_is_unwrapped():
    """A previous result's wrist may turn past pi: its displacements must not jump by 2 pi.

    Found on Kinova (continuous joints): started from the box DDP's converged results, the
    phase read each knot's angle modulo 2 pi and ended 450-1900 times dearer; unwrapped,
    it confirms three of the four in 9 iterations (`benchmarks/kkt_check.py`).
    """
    from ddp_pin import load_robot

    r = load_robot(Path(__file__).parent / "data" / "meta_ma23_continuous_azimuth.urdf")
    q0 = pin.neutral(r.model)
    p = make_problem(r, q0, q0, 0.2, u_min=-1e4, u_max=1e4, integrator="semi-implicit")
    # a path whose continuous joint turns once round (0 .. 2 pi) and comes back to q0
    turns = 2 * np.pi * np.sin(np.linspace(0.0, np.pi, p.N + 1)) ** 2
    xs = np.zeros((p.N + 1, p.model.nx))
    iv = r.model.joints[1].idx_v
    for k, angle in enumerate(turns):
        dq = np.zeros(r.nv)
        dq[iv] = angle
        xs[k, : r.nq] = pin.integrate(r.model, q0, dq)
    theta, delta = position_space.unwrapped_displacements(p, xs)
    assert np.allclose(theta[:, iv], turns, atol=1e-12)  # past pi, not wrapped
    assert abs(delta[iv]) < 1e-12  # back where it started: no net turn


@pytest.mark.parametrize("integrator", ["semi-implicit", "euler"])
def test_a_wrist_that_turns_past_pi_in_one_period_keeps_its_turns(integrator):
    """Kinova transfer 2 in 0.6 s of `benchmarks/arms.py`: the box DDP's wrist turns 7.8
    rad in a 10 ms period. The shortest turn between two knots loses 2 pi there; the
    knots' velocities (``T q'_{k+1}`` semi-implicit, ``T q'_k`` explicit) say how far
    the joint went. Read as the shortest turns, that path's inverse dynamics needed 13x
    its energy and the interior point found no step from it; unwrapped, it is a warm
    start and converges in 69 iterations."""
    from ddp_pin import load_robot

    r = load_robot(Path(__file__).parent / "data" / "meta_ma23_continuous_azimuth.urdf")
    q0 = pin.neutral(r.model)
    p = make_problem(r, q0, q0, 0.2, u_min=-1e4, u_max=1e4, integrator=integrator)
    iv, nq, T = r.model.joints[1].idx_v, r.nq, p.dt
    rng = np.random.default_rng(3)
    steps = rng.uniform(-7.8, 7.8, p.N)  # [rad] per period, most past pi
    turns = np.concatenate([[0.0], np.cumsum(steps)])
    xs = np.zeros((p.N + 1, p.model.nx))
    for k, angle in enumerate(turns):
        dq = np.zeros(r.nv)
        dq[iv] = angle
        xs[k, :nq] = pin.integrate(r.model, q0, dq)
    rate = steps / T
    if integrator == "semi-implicit":
        xs[1:, nq + iv] = rate  # q_{k+1} = q_k (+) T q'_{k+1}
    else:
        xs[:-1, nq + iv] = rate  # q_{k+1} = q_k (+) T q'_k
    theta, delta = position_space.unwrapped_displacements(p, xs)
    assert np.abs(theta[:, iv] - turns).max() < 1e-9
    assert np.abs(steps).max() > np.pi  # (the case the shortest turn gets wrong)
    goal_turns = round(turns[-1] / (2 * np.pi))
    assert abs(delta[iv] - 2 * np.pi * goal_turns) < 1e-9  # q_end = q0, with those turns


@pytest.mark.parametrize("integrator", ["semi-implicit", "euler"])
def test_the_compiled_band_is_the_numpy_one(integrator):
    """`newton_band` against the numpy assembly it replaced (tests/reference.py), on random
    curvatures, Jacobians, weights (not diagonal) and limit weights; and its Gauss-Newton
    diagonal, the damping's scale, is the band's diagonal without Hz."""
    p = make_problem("ur5", UR5_Q0, UR5_Q0 + UR5_MOVE, 0.2, integrator=integrator)
    tr = position_space._Transcription(p)
    bounds = position_space._Bounds(p, tr)
    rng = np.random.default_rng(1)
    N, nv, nf = tr.N, tr.nv, tr.free.size
    Hz = rng.standard_normal((N, 3 * nv, 3 * nv))
    Hz = Hz + Hz.transpose(0, 2, 1)
    G = tuple(rng.standard_normal((N, nv, nv)) for _ in range(3))
    A = rng.standard_normal((N, nv, nv))
    W = A @ A.transpose(0, 2, 1)
    extra = rng.uniform(0.0, 2.0, (N, 3 * nv))
    ab, diagonal = np.empty((3 * nv, nf * nv)), np.empty(nf * nv)
    newton_band(Hz, *G, W, extra, *bounds.windows, nf, ab, diagonal)
    ab_ref, diagonal_ref = reference.newton_band_reference(Hz, G, W, extra, bounds.windows, nf, nv)
    assert np.abs(ab - ab_ref).max() <= 1e-12 * np.abs(ab_ref).max()
    assert np.abs(diagonal - diagonal_ref).max() <= 1e-12 * np.abs(diagonal_ref).max()
    gn_only, _ = np.empty_like(ab), np.empty(nf * nv)
    newton_band(np.zeros_like(Hz), *G, W, extra, *bounds.windows, nf, gn_only, _)
    assert np.abs(diagonal - gn_only[-1]).max() <= 1e-12 * np.abs(diagonal).max()


def test_the_fallback_solves_exact_terminal_states_only(ma23):
    """A solve cut short is solved again in position space, whose transcription meets
    ``x_N = x_end`` exactly: an exact solve, never a penalty one (its answer would be
    another problem's; the scaling benchmark's 2-iteration penalty solves took 38 ms
    instead of 4 while it was)."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    cut = solve(p, terminal="penalty", penalty=1e6, max_iter=2)
    assert cut.status is Status.ITERATION_LIMIT and "position-space" not in cut.message
    exact = solve(p, max_iter=2)  # two position-space iterations from the DDP's iterate
    note = "the position-space solver did not converge either (2 iterations: 2 from this last"
    assert note in exact.message


def _ur10_transfer_0_in_1s():
    """UR10 transfer 0 in 1 s of `benchmarks/arms.py` (the box DDP: 500 iterations, at the
    goal with L = 100528, not converged)."""
    q0 = [1.420510014633512, 0.20003134622184682, -0.5402392809895915]
    q0 += [0.3393112888485619, 0.7065312964000277, 1.2611768694667687]
    q1 = [1.8677515797917177, 0.06195223066864594, -0.863069414093563]
    q1 += [0.5528828301949843, 0.974474702863666, 1.0879288972896233]
    return make_problem("ur10", q0, q1, 1.0, dt=0.01, integrator="semi-implicit")


def test_the_fallback_starts_warm_from_the_ddp_iterate():
    """The fallback's first try starts from the box DDP's last states (warm: its barrier
    parameter at WARM_MU0, its scale the quintic's) and converges in tens of iterations,
    to less energy than both the DDP's path and the quintic's minimum (L = 104504)."""
    res = solve(_ur10_transfer_0_in_1s())
    assert res.converged and "iterations from the box DDP's last iterate" in res.message
    assert len(res.iterations) <= 500 + 100
    # every iteration the message counts is in the history, rejected ones included
    k = int(re.search(r"converged in (\d+) position-space iterations", res.message).group(1))
    assert len(res.iterations) == 500 + k
    assert res.terminal_error == 0.0 and res.bound_violation == 0.0
    assert res.cost == pytest.approx(96321.84, rel=1e-6)
    assert "had less energy" not in res.message


def test_a_fallback_minimum_dearer_than_the_ddp_path_says_so(monkeypatch):
    """With the warm try cut to one iteration, the fallback converges from the quintic to
    another local minimum, L = 104504, dearer than the DDP's unconverged path at the goal
    (100528). The result is the converged one, and its message says that the DDP's path
    had less energy and how to follow it. Its iterations reach the log as they are made,
    numbered by the iterations spent: the failed try's one is logged, not in the result."""
    solve_ps = position_space.solve_position_space

    def cold_only(problem, max_iter=500, start=None, progress=None):
        return solve_ps(problem, 1 if start is not None else max_iter, start, progress)

    monkeypatch.setattr(position_space, "solve_position_space", cold_only)
    logged: list = []
    res = solve(_ur10_transfer_0_in_1s(), log=logged.append)
    assert res.converged and "position-space iterations from the quintic" in res.message
    assert [r.iteration for r in logged] == list(range(1, len(logged) + 1))
    assert [r for r in logged if r in res.iterations] == res.iterations
    assert len(logged) == len(res.iterations) + 1  # the warm try's one iteration
    assert res.terminal_error == 0.0 and res.bound_violation == 0.0
    assert res.cost == pytest.approx(104503.8876, rel=1e-6)
    assert "the box DDP's path, not converged, had less energy (L = 100527" in res.message


def test_the_box_ddp_after_a_phase_that_did_not_converge_numbers_on(ur5):
    """position_space=True with max_iter = 3: the phase stops at its limit, the box DDP
    runs its own 3 iterations; the log counts 1 .. 6, the result holds the DDP's 4 .. 6."""
    p = make_problem(ur5, UR5_Q0, UR5_Q0 + UR5_MOVE, 0.5, integrator="semi-implicit")
    logged: list = []
    res = solve(p, position_space=True, max_iter=3, log=logged.append)
    assert "position-space phase did not converge after 3 iterations" in res.message
    assert [r.iteration for r in logged] == list(range(1, 7))
    assert res.iterations == logged[3:]


def test_rejected_iterations_are_logged(ma23):
    """MA23 at +-45 N m from the quintic (it needs 82 N m at the shoulder): the filter finds
    no step on half of its 40 iterations, then none at all. Each iteration is logged, a
    rejected one with step length 0, no decrease and the iterate unchanged, as the box DDP
    logs its rejected line searches; the solver's records carry the step length as rho."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, u_min=-45.0, u_max=45.0)
    p = p.with_(integrator="semi-implicit")
    seen: list = []
    phase = position_space.solve_position_space(p, 200, progress=seen.append)
    assert not phase.converged and "no step passes" in phase.message
    assert len(phase.log) == phase.iterations and seen == phase.log
    assert [e[0] for e in phase.log] == list(range(1, phase.iterations + 1))
    rejected = [e for e in phase.log if e[4] == 0.0]
    assert rejected and all(e[3] == 0.0 and e[5] == 0.0 for e in rejected)
    for before, e in zip(phase.log, phase.log[1:]):
        if e[4] == 0.0:
            assert e[1] == before[1]  # the cost of the iterate it did not leave
    records = [_phase_record(e, 0) for e in phase.log]
    assert [r.rho for r in records] == [e[4] for e in phase.log]


def test_a_solve_started_at_its_optimum_stays_there():
    """UR3 transfer 0 in 1 s of `benchmarks/arms.py`: the box DDP's optimum, given to the
    position-space solver, is a warm start (torques within their bounds): it converges
    again in a few iterations to the same energy. Before warm starts (barrier parameter
    MU0, the objective scaled by the optimum's own small gradient) it did not converge in
    500: the stationarity test sat below the gradient's rounding."""
    q0 = [0.9853346558235923, 0.03841384930969438, 1.025243172936837]
    q0 += [1.3707780103600986, 0.22728164383354077, 0.9813118110743861]
    q1 = [1.1891755608631658, 0.21305491085070452, 0.5807249330462714]
    q1 += [1.0580235116576104, -0.04182601240224726, 1.4579627434286246]
    p = make_problem("ur3", q0, q1, 1.0, dt=0.01, integrator="semi-implicit")
    optimum = solve(p)
    assert optimum.converged and "position-space" not in optimum.message
    again = solve(p, position_space=True, initial_guess=optimum)
    assert again.converged and "position-space" in again.message
    assert len(again.iterations) <= 30
    assert again.cost == pytest.approx(optimum.cost, rel=1e-9)


def test_a_start_outside_the_bounds_is_not_warm(ma23):
    """Given states start warm (barrier parameter `WARM_MU0`) only when their torques are
    within the bounds: MA23's optimum at +-100 N m needs more than +-45, so under the
    tighter bounds the same states start cold, at `MU0` (a warm barrier from outside the
    bounds found no step on Kinova: docs/findings.md#warm-starts-of-the-interior-point)."""
    wide = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    optimum = solve(wide)
    assert optimum.converged and np.abs(optimum.u).max() > 45.0
    tight = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, u_min=-45.0, u_max=45.0)
    warm = position_space.solve_position_space(wide, 1, optimum.x)
    cold = position_space.solve_position_space(tight, 1, optimum.x)
    mu = 8  # the log's barrier parameter
    assert warm.log[0][mu] <= position_space.WARM_MU0
    assert cold.log[0][mu] == position_space.MU0


def test_position_space_where_it_does_not_apply_says_so():
    """position_space=True with RK4 ran the box DDP alone without a word (session 22's
    audit; the CLI's help says "Euler steps only")."""
    p = make_problem("ma23", [0.1] * 3, [0.5] * 3, 0.4, integrator="rk4")
    res = solve(p, position_space=True)
    assert res.converged
    assert "position_space=True does not apply to rk4 steps" in res.message
    assert "the box DDP ran alone" in res.message
    euler = solve(p.with_(integrator="semi-implicit"), position_space=True)
    assert "does not apply" not in euler.message
