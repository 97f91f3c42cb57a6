"""Metamorphic tests: pairs of problems whose answers must agree, or relate exactly.

No oracle is needed: the same transfer written another way (a URDF rewritten, a joint
locked instead of fixed, masses or units scaled, time reversed, a mirror image, a goal a
turn away, the CLI instead of the API) must give the same path and energy, or energies
in a known ratio. Each docstring states the relation and the agreement measured when the
test was written (on this machine); the tolerances are those with a margin of about
10-100x, not loose. The URDFs of `tests/data/meta_*.urdf` are the hand-written variants.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import Status, check_resolution, load_result, load_robot, make_problem, solve

DATA = Path(__file__).parent / "data"
Q0 = np.array([0.1, 0.2, 0.3])
QE = np.array([0.5, -0.1, 0.6])


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


@pytest.fixture(scope="module")
def ma23_ref():
    """The MA23 reference transfer (converged in 11 iterations, L = 33833.93)."""
    r = solve(make_problem(load_robot("ma23"), Q0, QE, 0.4))
    assert r.converged
    return r


def _ma23_scaled(sm: float, sl: float, effort: float) -> str:
    """MA23 (no visuals) with masses x sm, lengths x sl, inertias x sm sl^2, efforts x sm sl."""

    def f(v: float) -> str:
        return repr(float(v))

    def link(name, m, com, inertia):
        c = " ".join(f(sl * x) for x in com)
        i = [f(sm * sl * sl * x) for x in inertia]
        return (
            f'<link name="{name}"><inertial><origin xyz="{c}" rpy="0 0 0"/>'
            f'<mass value="{f(sm * m)}"/><inertia ixx="{i[0]}" ixy="0" ixz="0" iyy="{i[1]}" '
            f'iyz="0" izz="{i[2]}"/></inertial></link>'
        )

    def joint(name, parent, child, xyz, axis, lo, hi):
        o = " ".join(f(sl * x) for x in xyz)
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{o}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="{lo}" upper="{hi}" effort="{f(effort * sm * sl)}" velocity="3.0"/>'
            "</joint>"
        )

    parts = [
        '<robot name="ma23_scaled">',
        '<link name="base"/>',
        joint("shoulder_azimuth", "base", "turret", (0, 0, 0.8), "0 0 1", -3.0, 3.0),
        link("turret", 6.0, (0, 0, 0.125), (0.04625, 0.04625, 0.03)),
        joint("shoulder_elevation", "turret", "upper_arm", (0, 0, 0.25), "0 -1 0", -2.0, 2.0),
        link("upper_arm", 6.0, (0.225, 0, 0), (0.006075, 0.1042875, 0.1042875)),
        joint("elbow", "upper_arm", "forearm", (0.45, 0, 0), "0 -1 0", -2.5, 2.5),
        link("forearm", 4.0, (0.225, 0, 0), (0.00245, 0.068725, 0.068725)),
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


# --------------------------------------------------------------------------- continuous


def test_continuous_goal_a_turn_away_is_the_same_transfer():
    """A continuous joint's goal q_end + 2 pi k (k = 1, -1, 2) and a start q0 + 2 pi are
    the same transfer as q_end (the problem holds Pinocchio's (cos, sin)): the same L
    and torques. Measured: L equal to 1e-14 relative, torques to 1e-9 N m."""
    r = load_robot("double_pendulum_continuous")
    kw = dict(u_min=-50, u_max=50)
    ref = solve(make_problem(r, [0.1, 0.2], [0.6, 0.9], 0.5, **kw))
    assert ref.converged
    turn = 2 * np.pi
    for q0, qe in [
        ([0.1, 0.2], [0.6 + turn, 0.9]),
        ([0.1, 0.2], [0.6 - turn, 0.9 + turn]),
        ([0.1, 0.2], [0.6 + 2 * turn, 0.9]),
        ([0.1 + turn, 0.2], [0.6, 0.9]),
    ]:
        res = solve(make_problem(r, q0, qe, 0.5, **kw))
        assert res.converged
        assert rel(res.cost, ref.cost) < 1e-12
        assert np.abs(res.u - ref.u).max() < 1e-7


def test_continuous_joint_across_pi_takes_the_short_way():
    """A continuous azimuth from 2.9 to -2.9 rad (through pi), with start and end
    velocities, equals the revolute azimuth (limits widened to +-10) from 2.9 to
    2.9 + 0.483 (the short way), under all three integrators; and -3.1 -> 3.1 the
    other way (-3.1 - 0.083). Measured: L to 4e-11 relative (RK4; the Euler steps
    1e-15), torques to 3.4e-9."""
    cont = load_robot(str(DATA / "meta_ma23_continuous_azimuth.urdf"))
    wide = load_robot(str(DATA / "meta_ma23_wide_azimuth.urdf"))
    for integrator in ("euler", "semi-implicit", "rk4"):
        for a0, ae, v0, ve in [(2.9, -2.9, 1.0, -0.5), (-3.1, 3.1, -2.0, 3.0)]:
            kw = dict(integrator=integrator, v0=[v0, 0, 0], v_end=[ve, 0, 0.5])
            a = solve(make_problem(cont, [a0, 0.2, 0.3], [ae, -0.1, 0.6], 0.4, **kw))
            short = (ae - a0 + np.pi) % (2 * np.pi) - np.pi
            b = solve(make_problem(wide, [a0, 0.2, 0.3], [a0 + short, -0.1, 0.6], 0.4, **kw))
            assert a.converged and b.converged
            assert rel(a.cost, b.cost) < 1e-9
            assert np.abs(a.u - b.u).max() < 1e-6


# --------------------------------------------------------------------------- URDF rewrites


@pytest.mark.parametrize(
    "urdf",
    [
        "meta_ma23_extra_links.urdf",
        "meta_ma23_renamed.urdf",
        "meta_ma23_shuffled.urdf",
        "meta_ma23_split_link.urdf",
    ],
)
def test_rewritten_urdf_gives_the_same_answer(urdf, ma23_ref):
    """MA23 rewritten (massless links on fixed joints, every name changed, its elements
    in another order in the file, the upper arm split in two halves welded by a rotated
    fixed joint) is the same robot: the same L and torques. Measured: L identical (the
    split link: 3.4e-16 relative), torques to 1.1e-12 N m."""
    res = solve(make_problem(load_robot(str(DATA / urdf)), Q0, QE, 0.4))
    assert res.converged
    assert rel(res.cost, ma23_ref.cost) < 1e-12
    assert np.abs(res.u - ma23_ref.u).max() < 1e-9
    assert np.abs(res.x - ma23_ref.x).max() < 1e-10


def test_branch_order_in_the_file_does_not_change_the_answer():
    """A turret carrying two arms, its branches written in either order in the file: the
    same joint order and the same answer. Measured: identical."""
    a = load_robot(str(DATA / "meta_branched_lr.urdf"))
    b = load_robot(str(DATA / "meta_branched_rl.urdf"))
    q0 = {"azimuth": 0.1, "left": 0.2, "left_elbow": -0.3, "right": 0.1}
    qe = {"azimuth": 0.6, "left": 0.5, "left_elbow": 0.2, "right": -0.3}

    def vec(robot, d):
        return [d[j] for j in robot.joint_names]

    ra = solve(make_problem(a, vec(a, q0), vec(a, qe), 0.5))
    rb = solve(make_problem(b, vec(b, q0), vec(b, qe), 0.5))
    assert ra.converged and rb.converged
    perm = [b.joint_names.index(j) for j in a.joint_names]
    assert rel(ra.cost, rb.cost) < 1e-12
    assert np.abs(ra.u - rb.u[:, perm]).max() < 1e-9


def test_reversed_axis_and_moved_zero(ma23_ref):
    """The elevation axis reversed (+y instead of -y) with q_elevation -> -q_elevation
    gives torques u_elevation -> -u_elevation; the elbow's zero moved by 0.4 rad (origin
    pitched, limits shifted) with q_elbow -> q_elbow - 0.4 gives the same torques.
    Measured: L to 4e-16 relative, torques to 7e-13."""
    flip = load_robot(str(DATA / "meta_ma23_elevation_flipped.urdf"))
    m = np.array([1.0, -1.0, 1.0])
    a = solve(make_problem(flip, Q0 * m, QE * m, 0.4))
    assert a.converged and rel(a.cost, ma23_ref.cost) < 1e-12
    assert np.abs(a.u * m - ma23_ref.u).max() < 1e-9
    off = load_robot(str(DATA / "meta_ma23_elbow_offset.urdf"))
    d = np.array([0.0, 0.0, 0.4])
    b = solve(make_problem(off, Q0 - d, QE - d, 0.4))
    assert b.converged and rel(b.cost, ma23_ref.cost) < 1e-12
    assert np.abs(b.u - ma23_ref.u).max() < 1e-9


def test_mounted_and_yawed_base():
    """A chain mounted on a world link by a fixed joint (translated, turned 0.7 rad about
    the vertical, the axis of gravity) moves as the chain itself. Measured: L to 1.4e-15
    relative, torques to 4e-12."""
    a = solve(make_problem(load_robot(str(DATA / "tight_chain.urdf")), Q0, [0.4, -0.2, 0.5], 0.5))
    b = solve(
        make_problem(
            load_robot(str(DATA / "meta_tight_chain_mounted.urdf")), Q0, [0.4, -0.2, 0.5], 0.5
        )
    )
    assert a.converged and b.converged
    assert rel(a.cost, b.cost) < 1e-12
    assert np.abs(a.u - b.u).max() < 1e-8


def test_payload_edit_equals_urdf_point_mass():
    """`Robot.with_payload(2, "tool")` equals a URDF with a 2 kg point mass on the tool
    link. Measured: identical."""
    a = solve(make_problem(load_robot("ma23").with_payload(2.0, "tool"), Q0, QE, 0.4))
    b = solve(make_problem(load_robot(str(DATA / "meta_ma23_payload.urdf")), Q0, QE, 0.4))
    assert a.converged and b.converged
    assert rel(a.cost, b.cost) < 1e-12
    assert np.abs(a.u - b.u).max() < 1e-9


# --------------------------------------------------------------------------- locked joints


def test_locked_joint_equals_fixed_joint():
    """MA23 with `joints=` leaving out the elevation, locked at 0.3 rad, equals the URDF
    whose elevation is a fixed joint at 0.3 rad. Measured: L to 1.3e-16 relative,
    torques to 1e-13."""
    locked = load_robot(
        "ma23",
        joints=["shoulder_azimuth", "elbow"],
        locked_configuration={"shoulder_elevation": 0.3},
    )
    fixed = load_robot(str(DATA / "meta_ma23_elevation_fixed.urdf"))
    assert locked.joint_names == fixed.joint_names
    a = solve(make_problem(locked, [0.1, 0.1], [0.5, 0.5], 0.4))
    b = solve(make_problem(fixed, [0.1, 0.1], [0.5, 0.5], 0.4))
    assert a.converged and b.converged
    assert rel(a.cost, b.cost) < 1e-12
    assert np.abs(a.u - b.u).max() < 1e-9


# --------------------------------------------------------------------------- scaling


def test_mass_scaling(ma23_ref):
    """Every body's mass and inertia x s (`with_body_scaled`) and the torque bounds x s:
    the same path, L x s^2, for s = 1e-3, 7, 1e3. Measured: L / s^2 to 3.4e-16
    relative, u / s to 1.8e-12, states to 3.2e-13."""
    for s in (1e-3, 7.0, 1e3):
        robot = load_robot("ma23")
        for j in robot.joint_names:
            robot = robot.with_body_scaled(j, s)
        res = solve(make_problem(robot, Q0, QE, 0.4, u_min=-100 * s, u_max=100 * s))
        assert res.converged
        assert rel(res.cost / s**2, ma23_ref.cost) < 1e-12
        assert np.abs(res.u / s - ma23_ref.u).max() < 1e-9
        assert np.abs(res.x - ma23_ref.x).max() < 1e-10


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_mass_length_time_scaling_with_active_bounds(tmp_path, integrator):
    """MA23 with masses x m, lengths x l, time (duration, dt) x sqrt(l), start and end
    velocities / sqrt(l), efforts x m l (45 N m at unit scale: active on 1-7 % of the
    torques): the same L / (m l)^2. Measured, (m, l) = (1e-3, 1e-2), (1e3, 10),
    (5, 0.3): 2.3e-11 relative at most, the same iteration counts within 2."""
    out = []
    for sm, sl in [(1.0, 1.0), (1e-3, 1e-2), (1e3, 10.0), (5.0, 0.3)]:
        path = tmp_path / f"ma23_{sm:g}_{sl:g}.urdf"
        path.write_text(_ma23_scaled(sm, sl, 45.0))
        ts = np.sqrt(sl)
        p = make_problem(
            load_robot(str(path)),
            [0.1, 0.2, 0.3],
            [0.9, -0.4, 1.2],
            0.4 * ts,
            dt=0.01 * ts,
            integrator=integrator,
            v0=[0.5 / ts, 0, 0],
            v_end=[0, 0.3 / ts, 0],
        )
        res = solve(p)
        assert res.converged
        if sm == 1.0:
            assert np.any(np.isclose(np.abs(res.u), 45.0, rtol=1e-9))  # bounds active
        out.append((res.cost / (sm * sl) ** 2, len(res.iterations)))
    for cost, n in out[1:]:
        assert rel(cost, out[0][0]) < 1e-9
        assert abs(n - out[0][1]) <= 3


def test_weight_scaling(ma23_ref):
    """R = r I for r = 1e-4, 3, 1e4: the same torques, L x r. Measured: L / r to 4e-16
    relative, torques to 7e-13, the same 11 iterations."""
    for r in (1e-4, 3.0, 1e4):
        res = solve(make_problem(load_robot("ma23"), Q0, QE, 0.4, R=r * np.eye(3)))
        assert res.converged
        assert rel(res.cost / r, ma23_ref.cost) < 1e-12
        assert np.abs(res.u - ma23_ref.u).max() < 1e-9


def test_inactive_bounds_and_limits_change_nothing(ma23_ref):
    """Torque bounds that never bind (+-1e3 ... +-1e300 against the reference's +-100),
    no position limits, velocity limits of 1e3 or inf: the same answer. Measured:
    identical L, the same 11 iterations."""
    robot = load_robot("ma23")
    for kw in [
        dict(u_min=-1e3, u_max=1e3),
        dict(u_min=-1e20, u_max=1e20),
        dict(u_min=-1e300, u_max=1e300),
        dict(position_limits=False),
        dict(velocity_limits=[1e3] * 3),
        dict(velocity_limits=[np.inf] * 3),
    ]:
        res = solve(make_problem(robot, Q0, QE, 0.4, **kw))
        assert res.converged
        assert rel(res.cost, ma23_ref.cost) < 1e-12
        assert len(res.iterations) == len(ma23_ref.iterations)


# --------------------------------------------------------------------------- continuity


def test_goal_sensitivity_is_the_terminal_multiplier():
    """Continuity, quantified: central differences of the optimal L in each entry of
    x_end (q_end and v_end moved by +-1e-6) equal -terminal_multiplier (the envelope
    theorem), on a free MA23 transfer, on one with the azimuth's position limit active
    and on the Cartesian arm with its torque bounds active. Measured: 1.3e-8 relative
    at most."""
    ma23, cartesian = load_robot("ma23"), load_robot("cartesian")
    cases = [
        (ma23, Q0, QE, [0, 0, 0], [0, 0, 0]),
        (ma23, [2.5, 0.2, 0.3], [2.9, -0.1, 0.6], [6.0, 0, 0], [0, 0, 0]),
        (cartesian, [0.2, 0.3, 0.4], [0.6, 0.5, 0.7], [0.3, -0.2, 0.1], [-0.1, 0.4, 0.2]),
    ]
    for robot, q0, qe, v0, ve in cases:
        base = solve(make_problem(robot, q0, qe, 0.4, v0=v0, v_end=ve))
        assert base.converged
        lam = base.terminal_multiplier
        h = 1e-6
        for i in range(6):
            costs = []
            for sgn in (1.0, -1.0):
                q2, v2 = np.array(qe, float), np.array(ve, float)
                (q2 if i < 3 else v2)[i % 3] += sgn * h
                costs.append(solve(make_problem(robot, q0, q2, 0.4, v0=v0, v_end=v2)).cost)
            fd = (costs[0] - costs[1]) / (2 * h)
            assert abs(fd + lam[i]) <= 1e-6 * abs(lam[i])
    assert np.any(np.isclose(np.abs(base.u), 100.0))  # the Cartesian bounds were active


def test_zero_move_and_tiny_move_agree():
    """Holding MA23 still for 0.3 s against gravity and moving it by 1e-9 rad (or 1e-6)
    cost the same to first order: their L differ by 7e-11 relative (1e-9) and 1.4e-11
    (zero against the even fit L0 + 1.13e5 d^2 of moves d = +-1e-6 ... +-1e-4)."""
    robot = load_robot("ma23")
    q = [0.3, 0.2, 0.1]
    zero = solve(make_problem(robot, q, q, 0.3))
    assert zero.converged
    for d in (1e-9, -1e-9, 1e-6):
        res = solve(make_problem(robot, q, [0.3 + d, 0.2, 0.1], 0.3))
        assert res.converged
        assert rel(res.cost, zero.cost) < 1e-9


# --------------------------------------------------------------------------- warm starts


def test_warm_start_from_the_optimum_stays_there():
    """`initial_guess=result` from a converged solve: converged again at the same L within
    3 iterations, on MA23, the continuous double pendulum crossing pi and UR5 (RK4).
    Measured: 2.9e-13, 1.2e-10 and 8.4e-12 relative, 1 iteration each (harder arms take more:
    7-22 iterations on Panda, Z1, xArm7, UR3 transfers, L to 4e-11)."""
    cases = [
        (load_robot("ma23"), Q0, QE, {}),
        (
            load_robot("double_pendulum_continuous"),
            [3.0, 0.1],
            [-3.0, 0.4],
            dict(u_min=-20, u_max=20),
        ),
        (
            load_robot("ur5"),
            [0.1, -1.0, 0.5, -0.5, 0.3, 0.2],
            [0.2, -1.1, 0.6, -0.4, 0.4, 0.3],
            dict(integrator="rk4"),
        ),
    ]
    for robot, q0, qe, kw in cases:
        p = make_problem(robot, q0, qe, 0.4, **kw)
        a = solve(p)
        assert a.converged
        b = solve(p, initial_guess=a)
        assert b.converged
        assert rel(b.cost, a.cost) < 1e-9
        assert len(b.iterations) <= 3


def test_warm_start_after_an_iteration_limit_through_a_file(tmp_path):
    """A solve cut at 7 iterations, saved and loaded, then warm started, equals the warm
    start from the in-memory result. Measured: identical torques."""
    p = make_problem(load_robot("ma23"), Q0, [0.9, -0.4, 1.2], 0.4, u_min=-40, u_max=40)
    a = solve(p, max_iter=7)
    a.save(tmp_path / "a.json")
    b = solve(p, initial_guess=a)
    c = solve(p, initial_guess=load_result(tmp_path / "a.json"))
    assert b.converged and c.converged
    assert np.array_equal(b.u, c.u)


# --------------------------------------------------------------------------- CLI


def test_cli_and_api_give_identical_numbers(tmp_path):
    """`ddp-pin solve` with --out (JSON and NPZ) and `solve` on the same problem: the
    same torques, states and L, to the last bit (measured: identical), RK4 with
    asymmetric bounds and a continuous joint crossing pi."""
    exe = Path(sys.executable).with_name("ddp-pin")
    runs = [
        (
            ["ma23", "--q0", "0.1", "0.2", "0.3", "--qf", "0.5", "-0.1", "0.6"]
            + ["--duration", "0.4", "--integrator", "rk4", "--umin", "-80", "--umax", "90"],
            "r.json",
            make_problem(load_robot("ma23"), Q0, QE, 0.4, integrator="rk4", u_min=-80, u_max=90),
        ),
        (
            ["double_pendulum_continuous", "--q0", "3.0", "0.1", "--qf", "-3.0", "0.4"]
            + ["--duration", "0.4", "--umin", "-20", "--umax", "20"],
            "r.npz",
            make_problem(
                load_robot("double_pendulum_continuous"),
                [3.0, 0.1],
                [-3.0, 0.4],
                0.4,
                u_min=-20,
                u_max=20,
            ),
        ),
    ]
    for args, name, problem in runs:
        out = tmp_path / name
        subprocess.run(
            [str(exe), "solve", *args, "--quiet", "--out", str(out)],
            check=True,
            capture_output=True,
            timeout=300,
        )
        cli = load_result(out)
        api = solve(problem)
        assert cli.status == api.status and api.converged
        assert cli.problem.same_as(api.problem)
        assert cli.cost == api.cost
        assert np.array_equal(cli.u, api.u) and np.array_equal(cli.x, api.x)
        if name.endswith(".json"):
            assert json.loads(out.read_text())["cost"] == api.cost


# --------------------------------------------------------------------------- integrators


def test_integrators_agree_as_dt_shrinks():
    """L is a sum over steps (docs/problem.md), so L dt is the energy integral. For MA23
    (0.1 -> 0.5 rad in 0.4 s) the three integrators' L dt approach each other, at first
    order: the gaps of Euler and semi-implicit Euler to RK4 at dt = 20, 10, 5 ms were
    8.3, 4.5, 2.3 % and -4.0, -1.7, -0.82 % (ratios 1.86-2.33 between halvings); RK4's
    own L dt moves by 0.24 % then 0.06 %."""
    robot = load_robot("ma23")
    gaps = []
    rk4 = []
    for dt in (0.02, 0.01, 0.005):
        c = {}
        for integrator in ("euler", "semi-implicit", "rk4"):
            res = solve(
                make_problem(robot, [0.1] * 3, [0.5] * 3, 0.4, dt=dt, integrator=integrator)
            )
            assert res.converged
            c[integrator] = res.cost * dt
        rk4.append(c["rk4"])
        gaps.append(
            [(c["euler"] - c["rk4"]) / c["rk4"], (c["semi-implicit"] - c["rk4"]) / c["rk4"]]
        )
    gaps = np.abs(np.array(gaps))
    ratios = gaps[:-1] / gaps[1:]
    assert np.all((ratios > 1.6) & (ratios < 2.6)), ratios
    assert abs(rk4[1] - rk4[2]) < 0.5 * abs(rk4[0] - rk4[1])


def test_integrators_coincide_on_the_cartesian_rest_to_rest():
    """On the Cartesian arm (a double integrator with gravity) the three steps differ in
    their position update by multiples of sum(u_k), which the velocity constraint
    fixes: rest-to-rest, the three optima are the same. Measured: 1.5e-12 relative."""
    robot = load_robot("cartesian")
    for dt in (0.02, 0.01):
        costs = [
            solve(
                make_problem(
                    robot, [0.1] * 3, [0.5] * 3, 0.4, dt=dt, integrator=i, u_min=-1e4, u_max=1e4
                )
            ).cost
            for i in ("euler", "semi-implicit", "rk4")
        ]
        assert max(costs) - min(costs) < 1e-10 * costs[0]


# --------------------------------------------------------------------------- symmetries


def test_time_reversal_on_the_cartesian_arm():
    """Reversed in time (start and goal swapped, velocities swapped and negated, torques
    read backwards), explicit Euler becomes semi-implicit Euler and RK4 (exact for the
    zero-order hold here) stays RK4, gravity and active bounds included. Measured: L to
    5.7e-13 relative, torques to 1.1e-10 N."""
    robot = load_robot("cartesian")
    q0, qe = np.array([0.2, 0.3, 0.4]), np.array([0.6, 0.5, 0.7])
    v0, ve = np.array([0.3, -0.2, 0.1]), np.array([-0.1, 0.4, 0.2])
    for fw, bw in [("euler", "semi-implicit"), ("semi-implicit", "euler"), ("rk4", "rk4")]:
        a = solve(make_problem(robot, q0, qe, 0.4, v0=v0, v_end=ve, integrator=fw))
        b = solve(make_problem(robot, qe, q0, 0.4, v0=-ve, v_end=-v0, integrator=bw))
        assert a.converged and b.converged
        assert np.any(np.isclose(np.abs(a.u), 100.0))  # the bounds are active
        assert rel(a.cost, b.cost) < 1e-11
        assert np.abs(a.u - b.u[::-1]).max() < 1e-8


def test_time_reversal_of_ma23_under_rk4():
    """MA23 has no friction: its continuous dynamics are reversible, and RK4's error is
    O(dt^4): the reversed transfer costs the same to 5.9e-8 relative (torques 1.2e-4),
    where explicit Euler's differs by 3.4 %."""
    robot = load_robot("ma23")
    a = solve(make_problem(robot, Q0, QE, 0.4, integrator="rk4"))
    b = solve(make_problem(robot, QE, Q0, 0.4, integrator="rk4"))
    assert a.converged and b.converged
    assert rel(a.cost, b.cost) < 1e-6
    assert np.abs(a.u - b.u[::-1]).max() < 2e-3


def test_mirror_of_the_cartesian_x_axis_with_asymmetric_bounds():
    """x -> 1.5 - x (its range is 0 .. 1.5 m) with v_x -> -v_x and the x bounds
    [lo, hi] -> [-hi, -lo]: u_x -> -u_x, the same L and status, converged (bounds
    +-100) and infeasible ([-60, 90], [-48, 80]). Measured: L to 9e-16 relative,
    torques to 3.2e-12 N."""
    robot = load_robot("cartesian")
    q0, qe = np.array([0.2, 0.3, 0.4]), np.array([0.6, 0.5, 0.7])
    v0, ve = np.array([0.3, -0.2, 0.1]), np.array([-0.1, 0.4, 0.2])
    m, off = np.array([-1.0, 1.0, 1.0]), np.array([1.5, 0.0, 0.0])
    for lo, hi in [(-100.0, 100.0), (-60.0, 90.0), (-48.0, 80.0)]:
        lo3, hi3 = np.array([lo, -100, -100]), np.array([hi, 100, 100])
        a = solve(make_problem(robot, q0, qe, 0.4, v0=v0, v_end=ve, u_min=lo3, u_max=hi3))
        b = solve(
            make_problem(
                robot,
                off + m * q0,
                off + m * qe,
                0.4,
                v0=m * v0,
                v_end=m * ve,
                u_min=np.array([-hi, -100, -100]),
                u_max=np.array([-lo, 100, 100]),
            )
        )
        assert a.status == b.status
        assert rel(a.cost, b.cost) < 1e-12
        assert np.abs(a.u * m - b.u).max() < 1e-9


def test_azimuth_shift_and_mirror_of_ma23():
    """MA23's azimuth is about the vertical (gravity's axis): shifting it by 1 rad
    changes nothing, and the mirror azimuth -> -azimuth negates its torque, also with
    the azimuth's position limit active (start at 2.5 rad, 6 rad/s towards +3).
    Measured: L to 1.2e-15 relative, torques to 1.7e-12."""
    robot = load_robot("ma23")
    m = np.array([-1.0, 1.0, 1.0])
    for integrator in ("euler", "rk4"):
        a = solve(make_problem(robot, Q0, QE, 0.4, integrator=integrator))
        b = solve(make_problem(robot, Q0 + [1, 0, 0], QE + [1, 0, 0], 0.4, integrator=integrator))
        c = solve(make_problem(robot, Q0 * m, QE * m, 0.4, integrator=integrator))
        assert a.converged and b.converged and c.converged
        assert rel(b.cost, a.cost) < 1e-12 and np.abs(a.u - b.u).max() < 1e-9
        assert rel(c.cost, a.cost) < 1e-12 and np.abs(a.u * m - c.u).max() < 1e-9
    a = solve(make_problem(robot, [2.5, 0.2, 0.3], [2.9, -0.1, 0.6], 0.4, v0=[6.0, 0, 0]))
    b = solve(make_problem(robot, [-2.5, 0.2, 0.3], [-2.9, -0.1, 0.6], 0.4, v0=[-6.0, 0, 0]))
    assert a.converged and b.converged
    assert [d["bound"] for d in a.active_limits] == ["upper"]
    assert [d["bound"] for d in b.active_limits] == ["lower"]
    assert rel(a.cost, b.cost) < 1e-12
    assert np.abs(a.u * m - b.u).max() < 1e-9


def test_cartesian_superposition_and_translation():
    """Without active bounds the Cartesian arm's optimum is affine in the boundary data:
    the transfer between the midpoints of two transfers' (q0, q_end, v0, v_end) has the
    mean of their torques; translating q0 and q_end alike changes nothing; the x axis
    equals the closed-form least-norm torques. Measured: 9.4e-10 N (torques up to 113
    N), 5e-13 N, 1.0e-8 N."""
    robot = load_robot("cartesian")

    def go(q0, qe, v0, ve, integrator="euler"):
        p = make_problem(
            robot, q0, qe, 0.4, v0=v0, v_end=ve, integrator=integrator, u_min=-1e4, u_max=1e4
        )
        res = solve(p)
        assert res.converged
        return res

    b1 = [
        np.array(v) for v in ([0.2, 0.3, 0.4], [0.6, 0.5, 0.7], [0.3, -0.2, 0.1], [-0.1, 0.4, 0.2])
    ]
    b2 = [
        np.array(v) for v in ([0.5, 0.2, 0.3], [0.4, 0.6, 0.5], [0.0, 0.2, -0.3], [0.2, 0.0, -0.1])
    ]
    for integrator in ("euler", "rk4"):
        r1, r2 = go(*b1, integrator), go(*b2, integrator)
        rm = go(*[(x + y) / 2 for x, y in zip(b1, b2)], integrator)
        assert np.abs(rm.u - (r1.u + r2.u) / 2).max() < 1e-7
        c = np.array([0.3, 0.4, 0.2])
        rt = go(b1[0] + c, b1[1] + c, b1[2], b1[3], integrator)
        assert np.abs(rt.u - r1.u).max() < 1e-9
    r = go(*b1)
    N, T, m = r.problem.N, r.problem.dt, 8.0
    A = np.vstack([np.full(N, T / m), T * T / m * (N - 1 - np.arange(N))])
    rhs = np.array([b1[3][0] - b1[2][0], b1[1][0] - b1[0][0] - N * T * b1[2][0]])
    u = A.T @ np.linalg.solve(A @ A.T, rhs)
    assert np.abs(u - r.u[:, 0]).max() < 1e-6


# --------------------------------------------------------------------------- other paths


def test_reference_path_and_gauss_newton_reach_the_same_optimum(ma23_ref):
    """The interpreted reference path (compiled=False) and the Gauss-Newton pass
    (second_order=False) against the default: the same L. Measured: 9e-16 (interpreted,
    same 11 iterations) and 5e-11 relative (Gauss-Newton, 15 iterations)."""
    p = ma23_ref.problem
    a = solve(p, compiled=False)
    b = solve(p, second_order=False)
    assert a.converged and b.converged
    assert rel(a.cost, ma23_ref.cost) < 1e-12
    assert np.abs(a.u - ma23_ref.u).max() < 1e-9
    assert rel(b.cost, ma23_ref.cost) < 1e-9


def test_terminal_penalty_approaches_the_exact_goal():
    """The paper's relaxation p |x_N - x_end|^2 against the exact goal: L's shortfall and
    the goal error fall as 1/p (measured on MA23: 1.27e-2, 1.29e-4, 1.29e-6 relative
    for p = 1e6, 1e8, 1e10, ratios 98.2 and 100.0)."""
    robot = load_robot("ma23")
    exact = solve(make_problem(robot, [0.1] * 3, [0.5] * 3, 0.4)).cost
    gaps = []
    for p in (1e6, 1e8):
        res = solve(make_problem(robot, [0.1] * 3, [0.5] * 3, 0.4, terminal_penalty=p))
        gaps.append((exact - res.cost) / exact)
    assert gaps[0] > 0 and gaps[1] > 0
    assert 90 < gaps[0] / gaps[1] < 110


def test_check_resolution_is_the_solve_at_half_the_period(ma23_ref):
    """`check_resolution(result)`'s fine solve equals a solve of the same transfer at
    dt / 2. Measured: the same L (68344.898) and energy change +1.0 %."""
    chk = check_resolution(ma23_ref)
    fine = solve(ma23_ref.problem.with_(dt=0.005))
    assert fine.converged and chk.fine.converged
    assert rel(chk.fine.cost, fine.cost) < 1e-9
    assert abs(chk.energy_change - (fine.cost * 0.005 / (ma23_ref.cost * 0.01) - 1)) < 1e-9


def _prismatic_chain(sm: float, sl: float, effort: float) -> str:
    """Three prismatic joints x, y, z (2, 2, 4 kg x sm), ranges 0 .. 1.5 sl, efforts x sm."""

    def f(v: float) -> str:
        return repr(float(v))

    def joint(name, parent, child, axis):
        return (
            f'<joint name="{name}" type="prismatic"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="0.0" upper="{f(1.5 * sl)}" effort="{f(effort * sm)}" velocity="5.0"/>'
            "</joint>"
        )

    def link(name, m):
        i = f(0.01 * sm * sl * sl)
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
            f'<mass value="{f(m * sm)}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" '
            f'izz="{i}"/></inertial></link>'
        )

    return (
        '<robot name="prismatic_chain"><link name="base"/>'
        + joint("x", "base", "bx", "1 0 0")
        + link("bx", 2.0)
        + joint("y", "bx", "by", "0 1 0")
        + link("by", 2.0)
        + joint("z", "by", "bz", "0 0 1")
        + link("bz", 4.0)
        + "</robot>\n"
    )


def test_prismatic_scaling_with_an_active_position_limit(tmp_path):
    """A Cartesian chain with masses x m, lengths (positions, limits) x l, time x sqrt(l):
    forces scale with m (gravity's m g), so L / m^2 is invariant; here the start runs
    at 1.5 m/s towards the x limit, which is active. Measured, (m, l) = (1e-2, 1e-2),
    (30, 4), (1, 0.1): 4.0e-9 relative at most (the limit is held to 1e-8 absolute)."""
    q0, qe = np.array([1.45, 0.3, 0.4]), np.array([1.1, 0.5, 0.7])
    v0, ve = np.array([1.5, 0.0, 0.0]), np.array([0.0, 0.4, 0.2])
    costs = []
    for sm, sl in [(1.0, 1.0), (1e-2, 1e-2), (30.0, 4.0), (1.0, 0.1)]:
        path = tmp_path / f"chain_{sm:g}_{sl:g}.urdf"
        path.write_text(_prismatic_chain(sm, sl, 1000.0))
        ts = np.sqrt(sl)
        res = solve(
            make_problem(
                load_robot(str(path)),
                q0 * sl,
                qe * sl,
                0.4 * ts,
                dt=0.01 * ts,
                v0=v0 * sl / ts,
                v_end=ve * sl / ts,
            )
        )
        assert res.converged
        assert [d["limit"] for d in res.active_limits] == ["x position"]
        costs.append(res.cost / sm**2)
    for c in costs[1:]:
        assert rel(c, costs[0]) < 1e-7


def test_length_time_scaling_with_an_active_velocity_limit(tmp_path):
    """MA23 scaled as in `test_mass_length_time_scaling_with_active_bounds`, with
    velocity limits of 3 rad/s / sqrt(l) on every joint (the elbow's is active): the
    same L / (m l)^2. Measured: 1.3e-10 relative at most."""
    costs = []
    for sm, sl in [(1.0, 1.0), (1e-3, 1e-2), (1e3, 10.0), (5.0, 0.3)]:
        path = tmp_path / f"ma23_{sm:g}_{sl:g}.urdf"
        path.write_text(_ma23_scaled(sm, sl, 100.0))
        ts = np.sqrt(sl)
        res = solve(
            make_problem(
                load_robot(str(path)),
                [0.1, 0.2, 0.3],
                [0.9, -0.4, 1.2],
                0.4 * ts,
                dt=0.01 * ts,
                velocity_limits=[3.0 / ts] * 3,
                v0=[0.5 / ts, 0, 0],
            )
        )
        assert res.converged
        assert [d["limit"] for d in res.active_limits] == ["elbow velocity"]
        costs.append(res.cost / (sm * sl) ** 2)
    for c in costs[1:]:
        assert rel(c, costs[0]) < 1e-8


def test_gravity_free_energy_is_quadratic_in_the_move():
    """The Cartesian arm's x and y (z locked: no gravity) is a least-norm problem: the
    optimal L of a rest-to-rest move d along x is c d^2, c = 600375.2345 from the closed
    form. Measured: 1.8e-10 relative (d = 0.3, 0.1), 1.9e-8 (d = 1e-2, 1e-3). Smaller
    moves are less exact relative to themselves, by design of the absolute terminal_tol
    (1e-8): the solve stops after fewer multiplier updates, each cutting the goal error
    by 1/101, and L is 2e-6 below c d^2 at d = 1e-5, 2e-4 at d = 1e-6."""
    robot = load_robot("cartesian", joints=["x", "y"])
    N, T, m = 40, 0.01, 8.0
    A = np.vstack([np.full(N, T / m), T * T / m * (N - 1 - np.arange(N))])
    c = None
    for d in (0.3, 0.1, 1e-2, 1e-3):
        u = A.T @ np.linalg.solve(A @ A.T, np.array([0.0, d]))
        c = 0.5 * float(u @ u) / d**2
        res = solve(make_problem(robot, [0.3, 0.3], [0.3 + d, 0.3], 0.4))
        assert res.converged
        assert rel(res.cost / d**2, c) < 1e-6
    assert abs(c - 600375.2345) < 1e-3


# --------------------------------------------------------------------------- paper method


def _penalised_merit(res, p: float) -> float:
    """J = L + p |x_N (-) x_end|^2, the objective of eqn 14 (bounds inactive)."""
    prob = res.problem
    m = prob.robot.model
    x_n = res.x[-1]
    e = np.concatenate([pin.difference(m, prob.q_end, x_n[: m.nq]), x_n[m.nq :] - prob.v_end])
    return res.cost + p * float(e @ e)


def test_paper_method_agrees_with_the_default_where_its_model_is_exact():
    """On the Cartesian arm the paper's frozen E is exact: with inactive bounds the
    paper's method and the default method on the same penalised problem (p = 1e8) reach
    the same J = L + p |e|^2 (measured: 1.4e-16 relative); on MA23 the paper's method
    started from the default's optimum stays there (measured: J equal, 1 iteration), and
    says stalled: its frozen model predicts a decrease there (48 % of J) that the robot's
    dynamics do not give."""
    cart = make_problem(
        load_robot("cartesian"),
        [0.1] * 3,
        [0.5] * 3,
        0.4,
        terminal_penalty=1e8,
        u_min=-1e4,
        u_max=1e4,
    )
    a, c = solve(cart), solve(cart, method="paper")
    assert a.converged and c.converged
    assert rel(_penalised_merit(c, 1e8), _penalised_merit(a, 1e8)) < 1e-12
    ma = make_problem(load_robot("ma23"), [0.1] * 3, [0.5] * 3, 0.4, terminal_penalty=1e8)
    d = solve(ma)
    w = solve(ma, method="paper", initial_guess=d)
    assert d.converged and w.status is Status.STALLED
    assert "the model is not the robot's here" in w.message
    assert rel(_penalised_merit(w, 1e8), _penalised_merit(d, 1e8)) < 1e-9


def test_paper_method_converged_means_near_the_minimum_of_its_objective():
    """`converged` from the paper's method means at (a local) minimum of its own eqn-14
    objective: within 1e-3 of the default method's J on the same penalised problem, which
    the paper's method itself does not leave (previous test). On MA23 its line search
    fails 20.9 % above that J: it said converged there (rho halved below 1e-6, where any
    direction changes J by less than paper_tol); now stalled, saying why."""
    p = make_problem(load_robot("ma23"), [0.1] * 3, [0.5] * 3, 0.4, terminal_penalty=1e8)
    paper, default = solve(p, method="paper"), solve(p)
    assert default.converged
    if paper.converged:
        assert _penalised_merit(paper, 1e8) <= (1 + 1e-3) * _penalised_merit(default, 1e8)
    else:
        assert paper.status is Status.STALLED
        assert "no decrease of J along the paper's direction even at rho < 1e-6" in paper.message
        assert _penalised_merit(paper, 1e8) > (1 + 1e-3) * _penalised_merit(default, 1e8)
