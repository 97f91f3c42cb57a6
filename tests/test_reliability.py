"""Issue 11, the items not covered by tests/test_urdf_checks.py: results that reload their
own robot (3), concurrent solves (4), the paper method's status (6), continuous joints (7),
``--out`` checked first (8), broken result files (9), strict JSON (10), huge horizons (11),
the remaining tracebacks (12) and misleading output (13).

Each test fails on the behaviour the issue observed.
"""

import dataclasses
import json
import math
import re
import shutil
import threading
import tracemalloc
import zipfile

import numpy as np
import pytest

import ddp_pin
import ddp_pin.problem
from ddp_pin import (
    DdpPinError,
    ProblemError,
    RobotError,
    Status,
    design_regulator,
    load_result,
    load_robot,
    make_problem,
    solve,
)
from ddp_pin.cli import main
from ddp_pin.robot import bundled_robots_dir

SMALL = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--qf", "0.5", "0.5", "0.5", "--duration", "0.4"]

#: a continuous joint (spin) and a revolute one (lift): nq = 3, nv = 2
WHEEL_ARM = """<?xml version="1.0"?>
<robot name="wheel_arm">
  <link name="base"/>
  <link name="wheel"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/>
    <axis xyz="0 0 1"/><limit effort="20" velocity="10"/></joint>
  <joint name="lift" type="revolute"><parent link="wheel"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="20" velocity="10"/></joint>
</robot>
"""


def _one_error_line(err: str) -> str:
    """The single ``ddp-pin: error:`` line of stderr (no traceback)."""
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("ddp-pin: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def small_result(cartesian):
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4)
    return solve(p)


@pytest.fixture
def user_ma23(tmp_path):
    """A user's copy of ma23.urdf, same file name as the bundled one, forearm 5 kg (not 4)."""
    text = (bundled_robots_dir() / "ma23.urdf").read_text()
    head, tail = text.split('<link name="forearm">', 1)
    tail = tail.replace('<mass value="4.0"/>', '<mass value="5.0"/>', 1)
    path = tmp_path / "user" / "ma23.urdf"
    path.parent.mkdir()
    path.write_text(head + '<link name="forearm">' + tail)
    return path


# ---------------------------------------------------------------- item 3: results
def test_result_of_a_user_urdf_reloads_that_urdf_not_the_bundled_one(user_ma23, tmp_path):
    robot = load_robot(user_ma23)
    assert robot.name == "ma23" and robot.body_masses()["elbow"] == 5.0
    res = solve(make_problem(robot, [0, 0, 0], [0.2, 0.2, 0.2], 0.3))
    back = load_result(res.save(tmp_path / "r.json"))
    assert isinstance(back.problem, ddp_pin.TransferProblem)
    assert back.problem.robot.urdf_path == user_ma23.resolve()
    assert back.problem.robot.body_masses()["elbow"] == 5.0
    assert back.problem.robot.fingerprint() == robot.fingerprint()


@pytest.mark.parametrize("suffix", [".json", ".npz"])
@pytest.mark.parametrize(
    "make",
    [
        lambda: load_robot("cartesian").with_body_mass("z", 6.0),
        lambda: load_robot("cartesian").with_payload(1.5).with_body_scaled("y", 2.0),
        lambda: load_robot(
            "ma23",
            joints=["shoulder_elevation", "elbow"],
            locked_configuration={"shoulder_azimuth": 0.7},
        ),
    ],
    ids=["body-mass", "payload-and-scale", "locked-joint"],
)
def test_loaded_result_has_the_same_robot(make, suffix, tmp_path):
    robot = make()
    nq = robot.nq
    p = make_problem(robot, [0.1] * nq, [0.3] * nq, 0.3)
    res = solve(p)
    back = load_result(res.save(tmp_path / f"r{suffix}"))
    r2 = back.problem.robot
    assert r2.fingerprint() == robot.fingerprint()
    assert r2.body_masses() == pytest.approx(robot.body_masses(), rel=1e-15)
    assert r2.joint_names == robot.joint_names
    assert r2.locked_configuration == robot.locked_configuration
    assert back.problem.same_as(p)
    # the reloaded problem is the one solved: a warm start from the result stays there
    assert back.cost == pytest.approx(res.cost, rel=1e-15)
    np.testing.assert_array_equal(back.u, res.u)


def test_cartesian_with_6_kg_does_not_reload_with_4(tmp_path):
    """The issue's case: ``with_body_mass("z", 6)`` came back as the bundled 4 kg."""
    heavy = load_robot("cartesian").with_body_mass("z", 6.0)
    res = solve(make_problem(heavy, [0.1] * 3, [0.5] * 3, 0.4))
    back = load_result(res.save(tmp_path / "r.json"))
    assert back.problem.robot.body_masses()["z"] == 6.0


def test_result_stores_format_version_and_fingerprint(small_result, tmp_path):
    d = json.loads(small_result.save(tmp_path / "r.json").read_text())
    assert d["format"] == ddp_pin.problem.FORMAT_VERSION == 2
    assert d["ddp_pin_version"] == ddp_pin.__version__
    robot = small_result.problem.robot
    assert d["problem"]["fingerprint"] == robot.fingerprint()
    assert len(d["problem"]["fingerprint"]) == 64  # sha256
    assert d["problem"]["body_masses"] == robot.body_masses()
    assert d["problem"]["robot_recipe"]["urdf"] == str(robot.urdf_path)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('<mass value="5.0"/>', '<mass value="5.5"/>'),  # a mass
        ('ixx="0.00245"', 'ixx="0.003"'),  # an inertia
        ('<axis xyz="0 -1 0"/>', '<axis xyz="0 1 0"/>'),  # a joint axis
    ],
    ids=["mass", "inertia", "axis"],
)
def test_a_result_whose_urdf_changed_is_refused(user_ma23, tmp_path, capsys, old, new):
    text = user_ma23.read_text()
    assert old in text
    res = solve(make_problem(load_robot(user_ma23), [0, 0, 0], [0.2, 0.2, 0.2], 0.3))
    path = res.save(tmp_path / "r.json")
    user_ma23.write_text(text.replace(old, new))
    with pytest.raises(ProblemError, match="URDF has changed since"):
        load_result(path)
    assert main(["play", str(path), "--html", str(tmp_path / "p.html")]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "is not the model this was solved on" in line
    if old.startswith("<mass"):
        assert "'elbow' is 5.5 kg, was 5 kg" in line


def test_a_result_whose_urdf_is_gone_says_so(user_ma23, tmp_path):
    res = solve(make_problem(load_robot(user_ma23), [0, 0, 0], [0.2, 0.2, 0.2], 0.3))
    path = res.save(tmp_path / "r.json")
    user_ma23.unlink()
    with pytest.raises(DdpPinError, match="no longer exists"):
        load_result(path)


def test_format_1_result_still_loads_with_a_warning(small_result, tmp_path):
    d = small_result.to_dict()
    for key in ("format", "ddp_pin_version"):
        d.pop(key)
    for key in ("format", "robot_recipe", "fingerprint", "body_masses"):
        d["problem"].pop(key)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(d))
    with pytest.warns(UserWarning, match="format 1"):
        back = load_result(path)
    assert back.problem.same_as(small_result.problem)


def test_design_regulator_takes_the_result_alone(small_result, cartesian):
    alone = design_regulator(small_result)
    old_order = design_regulator(small_result.problem, small_result)
    np.testing.assert_array_equal(alone.Kp, old_order.Kp)
    np.testing.assert_array_equal(alone.Kv, old_order.Kv)
    # a second argument that disagrees (another mass, same shapes and dt) is refused
    heavier = make_problem(cartesian.with_body_mass("z", 6.0), [0.1] * 3, [0.5] * 3, 0.4)
    with pytest.raises(ProblemError, match="fingerprint"):
        design_regulator(small_result, heavier)
    with pytest.raises(ProblemError, match="fingerprint"):
        design_regulator(heavier, small_result)


def test_play_takes_the_result_alone(small_result, cartesian, tmp_path, capsys):
    from ddp_pin.view import play

    out = play(small_result, html=tmp_path / "p.html")  # no robot= needed
    assert out.stat().st_size > 100_000
    with pytest.raises(DdpPinError, match="another model"):
        play(small_result, robot=cartesian.with_body_mass("z", 6.0), html=tmp_path / "q.html")
    # the CLI: a result file with transfer options is refused, they could only disagree
    path = small_result.save(tmp_path / "r.json")
    assert main(["play", str(path), "--q0", "0", "0", "0"]) == 2
    assert "leave out --q0" in _one_error_line(capsys.readouterr().err)
    # --dt, --integrator and --method too (--dt 0.005 played the 10 ms result, exit 0)
    more = ["--dt", "0.005", "--integrator", "rk4", "--method", "paper"]
    assert main(["play", str(path), *more]) == 2
    assert "leave out --dt --integrator --method" in _one_error_line(capsys.readouterr().err)


# ------------------------------------------------------------- item 4: threads
def test_eight_threads_solving_one_problem_agree_with_a_serial_solve(ma23):
    p = make_problem(ma23, [0, 0, 0], [0.5, 0.4, -0.3], 0.5)
    serial = solve(p)
    assert serial.converged
    results: list = [None] * 8
    errors: list = []
    barrier = threading.Barrier(8)

    def run(i):
        try:
            barrier.wait()
            results[i] = solve(p)
        except Exception as exc:  # noqa: BLE001 (reported below)
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert [r.status for r in results] == [serial.status] * 8
    for r in results:
        # the same arithmetic in each thread: identical to the last bit
        assert r.cost == serial.cost
        np.testing.assert_array_equal(r.u, serial.u)


# ------------------------------------------------------------- item 6: paper status
def test_paper_method_outside_the_bounds_is_not_converged(ma23, tmp_path, capsys):
    """MA23 at +-60 N m: the paper method stops with a 3.6 N m excess; it said converged.
    (Its line search fails there, where its frozen model predicts a decrease the robot's
    dynamics do not give: stalled for that reason first; `SolveResult` refuses a converged
    status outside the bounds as well.)"""
    p = make_problem(ma23, [0, 0, 0], [0.5, 0.5, 0.5], 0.5, u_min=-60, u_max=60)
    res = solve(p, method="paper")
    assert res.bound_violation > 1.0
    assert res.status is Status.STALLED and not res.converged
    shown = re.search(r"largest bound violation ([\d.e+-]+)", res.message)
    assert shown and float(shown.group(1)) == pytest.approx(res.bound_violation, rel=1e-2)
    forced = dataclasses.replace(res, status=Status.CONVERGED)
    assert "stalled outside the bounds: torques exceed them by up to" in forced.message
    argv = [
        "solve",
        "ma23",
        "--q0",
        "0",
        "0",
        "0",
        "--qf",
        "0.5",
        "0.5",
        "0.5",
        "--duration",
        "0.5",
        "--umin",
        "-60",
        "--umax",
        "60",
        "--method",
        "paper",
        "--quiet",
    ]
    assert main(argv) == 1
    # within the tolerance (the paper's own Table 1 transfer, 5e-4 of the bound) it stays
    table1 = solve(make_problem(load_robot("cartesian"), [0.1] * 3, [0.5] * 3, 0.4), method="paper")
    assert 0 < table1.bound_violation < 1e-3 * 100 and table1.converged


def test_a_converged_status_is_checked_against_the_bounds(small_result):
    bad = dataclasses.replace(small_result, u=small_result.u * 1.01)  # 1 N over 100 N
    assert small_result.converged and bad.status is Status.STALLED


# ---------------------------------------------------------- item 7: continuous joints
@pytest.fixture
def wheel_arm(tmp_path):
    path = tmp_path / "wheel_arm.urdf"
    path.write_text(WHEEL_ARM)
    return load_robot(path)


def test_continuous_joint_takes_one_angle(wheel_arm, tmp_path):
    assert (wheel_arm.nq, wheel_arm.nv) == (3, 2)
    p = make_problem(wheel_arm, [0.0, 0.1], [2.0, 0.3], 0.5)
    np.testing.assert_allclose(p.q_end, [math.cos(2.0), math.sin(2.0), 0.3], rtol=0, atol=1e-15)
    res = solve(p)
    assert res.converged, res.message
    # the independent check: the final (cos, sin) is at angle 2
    q_end = res.q[-1]
    assert math.atan2(q_end[1], q_end[0]) == pytest.approx(2.0, abs=1e-7)
    # saved results write one angle per joint, and load back
    d = json.loads(res.save(tmp_path / "r.json").read_text())
    assert d["problem"]["q0"] == [0.0, 0.1]
    assert d["problem"]["q_end"] == pytest.approx([2.0, 0.3], abs=1e-15)
    assert load_result(tmp_path / "r.json").problem.same_as(p)


def test_cos_sin_pairs_are_accepted_only_as_unit_vectors(wheel_arm):
    c, s = math.cos(2.0), math.sin(2.0)
    p = make_problem(wheel_arm, [1.0, 0.0, 0.1], [c, s, 0.3], 0.5)
    assert p.same_as(make_problem(wheel_arm, [0.0, 0.1], [2.0, 0.3], 0.5))
    with pytest.raises(ProblemError, match=r"not a unit \(cos, sin\) pair"):
        make_problem(wheel_arm, [1.0, 1.0, 0.1], [c, s, 0.3], 0.5)
    with pytest.raises(ProblemError, match="expected 2, one per joint"):
        make_problem(wheel_arm, [0.0, 0.1, 0.2, 0.3], [2.0, 0.3], 0.5)


def test_cli_takes_one_angle_per_continuous_joint(wheel_arm, capsys):
    path = str(wheel_arm.urdf_path)
    argv = ["solve", path, "--q0", "0", "0.1", "--qf", "2", "0.3", "--duration", "0.5", "--quiet"]
    assert main(argv) == 0, capsys.readouterr().err  # was "outside the joint limits [-1.01..]"


def test_continuous_joint_locked_by_angle():
    r = load_robot(
        "double_pendulum_continuous", joints=["joint1"], locked_configuration={"joint2": 0.3}
    )
    assert r.locked_configuration[2:] == pytest.approx((math.cos(0.3), math.sin(0.3)))


# ----------------------------------------------------------- item 8: --out first
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda d: d / "missing" / "r.json", "does not exist"),
        (lambda d: d / "afile" / "r.json", "is a file, not a folder"),
        (lambda d: d, "is a directory"),
        (lambda d: d / "r.txt", r"use a \.json or \.npz file"),
    ],
    ids=["missing-folder", "through-a-file", "a-folder", "bad-suffix"],
)
def test_out_is_checked_before_solving(tmp_path, capsys, monkeypatch, make, match):
    (tmp_path / "afile").write_text("x")
    calls = []
    monkeypatch.setattr("ddp_pin.solver.solve", lambda *a, **k: calls.append(1))
    assert main(["solve", *SMALL, "--out", str(make(tmp_path))]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert re.search(match, line) and not calls


def test_min_duration_out_is_checked_first(tmp_path, capsys):
    out = tmp_path / "missing" / "d.json"
    argv = [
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
    assert main(argv) == 2
    assert "does not exist" in _one_error_line(capsys.readouterr().err)


# ------------------------------------------------------ item 9: broken result files
def _npz_of_another_program(path):
    np.savez(path, a=np.arange(3))


def _truncated_npz(small_result):
    def make(path):
        small_result.save(path)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])

    return make


@pytest.mark.parametrize(
    ("name", "make"),
    [
        (
            "lacks.json",
            lambda r: (
                lambda p: p.write_text(
                    json.dumps({**r.to_dict(), "problem": {"robot": "cartesian"}})
                )
            ),
        ),
        (
            "string.json",
            lambda r: lambda p: p.write_text(json.dumps({**r.to_dict(), "problem": "cartesian"})),
        ),
        ("list.json", lambda r: lambda p: p.write_text("[1, 2]")),
        ("binary.json", lambda r: lambda p: p.write_bytes(bytes(range(256)))),
        ("truncated.npz", _truncated_npz),
        ("random.npz", lambda r: lambda p: p.write_bytes(np.random.default_rng(0).bytes(4000))),
        ("other.npz", lambda r: _npz_of_another_program),
        (
            "array.npz",
            lambda r: (
                lambda p: (
                    np.save(p.with_suffix(".npy"), np.ones(3)) or p.with_suffix(".npy").rename(p)
                )
            ),
        ),
        ("zip.npz", lambda r: lambda p: zipfile.ZipFile(p, "w").close()),
    ],
)
def test_play_on_a_broken_file_is_one_line_exit_2(small_result, tmp_path, capsys, name, make):
    path = tmp_path / name
    make(small_result)(path)
    assert main(["play", str(path), "--html", str(tmp_path / "p.html")]) == 2
    _one_error_line(capsys.readouterr().err)
    with pytest.raises(DdpPinError):
        load_result(path)


# ------------------------------------------------------------ item 10: strict JSON
def _strict_load(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def test_paper_method_result_is_strict_json(cartesian, tmp_path):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4), method="paper")
    assert math.isnan(res.iterations[0].decrease)
    d = _strict_load(res.save(tmp_path / "r.json").read_text())
    assert d["iterations"][0]["decrease"] is None
    assert math.isnan(load_result(tmp_path / "r.json").iterations[0].decrease)


def test_a_nan_result_is_strict_json(small_result, tmp_path):
    bad = dataclasses.replace(
        small_result, x=small_result.x * np.nan, cost=math.nan, status=Status.STALLED
    )
    d = _strict_load(bad.save(tmp_path / "nan.json").read_text())
    assert d["cost"] is None and d["x"][0][0] is None
    back = load_result(tmp_path / "nan.json")
    assert np.isnan(back.x).all() and math.isnan(back.cost)
    meta = np.load(bad.save(tmp_path / "nan.npz"))["meta"]
    _strict_load(str(meta))


# ----------------------------------------------------------- item 11: huge horizons
def test_huge_horizon_is_refused_with_the_estimate(ma23, monkeypatch, capsys):
    monkeypatch.setattr(ddp_pin.problem, "available_memory", lambda: 8 * 10**9)
    with pytest.raises(ProblemError, match=r"N = 10000000 steps .* about 7\d\.?\d* GB .* 8 GB"):
        make_problem(ma23, [0, 0, 0], [0.1, 0.1, 0.1], 100.0, dt=1e-5)
    argv = [
        "solve",
        "ma23",
        "--q0",
        "0",
        "0",
        "0",
        "--qf",
        "0.1",
        "0.1",
        "0.1",
        "--duration",
        "100",
        "--dt",
        "1e-5",
    ]
    assert main(argv) == 2
    assert "GB to solve" in _one_error_line(capsys.readouterr().err)
    make_problem(ma23, [0, 0, 0], [0.1, 0.1, 0.1], 1.0, dt=1e-3)  # 1000 steps: fine


@pytest.mark.parametrize("name", ["ma23", "panda"])
def test_memory_estimate_bounds_the_measured_peak(name):
    """tracemalloc's peak of a 2000-step solve is below the estimate, and above a third."""
    r = load_robot(name)
    q0 = np.clip(r.neutral(), r.lower_limit + 0.1, r.upper_limit - 0.1)
    q1 = q0.copy()
    q1[0] += 0.1
    p = make_problem(r, q0, q1, 20.0, u_min=-1e3, u_max=1e3)
    solve(p, max_iter=2)  # compile first: numba's own allocations are not the solve's
    tracemalloc.start()
    try:
        solve(p, max_iter=3)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    estimate = ddp_pin.problem.solve_memory(p.N, r.nq, r.nv) - 50_000_000  # per-knot part
    assert peak / 3 < estimate and peak < estimate * 1.05, (peak, estimate)


# ---------------------------------------------------------- item 12: tracebacks
def test_reproduce_out_existing_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "existing"
    f.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(f)]) == 2
    assert "is a file, not a folder" in _one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("Q", "Q1", "0.4"), r"duration = '0\.4' \(str\); give a number"),
        (("Q", "Q1", np.array([0.4])), r"duration = array\(\[0\.4\]\)"),
        ((None, "Q1", 0.4), r"q0 is None; give 3 values"),
        (("Q", None, 0.4), r"q_end is None"),
        (("Q", "Q1", True), r"duration = True"),
        (("Q", ["a", "b", "c"], 0.4), r"q_end = \['a', 'b', 'c'\]: give 3 numbers"),
    ],
)
def test_make_problem_bad_arguments_raise_problem_error(ma23, args, match):
    sub = {"Q": [0, 0, 0], "Q1": [0.1, 0.1, 0.1]}
    q0, q1, duration = (sub.get(a, a) if isinstance(a, str) else a for a in args)
    with pytest.raises(ProblemError, match=match):
        make_problem(ma23, q0, q1, duration)


def test_make_problem_accepts_a_robot_name(ma23):
    p = make_problem("ma23", [0, 0, 0], [0.1, 0.1, 0.1], 0.4)
    assert p.same_as(make_problem(ma23, [0, 0, 0], [0.1, 0.1, 0.1], 0.4))
    assert make_problem(ma23, [0, 0, 0], [0.1] * 3, np.float64(0.4)).N == 40
    with pytest.raises(RobotError, match="unknown robot 'ma24'"):
        make_problem("ma24", [0, 0, 0], [0.1, 0.1, 0.1], 0.4)
    with pytest.raises(ProblemError, match="give a Robot"):
        make_problem(42, [0, 0, 0], [0.1, 0.1, 0.1], 0.4)


@pytest.mark.parametrize("method", ["default", "paper"])
def test_all_nan_initial_guess_is_refused(ma23, method):
    p = make_problem(ma23, [0, 0, 0], [0.1, 0.1, 0.1], 0.4)
    with pytest.raises(ProblemError, match="non-finite"):
        solve(p, method=method, initial_guess=np.full((p.N, 3), np.nan))


@pytest.mark.parametrize(
    ("locked", "match"),
    [
        ({"shoulder_azimuth": math.nan}, "at nan; give a finite value"),
        ({"shoulder_azimuth": 1e300}, r"at 1e\+300, outside its limits \[-3, 3\]"),
        ({"shoulder_azimuth": "abc"}, "give a number"),
        ([math.nan, 0.0, 0.0], "at nan"),
        ([50.0, 0.0, 0.0], "outside its limits"),
    ],
)
def test_nan_or_absurd_locked_configuration_is_refused(locked, match):
    with pytest.raises(RobotError, match=match):
        load_robot("ma23", joints=["shoulder_elevation", "elbow"], locked_configuration=locked)


# --------------------------------------------------------- item 13: misleading output
@pytest.mark.parametrize("port", ["99999", "0", "-5"])
def test_play_bad_port_is_refused_before_solving(port, capsys, monkeypatch):
    calls = []
    monkeypatch.setattr("ddp_pin.solver.solve", lambda *a, **k: calls.append(1))
    assert main(["play", *SMALL, "--port", port]) == 2
    assert "1..65535" in _one_error_line(capsys.readouterr().err) and not calls
    from ddp_pin.view import MeshcatServer

    with pytest.raises(DdpPinError, match="1..65535"):
        MeshcatServer(port=int(port))


def test_umin_minus_inf_is_read_and_refused_clearly(capsys):
    argv = ["solve", *SMALL, "--umin", "-inf", "--quiet"]
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "torque bounds must be finite" in line  # not argparse's "expected one argument"


def test_umin_in_scientific_notation_is_a_number(capsys):
    assert main(["solve", *SMALL, "--umin", "-1e2", "--umax", "1e2", "--quiet"]) == 0


def test_user_urdf_copy_keeps_its_folder(user_ma23, tmp_path):
    """Copying a user's URDF elsewhere: the copy is another robot path, same fingerprint."""
    copy = tmp_path / "copy.urdf"
    shutil.copy(user_ma23, copy)
    assert load_robot(copy).fingerprint() == load_robot(user_ma23).fingerprint()
    assert load_robot(copy).fingerprint() != load_robot("ma23").fingerprint()


def test_the_bound_check_is_relative_to_each_joints_bound(ma23):
    """An audit judged MA23's torques against bounds of +-1e-4 N m: 5.9e-4 N m (5.9 times
    the bound) passed as converged, under a tolerance floored at 1e-3 N m. Each joint is
    now measured against its own bound, whatever the units."""
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    res = solve(p)
    assert res.converged
    for s in (1e-5, 1.0, 1e5):
        peak = np.abs(res.u).max(axis=0)
        tight = p.with_(u_min=-peak * s / 5.9, u_max=peak * s / 5.9)
        forced = dataclasses.replace(res, problem=tight, u=res.u * s, status=Status.CONVERGED)
        assert forced.status is Status.STALLED
        assert re.search(r"by up to [\d.e+-]+ on '\w+' \(4\.9 of its bound", forced.message)
        within = p.with_(u_min=-peak * s / (1 + 5e-4), u_max=peak * s / (1 + 5e-4))  # 5e-4 out
        ok = dataclasses.replace(res, problem=within, u=res.u * s, status=Status.CONVERGED)
        assert ok.status is Status.CONVERGED
