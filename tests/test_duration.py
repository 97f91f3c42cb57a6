"""Minimum duration (issue 13 item 2) against the closed form of the Cartesian arm."""

import dataclasses
import json
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from ddp_pin import ProblemError, Status
from ddp_pin.cli import main
from ddp_pin.duration import min_duration, resample
from ddp_pin.problem import make_problem
from ddp_pin.solver import solve


def reach(N: int, a_hi: float, a_lo: float, T: float) -> float:
    """Farthest rest-to-rest move of ``q+ = q + T v, v+ = v + T a``, a_lo <= a <= a_hi, in N
    steps (explicit Euler, the paper's model).

    ``q_N - q_0 = T^2 sum_j a_j (N - 1 - j)`` and ``v_N = T sum_j a_j = 0``: a linear
    programme whose weights fall with j, so the optimum is bang-bang: a_hi on the first n
    steps, one switching step a_s, a_lo after. ``sum a = 0`` with ``a_lo <= a_s <= a_hi``
    gives ``n = floor(N r)``, ``r = -a_lo / (a_hi - a_lo)``, and
    ``a_s = -n a_hi - (N - 1 - n) a_lo``; then
    ``D = T^2 [a_hi (n (N-1) - n (n-1) / 2) + a_s (N - 1 - n) + a_lo (N-1-n)(N-2-n) / 2]``.
    """
    n = math.floor(N * (-a_lo) / (a_hi - a_lo))
    n = min(n, N - 1)
    a_s = -n * a_hi - (N - 1 - n) * a_lo
    return T**2 * (
        a_hi * (n * (N - 1) - n * (n - 1) / 2)
        + a_s * (N - 1 - n)
        + a_lo * (N - 1 - n) * (N - 2 - n) / 2
    )


def reach_lp(N: int, a_hi: float, a_lo: float, T: float) -> float:
    """The same by scipy's linprog, to check the closed form."""
    w = np.arange(N - 1, -1, -1.0)
    out = linprog(-w, A_eq=np.ones((1, N)), b_eq=[0.0], bounds=[(a_lo, a_hi)] * N)
    return -out.fun * T**2


@pytest.mark.parametrize("a_hi, a_lo", [(12.5, -12.5), (15.19, -34.81), (34.81, -15.19)])
@pytest.mark.parametrize("N", [1, 2, 3, 7, 36, 39, 40])
def test_closed_form_reach_equals_the_linear_programme(N, a_hi, a_lo):
    assert reach(N, a_hi, a_lo, 0.01) == pytest.approx(
        reach_lp(N, a_hi, a_lo, 0.01), rel=1e-9, abs=1e-15
    )


def closed_form_N(robot, q0, q_end, u_min, u_max, T):
    """Smallest N at which every axis of the (decoupled, constant-inertia) Cartesian arm
    reaches its goal from rest to rest: each axis alone, toward its goal."""
    m = robot.model
    data = m.createData()
    D = pin.crba(m, data, np.asarray(q0, float))
    assert np.allclose(D, np.diag(np.diag(D)))  # decoupled axes
    g = pin.computeGeneralizedGravity(m, data, np.asarray(q0, float))
    N_axes = []
    for i, d in enumerate(np.asarray(q_end, float) - np.asarray(q0, float)):
        if d == 0:
            continue
        up, down = (u_max[i] - g[i]) / D[i, i], (u_min[i] - g[i]) / D[i, i]
        a_hi, a_lo = (up, down) if d > 0 else (-down, -up)
        N = 1
        while reach(N, a_hi, a_lo, T) < abs(d):
            N += 1
        N_axes.append(N)
    return max(N_axes)


MOVES = {
    "x": ([0.2, 0.1, 0.1], [0.8, 0.1, 0.1]),
    "y": ([0.2, 0.1, 0.1], [0.2, 0.7, 0.1]),
    "z-up": ([0.2, 0.1, 0.1], [0.2, 0.1, 0.9]),  # against gravity: accelerates slowly
    "z-down": ([0.2, 0.1, 0.9], [0.2, 0.1, 0.1]),  # with gravity: brakes slowly
    "three-axis": ([0.1, 0.1, 0.1], [0.5, 0.5, 0.5]),
}


@pytest.mark.parametrize("move", MOVES, ids=MOVES)
def test_min_duration_equals_the_bang_bang_bound(cartesian, move):
    """The Cartesian arm with explicit Euler: t_min is the closed form's, to the period, and
    certified on both sides (the solve at t_min - dt is infeasible, with its evidence)."""
    q0, q_end = MOVES[move]
    out = min_duration(cartesian, q0, q_end, 0.01)
    lo, hi = -cartesian.effort_limit, cartesian.effort_limit
    assert out.N_min == closed_form_N(cartesian, q0, q_end, lo, hi, 0.01), out.message
    assert out.t_min == pytest.approx(out.N_min * 0.01)
    assert out.certified, out.message
    assert out.result.status is Status.CONVERGED
    assert out.below.status is Status.INFEASIBLE
    assert out.below.terminal_error > 1e-4
    assert f"t_min = {out.t_min:.6g} s" in out.message


def test_asymmetric_bounds_change_t_min(cartesian):
    """A weaker push than pull on x: the bound uses both, as the closed form does."""
    q0, q_end = [0.2, 0.1, 0.1], [0.8, 0.1, 0.1]
    u_min, u_max = np.array([-100.0] * 3), np.array([40.0, 100.0, 100.0])
    out = min_duration(cartesian, q0, q_end, 0.01, u_min=u_min, u_max=u_max)
    assert out.certified, out.message
    assert out.N_min == closed_form_N(cartesian, q0, q_end, u_min, u_max, 0.01)


def test_resample_keeps_a_constant_and_the_shape():
    us = np.tile([1.0, -2.0], (7, 1))
    assert np.allclose(resample(us, 13), np.tile([1.0, -2.0], (13, 1)))
    ramp = np.linspace(0, 1, 10)[:, None]
    out = resample(ramp, 20)
    assert out.shape == (20, 1) and np.all(np.diff(out[:, 0]) >= 0)


def test_min_duration_refuses_a_duration(cartesian):
    with pytest.raises(ProblemError, match="do not give one"):
        min_duration(cartesian, [0.1] * 3, [0.5] * 3, 0.01, duration=0.4)


def test_cli_min_duration(tmp_path, capsys):
    out = tmp_path / "tmin.json"
    code = main(
        [
            "min-duration",
            "cartesian",
            "--q0",
            "0.1",
            "0.1",
            "0.1",
            "--qf",
            "0.5",
            "0.5",
            "0.5",
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    assert text[-1].startswith("t_min = 0.36 s") and "solves in" in text[-1]
    d = json.loads(out.read_text())
    assert d["t_min"] == pytest.approx(0.36) and d["certified"] is True
    assert d["below"]["status"] == "infeasible" and d["result"]["status"] == "converged"


def quintic_upper_bound(robot, q0, q_end, u_min, u_max, dt):
    """Shortest duration [s] at which the rest-to-rest quintic along the straight joint-space
    path needs torques inside the bounds (inverse dynamics by pin.rnea on a fine grid,
    bisection on the duration): a feasible motion, so an upper bound on t_min."""
    m = robot.model
    data = m.createData()
    q0, q_end = np.asarray(q0, float), np.asarray(q_end, float)
    dq = q_end - q0
    s = np.linspace(0.0, 1.0, 401)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = 30 * s**2 - 60 * s**3 + 30 * s**4
    ddp = 60 * s - 180 * s**2 + 120 * s**3

    def ok(T):
        for k in range(s.size):
            tau = pin.rnea(m, data, q0 + p[k] * dq, dp[k] * dq / T, ddp[k] * dq / T**2)
            if np.any(tau > u_max) or np.any(tau < u_min):
                return False
        return True

    lo, hi = dt, 1.0
    while not ok(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


@pytest.mark.parametrize(
    ("name", "q0", "q_end"),
    [
        ("ma23", [0.1] * 3, [0.5] * 3),
        ("ma23", [0.1, 0.2, 0.3], [-0.5, 0.8, -0.2]),
        ("ur5", [0, -1.5, 1.5, 0, 0, 0], [0.5, -1.0, 1.0, 0.5, 0.5, 0.5]),
    ],
    ids=["ma23-small", "ma23-mixed", "ur5"],
)
def test_min_duration_is_below_the_time_scaled_quintic(name, q0, q_end):
    """On revolute arms: t_min cannot exceed the time-scaled straight-line quintic that the
    bounds allow (a feasible motion, in continuous time: one period of slack for the
    semi-implicit discretisation)."""
    from ddp_pin import load_robot

    robot = load_robot(name)
    out = min_duration(robot, q0, q_end, 0.01, integrator="semi-implicit")
    assert out.certified, out.message
    bound = quintic_upper_bound(robot, q0, q_end, -robot.effort_limit, robot.effort_limit, 0.01)
    assert out.t_min <= bound + 0.01, (out.t_min, bound)


def test_a_stalled_solve_does_not_stop_the_search_for_shorter_durations(ma23):
    """Only an infeasible verdict bounds the search from below. On this MA23 move at
    +-60 N m a solve at 0.64 s stalls though 0.45 s converges (an audit; the downward
    search stopped at the stall and reported 0.65 s); the search now looks past it, and an
    answer it cannot certify says it is an upper bound."""
    q0, q_end = [-0.708, -1.399, 1.265], [-0.482, 1.915, 0.36]
    bounds = dict(u_min=-60.0, u_max=60.0)
    out = min_duration(ma23, q0, q_end, 0.01, **bounds)
    assert out.t_min <= 0.5, out.message
    from ddp_pin.duration import reaches_goal

    at_t_min = solve(make_problem(ma23, q0, q_end, out.t_min, **bounds))
    assert reaches_goal(at_t_min, 1e-8), at_t_min.message  # feasible, if not optimal
    if not out.certified:
        assert "at most" in out.message and "a shorter duration may be feasible" in out.message


_LIMIT_R = 'lower="-3" upper="3" effort="{}" velocity="5"'
_LIMIT_P = 'lower="-0.5" upper="0.5" effort="200" velocity="2"'
_LINK = (
    '<link name="{0}"><inertial><origin xyz="0 0 0.25"/><mass value="1.0"/>'
    '<inertia ixx="0.02" iyy="0.02" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>'
)
_JOINT = (
    '<joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/>'
    '<origin xyz="0 0 0.5"/><axis xyz="{4}"/><limit {5}/></joint>'
)
_RPR = (
    '<?xml version="1.0"?><robot name="rpr"><link name="base"/>'
    + _JOINT.format("j1", "revolute", "base", "l1", "0 0 1", _LIMIT_R.format(100))
    + _LINK.format("l1")
    + _JOINT.format("j2", "prismatic", "l1", "l2", "1 0 0", _LIMIT_P)
    + _LINK.format("l2")
    + _JOINT.format("j3", "revolute", "l2", "l3", "0 1 0", _LIMIT_R.format(50))
    + _LINK.format("l3")
    + "</robot>"
)


def test_a_solve_cut_short_at_the_goal_proves_its_duration_feasible(tmp_path):
    """Session 14's audit: an R-P-R arm, 1 rad, 0.3 m, 0.5 rad in 6 periods of 20 ms.
    The solve there ends at the iteration limit with torques that reach the goal to 2e-10
    inside the bounds, and the search threw it away ("NOT certified", 0.14 s). A
    feasible transfer needs no least energy: 0.12 s is t_min, certified by 0.1 s."""
    from ddp_pin import load_robot
    from ddp_pin.duration import reaches_goal

    path = tmp_path / "rpr.urdf"
    path.write_text(_RPR)
    robot = load_robot(path)
    found = min_duration(robot, [0.0, 0.0, 0.0], [1.0, 0.3, 0.5], dt=0.02)
    assert found.certified and found.N_min == 6, found.message
    assert found.below is not None and found.below.status is Status.INFEASIBLE
    res = found.result
    assert res is not None and reaches_goal(res, 1e-8)
    p = res.problem
    xs = p.model.rollout(p.x0, res.u)
    assert np.abs(p.model.state_difference(p.x_end, xs[-1])).max() <= 1e-8
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    if res.status is not Status.CONVERGED:
        assert "feasible, their energy not a minimum" in found.message
        assert "had reached the goal: the transfer is feasible" in res.message
    # torques that miss the goal prove nothing
    off = dataclasses.replace(res, u=res.u * 0.9, status=Status.ITERATION_LIMIT)
    assert not reaches_goal(off, 1e-8)


@pytest.mark.parametrize(
    "value, shown",
    [(math.inf, "inf s"), (math.nan, "nan s"), (0.005, "0.005 s"), ("1", "'1'"), (True, "True")],
)
def test_a_bad_max_duration_is_one_clear_line(cartesian, value, shown):
    """An audit found ``inf`` told 'must be >= dt' (it is) and a string a TypeError."""
    with pytest.raises(ProblemError) as info:
        min_duration(cartesian, [0.1] * 3, [0.5] * 3, max_duration=value)
    assert str(info.value) == (
        f"max_duration = {shown}: need a finite number of seconds >= dt = 0.01 s"
    )


def test_cli_bad_max_duration_before_the_header(capsys):
    args = ["min-duration", "cartesian", "--q0", "0.1", "0.1", "0.1", "--qf", "0.5", "0.5", "0.5"]
    assert main([*args, "--max-duration", "inf"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == (
        "ddp-pin: error: max_duration = inf s: need a finite number of seconds >= dt = 0.01 s\n"
    )


_PENDULUM = """<?xml version="1.0"?>
<robot name="one"><link name="base"/>
<link name="l1"><inertial><origin xyz="0 0 0.25"/><mass value="1.0"/>
<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="5"/></joint>
</robot>"""


def test_a_search_that_comes_no_nearer_the_goal_stops(tmp_path):
    """Session 22's audit: a pendulum whose goal needs 1.18 N m against gravity, +-0.1 N m
    allowed. At dt = 0.01 the search doubled N to 12041 periods (100 times its estimate)
    and ran for 49 minutes; it now stops once the duration has grown 4 times with no
    solve nearer the goal (infeasible verdicts among them), and says so: at 42 s, in 3
    minutes. At dt = 0.05, here, at 14 s in 5 s."""
    from ddp_pin import load_robot
    from ddp_pin.duration import NO_NEARER_SPAN

    path = tmp_path / "one.urdf"
    path.write_text(_PENDULUM)
    found = min_duration(load_robot(path), [0.0], [0.5], dt=0.05, u_min=-0.1, u_max=0.1)
    assert math.isnan(found.t_min) and not found.certified and found.result is None
    assert "the search stopped at" in found.message and "not a proof" in found.message
    assert all(s.status == "infeasible" for s in found.solves[-3:])
    errors = [s.terminal_error for s in found.solves]
    last = found.solves[-1].N
    best_at = next(s.N for s in found.solves if s.terminal_error == min(errors))
    assert last >= NO_NEARER_SPAN * best_at and last < 120.0 / 0.05 / 4


_HANGING = """<?xml version="1.0"?>
<robot name="hanging"><link name="base"/>
<joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>
<origin xyz="0 0 1.0"/><axis xyz="0 1 0"/>
<limit lower="-2.5" upper="2.5" effort="3.0" velocity="8.0"/></joint>
<link name="arm"><inertial><origin xyz="0 0 -0.5"/><mass value="1.0"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
</robot>"""


def test_the_search_does_not_give_up_before_the_transfers_own_time_scale(tmp_path):
    """An audit's pendulum cannot be held at q0 (4.6 N m against +-3): `lower_estimate` is
    inf, the search started at N = 1 and its early stop gave up at 0.04 s, though 0.7 s
    converges; "max_duration searches on" did not either. The early stop now waits for
    NO_NEARER_SPAN times `free_time_scale`, and a max_duration given turns it off."""
    from ddp_pin import load_robot
    from ddp_pin.duration import NO_NEARER_SPAN, free_time_scale, lower_estimate

    path = tmp_path / "hanging.urdf"
    path.write_text(_HANGING)
    r = load_robot(path)
    q0, qe = r.q_from_angles(np.array([1.2])), r.q_from_angles(np.array([-1.2]))
    assert math.isinf(lower_estimate(r, q0, qe, np.array([-3.0]), np.array([3.0])))
    scale = free_time_scale(r, q0, qe, np.array([-3.0]), np.array([3.0]))
    assert 0.1 < scale < 10.0
    found = min_duration(r, [1.2], [-1.2], dt=0.01)
    assert math.isfinite(found.t_min) and found.certified
    assert solve(make_problem(r, [1.2], [-1.2], found.t_min)).converged
    given = min_duration(r, [1.2], [-1.2], dt=0.01, max_duration=3.0)
    assert given.t_min == found.t_min
    assert NO_NEARER_SPAN * scale > 0.04


def test_no_verdict_at_the_longest_duration_is_not_called_infeasible(tmp_path):
    """An audit: one solve at N_max cut short 7.6e-4 from the goal was reported "no
    feasible duration up to 4 s"; more iterations converge there. Without an infeasible
    verdict the message now says nothing was shown feasible, and why that is no proof."""
    from ddp_pin.solver import SolverOptions

    found = min_duration(
        "cartesian", [0.1] * 3, [0.5] * 3, dt=0.01, max_duration=0.3,
        options=SolverOptions(max_iter=1),
    )  # fmt: skip
    assert math.isnan(found.t_min)
    assert found.solves[-1].status == "iteration limit"
    assert "no duration up to 0.3 s shown feasible" in found.message
    assert "not a proof of infeasibility" in found.message


def test_moving_ends_are_not_certified(cartesian):
    """With v0 = v_end = 2 m/s on one axis the feasible N are 9..12 and 52 on (an audit's
    exact LP): an infeasible t_min - dt proves nothing below it, so no certificate."""
    v = np.array([2.0, 0.0, 0.0])
    found = min_duration(cartesian, [0.5, 0.1, 0.1], [0.7, 0.1, 0.1], 0.01, v0=v, v_end=v)
    assert not found.certified and "v0 or v_end not zero" in found.message
    assert solve(
        make_problem(cartesian, [0.5, 0.1, 0.1], [0.7, 0.1, 0.1], 0.1, v0=v, v_end=v)
    ).converged
