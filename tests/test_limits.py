"""Position and velocity limits held on the path (issue 13 item 1), against SLSQP and a QP."""

import numpy as np
import pytest
from scipy.optimize import minimize

from ddp_pin import (
    ProblemError,
    SolveResult,
    SolverOptions,
    Status,
    load_robot,
    make_problem,
    solve,
)
from ddp_pin.problem import problem_from_summary
from ddp_pin.start import initial_torques

TOL = 1e-8  # the accuracy on the path, [rad, m, rad/s, m/s]


def planar_2r_urdf(elbow_limit: float) -> str:
    """Issue 13's 2R arm in a vertical plane (0.5 and 0.4 m links, 2 and 1.5 kg, +-30 and
    +-10 N m), the elbow limited to +-elbow_limit rad."""

    def link(name, mass, length):
        r = 0.025
        ixx, izz = mass * (3 * r**2 + length**2) / 12, mass * r**2 / 2
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2!r}"/>'
            f'<mass value="{mass!r}"/><inertia ixx="{ixx!r}" ixy="0" ixz="0" '
            f'iyy="{ixx!r}" iyz="0" izz="{izz!r}"/></inertial></link>'
        )

    def joint(name, parent, child, z, effort, limit):
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z!r}"/><axis xyz="0 1 0"/>'
            f'<limit lower="{-limit!r}" upper="{limit!r}" effort="{effort!r}" '
            'velocity="100"/></joint>'
        )

    return (
        '<?xml version="1.0"?><robot name="planar2r"><link name="base"/>'
        + joint("shoulder", "base", "upper", 0.0, 30.0, 3.0)
        + link("upper", 2.0, 0.5)
        + joint("elbow", "upper", "fore", 0.5, 10.0, elbow_limit)
        + link("fore", 1.5, 0.4)
        + "</robot>"
    )


@pytest.fixture(scope="module")
def arm2r(tmp_path_factory):
    path = tmp_path_factory.mktemp("limits") / "planar2r.urdf"
    path.write_text(planar_2r_urdf(0.7))
    return load_robot(path)


def sensitivities(problem, us):
    """States xs (N+1, nx) of a rollout and their Jacobians dX_k/du (N+1, ndx, N nv)."""
    dm = problem.model
    N, nv, ndx = problem.N, problem.robot.nv, dm.ndx
    Fx, Fu = np.zeros((ndx, ndx)), np.zeros((ndx, nv))
    xs = np.zeros((N + 1, dm.nx))
    xs[0] = problem.x0
    S = np.zeros((N + 1, ndx, N * nv))
    for k in range(N):
        dm.derivatives(xs[k], us[k], Fx, Fu, xnext=xs[k + 1])
        S[k + 1] = Fx @ S[k]
        S[k + 1][:, k * nv : (k + 1) * nv] += Fu
    return xs, S


def slsqp_with_path_bounds(problem, z0):
    """SLSQP on the torques: x_N = x_end, and every path bound of the problem written out
    as ``lower <= x_k[ix] <= upper`` for k = 1..N, with exact sensitivities."""
    N, nv = problem.N, problem.robot.nv
    b = problem.path_bounds
    cache = {}

    def rollout(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = sensitivities(problem, z.reshape(N, nv))
        return cache[key]

    def eq(z):
        xs, _ = rollout(z)
        return problem.model.state_difference(problem.x_end, xs[-1])

    def eq_jac(z):
        return rollout(z)[1][-1]

    def ineq(z):
        xs, _ = rollout(z)
        v = xs[1:, b.ix]
        return np.concatenate([(b.upper - v).ravel(), (v - b.lower).ravel()])

    def ineq_jac(z):
        S = rollout(z)[1][1:, b.it, :]  # (N, nb, N nv)
        return np.concatenate([-S.reshape(-1, N * nv), S.reshape(-1, N * nv)])

    out = minimize(
        lambda z: (0.5 * z @ z, z),
        z0,
        jac=True,
        method="SLSQP",
        bounds=list(zip(np.tile(problem.u_min, N), np.tile(problem.u_max, N))),
        constraints=[
            {"type": "eq", "fun": eq, "jac": eq_jac},
            {"type": "ineq", "fun": ineq, "jac": ineq_jac},
        ],
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    z = out.x
    assert np.abs(eq(z)).max() < 1e-7 and ineq(z).min() > -1e-7, out.message
    return z.reshape(N, nv), 0.5 * float(z @ z)


Q0, Q_END = [0.3, 0.4], [0.1, -0.6]  # in 0.6 s: the free optimum lifts the elbow to 0.9 rad


def test_the_paper_problem_leaves_the_limits_and_the_default_does_not(arm2r):
    """The elbow from 0.4 to -0.6 rad while the shoulder drops 0.2 rad, in 0.6 s: without
    limits the optimum first lifts the elbow to 0.9 rad, past its 0.7 rad limit; with them
    (the default) it stays inside to 1e-8 and the energy can only rise."""
    free = solve(make_problem(arm2r, Q0, Q_END, 0.6, position_limits=False))
    assert free.status is Status.CONVERGED, free.message
    assert free.q[:, 1].max() > 0.85
    p = make_problem(arm2r, Q0, Q_END, 0.6)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert p.limit_violation(res.x) <= TOL
    assert res.terminal_error <= TOL
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    assert res.cost >= free.cost
    active = {(a["limit"], a["bound"]) for a in res.active_limits}
    assert ("elbow position", "upper") in active
    assert all(a["multiplier"] > 0 for a in res.active_limits)


def test_limited_optimum_equals_slsqp_with_the_path_constraint(arm2r):
    """The same transfer against SLSQP with ``q_1 ... q_N`` inside [lower, upper] written
    out, both started from the same torques (gravity compensation). 1e-6 relative: both
    meet the constraints to 1e-8 and SLSQP's ftol is 1e-15."""
    p = make_problem(arm2r, Q0, Q_END, 0.6)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert res.active_limits  # the constraint is active: the comparison is not the free one
    _, L_ref = slsqp_with_path_bounds(p, initial_torques(p).ravel())
    assert res.cost == pytest.approx(L_ref, rel=1e-6)


def cartesian_qp(problem):
    """The velocity-limited Cartesian transfer as the convex QP it is (linear dynamics,
    constant gravity): SLSQP finds its unique optimum."""
    return slsqp_with_path_bounds(problem, initial_torques(problem).ravel())


def test_velocity_limited_cartesian_transfer_equals_its_qp(cartesian):
    """0.1 -> 0.5 m on each axis in 0.6 s at |v| <= 1 m/s (the free optimum peaks at 1.0
    to 1.5 m/s): the bound is active, met to 1e-8, and the cost is the QP's to 1e-6."""
    free = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.6))
    assert np.abs(free.v).max() > 1.0
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.6, velocity_limits=[1.0] * 3)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert np.abs(res.v).max() <= 1.0 + TOL
    assert res.terminal_error <= TOL
    _, L_ref = cartesian_qp(p)
    assert res.cost == pytest.approx(L_ref, rel=1e-6)
    assert res.cost > free.cost
    assert any(a["limit"].endswith("velocity") for a in res.active_limits)


def test_velocity_limits_from_the_urdf(cartesian):
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, velocity_limits="urdf")
    assert p.velocity_limits.tolist() == cartesian.velocity_limit.tolist() == [5.0] * 3
    assert p.path_bounds.labels[-1] == "z velocity"


def test_a_result_keeps_its_limits(cartesian, tmp_path):
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.6, velocity_limits=[1.0, np.inf, 1.0])
    res = solve(p)
    loaded = SolveResult.load(res.save(tmp_path / "r.json"))
    assert loaded.active_limits == res.active_limits
    again = problem_from_summary(loaded.problem)
    assert again.velocity_limits.tolist() == [1.0, np.inf, 1.0]
    assert again.path_bounds.labels == p.path_bounds.labels
    off = problem_from_summary(
        make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, position_limits=False).summary()
    )
    assert off.position_limits is False and off.path_bounds.it.size == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"velocity_limits": "fast"}, r"velocity_limits = 'fast': give 'urdf', one value per"),
        ({"velocity_limits": [1.0, 2.0]}, r"velocity_limits = \[1\.0, 2\.0\]: need 3 values > 0"),
        ({"velocity_limits": [1.0, -1.0, 1.0]}, "need 3 values > 0"),
        ({"velocity_limits": [1.0, float("nan"), 1.0]}, "need 3 values > 0"),
        (
            {"velocity_limits": [1.0] * 3, "v0": [0.0, 2.0, 0.0]},
            r"v0\[1\] = 2 \(joint 'y'\) is outside its velocity limit 1",
        ),
        ({"position_limits": "yes"}, "position_limits must be True or False, got 'yes'"),
    ],
    ids=["unknown-word", "wrong-length", "negative", "nan", "v0-outside", "not-bool"],
)
def test_bad_limits_are_refused(cartesian, kwargs, message):
    with pytest.raises(ProblemError, match=message):
        make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, **kwargs)


def test_min_duration_and_tradeoff_on_a_user_urdf(arm2r, tmp_path):
    """The 2R arm of a user's URDF: a certified minimum duration, a trade-off curve from it
    whose energy falls from t_min on, and the CLI on the URDF path."""
    from ddp_pin import min_duration, tradeoff
    from ddp_pin.cli import main

    out = min_duration(arm2r, Q0, Q_END, 0.01)
    assert out.certified, out.message
    assert out.below.status is Status.INFEASIBLE
    curve = tradeoff(arm2r, Q0, Q_END, from_min=3)
    assert curve.t_min == out.t_min
    assert all(r.status == "converged" for r in curve.rows)
    assert curve.rows[0].cost > curve.rows[-1].cost  # the fastest move costs the most
    urdf = str(arm2r.urdf_path)
    args = ["min-duration", urdf, "--q0", *map(str, Q0), "--q-end", *map(str, Q_END)]
    assert main(args) == 0


#: transfers 0, 1 and 3 of `benchmarks/arms.py` on UR3: (q0, q_end)
UR3_TRANSFERS = [
    (
        [0.9853346558235923, 0.03841384930969438, 1.025243172936837]
        + [1.3707780103600986, 0.22728164383354077, 0.9813118110743861],
        [1.1891755608631658, 0.21305491085070452, 0.5807249330462714]
        + [1.0580235116576104, -0.04182601240224726, 1.4579627434286246],
    ),
    (
        [0.7367406331318125, 1.2195862683387806, -0.5810464034036286]
        + [0.05350264085060896, 0.31759498745902803, 0.5359463205244288],
        [0.5642432856636989, 1.3892619652726919, -0.05442652845082541]
        + [-0.5314125432525519, 0.5588117460413679, 0.2690640921647597],
    ),
    (
        [-0.38019232943912806, -1.1560669230625469, 1.4613728156702814]
        + [1.028896932074772, 0.7160120251080171, -0.14779329972730748],
        [-0.767301124390638, -1.5729794517435964, 1.944993324189645]
        + [0.5248963924135917, 1.0444326784004354, 0.241434196572203],
    ),
]


def test_guessing_the_limits_a_step_reaches_saves_iterations(monkeypatch):
    """UR3, three transfers of the arms benchmark in 0.6 s and 1 s (semi-implicit Euler,
    dt = 10 ms, the URDF efforts as bounds), each converging onto 2-3 wrist limits.
    Without the guesses (`LIMIT_GUESSES = 0`) a full step crosses a limit the
    Gauss-Newton model does not see and is cut short. Measured: 517 iterations in all
    with the guesses, 729 without (each of the six takes fewer with them). One transfer
    alone is no measure: the counts of a single solve swing by 1.5x with the start."""
    from ddp_pin import solver as solver_module

    r = load_robot("ur3")
    problems = [
        make_problem(r, q0, q1, T, dt=0.01, integrator="semi-implicit")
        for q0, q1 in UR3_TRANSFERS
        for T in (0.6, 1.0)
    ]
    guessed = [solve(p) for p in problems]
    for res in guessed:
        assert res.status is Status.CONVERGED, res.message
        assert res.active_limits  # the optimum does touch the limits
    monkeypatch.setattr(solver_module, "LIMIT_GUESSES", 0)
    plain = [solve(p) for p in problems]
    assert all(res.terminal_error <= 1e-8 for res in plain)  # it does get there, slower
    n_guessed = sum(len(res.iterations) for res in guessed)
    n_plain = sum(len(res.iterations) for res in plain)
    assert n_guessed < 0.85 * n_plain, (n_guessed, n_plain)


@pytest.mark.parametrize("duration", [1.0, 2.0])
def test_a_goal_reached_before_the_limits_settle_is_not_convergence(duration):
    """MA23 0.1 -> 0.5 rad pressed against a joint limit: the terminal error falls below
    its tolerance while the path still leaves the limit by ~1e-6; the solve goes on (the
    limits' multipliers updated) until both hold, and converges inside the limits."""
    p = make_problem(load_robot("ma23"), [0.1] * 3, [0.5] * 3, duration)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    assert res.active_limits, "the transfer should press against a limit"
    tol = SolverOptions().terminal_tol
    assert p.limit_violation(res.x) <= tol and res.terminal_error <= tol


def test_a_move_too_far_for_its_velocity_limits_is_infeasible_and_says_why():
    """MA23, 0.4 rad on every joint at |q'| <= 0.5 rad/s: any path needs at least
    0.4 / 0.5 = 0.8 s, whatever the torques. In 0.6 s the solve must report `infeasible`,
    naming the velocity limits; in 1.2 s it converges, inside them (the torque bounds
    alone allow the move in 0.4 s)."""
    r = load_robot("ma23")
    slow = make_problem(r, [0.1] * 3, [0.5] * 3, 0.6, velocity_limits=[0.5] * 3)
    res = solve(slow)
    assert res.status is Status.INFEASIBLE, res.message
    # explicit Euler (the default): q_N - q_0 = T (v_0 + v_1 + ... + v_N-1), at most
    # (N - 1) T 0.5 = 0.295 rad from rest: a proof, and the least-squares phase's evidence
    assert "the velocity limits alone rule it out: joint " in res.message
    assert "must move 0.4 rad in 0.6 s" in res.message and "0.295 rad at most" in res.message
    assert "the least-squares phase ends at max|x_N - x_end| = " in res.message
    assert res.terminal_error >= 0.4 - 0.295 - 1e-6  # it cannot do better than the proof
    # RK4's stages move between the knots: no proof, the least-squares evidence alone
    rk4 = solve(slow.with_(integrator="rk4"))
    assert rk4.status is Status.INFEASIBLE, rk4.message
    assert "the torque bounds and the position and velocity limits do not let" in rk4.message
    ok = solve(slow.with_(duration=1.2))
    assert ok.status is Status.CONVERGED, ok.message
    assert np.abs(ok.v).max() <= 0.5 + 1e-8


@pytest.mark.parametrize("integrator", ["euler", "semi-implicit"])
def test_the_speed_proof_fires_only_past_the_reach_of_the_steps(integrator):
    """The velocity-limit proof is exact for the Euler steps: from rest to rest both move a
    joint by at most (N - 1) T vmax (the end velocity is 0 at the goal for semi-implicit
    Euler, the start velocity for explicit Euler). A move 10 % short of that reach gets
    no proof, and converges; 1 % past it is proved infeasible, and misses the goal by at
    least that 1 %."""
    r = load_robot("ma23")
    N, dt, vmax = 100, 0.01, 0.5
    reach = (N - 1) * dt * vmax
    q0 = np.array([0.1, 0.1, 0.1])

    def problem(move):
        return make_problem(
            r, q0, q0 + [move, 0.0, 0.0], N * dt, dt=dt, integrator=integrator,
            velocity_limits=[vmax] * 3,
        )  # fmt: skip

    inside = solve(problem(0.9 * reach))
    assert inside.status is Status.CONVERGED, inside.message
    past = solve(problem(1.01 * reach))
    assert past.status is Status.INFEASIBLE, past.message
    assert f"joint {r.joint_names[0]!r} must move" in past.message
    assert past.terminal_error >= 0.01 * reach * (1 - 1e-6)


def test_a_continuous_joint_before_it_does_not_turn_short_into_past():
    """The shortfall names a joint that stopped before its goal "short of" it, read in the
    tangent space: on the double pendulum with continuous joints (cos, sin: two
    coordinates for joint 1), joint 2 swung 1 rad in 0.2 s at |q'| <= 1 rad/s gets at most
    0.19 rad along, and is short of its goal, moving towards it either way."""
    r = load_robot("double_pendulum_continuous")
    for sign in (1.0, -1.0):
        p = make_problem(
            r, [0.3, 0.2], [0.3, 0.2 + sign], 0.2, u_min=-50, u_max=50,
            velocity_limits=[10.0, 1.0],
        )  # fmt: skip
        res = solve(p)
        assert res.status is Status.INFEASIBLE, res.message
        assert "joint 'joint2' must move 1 rad in 0.2 s" in res.message
        assert "joint 'joint2' ends" in res.message
        assert res.message.split("joint 'joint2' ends")[1].split(";")[0].find("short of") > 0


def test_without_position_limits_the_ends_may_lie_outside_them(cartesian):
    """`position_limits=False` solves the paper's problem, which has no joint limits; an
    audit found q0 outside the URDF limits refused all the same. With the limits held it
    still is."""
    from ddp_pin import ProblemError, make_problem, solve

    p = make_problem(cartesian, [0.1, 0.1, 1.6], [0.5, 0.5, 1.4], 0.4, position_limits=False)
    assert solve(p).converged
    with pytest.raises(
        ProblemError, match=r"q0\[2\] = 1.6 \(joint 'z'\) is outside the joint limits"
    ):
        make_problem(cartesian, [0.1, 0.1, 1.6], [0.5, 0.5, 1.4], 0.4)


def test_an_infeasible_verdict_at_the_goal_says_the_limits_are_why(cartesian):
    """A start on a limit moving outward (explicit Euler: knot 1 lies past it whatever the
    torques). The verdict said the robot cannot reach x_end and quoted a shortfall of
    7.9e-13; it now says the path found reaches the goal only outside the limits."""
    from ddp_pin import make_problem, solve

    res = solve(make_problem(cartesian, [1.5, 0.1, 0.1], [1.0, 0.1, 0.1], 0.5, v0=[0.5, 0, 0]))
    assert res.status.value == "infeasible"
    assert "reaches the goal (max|x_N - x_end| = " in res.message
    assert "only outside them; the path leaves its limits by 0.0125 (x position" in res.message
