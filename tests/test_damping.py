"""Viscous joint damping in the dynamics (`TransferProblem.damping`, `DiscreteModel`).

Checked against what does not share the code: the least-norm closed form of the
Cartesian arm (linear with damping too), Pinocchio's crba and gravity, a result file read
back, the CLI, and the closed-loop plant. The kernels and Jacobians with damping are in
`tests/test_aba_derivatives.py`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import ProblemError, load_robot, make_problem, solve
from ddp_pin.cli import main
from ddp_pin.regulator import design_regulator
from ddp_pin.result import load_result
from ddp_pin.simulate import simulate_closed_loop
from ddp_pin.start import initial_trajectory

CART_Q0, CART_QF = [0.1, 0.1, 0.1], [0.5, 0.4, 0.3]


def _least_norm_cartesian(robot, damping, q0, qf, T, N):
    """The exact minimum of 1/2 |u|^2 s.t. x_N = x_end on the damped Cartesian arm.

    Its mass matrix and gravity are constant (Pinocchio's crba and gravity at q0), so
    semi-implicit Euler with implicit damping, ``(M + T D) (v+ - v) = T (u - g - D v)``,
    ``q+ = q + T v+``, is affine: x_N = Phi x0 + G u + h, solved by least norm.
    """
    m = robot.model
    data = m.createData()
    M = pin.crba(m, data, np.asarray(q0, float))
    g = pin.computeGeneralizedGravity(m, data, np.asarray(q0, float))
    n, D = m.nv, np.diag(damping)
    Ainv = np.linalg.inv(M + T * D)
    Av = np.eye(n) - T * Ainv @ D  # v+ = Av v + T Ainv (u - g)
    A = np.block([[np.eye(n), T * Av], [np.zeros((n, n)), Av]])
    Bv = T * Ainv
    B = np.vstack([T * Bv, Bv])
    x = np.concatenate([q0, np.zeros(n)])
    G = np.zeros((2 * n, N * n))
    for k in range(N):
        x = A @ x - B @ g
        G = A @ G
        G[:, k * n : (k + 1) * n] += B
    target = np.concatenate([qf, np.zeros(n)])
    u = G.T @ np.linalg.solve(G @ G.T, target - x)
    return 0.5 * float(u @ u)


def test_the_damped_cartesian_arm_reaches_its_closed_form_optimum():
    robot = load_robot("cartesian")
    damping = np.array([20.0, 40.0, 80.0])  # N s/m on masses of tens of kg: tau 0.1-1 s
    p = make_problem(
        robot, CART_Q0, CART_QF, 0.5, integrator="semi-implicit", u_min=-1e4, u_max=1e4
    )
    damped = p.with_(damping=damping)
    res, free = solve(damped), solve(p)
    assert res.converged and free.converged
    L = _least_norm_cartesian(robot, damping, CART_Q0, CART_QF, p.dt, p.N)
    assert res.cost == pytest.approx(L, rel=1e-8)
    assert res.cost > 1.05 * free.cost  # the damping takes energy
    # the states are the damped model's rollout of the torques
    xs = damped.model.rollout(damped.x0, res.u)
    assert np.abs(xs - res.x).max() < 1e-9


def test_damping_setting_is_checked_and_resolved():
    xarm = load_robot("xarm7")
    q0, qf = np.zeros(7), np.full(7, 0.2)
    p = make_problem(xarm, q0, qf, 1.0, integrator="semi-implicit", damping="urdf")
    assert np.array_equal(p.damping, np.asarray(xarm.model.damping))
    assert make_problem("ur5", np.zeros(6), np.full(6, 0.1), 0.5, damping="urdf").damping is None
    for bad, match in (
        ("yes", r"damping = 'yes': give 'urdf', one value per joint, or None"),
        ([1.0, 2.0], r"need 7 finite values >= 0 .* one per joint of joint1"),
        ([-1.0] * 7, r"need 7 finite values >= 0"),
        ([np.nan] * 7, r"need 7 finite values >= 0"),
    ):
        with pytest.raises(ProblemError, match=match):
            make_problem(xarm, q0, qf, 1.0, damping=bad)
    # RK4 takes damping explicitly: xArm7's wrist (70 us) is refused at 10 ms, with the dt
    # (6.8e-05 s at the ends; 6.72e-05 s where the seeded samples put the arm)
    with pytest.raises(ProblemError, match=r"time constant of 6.\d+e-05 s.*dt <= 0.0001[67]"):
        make_problem(xarm, q0, qf, 1.0, integrator="rk4", damping="urdf")
    ok = make_problem("ma23", [0.1] * 3, [0.5] * 3, 0.4, integrator="rk4", damping=[1.0] * 3)
    assert ok.damping.tolist() == [1.0] * 3
    with pytest.raises(ProblemError, match=r"method='paper' solves the paper's model"):
        solve(ok, method="paper")


def test_a_damped_start_is_gap_free_and_a_damped_result_reads_back(tmp_path):
    # the inverse dynamics of the start carries the damping torque: its own rollout is the
    # quintic, ending at the goal
    p = make_problem(
        "ma23", [0.1] * 3, [0.5] * 3, 0.4, integrator="semi-implicit", damping=[2.0, 5.0, 1.0]
    )
    xs, us = initial_trajectory(p)
    assert np.abs(p.model.rollout(p.x0, us) - xs).max() < 1e-10
    res = solve(p)
    assert res.converged
    back = load_result(res.save(tmp_path / "r.json"))
    assert back.problem.damping.tolist() == [2.0, 5.0, 1.0]
    assert back.cost == res.cost and np.array_equal(back.u, res.u)


def test_xarm7_with_its_urdf_damping_converges_without_whipping_its_wrist():
    """Without damping the least-energy path of this transfer (benchmarks/arms.py's
    xArm7 transfer 0 in 1 s) whips joint 7 at hundreds of rad/s through semi-implicit
    Euler's error; the URDF's damping makes that cost what it costs the real joint."""
    rng = np.random.default_rng(11)
    xarm = load_robot("xarm7")
    lo, hi = xarm.lower_limit, xarm.upper_limit
    q0 = np.clip(rng.uniform(-0.5, 0.5, 7), lo, hi)
    qf = np.clip(q0 + rng.uniform(-0.5, 0.5, 7), lo, hi)
    p = make_problem(xarm, q0, qf, 1.0, integrator="semi-implicit", damping="urdf")
    res = solve(p)
    assert res.converged, res.message
    assert len(res.iterations) <= 60
    assert np.abs(res.v).max() < 10.0  # rad/s: no whip
    assert res.discretization_error < 0.5  # the path is resolved by the time step
    assert "friction" in res.message and "its damping is in them" in res.message


@pytest.mark.filterwarnings("ignore:designing a regulator on a result:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:the hold gains do not stabilise:RuntimeWarning")
def test_the_closed_loop_plant_has_the_damping():
    """The regulator of a damped transfer, on the nominal robot, follows its reference:
    the plant integrates the same damping (a plant without it would see the damping
    compensation of the torques as a push)."""
    p = make_problem(
        "ma23", [0.1] * 3, [0.5] * 3, 0.4, integrator="semi-implicit", damping=[20.0, 30.0, 10.0]
    )
    res = solve(p)
    assert res.converged
    reg = design_regulator(p, res)
    run = simulate_closed_loop(reg, p.robot, settle_time=0.2)
    # measured: 4.7e-3 rad (the semi-implicit model against the continuous plant); with the
    # plant's damping left out, 0.26
    assert np.abs(run.position_error).max() < 0.02
    # damping too stiff for RK4 at 20 substeps: more by default, refused when given
    stiff = p.with_(damping=[2e4, 2e4, 2e4])
    stiff_reg = design_regulator(stiff, solve(stiff))
    with pytest.raises(ProblemError, match=r"substeps = 20: .* give substeps >= \d+"):
        simulate_closed_loop(stiff_reg, p.robot, settle_time=0.0, substeps=20)
    run = simulate_closed_loop(stiff_reg, p.robot, settle_time=0.0)
    assert np.all(np.isfinite(run.x))


def test_cli_damping(capsys):
    argv = ["solve", "ma23", "--q0", "0.1", "0.1", "0.1", "--qf", "0.5", "0.5", "0.5"]
    argv += ["--duration", "0.4", "--integrator", "semi-implicit", "--quiet"]
    assert main([*argv, "--damping", "2", "5", "1"]) == 0
    assert "converged" in capsys.readouterr().out
    assert main([*argv, "--damping", "2", "x", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ddp-pin: error: --damping 2 x 1: give 'urdf'") and err.count("\n") == 1


_FOLDING = """<?xml version="1.0"?>
<robot name="planar"><link name="base"/>
<link name="l1"><inertial><mass value="1"/><origin xyz="0.25 0 0"/>
<inertia ixx="0.001" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="l2"><inertial><mass value="1"/><origin xyz="0.25 0 0"/>
<inertia ixx="0.001" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
<joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/>
<axis xyz="0 0 1"/><limit effort="50" velocity="5"/></joint></robot>"""


def test_rk4_damping_is_checked_where_the_path_may_fold_the_arm(tmp_path):
    """Session 22's audit: the check read the inertia at q0 and q_end only (dt = 2.08 time
    constants there); the elbow folds on the way (3.49 there, past RK4's limit), and the
    solve came back "converged" on a path RK4 cannot integrate (replayed at dt / 50, 2.3
    from the goal)."""
    from ddp_pin import load_robot

    path = tmp_path / "planar.urdf"
    path.write_text(_FOLDING)
    r = load_robot(path)
    th = np.pi - 0.8
    with pytest.raises(
        ProblemError, match=r"time constant of 0\.00286 s \(at q = \[[-0-9.]+, 3\.1416\]\)"
    ):
        make_problem(r, [0, th], [0.1, -th], 0.5, integrator="rk4", damping=[50.0, 0.0])
    make_problem(r, [0, th], [0.1, -th], 0.5, integrator="semi-implicit", damping=[50.0, 0.0])
    make_problem(r, [0, th], [0.1, -th], 0.5, dt=0.005, integrator="rk4", damping=[50.0, 0.0])
