import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from ddp_pin import ProblemError, load_result, load_robot, start
from ddp_pin.options import BOOL_OPTIONS
from ddp_pin.problem import make_problem
from ddp_pin.result import SolveResult, Status
from ddp_pin.solver import SolverOptions, solve

# ----------------------------------------------------------------- independent references


def linear_model(T, n=3, masses=(8.0, 6.0, 4.0), g3=4 * 9.81):
    """The Cartesian arm's exact discrete model x+ = A x + B u + d (eqn 9)."""
    D = np.diag(masses)
    A = np.block([[np.eye(n), T * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    B = np.vstack([np.zeros((n, n)), T * np.linalg.inv(D)])
    d = np.concatenate([np.zeros(n), -T * np.linalg.solve(D, [0.0, 0.0, g3])])
    return A, B, d


def reachability(A, B, d, x0, x_end, N):
    """M_k = A^(N-1-k) B stacked as (N, 2n, n), and e = x_end - A^N x0 - sum A^j d."""
    M = np.empty((N, A.shape[0], B.shape[1]))
    P = np.eye(A.shape[0])
    drift = np.zeros(A.shape[0])
    for k in range(N - 1, -1, -1):
        M[k] = P @ B
        drift += P @ d
        P = A @ P
    return M, x_end - P @ x0 - drift


def closed_form_exact(M, e):
    """docs/closed_forms.md#exact-terminal-state: u_k = B'(A')^(N-1-k) W^-1 e, W = sum M_k M_k'."""
    W = np.einsum("kij,klj->il", M, M)
    nu = np.linalg.solve(W, e)
    return np.einsum("kji,j->ki", M, nu)


def closed_form_penalty(M, e, p):
    """docs/closed_forms.md#terminal-penalty: u_k = B'(A')^(N-1-k) (W + I/(2p))^-1 e."""
    W = np.einsum("kij,klj->il", M, M)
    nu = np.linalg.solve(W + np.eye(len(e)) / (2 * p), e)
    return np.einsum("kji,j->ki", M, nu)


def penalty_box_qp_miss(p, penalty):
    """x_N - x_end of min 1/2 |u|^2 + penalty |x_N - x_end|^2, |u| <= u_max, on the
    Cartesian arm's linear model: a bounded linear least-squares problem (scipy's BVLS)."""
    from scipy.optimize import lsq_linear

    A, B, d = linear_model(p.dt)
    x0, x_end = np.concatenate([p.q0, np.zeros(3)]), np.concatenate([p.q_end, np.zeros(3)])
    M, e = reachability(A, B, d, x0, x_end, p.N)
    Mf = M.transpose(1, 0, 2).reshape(6, -1)  # x_N - x_end = Mf u - e, u stacked by step
    w = np.sqrt(2.0 * penalty)
    out = lsq_linear(
        np.vstack([np.eye(Mf.shape[1]), w * Mf]),
        np.concatenate([np.zeros(Mf.shape[1]), w * e]),
        bounds=(np.tile(p.u_min, p.N), np.tile(p.u_max, p.N)),
        method="bvls",
        tol=1e-14,
    )
    return Mf @ out.x - e


def box_qp_by_dual_newton(M, e, lo, hi):
    """min 1/2 sum |u_k|^2 s.t. sum M_k u_k = e, lo <= u <= hi, independently of ddp_pin.

    The dual gives u_k(nu) = clip(M_k' nu, lo, hi); a semismooth Newton iteration on
    r(nu) = sum M_k u_k(nu) - e = 0 terminates at the exact active set.
    """
    nu = np.linalg.solve(np.einsum("kij,klj->il", M, M), e)
    for _ in range(100):
        z = np.einsum("kji,j->ki", M, nu)
        u = np.clip(z, lo, hi)
        r = np.einsum("kij,kj->i", M, u) - e
        if np.abs(r).max() < 1e-13:
            break
        free = (z > lo) & (z < hi)
        H = np.einsum("kij,kj,klj->il", M, free.astype(float), M)
        step = np.linalg.lstsq(H, -r, rcond=None)[0]
        t = 1.0
        while t > 1e-10:
            nu_t = nu + t * step
            u_t = np.clip(np.einsum("kji,j->ki", M, nu_t), lo, hi)
            if np.abs(np.einsum("kij,kj->i", M, u_t) - e).max() < np.abs(r).max():
                break
            t *= 0.5
        nu = nu_t
    return u


def slsqp_reference(problem):
    """SLSQP on the torques with exact sensitivities of x_N (chained Fx, Fu)."""
    dm = problem.model
    N, nv, ndx = problem.N, problem.robot.nv, dm.ndx
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))

    cache = {}

    def terminal(z):
        key = z.tobytes()
        if key in cache:
            return cache[key]
        us = z.reshape(N, nv)
        x = problem.x0.copy()
        xn = np.empty_like(x)
        for k in range(N):
            dm.derivatives(x, us[k], Fx[k], Fu[k], xnext=xn)
            x = xn.copy()
        J = np.zeros((ndx, N * nv))
        P = np.eye(ndx)
        for k in range(N - 1, -1, -1):
            J[:, k * nv : (k + 1) * nv] = P @ Fu[k]
            P = P @ Fx[k]
        cache.clear()
        cache[key] = dm.state_difference(problem.x_end, x), J
        return cache[key]

    from ddp_pin.start import initial_torques

    z0 = initial_torques(problem).ravel()
    bounds = list(zip(np.tile(problem.u_min, N), np.tile(problem.u_max, N)))
    out = minimize(
        lambda z: (0.5 * z @ z, z),
        z0,
        jac=True,
        method="SLSQP",
        bounds=bounds,
        constraints=[
            {"type": "eq", "fun": lambda z: terminal(z)[0], "jac": lambda z: terminal(z)[1]}
        ],
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert np.abs(terminal(out.x)[0]).max() < 1e-7, out.message
    return out.x.reshape(N, nv), out.fun


# ----------------------------------------------------------------- the paper's problems


def test_large_amplitude_equals_the_closed_form(cartesian):
    """No bound active: the exact optimum is docs/closed_forms.md#exact-terminal-state.

    Tolerance 1e-8 relative on L and torques. The cost error of a solution that misses
    the goal by |e| is about |lambda| |e| with lambda ~ W^-1 e ~ 1e6, so we ask for
    terminal_tol = 1e-10 to make that error 1e-4 / 1.7e5 < 1e-9.
    """
    p = make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.8, u_min=-75, u_max=75)
    res = solve(p, terminal_tol=1e-10)
    assert res.status is Status.CONVERGED, res.message
    M, e = reachability(*linear_model(p.dt), p.x0, p.x_end, p.N)
    u_ref = closed_form_exact(M, e)
    assert np.abs(u_ref).max() < 75  # no bound active indeed
    L_ref = 0.5 * np.sum(u_ref**2)
    assert abs(res.cost - L_ref) <= 1e-8 * L_ref
    assert np.abs(res.u - u_ref).max() <= 1e-8 * np.abs(u_ref).max() * 10
    assert abs(L_ref - 171717.686) < 1e-3  # docs/findings.md#reference-costs
    assert res.terminal_error <= 1e-10


def test_penalty_on_the_linear_model_converges_in_one_iteration(cartesian):
    """Linear model, quadratic cost, no active bound: one DDP iteration is the optimum."""
    P = 1e4
    p = make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.8, u_min=-1e4, u_max=1e4)
    res = solve(p, terminal="penalty", penalty=P)
    assert res.status is Status.CONVERGED
    assert len(res.iterations) == 1
    M, e = reachability(*linear_model(p.dt), p.x0, p.x_end, p.N)
    u_ref = closed_form_penalty(M, e, P)
    assert np.abs(res.u - u_ref).max() <= 1e-9 * np.abs(u_ref).max()
    # the miss of docs/closed_forms.md#terminal-penalty: -(I + 2 p W)^-1 e
    W = np.einsum("kij,klj->il", M, M)
    miss = -np.linalg.solve(np.eye(6) + 2 * P * W, e)
    assert np.allclose(p.model.state_difference(p.x_end, res.x[-1]), miss, atol=1e-9)
    assert res.terminal_error > 0.1  # docs/findings.md#a-penalty-does-not-reach-the-goal


def test_small_amplitude_equals_the_box_qp_optimum(cartesian):
    """Bound active on axis 1: the optimum is that of a convex QP, solved here by dual Newton."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, terminal_tol=1e-10)
    assert res.status is Status.CONVERGED, res.message
    M, e = reachability(*linear_model(p.dt), p.x0, p.x_end, p.N)
    assert np.abs(closed_form_exact(M, e)[:, 0]).max() > 117  # unconstrained peak 117 N
    u_ref = box_qp_by_dual_newton(M, e, p.u_min, p.u_max)
    L_ref = 0.5 * np.sum(u_ref**2)
    assert abs(res.cost - L_ref) <= 1e-8 * L_ref
    assert abs(L_ref - 205618.526) < 5e-3  # docs/findings.md#reference-costs
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    assert np.isclose(np.abs(res.u[:, 0]).max(), 100.0)  # the bound is active
    assert res.terminal_error <= 1e-10
    # the default tolerance is 1e-8
    assert solve(p).terminal_error <= 1e-8


@pytest.mark.parametrize(
    "name, joints, q0, qf, duration",
    [
        ("ma23", None, [0.1] * 3, [0.5] * 3, 0.4),
        ("ur5", None, [0.1] * 6, [0.5] * 6, 0.5),
    ],
)
def test_nonlinear_arms_agree_with_slsqp(name, joints, q0, qf, duration):
    """Cost within 1e-6 relative of SLSQP on the same discrete problem; bounds met."""
    robot = load_robot(name, joints=joints)
    p = make_problem(robot, q0, qf, duration)
    res = solve(p, terminal_tol=1e-10)
    assert res.status is Status.CONVERGED, res.message
    u_ref, L_ref = slsqp_reference(p)
    assert abs(res.cost - L_ref) <= 1e-6 * L_ref
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)


def test_bounds_active_on_a_nonlinear_arm(ma23):
    """Tight bounds on the MA23 elevation: still the SLSQP optimum, never outside the box."""
    # dt = 20 ms keeps the SLSQP reference (dense, O(n^3) per iteration) to seconds
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, dt=0.02, u_min=-50, u_max=50)
    res = solve(p, terminal_tol=1e-10)
    assert res.status is Status.CONVERGED, res.message
    assert np.isclose(np.abs(res.u).max(), 50.0)  # unconstrained peak is 59 N m
    assert np.all(np.abs(res.u) <= 50.0)
    _, L_ref = slsqp_reference(p)
    assert abs(res.cost - L_ref) <= 1e-6 * L_ref


@pytest.mark.parametrize("c", [1e2, 1e3])
def test_merit_decreases_and_each_multiplier_update_divides_the_error(cartesian, c):
    """On the linear model the preconditioned multiplier method converges at the rate
    ~1/(1 + c) per update (c = penalty0): every update divides |e| by >= (1 + c) / 5."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, terminal_tol=1e-10, penalty0=c)
    recs = res.iterations
    # every accepted step decreases the merit; the merit changes at multiplier updates,
    # so compare only between them (the first step closes the gaps of the quintic start)
    # (up to rounding: 1e-13 of the merit, what the line search accepts as no change)
    for a, b in zip(recs[1:], recs[2:]):
        assert b.decrease > -1e-13 * abs(b.merit) and b.rho > 0
        if a.updates == b.updates:
            assert b.merit < a.merit + 1e-13 * abs(a.merit)
    assert recs[0].gap == 0.0  # the gaps are closed after the first step
    # terminal error at each multiplier update
    ends = [a.terminal_error for a, r in zip(recs, recs[1:]) if r.updates != a.updates]
    ends.append(recs[-1].terminal_error)
    ratios = np.array(ends[1:]) / np.array(ends[:-1])
    assert len(ratios) >= 1 and np.all(ratios < 5.0 / (1.0 + c)), ratios
    assert res.terminal_error < 1e-10
    # the gradient (the Newton step max|alpha|) at the last iterations falls with it
    steps = [r.step for r in recs]
    assert steps[-1] < 1e-3 * max(steps)


def test_infeasible_transfer_is_reported(cartesian):
    """0.1 -> 1.0 m in 0.4 s at 100 N: the 8 kg axis needs 2 sqrt(0.9 * 8 / 100) = 0.54 s."""
    p = make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.4)
    res = solve(p)
    assert res.status is Status.INFEASIBLE
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    assert "joint 'x' ends" in res.message and "short of" in res.message
    # bang-bang on x reaches 0.6 m (test_mutants derives it): 0.4 m short, to the bounds' 1e-6
    assert res.terminal_error == pytest.approx(0.4, abs=1e-6)
    # the axis at the bound the whole time: bang-bang on x
    assert np.mean(np.isclose(np.abs(res.u[:, 0]), 100.0)) > 0.9


def test_a_solve_cut_short_while_seeking_infeasibility_evidence_says_so():
    """An iteration limit inside the least-squares phase (the penalty at its ceiling, the
    goal open) gives no verdict, and the message says where the solve was; a limit in the
    first rounds does not claim that. A double pendulum swung 3 rad in 0.2 s at 1 N m
    (measured: the penalty at its ceiling from iteration 121, the phase unsettled at 500)."""
    p = make_problem(load_robot("double_pendulum"), [0, 0], [3, 3], 0.2, u_min=-1, u_max=1)
    cut = solve(p, max_iter=300)
    assert cut.iterations[-1].penalty == SolverOptions().penalty_max
    assert cut.status is Status.ITERATION_LIMIT, cut.message
    assert "the search for the smallest terminal error the bounds allow" in cut.message
    assert "infeasible:" not in cut.message
    early = solve(p, max_iter=3)
    assert early.status is Status.ITERATION_LIMIT
    assert "smallest terminal error" not in early.message


_TIGHT_CHAIN = Path(__file__).parent / "data" / "tight_chain.urdf"
_EVIDENCE_CHAIN = Path(__file__).parent / "data" / "evidence_chain.urdf"


def _no_search(monkeypatch):
    """The solver without SciPy's search after its least-squares phase (as before it)."""
    from ddp_pin import solver as solver_module

    monkeypatch.setattr(solver_module._BoxDdpSolver, "search_goal", lambda self, err, floor: False)


def test_a_feasible_tight_transfer_the_least_squares_phase_misses_is_not_infeasible(
    monkeypatch,
):
    """A 3-joint chain of session 11's fuzz at 0.76-0.84 of the quintic's peak torques,
    explicit Euler: the least-squares phase settles 9e-5 from the goal (a local minimum),
    and that was reported infeasible. SciPy's bounded least squares from that end reaches
    the goal inside the bounds and the position limits, and the solve goes on from there.
    It then stopped "converged" at the ceiling penalty with a projected gradient of 707
    (L = 80680): stationary only in the stiff model. Now that is no convergence: the
    solve restarts there at penalty0 and ends at the iteration limit at the goal; a warm
    start from its result converges, with a gradient of 1e-10, to L = 21847 (SLSQP from
    the old result: 21847.47).

    That path turns on rounding in the box QPs of this stiff model (condition 1e12):
    session 14's backward passes resumed after a limit guess (the same model, the QPs
    not solved again at the knots that did not change) end it stalled at the goal, the
    least-squares phase never settling off it. So the case runs with full passes, the
    path of the fuzz, and the default solve is checked to end at the goal as well."""
    from ddp_pin import solver as solver_module

    r = load_robot(str(_TIGHT_CHAIN))
    q0 = [-0.49423435927671866, -0.3302156203997383, 0.5836063855568905]
    q_end = [-0.1192343999201837, 0.31035439913715257, 1.1529747706326985]
    u_max = np.array([17.974124122830045, 80.76793043569546, 4.6428490239793385])
    p = make_problem(
        r, q0, q_end, 1.49, dt=1.49 / 37, u_min=-u_max, u_max=u_max, integrator="euler"
    )
    default = solve(p, position_space_fallback=False)
    assert default.status in (Status.ITERATION_LIMIT, Status.STALLED), default.message
    assert default.terminal_error <= 1e-8 and default.bound_violation == 0.0
    # the position-space fallback then converges it to SLSQP's optimum
    rescued = solve(p)
    assert rescued.converged and rescued.cost == pytest.approx(21847.47, rel=1e-6), rescued.message
    assert "position-space iterations" in rescued.message
    lq_pass = solver_module._BoxDdpSolver.lq_pass
    monkeypatch.setattr(
        solver_module._BoxDdpSolver,
        "lq_pass",
        lambda self, backward, Vx_N, Vx, Vxx, changed_to=None: lq_pass(
            self, backward, Vx_N, Vx, Vxx
        ),
    )
    res = solve(p, position_space_fallback=False)
    assert res.status is Status.ITERATION_LIMIT, res.message
    assert res.terminal_error <= 1e-8 and p.limit_violation(res.x) <= 1e-8
    assert res.bound_violation == 0.0
    assert np.allclose(p.model.rollout(p.x0, res.u), res.x, rtol=0, atol=1e-12)
    warm = solve(p, initial_guess=res.u)
    assert warm.status is Status.CONVERGED and warm.dual_residual <= SolverOptions().dual_tol
    assert warm.cost == pytest.approx(21847.47, rel=1e-6) and warm.cost < 0.3 * res.cost
    _no_search(monkeypatch)
    before = solve(p, position_space_fallback=False)
    assert before.status is Status.INFEASIBLE and 1e-5 < before.terminal_error < 1e-3


def test_the_search_for_the_goal_is_skipped_on_an_affine_model_only(cartesian, monkeypatch):
    """The Cartesian arm's step is affine: its least-squares phase is convex and its end
    the global minimum, so SciPy's search is not run (0.33 s a row of the README's sweep);
    on MA23 (0.1 -> 0.5 rad in 0.2 s, out of reach at its 100 N m) it is."""
    from ddp_pin import feasibility

    calls = []
    search = feasibility.nearest_to_goal
    monkeypatch.setattr(
        feasibility, "nearest_to_goal", lambda *a, **k: calls.append(1) or search(*a, **k)
    )
    assert solve(make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.4)).status is Status.INFEASIBLE
    assert calls == []
    res = solve(make_problem(load_robot("ma23"), [0.1] * 3, [0.5] * 3, 0.2))
    assert res.status is Status.INFEASIBLE and calls == [1]


def test_a_torque_held_at_zero_gets_a_verdict_without_the_search(ma23):
    """u_min = u_max = 0 on the shoulder: SciPy's bounded least squares needs open boxes,
    so the search is skipped (it raised ValueError) and the phase's end is the evidence."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.2, u_min=[-100, 0, -100], u_max=[100, 0, 100])
    res = solve(p)
    assert res.status is Status.INFEASIBLE and "the least-squares phase ends" in res.message
    assert np.all(res.u[:, 1] == 0.0)


def test_the_infeasible_evidence_is_the_nearest_end_either_search_found(monkeypatch):
    """On a chain of the fuzz whose goal is out of reach (RK4, bounds of 6e-3 to 0.5), the
    least-squares phase ends 1.56 from the goal; SciPy's search from it, in the same
    energy metric, ends 1.19 away. The verdict quotes that, and it is what the returned
    torques do."""
    r = load_robot(str(_EVIDENCE_CHAIN))
    q0 = [-0.2713068837812057, -1.2342966198548455, 1.3181804957742032]
    q_end = [-0.18314036849819373, -0.6310798026203253, 0.356261504574108]
    u_max = np.array([0.5065721647530442, 0.15222240363901715, 0.006134074774838651])
    p = make_problem(r, q0, q_end, 1.33, dt=1.33 / 33, u_min=-u_max, u_max=u_max, integrator="rk4")
    res = solve(p)
    assert res.status is Status.INFEASIBLE
    assert "SciPy's bounded least squares" in res.message
    rolled = p.model.rollout(p.x0, res.u)
    assert np.allclose(rolled, res.x, rtol=0, atol=1e-12)
    err = np.abs(p.model.state_difference(p.x_end, rolled[-1])).max()
    assert res.terminal_error == pytest.approx(err, rel=1e-12)
    assert f"{err:.4g}" in res.message
    _no_search(monkeypatch)
    before = solve(p)
    assert before.status is Status.INFEASIBLE and "SciPy" not in before.message
    assert res.terminal_error < 0.8 * before.terminal_error


def test_paper_method_behaves_as_its_table_1(cartesian):
    """The paper's method: J decreases at every iteration, rho is 1 or halved, the goal is
    only approached (penalty) and the bounds only met in the limit (multipliers)."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, method="paper", penalty=1e8)
    assert res.status is Status.CONVERGED, res.message
    recs = res.iterations
    assert len(recs) >= 5
    for b in recs[1:]:
        assert b.decrease > 0
    assert all(r.rho in (1.0, 0.5, 0.25, 0.125) for r in recs)
    # a penalty misses the goal, by what the penalised box QP min 1/2|u|^2 + p|x_N - x_end|^2,
    # |u| <= 100, says (independently: scipy's bounded least squares on the linear model;
    # 2.55e-3 on x). 1e-3 relative: the multipliers leave x 0.05 N over its bound, which
    # moves x_N by 1e-6 (measured 4e-4 relative); y and z, off their bounds, agree to 1e-6.
    miss = res.x[-1] - np.concatenate([p.q_end, np.zeros(3)])
    ref = penalty_box_qp_miss(p, 1e8)
    assert res.terminal_error == pytest.approx(np.abs(ref).max(), rel=1e-3)
    np.testing.assert_allclose(miss, ref, rtol=1e-3, atol=1e-6 * np.abs(ref).max())
    exact = solve(p)
    assert exact.terminal_error < 1e-8 < res.terminal_error
    assert res.bound_violation < 0.1 * recs[1].bound_violation


#: a double pendulum whose elbow may bend 0.05 rad either way
TIGHT_ELBOW = """<?xml version="1.0"?>
<robot name="tight_elbow">
<link name="base"/>
<link name="l1"><inertial><origin xyz="0 0 -0.25"/><mass value="1.0"/>
<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="l2"><inertial><origin xyz="0 0 -0.25"/><mass value="1.0"/>
<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
<limit lower="-0.1" upper="1.1" effort="50" velocity="5"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
<origin xyz="0 0 -0.5"/><axis xyz="0 1 0"/>
<limit lower="-0.05" upper="0.05" effort="50" velocity="5"/></joint>
</robot>
"""


def test_the_paper_method_is_not_converged_on_a_path_outside_the_joint_limits(tmp_path):
    """Eqn 14 bounds the torques only. Swinging the shoulder 1 rad bends the elbow 0.15 rad
    on the paper's path, past its 0.05 rad limit: that is no solution of the problem
    (which holds the limits), and the result says so; the default method holds them."""
    path = tmp_path / "tight_elbow.urdf"
    path.write_text(TIGHT_ELBOW)
    p = make_problem(load_robot(path), [0.0, 0.0], [1.0, 0.0], 1.0)
    paper = solve(p, method="paper")
    assert paper.status is Status.STALLED
    assert paper.position_limit_violation > 0.05
    assert re.search(
        r"the path leaves its limits by [0-9.]+ \(j2 position at -0\.\d+ \(limit -0\.05\)\)",
        paper.message,
    ), paper.message
    assert "the paper's method does not hold them" in paper.message
    assert "position_limits=False drops them" in paper.message
    default = solve(p)
    assert default.converged and default.position_limit_violation <= 1e-8
    free = solve(p.with_(position_limits=False), method="paper")
    assert free.status is Status.CONVERGED
    # a velocity limit is named as one, with its own way out (session 22's audit: "the
    # joint limits" and position_limits=False, for a velocity 1.45 past its limit 1)
    fast = solve(
        p.with_(position_limits=False, velocity_limits=np.array([1.0, 1.0])), method="paper"
    )
    assert re.search(r"\(j1 velocity at [0-9.]+ \(limit 1\)\)", fast.message), fast.message
    assert "velocity_limits=None drops them" in fast.message


def test_warm_start_from_a_result(cartesian):
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    first = solve(p)
    again = solve(p, initial_guess=first)
    assert again.converged and len(again.iterations) <= 3
    assert abs(again.cost - first.cost) < 1e-6 * first.cost


def test_continuous_joint_robot_solves():
    r = load_robot("double_pendulum_continuous")
    q0 = np.array([1.0, 0.0, 1.0, 0.0])  # (cos, sin) per joint: angle 0
    qf = np.array([np.cos(0.5), np.sin(0.5), np.cos(-0.3), np.sin(-0.3)])
    p = make_problem(r, q0, qf, 0.5, u_min=-20, u_max=20)
    res = solve(p)
    assert res.converged, res.message
    assert res.terminal_error < 1e-8


def test_save_and_load_roundtrip(tmp_path, cartesian):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4))
    for suffix in (".json", ".npz"):
        path = res.save(tmp_path / f"r{suffix}")
        back = SolveResult.load(path)
        assert back.status is res.status and back.cost == res.cost
        assert np.array_equal(back.beta, res.beta) and np.array_equal(back.x, res.x)
        assert len(back.iterations) == len(res.iterations)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q0=[0.1, 0.1]), "q0 has 2 entries"),
        (dict(q0=[0.1, 0.1, 2.0]), r"q0\[2\] = 2 .*outside the joint limits \[0, 1.5\]"),
        (dict(u_min=[10, 0, 0], u_max=[5, 5, 5]), "u_min = 10 > u_max = 5 for joint 'x'"),
        (dict(dt=0.0), "dt = 0.0 s"),
        (dict(duration=0.405), "not a whole number of periods"),
        (dict(integrator="verlet"), "unknown integrator 'verlet'"),
    ],
)
def test_bad_problems(cartesian, kwargs, match):
    args = dict(q0=[0.1] * 3, q_end=[0.5] * 3, duration=0.4)
    args.update(kwargs)
    with pytest.raises(ProblemError, match=match):
        make_problem(cartesian, **args)


def test_bad_options():
    with pytest.raises(ProblemError, match="unknown method 'fast'"):
        SolverOptions(method="fast")


def test_position_limits_along_the_path_are_reported(ma23):
    """The problem bounds torques only; a path that leaves the joint range is flagged."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p)
    assert res.position_limit_violation == 0.0
    lo, hi = ma23.lower_limit, ma23.upper_limit
    res.x[20, 1] = hi[1] + 0.25  # as if the optimum had left the range
    assert np.isclose(res.position_limit_violation, 0.25)
    assert res.to_dict()["position_limit_violation"] > 0 and lo[1] < 0


def test_first_rollout_ignores_garbage_in_the_nominal_buffers(cartesian, monkeypatch):
    """The initial rollout has no feedback: NaN left in the nominal buffers must not leak."""
    import ddp_pin.solver as solver_module

    real_zeros = np.zeros

    def nan_filled(shape, *args, **kwargs):
        out = real_zeros(shape, *args, **kwargs)
        if out.dtype.kind == "f" and out.ndim == 2:
            out[:] = np.nan  # what np.empty may hand back
        return out

    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    monkeypatch.setattr(solver_module._Trajectory, "__init__", _trajectory_init_with(nan_filled))
    res = solve(p)
    assert res.converged and np.isfinite(res.cost)


def _trajectory_init_with(alloc):
    """A `_Trajectory.__init__` whose state and torque buffers come from ``alloc``."""
    from ddp_pin.solver import _Trajectory

    original = _Trajectory.__init__

    def init(self, N, nq, nv, ndx):
        original(self, N, nq, nv, ndx)
        self.xs[:] = alloc(self.xs.shape)
        self.us[:] = alloc(self.us.shape)

    return init


# ----------------------------------------------------------------- issue 10: robustness


def planar_2r_urdf(s_m: float, s_l: float) -> str:
    """A 2R arm in a vertical plane (0.5 and 0.4 m links, 2 and 1.5 kg, 30 and 10 N m),
    masses x s_m and lengths x s_l: inertias x s_m s_l^2, torques x s_m s_l."""

    def link(name, mass, length):
        m, ln, r = mass * s_m, length * s_l, 0.025 * s_l
        ixx, izz = m * (3 * r**2 + ln**2) / 12, m * r**2 / 2
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 {ln / 2!r}"/>'
            f'<mass value="{m!r}"/><inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{ixx!r}" '
            f'iyz="0" izz="{izz!r}"/></inertial></link>'
        )

    def joint(name, parent, child, z, effort):
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z * s_l!r}"/><axis xyz="0 1 0"/>'
            f'<limit lower="-3" upper="3" effort="{effort * s_m * s_l!r}" velocity="100"/>'
            "</joint>"
        )

    return (
        '<?xml version="1.0"?><robot name="planar2r"><link name="base"/>'
        + joint("shoulder", "base", "upper", 0.0, 30.0)
        + link("upper", 2.0, 0.5)
        + joint("elbow", "upper", "fore", 0.5, 10.0)
        + link("fore", 1.5, 0.4)
        + "</robot>"
    )


def test_the_same_problem_in_other_units_gives_the_same_answer(tmp_path):
    """Mass x s_m, length x s_l, time x sqrt(s_l) is the same problem: L / (s_m s_l)^2 and
    the iteration count must not change (the first release: infeasible at (1e3, 10),
    stalled at (1e-3, 1e-2), a 65 % worse optimum at (30, 1)).

    1e-6: every solve meets x_N to 1e-8 rad (and the velocity to 1e-8 in its units), which
    moves L by ~|lam| 1e-8, i.e. ~1e-8 relative or less; 1e-6 leaves room for the scaled
    velocity tolerance.
    """
    costs, iters = [], []
    for s_m, s_l in [(1.0, 1.0), (1e-3, 1e-2), (1e3, 10.0), (30.0, 1.0), (0.1, 1e-2)]:
        path = tmp_path / f"arm_{s_m:g}_{s_l:g}.urdf"
        path.write_text(planar_2r_urdf(s_m, s_l))
        ts = np.sqrt(s_l)
        p = make_problem(load_robot(path), [0.3, 0.4], [0.8, -0.2], 0.6 * ts, dt=0.01 * ts)
        res = solve(p)
        assert res.status is Status.CONVERGED, (s_m, s_l, res.message)
        assert np.all(np.abs(res.u) <= p.u_max)
        costs.append(res.cost / (s_m * s_l) ** 2)
        iters.append(len(res.iterations))
    assert np.ptp(costs) <= 1e-6 * costs[0], costs
    assert max(iters) <= 1.1 * min(iters), iters  # rounding differs by scale, not the path


def test_a_solve_started_at_the_optimum_stays_there(ma23):
    """Warm-started from a converged result (torques and multiplier), the solver returns it
    at once: no iteration leaves the optimum, and the cost is the same to 1e-12."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    first = solve(p)
    assert first.converged
    again = solve(p, initial_guess=first)
    assert again.converged, again.message
    assert len(again.iterations) <= 1
    assert abs(again.cost - first.cost) <= 1e-9 * first.cost
    assert again.terminal_error <= 1e-8


def test_a_model_that_predicts_a_rise_proves_no_stationarity(ma23, monkeypatch):
    """A backward pass whose expected decrease is negative (the LQ model predicts a rise:
    rounding at a huge multiplier, the tight chain's solve at c = 1e8 with a merit of
    -3e13 and an expected decrease of -4.6e13) passed the stationarity test, and its
    iterate was "converged" far from a minimum. Here every pass predicts a rise by the
    energy's size: the quintic start is at the goal, and was then returned "converged"
    after one iteration. Now only the projected gradient can say so: the solve converges
    to the SLSQP optimum, or does not claim convergence."""
    from ddp_pin import solver as solver_module

    lq_pass = solver_module._BoxDdpSolver.lq_pass

    def rising(self, *args):
        dV1, dV2, ok = lq_pass(self, *args)
        return dV1 + dV2 + self.w.nom.cost, -dV2, ok

    monkeypatch.setattr(solver_module._BoxDdpSolver, "lq_pass", rising)
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, max_iter=60)
    if res.status is Status.CONVERGED:
        assert res.dual_residual <= SolverOptions().dual_tol, res.message
        _, L_ref = slsqp_reference(p)
        assert res.cost == pytest.approx(L_ref, rel=1e-6)
    else:
        assert res.status is Status.ITERATION_LIMIT, res.message


def _kkt_cases():
    panda_q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    ur3_q0 = [1.109683, -0.714051, -0.753237, 0.447237, -0.481453, -0.128942]
    ur3_q1 = [0.884795, -1.114235, -0.584843, 0.155825, 0.006563, 0.045343]
    return {
        "cartesian at 100 N": lambda: make_problem(
            load_robot("cartesian"), [0.1] * 3, [0.5] * 3, 0.4
        ),
        "ma23 at 45 N m": lambda: make_problem(
            load_robot("ma23"), [0.1] * 3, [0.5] * 3, 0.4, u_min=-45, u_max=45
        ),
        "panda": lambda: make_problem(
            load_robot("panda"),
            panda_q0,
            panda_q0 + np.array([0.3, 0.2, -0.3, 0.3, 0.2, -0.2, 0.3]),
            0.6,
        ),
        "ur3 on its limits": lambda: make_problem(load_robot("ur3"), ur3_q0, ur3_q1, 0.6),
    }


@pytest.mark.parametrize("name", list(_kkt_cases()))
def test_a_converged_solve_is_a_kkt_point_by_an_independent_check(name):
    """ "converged" claims a KKT point. Checked apart from the solver's multipliers and its
    stationarity tests (`reference.kkt_residual`): least-squares multipliers on the goal,
    the position limits touched and the clamped torques explain the energy's gradient
    to 1e-6 (measured on these: 3e-14 to 1e-11; on the arms of `benchmarks/arms.py` whose
    open-loop gain is below 1e10, at most 2e-6). Cases with clamped torques (Cartesian,
    MA23) and with limits touched (Panda, UR3)."""
    from reference import kkt_residual

    p = _kkt_cases()[name]()
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert res.open_loop_gain < 1e8  # where the check means something in double precision
    assert kkt_residual(p, res.x, res.u) <= 1e-6
    # and the check itself: a solve cut after one iteration is far from a KKT point
    start = solve(p, max_iter=1)
    assert kkt_residual(p, start.x, start.u) > 1e-3


def test_a_second_stationary_point_in_the_stiff_model_is_no_convergence(ma23, monkeypatch):
    """A subproblem solved at the ceiling penalty with a projected gradient above
    ``dual_tol`` (`_BoxDdpSolver.stiff`) proves nothing: the first time, the augmented
    Lagrangian restarts from that iterate at ``penalty0``; the second time the solve stops
    ``stalled`` and says why, with the path at the goal. Here every solved subproblem is
    made to look stiff."""
    from ddp_pin import solver as solver_module

    restarts = []
    restart_al = solver_module._BoxDdpSolver.restart_al
    monkeypatch.setattr(
        solver_module._BoxDdpSolver,
        "restart_al",
        lambda self: restarts.append(len(self.history)) or restart_al(self),
    )
    monkeypatch.setattr(solver_module._BoxDdpSolver, "stiff", lambda self, c: True)
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, position_space_fallback=False)
    assert len(restarts) == 1
    assert res.status is Status.STALLED, res.message
    assert "stationary only in the model at the ceiling penalty" in res.message
    assert res.terminal_error <= 1e-8


def test_tight_bounds_transfer_converges_to_the_slsqp_optimum(ma23):
    """MA23 0.1 -> 0.5 rad in 0.4 s at +-45 N m (the first release: 1115 iterations; at
    +-44 N m no convergence in 20000): converged, cost equal to SLSQP's to 1e-6."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, u_min=-45, u_max=45)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert len(res.iterations) <= 100
    saturated = np.isclose(np.abs(res.u), 45.0).mean()
    assert 0.1 < saturated < 0.6  # the bounds are active on a good part of the path
    _, L_ref = slsqp_reference(p)
    assert abs(res.cost - L_ref) <= 1e-6 * L_ref
    assert abs(res.cost - 52954.52) < 0.01  # issue 10's SLSQP figure


def test_long_horizon_converges(ma23):
    """The same MA23 move in 3 s (the first release: iteration limit): converged.

    Without position limits (the paper's problem) the longer move costs less energy than
    the 0.4 s one: the optimum swings the elbow over, past its 2.5 rad limit, where gravity
    holds it cheaply. With the limits (the default) the elbow stops at 2.5 rad, the path
    stays inside to 1e-8, and the energy can only be higher.
    """
    free = solve(make_problem(ma23, [0.1] * 3, [0.5] * 3, 3.0, position_limits=False))
    assert free.status is Status.CONVERGED, free.message
    short = solve(make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, position_limits=False))
    assert free.cost < short.cost
    assert free.position_limit_violation > 0.1  # the paper's optimum leaves the limits
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 3.0)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert p.limit_violation(res.x) <= 1e-8
    assert res.cost >= free.cost
    assert {(a["limit"], a["bound"]) for a in res.active_limits} == {("elbow position", "upper")}


def test_a_seven_joint_arm_with_strong_gravity_modes_converges():
    """Panda (unstable gravity modes of 6.5 1/s), a 7-joint move in 0.6 s at its URDF
    bounds (the first release: iteration limit)."""
    robot = load_robot("panda")
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    p = make_problem(robot, q0, q0 + np.array([0.3, 0.2, -0.3, 0.3, 0.2, -0.2, 0.3]), 0.6)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert res.terminal_error <= 1e-8
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)


def test_dual_residual_is_reported_and_small_at_convergence(cartesian):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4))
    assert res.converged
    assert 0 <= res.dual_residual < 1e-6
    assert all(r.dual_residual >= 0 for r in res.iterations)


def test_a_solve_whose_gaps_never_close_does_not_claim_the_goal(ma23):
    """MA23 started at 300 rad/s (URDF limit 3): no finite step closes the gaps of the
    quintic start, whose states end at x_end by construction. The goal error is that of
    the torques' rollout (it diverges: inf), not the guess's 0, and the message says so."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, v0=[300.0, 0.0, 0.0])
    res = solve(p, max_iter=20)
    assert res.iterations[-1].gap > 1.0  # the gaps stayed open
    assert not res.converged
    assert res.terminal_error == np.inf
    assert "gaps never closed (largest 562)" in res.message
    assert "torques' rollout from x0 diverges at knot 11" in res.message
    with np.errstate(all="ignore"):
        assert not np.isfinite(p.model.rollout(p.x0, res.u)).all()


@pytest.mark.parametrize(
    "bound, scale", [(1e4, 1.0), (1e20, 1.0), (1e300, 1.0), (1e4, 1e-100), (1e4, 1e100)]
)
def test_the_dual_residual_reads_the_torques_the_move_needs(ma23, bound, scale):
    """Bounds far from active and the weight R in other units leave the optimum alone.

    The dual residual is measured against the torques, with a floor for a move that needs
    none; that floor once came from the bounds (a billionth of their span, in N m): at
    +-1e20 N m it drowned the gradient, and the solve stopped after 4 iterations, 44 %
    above the optimum; so did R = 1e-100 (the torques' scale in the metric of R)."""
    q0, qf = [0.1] * 3, [0.5] * 3
    ref = solve(make_problem(ma23, q0, qf, 0.4, u_min=-100.0, u_max=100.0))
    p = make_problem(ma23, q0, qf, 0.4, u_min=-bound, u_max=bound, R=scale * np.eye(3))
    res = solve(p)
    assert ref.converged and res.converged
    assert np.max(np.abs(ref.u)) < 90.0  # +-100 N m is not active either
    assert res.cost / scale == pytest.approx(ref.cost, rel=1e-9)
    np.testing.assert_allclose(res.u, ref.u, atol=1e-6 * np.abs(ref.u).max())


@pytest.mark.parametrize(
    "options, match",
    [
        (dict(max_iter=2.5), "max_iter must be an integer >= 1, got 2.5"),
        (dict(max_iter=0), "max_iter must be an integer >= 1"),
        (dict(max_iter=True), "max_iter must be an integer"),
        (dict(inner_max_iter=0), "inner_max_iter must be an integer >= 1"),
        (dict(penalty_growth=1.0), "penalty_growth must be finite and > 1"),
        (dict(penalty0=1e9, penalty_max=1e6), "penalty0 = 1e\\+09 must be <= penalty_max"),
        (dict(min_step=2.0), r"min_step must be in \(0, 1\]"),
        (dict(line_search_fraction=-0.1), r"line_search_fraction must be in \(0, 1\)"),
        (dict(reg0=-1.0), "reg0 must be finite and >= 0"),
        (dict(terminal_tol=0.0), "terminal_tol must be > 0"),
        (dict(dual_tol=float("nan")), "dual_tol must be a number, got nan"),
        (dict(penalty="big"), "penalty must be a number"),
        (dict(paper_c=1.0), "paper_c must be <= 0"),
        (dict(terminal="soft"), "unknown terminal 'soft'"),
        (dict(method="fast"), "unknown method 'fast'"),
        (dict(mu0=1e4), "valid options: method, terminal"),
    ],
)
def test_bad_options_are_refused_by_name(cartesian, options, match):
    with pytest.raises(ProblemError, match=match):
        if "mu0" in options:
            solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4), **options)
        else:
            SolverOptions(**options)


@pytest.mark.parametrize(
    "options, match",
    [
        (
            dict(method="paper", terminal_tol=1e-3),
            "terminal_tol = 0.001 does not apply to method='paper'",
        ),
        (dict(method="paper", penalty0=10.0), "penalty0 = 10.0 does not apply"),
        (
            dict(penalty=1e6),
            "penalty = 1000000.0 does not apply to method='default' with terminal='exact'",
        ),
        (dict(paper_tol=1e-3), "paper_tol = 0.001 does not apply to method='default'"),
    ],
)
def test_options_of_the_other_method_are_refused(options, match):
    with pytest.raises(ProblemError, match=match):
        SolverOptions(**options)


def test_options_of_each_method_are_accepted():
    assert SolverOptions(method="paper", penalty=1e4, paper_tol=1e-6, max_iter=3).penalty == 1e4
    assert SolverOptions(terminal="penalty", penalty=1e6, penalty0=10.0).penalty == 1e6


def test_cli_refuses_an_option_of_the_other_method(capsys):
    from ddp_pin.cli import main

    code = main(
        [
            "solve",
            "cartesian",
            "--q0",
            "0.1",
            "0.1",
            "0.1",
            "--q-end",
            "0.5",
            "0.5",
            "0.5",
            "--duration",
            "0.4",
            "--penalty",
            "1e6",
            "--quiet",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "penalty = 1000000.0 does not apply to method='default'" in err
    assert "Traceback" not in err


def test_reprs_are_short_and_say_what_matters(cartesian):
    problem = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(problem)
    text = repr(res)
    assert len(text) < 300, text
    assert "'cartesian'" in text and "status='converged'" in text and "N=40" in text
    assert len(repr(problem)) < 1000 and len(repr(cartesian)) < 300


def test_a_result_says_which_derivatives_it_used(cartesian, tmp_path):
    problem = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(problem)
    assert res.derivatives_path == "compiled"
    slow = solve(problem, compiled=False)
    assert slow.derivatives_path == "pinocchio"
    assert abs(slow.cost - res.cost) <= 1e-9 * res.cost
    path = tmp_path / "r.json"
    res.save(path)
    assert load_result(path).derivatives_path == "compiled"


def test_the_terminal_penalty_belongs_to_the_problem(cartesian, tmp_path):
    """``make_problem(..., terminal_penalty=p)`` is the penalty problem: the same solve as
    the older options-only spelling, for both methods; it survives a save and a load."""
    exact = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    relaxed = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, terminal_penalty=1e6)
    assert exact.terminal_penalty is None and relaxed.terminal_penalty == 1e6
    a = solve(relaxed)
    b = solve(exact, terminal="penalty", penalty=1e6)
    assert a.cost == b.cost and len(a.iterations) == len(b.iterations)
    assert a.terminal_error > 1e-6  # a penalty misses the goal (docs/findings.md)
    c = solve(relaxed, method="paper", max_iter=5)
    d = solve(exact, method="paper", penalty=1e6, max_iter=5)
    assert c.cost == d.cost
    path = tmp_path / "r.json"
    a.save(path)
    assert load_result(path).problem.terminal_penalty == 1e6
    with pytest.raises(ProblemError, match="terminal penalty is given twice"):
        solve(relaxed, terminal="penalty", penalty=1e3)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "big", True])
def test_a_bad_terminal_penalty_is_refused(cartesian, bad):
    with pytest.raises(ProblemError, match="terminal_penalty = "):
        make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, terminal_penalty=bad)


def test_newton_steps_reach_the_same_optimum_in_fewer_iterations(ma23):
    """The second-order pass (default) against Gauss-Newton on the MA23 move in 3 s: the
    same converged cost to 1e-8, some steps taken from the Newton pass, and at most 60 %
    of the iterations (measured: 46 against 124)."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 3.0)
    gn = solve(p, second_order=False)
    newton = solve(p)
    assert gn.status is newton.status is Status.CONVERGED, (gn.message, newton.message)
    assert abs(newton.cost - gn.cost) <= 1e-8 * gn.cost
    assert not any(r.newton for r in gn.iterations)
    assert any(r.newton for r in newton.iterations)
    assert len(newton.iterations) <= 0.6 * len(gn.iterations), (
        len(newton.iterations),
        len(gn.iterations),
    )


@pytest.mark.parametrize("name", BOOL_OPTIONS)
def test_switches_must_be_booleans(cartesian, name):
    with pytest.raises(ProblemError, match=f"{name} must be True or False, got 'yes'"):
        solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4), **{name: "yes"})


UR10_Q0 = [-1.3498841879581014, -1.3912161836390204, -1.0262997231325501]
UR10_Q0 += [0.30883309927935443, 0.5769466207861771, 0.05036570981485422]
UR10_Q1 = [-1.1231405308120577, -0.7967952667563488, -0.44028993812328077]
UR10_Q1 += [0.08688847293787547, -0.01667974927520732, 0.15950785730585534]


def _solve_from_the_gapped_quintic(p, **options):
    """The default method started from the quintic's own states with gaps (`gapped_start`,
    the start before `tracking_rollout`, and what a torque-bound quintic still gets)."""
    import time

    from ddp_pin import solver as solver_module

    xs, us = start.gapped_start(p, start.quintic_states(p))
    rows = []
    run = solver_module._BoxDdpSolver(p, SolverOptions(**options), rows.append, time.perf_counter())
    return run.run(us, xs), rows


def test_each_subproblem_starts_unregularised():
    """UR10, transfer 2 in 0.6 s of `benchmarks/arms.py`, from the gapped quintic (Crocoddyl
    ends 2.6e-3 from the goal). A subproblem that fails leaves the regularisation high (here
    up to 1e4). Carried into the next subproblems, it shrank their steps, and with them the
    expected decrease, until they passed as solved before any iteration. The penalty then
    ran to its ceiling in 8 empty rounds, and the transfer was reported infeasible at
    iteration 131, 4.6 rad from the goal. So every outer update resets the regularisation:
    the first iteration of each subproblem runs at most a few failed backward passes above
    zero (<= 1e-6)."""
    p = make_problem(load_robot("ur10"), UR10_Q0, UR10_Q1, 0.6, dt=0.01, integrator="semi-implicit")
    res, rows = _solve_from_the_gapped_quintic(p, max_iter=200)
    assert res.status is not Status.INFEASIBLE, res.message
    starts = [
        (before.regularization, first.regularization)
        for before, first in zip(rows, rows[1:])
        if (first.updates, first.penalty) != (before.updates, before.penalty)
    ]
    assert max(before for before, _ in starts) >= 1e-3  # a subproblem did end high
    assert all(first <= 1e-6 for _, first in starts), starts


def test_cli_gauss_newton_switch(tmp_path, capsys):
    """``--gauss-newton`` solves without Newton steps; with the paper's method, which has
    none, it is refused by name (exit 2)."""
    from ddp_pin.cli import main

    move = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5"]
    move += ["--duration", "0.4", "--quiet"]
    out = tmp_path / "gn.json"
    assert main(["solve", *move, "--gauss-newton", "--out", str(out)]) == 0
    res = load_result(out)
    assert res.converged and not any(r.newton for r in res.iterations)
    capsys.readouterr()
    assert main(["solve", *move, "--method", "paper", "--gauss-newton"]) == 2
    err = capsys.readouterr().err
    assert "second_order = False does not apply to method='paper'" in err
    assert "Traceback" not in err


def test_an_infeasible_goal_is_found_out_though_every_inner_budget_is_spent():
    """UR5 in 0.13 s (the minimum-duration search's arm, 0.14 s short of its t_min). No
    subproblem is solved in its 10 iterations, and a spent budget moves the multiplier;
    without more, the penalty never grows and the least-squares evidence never runs
    (measured: iteration limit with |e| ~ 1). The multiplier's energy 1/2 lam' W lam
    exceeds 1e3 times the path's from the second update on (at most 130 on feasible
    transfers that crawl), and then the penalty grows instead: infeasible, with evidence,
    in ~140 iterations."""
    q0, q_end = [0, -1.5, 1.5, 0, 0, 0], [0.5, -1.0, 1.0, 0.5, 0.5, 0.5]
    p = make_problem(load_robot("ur5"), q0, q_end, 0.13, dt=0.01, integrator="semi-implicit")
    rows = []
    res = solve(p, log=rows.append)
    assert res.status is Status.INFEASIBLE, res.message
    assert "short of its goal" in res.message or "past its goal" in res.message
    # the penalty rose to its ceiling on spent budgets alone
    assert max(r.penalty for r in rows) == SolverOptions().penalty_max
    assert len(rows) < 300


def test_a_runaway_multiplier_goes_back_to_the_iterate_nearest_the_goal():
    """UR10, transfer 2 in 0.6 s of `benchmarks/arms.py`, from the gapped quintic (feasible:
    Crocoddyl ends 2.6e-3 from the goal). At c = 100 its first subproblem leaves the goal
    (|e| from 0.03 to 4.6, the energy 3x up), and the multiplier runs away with it. When
    the multiplier's energy prices the goal out, the penalty grows and the solve goes back
    to the iterate nearest the goal: it ends at the goal (measured 1.8e-9 at iteration
    211). Without going back the evidence phase started from |e| ~ 4 and found a local
    floor of 5.4: a false "infeasible"."""
    p = make_problem(load_robot("ur10"), UR10_Q0, UR10_Q1, 0.6, dt=0.01, integrator="semi-implicit")
    res, _ = _solve_from_the_gapped_quintic(p, max_iter=300)
    assert res.status is not Status.INFEASIBLE, res.message
    assert res.terminal_error <= 1e-6, res.message


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit", "rk4"])
def test_the_default_start_is_a_rollout_of_the_quintic(ur5, integrator):
    """`tracking_rollout`: the problem's own step under the quintic's discrete inverse
    dynamics. Checked against the model step by step (no gaps), against the quintic's
    positions (both Euler steps follow it exactly; RK4 within its O(T^3) a step), and at
    the ends, with boundary velocities, where both Euler steps arrive exactly."""
    from ddp_pin.dynamics import DiscreteModel

    q0, q_end = [0.0, -1.5, 1.5, 0.0, 0.3, 0.0], [0.4, -1.1, 1.2, 0.3, 0.0, 0.2]
    v0, v_end = [0.1] * 6, [-0.2] * 6
    p = make_problem(ur5, q0, q_end, 0.6, dt=0.01, integrator=integrator, v0=v0, v_end=v_end)
    xs, us = start.initial_trajectory(p)
    dm = DiscreteModel(ur5.model, p.dt, integrator)
    gaps = [np.abs(dm.step(xs[k], us[k]) - xs[k + 1]).max() for k in range(p.N)]
    assert max(gaps) <= 1e-12
    assert np.all(us <= p.u_max) and np.all(us >= p.u_min)
    ref = start.quintic_states(p)[:, :6]
    inner = slice(2, p.N - 1)  # Euler moves q1, semi-implicit q_(N-1), to meet v0 and v_end
    drift = np.abs(xs[inner, :6] - ref[inner]).max()
    end = np.abs(xs[-1] - p.x_end).max()
    if integrator == "rk4":
        assert 1e-9 < drift < 1e-3 and end < 1e-3
    else:
        assert drift < 1e-12 and end < 1e-12
    gapped = start.gapped_start(p, start.quintic_states(p))[0]
    assert np.abs(gapped[-1] - p.x_end).max() == 0.0  # the fallback: the quintic's states


@pytest.mark.parametrize(("integrator", "first"), [("semi-implicit", 0), ("rk4", 4)])
def test_a_feasible_start_inside_the_velocity_limits_is_never_left_for_infeasible(
    integrator, first
):
    """UR10 with its URDF velocity limits (2.2-3.2 rad/s), two transfers of
    `benchmarks/arms.py` whose quintic fits every bound: transfer 2 in 0.6 s (semi-implicit
    Euler) and transfer 4 in 1 s (RK4). From the gapped quintic, the first step closed the
    gaps through the LQ feedback and left the limits by 3.5-73 rad/s (the wrists, light
    and high-gain, driven into their torque bounds); both solves then ended `infeasible`,
    1.1 and 16 from the goal. Started from the rollout of the quintic, a feasible point,
    neither is: each ends at the goal, inside the limits."""
    transfers = {
        0: (UR10_Q0, UR10_Q1, 0.6),
        4: (
            [0.41257043539540006, -1.4809460156688012, -1.0517990286272556]
            + [-0.17483236634146704, -0.339868099680229, 0.19168372473964723],
            [-0.09453092418474507, -2.002322160572991, -0.9141677332105388]
            + [0.2153201681652972, -0.4411749210560514, 0.32414205996754764],
            1.0,
        ),
    }
    q0, q1, duration = transfers[first]
    r = load_robot("ur10")
    p = make_problem(r, q0, q1, duration, dt=0.01, integrator=integrator, velocity_limits="urdf")
    res = solve(p, max_iter=150)
    assert res.status is not Status.INFEASIBLE, res.message
    assert res.terminal_error <= 1e-4, res.message
    assert np.abs(res.v).max() <= r.velocity_limit.max() + 1e-3


def test_a_penalty_solve_runs_past_the_inner_budget_and_is_converged_only_when_solved(ma23):
    """``terminal="penalty"`` has no outer loop: its one subproblem runs until it is solved,
    not for ``inner_max_iter`` iterations (measured before the fix: MA23 in 3 s stopped at
    the inner budget and was reported converged). Converged means stationary: restarted
    from its own torques, the solve takes no step."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 3.0)
    res = solve(p, terminal="penalty", penalty=1e6, inner_max_iter=5)
    assert res.status is Status.CONVERGED, res.message
    assert len(res.iterations) > 5
    again = solve(p, terminal="penalty", penalty=1e6, initial_guess=res.u)
    assert again.status is Status.CONVERGED and len(again.iterations) == 0
    assert again.cost == res.cost
    cut = solve(p, terminal="penalty", penalty=1e6, max_iter=5)
    assert cut.status is Status.ITERATION_LIMIT, cut.message
    # cut short, it returns its last iterate, not the start (which meets the goal exactly,
    # but is no better on the penalty's merit: L = 205761 against 80609 after 5 steps)
    from ddp_pin.start import initial_trajectory

    start = p.cost(initial_trajectory(p)[1])
    assert cut.cost == cut.iterations[-1].cost < 0.5 * start


def test_a_path_the_time_step_does_not_resolve_is_said_so():
    """UR3, transfer 2 in 0.6 s of `benchmarks/arms.py`. Its least-energy path under
    semi-implicit Euler at 10 ms whips wrist 3 up to 237 rad/s (URDF limit 3.2), 2.4 rad
    in a period: the integrator's errors along it add up to 6.8 times a joint's
    displacement, and the energy it reaches (1273) is below RK4's optimum (1668) by what
    the integrator gives away. The result says so in its message; under RK4 the same
    transfer is resolved (2e-4) and carries no note."""
    r = load_robot("ur3")
    q0 = [1.109683, -0.714051, -0.753237, 0.447237, -0.481453, -0.128942]
    q1 = [0.884795, -1.114235, -0.584843, 0.155825, 0.006563, 0.045343]
    semi = solve(make_problem(r, q0, q1, 0.6, dt=0.01, integrator="semi-implicit"))
    rk4 = solve(make_problem(r, q0, q1, 0.6, dt=0.01, integrator="rk4"))
    assert semi.converged and rk4.converged
    assert semi.discretization_error > 2.0 and rk4.discretization_error < 0.01
    joint, turn = semi.turn_per_period
    assert r.joint_names[joint] == "wrist_3_joint" and turn > 1.0
    assert "the time step does not resolve this path" in semi.message
    assert "'wrist_3_joint' turns up to" in semi.message and "URDF limit" in semi.message
    assert "does not resolve" not in rk4.message
    assert semi.cost < 0.9 * rk4.cost


def test_a_heavy_arm_converges_on_a_path_its_time_step_resolves():
    """UR10 (control authority spread 2.2e4), transfer 1 in 0.6 s of `benchmarks/arms.py`,
    under RK4. Measured: converged in 212 iterations, L = 55180.50046, the path resolved
    (discretization error 9e-4); restarted from its result the solve stays there."""
    q0 = [-0.23050561518513168, 1.2350017489103529, 0.42746813930388505]
    q0 += [0.7340185412191671, 1.4898582282028148, 0.49401045255669773]
    q1 = [0.172312058574571, 1.8225284380688165, 0.6337522165616326]
    q1 += [0.8528198914158486, 1.2942460391181059, 0.1302905853072136]
    p = make_problem(load_robot("ur10"), q0, q1, 0.6, dt=0.01, integrator="rk4")
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert len(res.iterations) <= 400
    assert res.discretization_error < 0.01 and "does not resolve" not in res.message
    again = solve(p, initial_guess=res)
    assert again.converged and len(again.iterations) <= 20
    assert again.cost == pytest.approx(res.cost, rel=1e-9)


# ----------------------------------------------------------------- projection onto the goal
@pytest.mark.parametrize(("name", "max_iter"), [("cartesian", 8), ("ma23", 5)])
def test_a_solve_cut_short_near_the_goal_is_projected_onto_it(name, max_iter):
    """0.1 -> 0.5 on every joint in 0.4 s, cut after a few iterations, ends off the goal
    (2.7e-8 and 1e-3) and cheaper than the start. The result is that last iterate
    projected onto the goal: at it to 1e-12, dynamically consistent, cheaper than the
    start, and (one step from the optimum on the linear Cartesian model, two on MA23)
    within 1e-6 of the converged cost. Without the projection (``projection=False``)
    MA23 returns its start, which meets the goal exactly (L = 61368 against 42645), and
    the Cartesian arm, whose start has gaps, its last iterate, off the goal.

    Mutant ``solver-projection-not-kept``: those are returned."""
    r = load_robot(name)
    p = make_problem(r, [0.1] * 3, [0.5] * 3, 0.4)
    from ddp_pin.start import initial_trajectory

    start = p.cost(initial_trajectory(p)[1])
    converged = solve(p)
    assert converged.status is Status.CONVERGED
    rows = []
    res = solve(p, max_iter=max_iter, log=rows.append, position_space_fallback=False)
    assert res.status is Status.ITERATION_LIMIT
    assert rows[-1].terminal_error > 1e-8  # the last iterate missed the goal
    assert "projected onto it" in res.message, res.message
    assert res.terminal_error <= 1e-12
    assert np.allclose(p.model.rollout(p.x0, res.u), res.x, rtol=0, atol=1e-12)
    assert res.cost < start
    assert abs(res.cost / converged.cost - 1) <= 1e-6, (res.cost, converged.cost)
    # (without other starts either: the Cartesian arm's last iterate is off the goal)
    raw = solve(
        p, max_iter=max_iter, projection=False, second_start=False, position_space_fallback=False
    )
    assert "projected" not in raw.message
    if name == "ma23":  # the cheapest iterate at the goal: the start
        assert raw.cost == pytest.approx(start, rel=1e-12)
    else:  # no iterate met it (the start has gaps: the quintic needs 115 N): the last one
        assert raw.terminal_error == pytest.approx(rows[-1].terminal_error, rel=1e-9)


def test_a_solve_cut_short_on_an_unstable_path_is_projected_in_closed_loop():
    """Kinova, a move of 0.1-0.4 rad per joint in 0.6 s, cut after 30 iterations: the last
    iterate ends 0.035 from the goal on a path that whips the wrists, where one step's
    Jacobian reaches 4e3 and the open-loop sensitivities of x_N 1e18. Projected in closed
    loop on the last gains, it meets the goal to 1e-8 within 3 % of its own cost (the start,
    the cheapest iterate at the goal, costs 5 times more).

    Mutant ``solver-projection-open-loop``: the start is returned."""
    r = load_robot("kinova")
    q0 = r.q_from_angles([0.86, 2.67, 1.04, 0.2, 3.6, -0.74])
    q_end = r.q_from_angles([0.75, 2.29, 1.27, 0.52, 4.03, -0.45])
    p = make_problem(r, q0, q_end, 0.6)
    from ddp_pin.start import initial_trajectory

    start = p.cost(initial_trajectory(p)[1])
    rows = []
    res = solve(p, max_iter=30, log=rows.append)
    rows = rows[: len(res.iterations)]  # the box DDP's (then the fallback's, not converged)
    assert res.status is Status.ITERATION_LIMIT
    assert rows[-1].terminal_error > 1e-2  # the last iterate missed the goal
    assert "projected onto it" in res.message, res.message
    assert res.terminal_error <= 1e-8 and p.limit_violation(res.x) <= 1e-8
    assert np.allclose(p.model.rollout(p.x0, res.u), res.x, rtol=0, atol=1e-9)
    assert abs(res.cost / rows[-1].cost - 1) <= 0.03, (res.cost, rows[-1].cost)
    assert res.cost < start / 4


#: a random 4-joint chain (prismatic, revolute, continuous, revolute; a 28 kg last link on
#: a 0.03 kg one) whose open-loop rollout grows rounding 100-fold every 8 steps
_UNSTABLE_CHAIN = Path(__file__).parent / "data" / "unstable_chain.urdf"


def test_a_tracked_start_on_an_unstable_arm_keeps_its_states():
    """The quintic tracked by inverse dynamics is a consistent start up to rounding, but on
    this chain its torques rolled out open loop reach 1e165 by knot 120: the solve stalled
    at iteration 0 there. The start keeps the tracked states (gaps of rounding, closed
    under the LQ feedback): the solve's path stays bounded and its torques reproduce it.
    Found by a fuzz of random chains (session 10)."""
    r = load_robot(str(_UNSTABLE_CHAIN))
    q0 = [-0.004628190825796771, -0.7523131293816289, -2.47414198344773, 1.23687925225751]
    q_end = [0.036217780590401046, 1.447475351416582, -3.973500713592733, -0.32595635500852016]
    p = make_problem(r, q0, q_end, 2.4, dt=0.02, integrator="semi-implicit")
    from ddp_pin.start import initial_trajectory

    assert not np.all(np.abs(p.model.rollout(p.x0, initial_trajectory(p)[1])) < 1e3)
    res = solve(p, max_iter=20)
    assert res.status is not Status.STALLED, res.message
    assert np.abs(res.x).max() < 10.0
    assert np.allclose(p.model.rollout(p.x0, res.u), res.x, rtol=0, atol=1e-6)


def _open_loop_gains(p, res):
    """|D^-1 Phi(N, k) D|_F for k = 0..N-1, Phi from Pinocchio's own Jacobians (numpy)."""
    from ddp_pin import DiscreteModel

    dm = DiscreteModel(p.robot.model, p.dt, p.integrator, compiled=False)
    Fx = np.zeros((p.N, dm.ndx, dm.ndx))
    dm.linearize(res.x, res.u, Fx, np.zeros((p.N, dm.ndx, dm.nv)))
    D = np.concatenate([p.joint_scales, p.joint_scales / p.duration])
    G, gains = np.eye(dm.ndx), []
    for k in range(p.N - 1, -1, -1):
        G = G @ Fx[k]
        gains.append(np.linalg.norm(G * D[None, :] / D[:, None]))
    return np.array(gains[::-1])


def test_the_open_loop_gain_is_how_a_state_error_grows_and_a_large_one_is_reported():
    """`SolveResult.open_loop_gain` against the product of Pinocchio's step Jacobians, and
    against what an error at the worst knot does in a rollout of the torques; on the
    unstable chain (rounding x 100 every 8 steps) the message says to play the torques
    with their feedback, on MA23 it does not."""
    from ddp_pin.result import OPEN_LOOP_GAIN_MAX

    r = load_robot("ma23")
    p = make_problem(r, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p)
    gains = _open_loop_gains(p, res)
    assert res.open_loop_gain == pytest.approx(gains.max(), rel=1e-9)
    assert 1.0 < res.open_loop_gain < 1e3 and "hypersensitive" not in res.message
    # an error of 1e-7 of the scales at the worst knot k, along Phi(N, k)'s top direction
    k = int(np.argmax(gains))
    dm, D = p.model, np.concatenate([p.joint_scales, p.joint_scales / p.duration])
    Fx = np.zeros((p.N, dm.ndx, dm.ndx))
    dm.linearize(res.x, res.u, Fx, np.zeros((p.N, dm.ndx, dm.nv)))
    Phi = np.linalg.multi_dot([Fx[j] for j in range(p.N - 1, k - 1, -1)] + [np.eye(dm.ndx)])
    direction = np.linalg.svd(Phi * D[None, :] / D[:, None])[2][0]
    x = dm.state_integrate(res.x[k], 1e-7 * D * direction)
    moved = dm.rollout(x, res.u[k:])[-1]
    growth = np.linalg.norm(dm.state_difference(res.x[-1], moved) / D) / 1e-7
    assert res.open_loop_gain / np.sqrt(dm.ndx) <= growth * 1.01
    assert growth <= res.open_loop_gain * 1.01

    chain = load_robot(str(_UNSTABLE_CHAIN))
    q0 = [-0.004628190825796771, -0.7523131293816289, -2.47414198344773, 1.23687925225751]
    q_end = [0.036217780590401046, 1.447475351416582, -3.973500713592733, -0.32595635500852016]
    pc = make_problem(chain, q0, q_end, 2.4, dt=0.02, integrator="semi-implicit")
    rc = solve(pc, max_iter=20)
    assert rc.open_loop_gain > OPEN_LOOP_GAIN_MAX and "hypersensitive" in rc.message
    assert "design_regulator(result, gains='ddp')" in rc.message
    log_gains = np.log10(_open_loop_gains(pc, rc))
    assert np.log10(rc.open_loop_gain) == pytest.approx(log_gains.max(), rel=1e-6)


def test_the_projection_counts_a_held_limit_by_its_excursion_only():
    """The projection's residual (`_residual_W`) counts a held path limit by how far it is
    out of its bounds: a step that brings it inside is no worse than one that leaves it on
    the bound. Counted by its distance to the bound, such steps were refused (UR10,
    transfer 3 in 1 s of ``arms.py --held-out``: 2.85e-6 from the goal, the start returned,
    L = 316768 where the projection gives 119501)."""
    from ddp_pin import solver as solver_module

    r = load_robot("ma23")
    p = make_problem(r, [0.1] * 3, [0.5] * 3, 0.4)
    run = solver_module._BoxDdpSolver(p, SolverOptions(), None)
    run.init_limits()
    xs = p.model.rollout(p.x0, start.initial_torques(p))
    held = np.zeros((p.N, run.lim.it.size), dtype=bool)
    held[10, 0] = True  # the first joint's upper position limit at knot 11
    Winv = np.eye(p.model.ndx)
    base = run._residual_W(xs, held, Winv)
    upper = r.upper_limit[0]
    inside, out = xs.copy(), xs.copy()
    inside[11, 0] = upper - 0.3
    out[11, 0] = upper + 0.3
    assert run._residual_W(inside, held, Winv) == pytest.approx(base, rel=1e-12)
    assert run._residual_W(out, held, Winv) == pytest.approx(np.hypot(base, 0.3), rel=1e-12)


def test_newton_tensors_in_probed_parts_equal_the_whole(monkeypatch):
    """The second-derivative tensors are computed from the last knots back, in parts, each
    part probed by the Newton recursion before the next is computed. With tensors fresh
    at every nominal (no reuse), the solve is the same to the last bit as with the whole
    path's tensors at once: the parts get the whole path's finite-difference steps, and a
    probe leaves no trace (UR5, 0.1 -> 0.5 rad on every joint in 1 s, Newton steps taken)."""
    from ddp_pin import solver as solver_module

    r = load_robot("ur5")
    q0 = r.neutral() + 0.1
    p = make_problem(r, q0, q0 + 0.4, 1.0, integrator="semi-implicit")
    monkeypatch.setattr(solver_module, "NEWTON_TENSOR_AGE", 1)
    parts = solve(p, max_iter=60)
    monkeypatch.setattr(solver_module, "NEWTON_PROBES", ())
    whole = solve(p, max_iter=60)
    assert any(rec.newton for rec in whole.iterations)
    assert len(parts.iterations) == len(whole.iterations)
    assert parts.cost == whole.cost and np.array_equal(parts.u, whole.u)


def test_a_division_by_zero_in_the_dynamics_is_a_clear_error(ma23, monkeypatch):
    """`load_robot` checks the mass matrix at a few configurations, not along every path:
    where the compiled dynamics still divide by a zero pivot, the solve says so."""
    from ddp_pin import solver as solver_module

    def singular(self, *args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(solver_module._BoxDdpSolver, "run", singular)
    with pytest.raises(ProblemError, match="mass matrix of 'ma23' is singular somewhere"):
        solve(make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4))


def test_no_convergence_is_claimed_on_a_regularised_model():
    """An so100 transfer of session 12's fuzz (euler, tight bounds at 0.66-1.14 of the
    quintic's torques): its line searches failed at c = 1e11 while the regularisation
    rose to 0.1, which shrank the step and its expected decrease until the stationarity
    test passed: "converged" at L = 8.64047 with a projected gradient of 7.6e7, the
    energy's gradient unexplained by any multipliers (`reference.kkt_residual` 0.79, with
    an open-loop gain of 5e6, where the check holds). At the goal only an unregularised
    model's decrease counts now."""
    from reference import kkt_residual

    q0 = [-1.8429494796185364, 2.9612098622365415, -1.2744878592371445]
    q0 += [1.053941706103661, -2.652256102080123, 1.9424115807513997]
    q1 = [-1.96998192438712, 2.875940765440147, -1.6577701185072966]
    q1 += [1.1120132992905993, -3.1111738588404294, 1.5131669798063214]
    u_max = np.array([0.009831799579396389, 0.6261303960254738, 0.059971259622076105])
    u_max = np.r_[u_max, 0.130044718978101, 0.00306304981952285, 0.0031805140767331426]
    p = make_problem(
        load_robot("so100"), q0, q1, 0.87, dt=0.01, u_min=-u_max, u_max=u_max, integrator="euler"
    )
    res = solve(p, position_space_fallback=False)
    if res.status is Status.CONVERGED:
        assert res.open_loop_gain < 1e8 and kkt_residual(p, res.x, res.u) <= 1e-6, res.message
    else:
        assert res.status is Status.ITERATION_LIMIT, res.message
        assert res.terminal_error <= 1e-8  # the cheapest iterate at the goal comes back
    # the position-space fallback converges it, to L = 5.1772 (the box DDP's iterate: 8.64):
    # a KKT point whose clamped torques an interior point leaves within 1e-7 of their
    # bounds' widths (complementarity 1e-9 with small multipliers), not 1e-9
    res = solve(p)
    assert res.converged and res.cost == pytest.approx(5.17722089, rel=1e-8), res.message
    assert kkt_residual(p, res.x, res.u, clamp_tol=1e-7) <= 1e-6


PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]


def _panda_in_1s():
    """The Panda's arm, a 0.4 rad move of every joint in 1 s, semi-implicit Euler at 10 ms."""
    return make_problem(
        load_robot("panda", joints=PANDA_ARM),
        [0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8],
        [0.4, 0.0, 0.4, -1.6, 0.4, 2.0, 1.2],
        1.0,
        dt=0.01,
        integrator="semi-implicit",
    )


def test_an_initial_guess_whose_rollout_overflows_is_refused_naming_the_knot():
    """Full torque on every Panda joint for 1 s spins the light wrists until semi-implicit
    Euler at 10 ms overflows (knot 31). Nothing can be linearised along that rollout: the
    solve stalled before its first step and returned NaN torques (0 x inf in the rollout
    without feedback) with a message of "nan rad/s". Now the guess is refused, naming
    the knot, the fastest joint and what keeps such a motion finite."""
    p = _panda_in_1s()
    us = np.tile(p.u_max, (p.N, 1))
    for method in ("default", "paper"):  # the paper method rolls it out unclipped: the same
        with pytest.raises(
            ProblemError,
            match=r"the initial guess's rollout overflows at knot \d+ \(t = 0\.\d+ s\); joint "
            r"'panda_joint\d' at .* rad/s at knot \d+: under semi-implicit at dt = 0\.01 s the "
            r"discrete model diverges .* integrator='rk4'.*or no initial guess",
        ):
            solve(p, initial_guess=us, method=method)
    # the default start of the same transfer still solves
    assert solve(p, max_iter=3).status is Status.ITERATION_LIMIT


def test_a_rollout_without_feedback_that_overflows_keeps_its_torques():
    """The compiled rollout adds ``K dx`` to the torques; without feedback K is zero, and
    once the states overflow ``0 x inf`` made every later torque NaN."""
    import ddp_pin.solver as solver_module

    p = _panda_in_1s()
    run = solver_module._BoxDdpSolver(p, SolverOptions(), None)
    us = np.tile(2.0 * p.u_max, (p.N, 1))  # beyond the bounds: clipped
    with np.errstate(all="ignore"):
        run.set_nominal(us)
    assert not np.all(np.isfinite(run.w.nom.xs))
    assert np.array_equal(run.w.nom.us, np.tile(p.u_max, (p.N, 1)))


def test_a_failed_solve_from_rest_says_when_the_bounds_cannot_hold_the_start():
    """MA23 at q0 = 0.1 rad needs 39.4 N m at the shoulder against gravity; with bounds of
    20 N m the arm falls from its first step. Not proof of infeasibility, but the likely
    reason a solve fails: the message says so, naming the joint. A converged solve, or
    bounds that hold the start, get no such note."""
    r = load_robot("ma23")
    tight = make_problem(r, [0.1] * 3, [0.5] * 3, 0.4, u_min=[-20.0] * 3, u_max=[20.0] * 3)
    res = solve(tight, max_iter=5, position_space_fallback=False)
    assert res.status is not Status.CONVERGED
    assert (
        "the torque bounds cannot hold the arm at rest at q0 against gravity (1 joint(s); "
        "joint 'shoulder_elevation' needs 39.4, its bound is 20)" in res.message
    ), res.message
    held = solve(
        make_problem(r, [0.1] * 3, [0.5] * 3, 0.4), max_iter=5, position_space_fallback=False
    )
    assert held.status is not Status.CONVERGED and "cannot hold" not in held.message
    # a gravity torque of rounding size against a bound of 0 is held (UR5's pan joint
    # "needed 1.4e-15, its bound is 0" with --umax 0)
    ur5 = make_problem("ur5", [0, -1, 1, 0, 0, 0], [0.3, -1.3, 1.3, 0.3, 0.3, 0.3], 0.6)
    zero = solve(ur5.with_(u_max=np.zeros(6)), max_iter=2, second_start=False)
    assert zero.status is not Status.CONVERGED
    assert "shoulder_pan_joint' needs" not in zero.message, zero.message


def test_a_path_far_beyond_the_move_s_scale_is_named_diverged(ma23):
    """`divergence_knot`: a state more than 1e6 times the move's scale (its displacement
    or the joints' ranges, over the duration for speeds) is no motion; the hard arms'
    whipping optima stay below 3e3 of it."""
    from ddp_pin.solver import DIVERGED, divergence_knot

    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4, dt=0.01)
    res = solve(p)
    assert res.converged and divergence_knot(p, res.x) == -1
    scale = max(0.4, float(np.max(ma23.upper_limit - ma23.lower_limit)))
    xs = res.x.copy()
    xs[7:, 4] = 2.0 * DIVERGED * scale / p.duration  # joint 2's speed from knot 7
    assert divergence_knot(p, xs) == 7
    xs = res.x.copy()
    xs[12:, 0] += 2.0 * DIVERGED * scale  # joint 1's position from knot 12
    assert divergence_knot(p, xs) == 12


def _chain(n: int) -> str:
    """A serial chain of n revolute joints about z and y in turn, 0.15 m apart."""
    inertial = (
        '<inertial><origin xyz="0 0 0.25"/><mass value="{m}"/><inertia ixx="{i}" iyy="{i}" '
        'izz="{j}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    parts = ['<?xml version="1.0"?><robot name="chain">']
    parts.append(f'<link name="l0">{inertial.format(m=1.0, i=0.02, j=0.002)}</link>')
    for k in range(1, n + 1):
        m = 1.0 - 0.07 * (k - 1)
        axis = "0 0 1" if k % 2 else "0 1 0"
        parts.append(
            f'<joint name="j{k}" type="revolute"><parent link="l{k - 1}"/><child link="l{k}"/>'
            f'<origin xyz="0 0 0.15"/><axis xyz="{axis}"/>'
            '<limit lower="-3" upper="3" effort="200" velocity="5"/></joint>'
        )
        parts.append(f'<link name="l{k}">{inertial.format(m=m, i=0.02 * m, j=0.002 * m)}</link>')
    return "".join(parts) + "</robot>"


def test_a_start_that_blows_up_is_said_to_diverge_not_unresolved(tmp_path):
    """A 12-joint chain, 0.2 rad each in 11 periods of 20 ms (session 14's audit): the
    first step from the gapped start leaves the states at 1e55, finite, and the solve
    stalls. Its message quoted the integrator's errors (4e211 times a displacement) and
    the open-loop gain, as for a whipping optimum; now it says the path diverges."""
    path = tmp_path / "chain12.urdf"
    path.write_text(_chain(12))
    p = make_problem(load_robot(path), [0.0] * 12, [0.2] * 12, 0.22, dt=0.02)
    res = solve(p, second_start=False)  # the second start (gravity) stays finite
    assert not res.converged
    assert np.abs(res.x).max() > 1e20  # what the test is about: a blown-up, finite path
    assert "the states returned diverge from knot" in res.message
    assert "does not resolve" not in res.message and "hypersensitive" not in res.message


def test_a_tight_transfer_the_quintic_start_misses_converges_from_the_second_start():
    """A 3-joint chain of session 14's comparison with SLSQP (`tests/data/
    tight_asymmetric_chain.urdf`), asymmetric bounds of which two exclude zero: from the
    quintic start the solve ended at the iteration limit 0.016 from the goal. SLSQP from
    gravity compensation finds L = 673832.53 (cold) and ddp-pin converges to 673832.496
    from there; the second start, from gravity compensation, converges to it. Without the
    second start (`second_start=False`) the solve still stops short."""
    p = make_problem(
        load_robot(str(Path(__file__).parent / "data" / "tight_asymmetric_chain.urdf")),
        [0.3431598990954363, 0.9998862580851515, -0.980162802986994],
        [1.2804737673229605, -1.1140098118908952, 0.18246133316785995],
        0.4625,
        dt=0.0125,
        integrator="semi-implicit",
        u_min=[-167.17758781857168, -162.77053609100608, -130.42713007170283],
        u_max=[-5.067123913734818, -35.46815462536888, 34.13376651849357],
    )
    once = solve(p, second_start=False, position_space_fallback=False)
    assert once.status is Status.ITERATION_LIMIT and once.terminal_error > 1e-3
    logged: list = []
    res = solve(p, log=logged.append)
    assert res.converged, res.message
    # the log counts on through both runs; the result's records are the second run's
    assert [r.iteration for r in logged] == list(range(1, len(logged) + 1))
    assert res.iterations == logged[len(once.iterations) :]
    assert res.cost == pytest.approx(673832.496, rel=1e-6)
    assert "started again (second_start) from the quintic start: iteration limit" in res.message
    assert "this is the result of gravity compensation at q0" in res.message
    assert res.bound_violation == 0.0


def test_bounds_that_the_free_optimum_keeps_inside_converge_from_the_widened_start():
    """A 4-joint chain of `benchmarks/slsqp_check.py` (`tests/data/loose_bounds_chain.urdf`,
    RK4): with bounds of +-1e4 the solve converges; with bounds three times that
    optimum's peak torques, which it keeps inside, the quintic start (gapped: holding q0
    needs 144 N m on j1, the bound is 102) stalls 6.8 from the goal and gravity
    compensation 13.6. The optimum with the bounds widened to ten times the quintic's
    torques, clipped, converges to the free optimum: the same energy to 1e-8."""
    robot = load_robot(str(Path(__file__).parent / "data" / "loose_bounds_chain.urdf"))
    q0 = [-1.1283923818864503, -1.6983922864625833, 1.1529583824163803, 0.20556706006397635]
    q_end = [-1.1879624903548889, 1.791372983864964, -0.7170612345960659, -0.023886019690544213]
    free = solve(
        make_problem(robot, q0, q_end, 0.82, dt=0.02, u_min=-1e4, u_max=1e4, integrator="rk4")
    )
    assert free.converged
    u_max = 3.0 * np.abs(free.u).max(axis=0)
    p = make_problem(robot, q0, q_end, 0.82, dt=0.02, u_min=-u_max, u_max=u_max, integrator="rk4")
    res = solve(p)
    assert res.converged, res.message
    assert res.cost == pytest.approx(free.cost, rel=1e-8)
    assert "this is the result of the optimum with widened bounds, clipped" in res.message
    assert res.bound_violation == 0.0


def test_a_transfer_that_barely_moves_has_the_optimum_of_one_that_does_not_move():
    """A move of 1e-9 rad is, to the tolerance, the hold problem (q_end = q0): the same
    optimum. Its joint scales were the move itself (1e-9 where the hold got 1), so its
    terminal metric was 1e18 times stiffer, the steps vanished and the solve reported
    ``converged`` at the start (L = 14947.98, dual residual 8e3) where the hold problem
    finds a path 5 % cheaper. Both are now measured against the robot (`MOVE_FLOOR`)."""
    ur5 = load_robot("ur5")
    q0 = np.array([0.0, -1.5, 1.5, 0.0, 0.0, 0.0])
    hold = solve(make_problem(ur5, q0, q0, 0.5, dt=0.01))
    p = make_problem(ur5, q0, q0 + 1e-9, 0.5, dt=0.01)
    tiny = solve(p)
    assert hold.status == tiny.status == Status.CONVERGED
    assert tiny.cost == pytest.approx(hold.cost, rel=1e-6)
    assert tiny.cost < 0.97 * p.cost(start.initial_trajectory(p)[1])


def test_joint_scales_are_continuous_in_the_move():
    """`joint_scales` of no move and of a move far below MOVE_FLOOR are the same floor:
    1e-3 rad for angles, 1e-3 of the robot's size for lengths."""
    from ddp_pin.problem import MOVE_FLOOR

    for name in ("ur5", "cartesian"):
        robot = load_robot(name)
        q0 = np.full(robot.nq, 0.3)
        scales = [make_problem(robot, q0, q0 + d, 0.5).joint_scales for d in (0.0, 1e-12)]
        unit = robot.length_scale if name == "cartesian" else 1.0
        assert np.array_equal(scales[0], scales[1])
        assert np.allclose(scales[0], MOVE_FLOOR * unit)
        moved = make_problem(robot, q0, q0 + 0.2, 0.5).joint_scales
        assert np.allclose(moved, 0.2)


def test_solve_time_counts_every_run_of_the_call(monkeypatch):
    """The result's solve_time was its own run's: the other starts and the position-space
    fallback after it did not count (a pendulum solve of 1.9 s wall time said 0.55 s)."""
    import time

    import ddp_pin.solver

    def slow_fallback(problem, options, result, *args):
        time.sleep(0.3)
        return result

    monkeypatch.setattr(ddp_pin.solver, "_position_space_fallback", slow_fallback)
    p = make_problem("ur5", [0, -1, 1, 0, 0, 0], [0.3, -1.3, 1.3, 0.3, 0.3, 0.3], 0.6)
    t = time.perf_counter()
    res = solve(p, SolverOptions(max_iter=3))
    wall = time.perf_counter() - t
    assert res.status is Status.ITERATION_LIMIT
    assert 0.3 <= res.solve_time <= wall
