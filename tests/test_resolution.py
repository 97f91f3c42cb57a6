"""`ddp_pin.check_resolution`: the same transfer solved again at a finer period."""

import numpy as np
import pytest

from ddp_pin import ProblemError, check_resolution, load_robot, make_problem, solve
from ddp_pin.resolution import ENERGY_CHANGE_MAX

# UR3, transfer 2 of `benchmarks/arms.py` (its wrist 3 whips at 237 rad/s under
# semi-implicit Euler at 10 ms: tests/test_solver.py)
UR3_Q0 = [1.109683, -0.714051, -0.753237, 0.447237, -0.481453, -0.128942]
UR3_Q1 = [0.884795, -1.114235, -0.584843, 0.155825, 0.006563, 0.045343]


def test_a_path_that_feeds_on_the_integrator_moves_when_the_period_is_halved():
    """Measured: at 5 ms the energy integral rises by 22 % (12.73 -> 15.49) and the path
    moves by 2.9 rad; under RK4 the same transfer changes by less than 0.1 %."""
    r = load_robot("ur3")
    semi = solve(make_problem(r, UR3_Q0, UR3_Q1, 0.6, dt=0.01, integrator="semi-implicit"))
    chk = check_resolution(semi)
    assert chk.fine.problem.dt == 0.005 and chk.fine.problem.N == 2 * semi.problem.N
    assert chk.fine.converged
    assert chk.energy_change > 2 * ENERGY_CHANGE_MAX and chk.path_difference > 1.0
    assert not chk.resolved and "NOT resolved" in chk.summary()
    rk4 = solve(make_problem(r, UR3_Q0, UR3_Q1, 0.6, dt=0.01, integrator="rk4"))
    good = check_resolution(rk4)
    assert good.resolved and abs(good.energy_change) < 1e-3, good.summary()


def test_the_cartesian_robot_is_resolved_at_half_the_period(cartesian):
    """The Cartesian arm is a double integrator: halving the period changes its optimal
    energy integral by O(T) only (measured 0.04 %), and the path by millimetres."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    chk = check_resolution(solve(p))
    assert chk.resolved, chk.summary()
    assert abs(chk.energy_change) < 0.01 and chk.path_difference < 0.01
    # the energy integral: L dt, in both
    assert chk.fine.cost * 0.005 == pytest.approx(chk.coarse.cost * 0.01, rel=0.01)


def test_another_integrator_at_the_same_period(cartesian):
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    chk = check_resolution(solve(p), refine=np.int64(1), integrator="rk4")  # numpy ints too
    assert chk.fine.problem.integrator == "rk4" and chk.fine.problem.dt == p.dt
    assert np.isfinite(chk.energy_change)


@pytest.mark.parametrize("refine", [0, 1.5, -2, True])
def test_bad_refinements_are_refused_by_name(cartesian, refine):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4))
    with pytest.raises(ProblemError, match="refine"):
        check_resolution(res, refine=refine)
    with pytest.raises(ProblemError, match="the same problem"):
        check_resolution(res, refine=1)


def test_cli_check_resolution(capsys):
    from ddp_pin.cli import main

    move = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5"]
    assert main(["solve", *move, "--duration", "0.4", "--quiet", "--check-resolution"]) == 0
    out = capsys.readouterr().out
    assert "check at dt = 5 ms (euler): converged" in out and ": resolved" in out
    # only `solve` has it: the other transfer commands refuse it, not ignore it
    with pytest.raises(SystemExit) as stop:
        main(["min-duration", *move, "--check-resolution"])
    assert stop.value.code == 2
    assert "unrecognized arguments: --check-resolution" in capsys.readouterr().err


def test_no_verdict_when_the_refined_solve_does_not_converge(cartesian):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4))
    chk = check_resolution(res, max_iter=2)
    assert not chk.fine.converged and not chk.resolved
    assert "no verdict: the refined solve did not converge (iteration limit)" in chk.summary()


def test_a_panda_transfer_is_resolved_from_the_default_start():
    """Four Panda joints in 0.6 s (notebook 03): from the quintic the refined solve
    converges (26 iterations, the energy within 0.1 %); from the first result's torques,
    rolled out at 5 ms, it stalled 1.2 from the goal."""
    panda = load_robot(
        "panda",
        joints=["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4"],
        locked_configuration={"panda_joint6": 1.57},
    )
    p = make_problem(panda, [0.0, -0.3, 0.0, -2.0], [0.6, 0.2, 0.3, -1.5], 0.6)
    chk = check_resolution(solve(p))
    assert chk.resolved and abs(chk.energy_change) < 0.01, chk.summary()


def test_a_paper_method_result_is_refused_by_name(cartesian, capsys):
    from ddp_pin.cli import main

    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    with pytest.raises(ProblemError, match="method is 'paper'"):
        check_resolution(solve(p, method="paper"))
    move = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5"]
    args = ["solve", *move, "--duration", "0.4", "--method", "paper", "--check-resolution"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--check-resolution compares solves of the default method" in err
    assert "Traceback" not in err


def test_the_path_difference_of_a_continuous_joint_is_an_angle():
    """double_pendulum_continuous: each joint a (cos, sin) pair. The path difference is
    measured in the tangent space, as an angle (checked against the two paths' angles)."""
    r = load_robot("double_pendulum_continuous")
    q0 = np.array([np.cos(0.3), np.sin(0.3), np.cos(-0.2), np.sin(-0.2)])
    q1 = np.array([np.cos(1.3), np.sin(1.3), np.cos(0.5), np.sin(0.5)])
    p = make_problem(r, q0, q1, 1.0, integrator="semi-implicit", u_min=-50, u_max=50)
    chk = check_resolution(solve(p))
    assert chk.coarse.converged and chk.fine.converged

    def angles(x):
        return np.arctan2(x[:, [1, 3]], x[:, [0, 2]])

    gap = angles(chk.fine.x[::2]) - angles(chk.coarse.x)
    gap = (gap + np.pi) % (2 * np.pi) - np.pi
    assert chk.path_difference == pytest.approx(np.abs(gap).max(), rel=1e-9)
