"""Behavioural tests that kill the mutants issue 16 found surviving the suite (items 2, 3).

Each test states the behaviour a user relies on; the mutant it kills is named in its
docstring. They were checked by applying each mutant to a copy of the package.
"""

import json

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import (
    ProblemError,
    RobotError,
    SolveResult,
    Status,
    design_regulator,
    load_robot,
    make_problem,
    solve,
)

INERTIA = 'ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"'


@pytest.fixture(scope="module")
def solved(cartesian):
    """Cartesian 0.1 -> 0.5 m on each axis in 0.4 s, solved by the default method."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p)
    assert res.status is Status.CONVERGED, res.message
    return p, res


# ----------------------------------------------------------------- paper stopping test
def test_paper_method_on_ma23_does_not_stop_early(ma23):
    """The paper method stops when J neither decreases nor moves with the multipliers.

    Mutant: ``and`` -> ``or`` in that test; the MA23 then stops after 1 iteration 0.09
    rad from the goal with status converged.

    Regression values measured on the current code (6 iterations, max|x_N - x_end| =
    3.0135e-4 with p = 1e8, L = 51537.80425): the iteration count is pinned exactly (the
    method is deterministic, no random draw), the terminal error to 1e-3 relative and L to
    1e-8 relative, loose against rounding differences between BLAS builds yet far below
    what any change of the stopping test or the step moves (0.09 / 3e-4 = 300 times).
    Its line search then fails where its frozen model still predicts a decrease (0.353,
    7e-6 of J, above paper_tol): stalled, 21 % above the default method's J on the same
    objective (tests/test_metamorphic.py); it said converged.
    """
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p, method="paper")
    assert res.status is Status.STALLED, res.message
    assert "the model is not the robot's here" in res.message
    assert len(res.iterations) - 1 == 6, res.message  # the first row is the initial guess
    assert res.terminal_error < 0.02
    assert res.terminal_error == pytest.approx(3.0135e-4, rel=1e-3)
    assert res.cost == pytest.approx(51537.80425, rel=1e-8)


# ----------------------------------------------------------------- planar and floating
def _two_joint_urdf(first_type: str) -> str:
    """A base, a joint of ``first_type`` to l1, then a revolute joint to l2."""
    link = '<link name="{}"><inertial><mass value="1"/><inertia ' + INERTIA + "/></inertial></link>"
    limit = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'
    return (
        '<?xml version="1.0"?>\n<robot name="t"><link name="base"/>'
        + link.format("l1")
        + link.format("l2")
        + f'<joint name="carriage" type="{first_type}"><parent link="base"/>'
        f'<child link="l1"/><axis xyz="0 0 1"/>{limit}</joint>'
        '<joint name="elbow" type="revolute"><parent link="l1"/><child link="l2"/>'
        f'<axis xyz="0 0 1"/>{limit}</joint></robot>'
    )


@pytest.mark.parametrize("jtype", ["planar", "floating"])
def test_planar_and_floating_joints_are_refused(tmp_path, jtype):
    """Mutant: the planar (or floating) refusal removed from `check_urdf`: the URDF loads."""
    path = tmp_path / f"{jtype}.urdf"
    path.write_text(_two_joint_urdf(jtype))
    with pytest.raises(RobotError, match=f"joint 'carriage' is {jtype}"):
        load_robot(path)


def test_the_two_joint_urdf_loads_with_a_prismatic_joint(tmp_path):
    """The URDF of the test above is otherwise good: only the joint type is refused."""
    path = tmp_path / "prismatic.urdf"
    path.write_text(_two_joint_urdf("prismatic"))
    assert load_robot(path).joint_names == ("carriage", "elbow")


# ----------------------------------------------------------------- save / load
def _normalised(d: dict) -> str:
    """A dict as canonical JSON text: NaN equals NaN, tuples are lists, keys sorted."""
    return json.dumps(json.loads(json.dumps(d)), sort_keys=True)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_save_load_round_trip_keeps_the_whole_result(solved, tmp_path, suffix):
    """Every field of a result survives save and load, not only a few arrays."""
    _, res = solved
    loaded = SolveResult.load(res.save(tmp_path / f"r{suffix}"))
    assert _normalised(loaded.to_dict()) == _normalised(res.to_dict())
    assert loaded.status is res.status


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_warm_start_from_a_loaded_result_stays_at_the_optimum(solved, tmp_path, suffix):
    """A loaded result warm-starts like the original: one iteration, the same optimum.

    Mutant: `SolveResult.load` does not restore the terminal multiplier; the warm start
    then restarts the augmented Lagrangian from zero (5 iterations on this problem, 13 on
    the MA23). 1e-9 relative on L: the warm start measured 1e-11.
    """
    p, res = solved
    loaded = SolveResult.load(res.save(tmp_path / f"r{suffix}"))
    np.testing.assert_array_equal(loaded.terminal_multiplier, res.terminal_multiplier)
    assert np.any(res.terminal_multiplier != 0)  # else the check above proves nothing
    warm = solve(p, initial_guess=loaded)
    assert warm.status is Status.CONVERGED, warm.message
    assert len(warm.iterations) <= 1
    assert warm.cost == pytest.approx(res.cost, rel=1e-9)


# ----------------------------------------------------------------- R
@pytest.mark.parametrize(
    "R",
    [
        -np.eye(3),
        np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # not symmetric
        np.zeros((3, 3)),  # singular
        np.diag([1.0, 1.0, 0.0]),  # semidefinite only
        np.diag([1.0, -1.0, 1.0]),  # indefinite
    ],
    ids=["minus-identity", "non-symmetric", "zero", "semidefinite", "indefinite"],
)
def test_R_must_be_symmetric_positive_definite(cartesian, R):
    """Mutant: the check removed; ``R = -I`` then "converges" with a negative cost."""
    with pytest.raises(ProblemError, match="give a symmetric positive definite 3x3 matrix"):
        make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, R=R)


# ----------------------------------------------------------------- regulator dt
def test_regulator_refuses_a_result_solved_at_another_dt(cartesian, solved):
    """A 10 ms result has the shapes of a 20 ms problem twice as long (N = 40 both).

    Mutant: the dt check of `design_regulator` removed; the result is then accepted.
    """
    _, res = solved
    other = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.8, dt=0.02)
    assert other.N == res.u.shape[0]  # same shapes: only dt tells them apart
    with pytest.raises(ProblemError, match=r"dt = 0\.01 s.*dt = 0\.02 s"):
        design_regulator(other, res)


# ----------------------------------------------------------------- horizon rounding
@pytest.mark.parametrize(
    ("duration", "dt", "N"),
    [
        (0.6, 0.025, 24),
        (0.3, 0.1, 3),
        (0.29, 0.01, 29),
        (0.57, 0.01, 57),
        (2.3, 0.1, 23),
        (0.35, 0.05, 7),
        (0.7, 0.01, 70),
        (0.4, 0.01, 40),
    ],
)
def test_horizon_is_the_nearest_whole_number_of_periods(cartesian, duration, dt, N):
    """``duration / dt`` is a hair below the integer for most of these (0.6 / 0.025 =
    23.999999999999996), so truncation loses a step.

    Mutant: ``int(round(d / dt))`` -> ``int(d / dt)`` in `TransferProblem.N`: 0.6 s at
    25 ms gives N = 23 and a horizon ending at 0.575 s. 1e-12 s: ``N * dt`` rounds once.
    """
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, duration, dt=dt)
    assert p.N == N
    assert p.times.shape == (N + 1,)
    assert p.times[-1] == pytest.approx(duration, abs=1e-12)


# ----------------------------------------------------------------- infeasible transfer
def test_infeasible_transfer_ends_where_bang_bang_takes_it(cartesian):
    """Cartesian 0.1 -> 1.0 m in 0.4 s at +-100 N: x ends 0.4 m short, at rest.

    The x axis carries 8 kg, so |a| <= a_max = 100 / 8 = 12.5 m/s^2. With the Euler
    model ``q_{k+1} = q_k + T v_k``, ``v_{k+1} = v_k + T a_k`` from rest to rest, the
    farthest reach is bang-bang: a_max for N/2 steps, -a_max for N/2 steps, so
    ``v_k = a_max T min(k, N - k)`` and
    ``q_N - q_0 = T sum_k v_k = a_max T^2 (sum_{k<=N/2} k + sum_{k<N/2} k) = a_max T^2 N^2 / 4``
    = 12.5 * (0.01 * 40)^2 / 4 = 0.5 m, the continuous value a_max t^2 / 4. x reaches
    0.6 m of the 1.0 m asked: 0.4 m short, which is the largest terminal error (y and z,
    lighter, get closer). 1e-6: the solver meets the bounds and the rest state to far
    better, and this pins the result where the old test accepted 0.3 to 0.5.
    """
    p = make_problem(cartesian, [0.1] * 3, [1.0] * 3, 0.4)
    assert p.N == 40 and p.dt == 0.01 and p.u_max[0] == 100.0
    m = cartesian.model
    assert pin.crba(m, m.createData(), p.q0)[0, 0] == pytest.approx(8.0)  # kg moved by x
    res = solve(p)
    assert res.status is Status.INFEASIBLE
    assert "joint 'x' ends 0.4 m short" in res.message
    assert res.x[-1, 0] == pytest.approx(0.6, abs=1e-6)
    assert res.x[-1, 3] == pytest.approx(0.0, abs=1e-6)  # x at rest
    assert res.terminal_error == pytest.approx(0.4, abs=1e-6)
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    np.testing.assert_allclose(res.u[:20, 0], 100.0, atol=1e-6)
    np.testing.assert_allclose(res.u[20:, 0], -100.0, atol=1e-6)


def test_every_mutant_of_the_mutation_run_applies_to_the_sources(monkeypatch):
    """`benchmarks/mutation.py`'s table: each mutant's text occurs exactly once in its file
    (a refactor that moves the code would otherwise leave the mutant silently unrun)."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "mutation.py"
    spec = importlib.util.spec_from_file_location("mutation_table", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # its dataclasses look it up
    spec.loader.exec_module(module)
    assert module.check_mutants(module.MUTANTS) == []


# ----------------------------------------------------------------- best iterate at the goal
def test_a_solve_cut_short_returns_the_cheapest_iterate_at_the_goal():
    """UR10, transfer 0 in 0.6 s of `benchmarks/arms.py` without position limits, with a
    loose goal (terminal_tol = 1e-2) and 60 iterations: its crawl passes the goal many
    times, each time cheaper, and ends off it. The result is the cheapest iterate that met
    the goal: never the start, which meets it exactly at the highest energy.

    Mutant ``solver-best-iterate-worse`` (``<`` -> ``>`` in the comparison): the start
    is returned (measured L = 537620 against 284629)."""
    q0 = [1.420510014633512, 0.20003134622184682, -0.5402392809895915]
    q0 += [0.3393112888485619, 0.7065312964000277, 1.2611768694667687]
    q1 = [1.8677515797917177, 0.06195223066864594, -0.863069414093563]
    q1 += [0.5528828301949843, 0.974474702863666, 1.0879288972896233]
    r = load_robot("ur10")
    p = make_problem(r, q0, q1, 0.6, dt=0.01, integrator="semi-implicit", position_limits=False)
    from ddp_pin.start import initial_trajectory

    start = p.cost(initial_trajectory(p)[1])
    rows = []
    # without the projection of the last iterate, which would otherwise rescue the result
    res = solve(p, terminal_tol=1e-2, max_iter=60, log=rows.append, projection=False)
    assert res.status is Status.ITERATION_LIMIT, res.message
    ddp_rows = rows[: len(res.iterations)]  # (then the fallback's, not converged)
    at_goal = [row.cost for row in ddp_rows[:-1] if row.terminal_error <= 1e-2]
    assert len(at_goal) >= 2  # the case does what the test is about
    assert res.terminal_error <= 1e-2
    assert res.cost <= min(at_goal) * (1 + 1e-9)
    assert res.cost < 0.7 * start
