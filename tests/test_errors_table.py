"""Documented errors that no other test raised (issue 16 item 3), as one table.

Each row of `ROWS` is a callable taking a `Context` (lazily solved data shared by the
rows), the exception class expected and a regular expression its message must match.
The messages come from the source: they name the value at fault and what is valid.
"""

import dataclasses
import functools
import json

import numpy as np
import pytest

from ddp_pin import (
    DdpPinError,
    ProblemError,
    RobotError,
    SolveResult,
    design_regulator,
    load_robot,
    make_problem,
    simulate_closed_loop,
    solve,
)

INERTIA = 'ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"'


def slide_urdf(effort: str) -> str:
    """One prismatic joint ``slide`` moving a 1 kg link, with the given effort limit."""
    return (
        '<?xml version="1.0"?>\n<robot name="t"><link name="base"/>'
        f'<link name="l1"><inertial><mass value="1"/><inertia {INERTIA}/></inertial></link>'
        '<joint name="slide" type="prismatic"><parent link="base"/><child link="l1"/>'
        f'<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="{effort}" velocity="1"/>'
        "</joint></robot>"
    )


class Context:
    """What the rows need, built on first use: a cartesian problem, its solve, a regulator."""

    def __init__(self, cartesian, tmp_path):
        self.robot = cartesian
        self.tmp = tmp_path

    @functools.cached_property
    def problem(self):
        return make_problem(self.robot, [0.1] * 3, [0.5] * 3, 0.4)

    @functools.cached_property
    def result(self) -> SolveResult:
        return solve(self.problem)

    @functools.cached_property
    def regulator(self):
        return design_regulator(self.problem, self.result)

    def file(self, name: str, text: str):
        path = self.tmp / name
        path.write_text(text)
        return path


@pytest.fixture(scope="module")
def shared(cartesian, tmp_path_factory):
    return Context(cartesian, tmp_path_factory.mktemp("errors"))


def _nan_guess(c):
    us = np.zeros((c.problem.N, 3))
    us[7, 1] = np.nan
    return solve(c.problem, initial_guess=us)


def _missing_effort(c):
    return make_problem(load_robot(c.file("noeffort.urdf", slide_urdf("0"))), [0.0], [0.5], 0.4)


#: a continuous joint may omit <limit>: Pinocchio then reads an infinite effort limit
CONTINUOUS_NO_LIMIT = """<?xml version="1.0"?>
<robot name="wheel">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.25"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/></joint>
</robot>
"""


def _infinite_effort(c):
    return make_problem(load_robot(c.file("wheel.urdf", CONTINUOUS_NO_LIMIT)), [0.0], [1.0], 1.0)


def _with(c, **changes) -> str:
    """The JSON of the shared result with some top-level entries changed."""
    return json.dumps({**c.result.to_dict(), **changes})


#: id -> (callable of a Context, exception class, regular expression of the message)
ROWS = {
    # session 22's audit: a raw TypeError, a bool taken as 1.0, "'.' is a directory"
    "with-unknown-field": (
        lambda c: c.problem.with_(foo=1),
        ProblemError,
        r"TransferProblem has no field 'foo'; the fields: robot, q0, q_end, duration",
    ),
    "q0-bool": (
        lambda c: make_problem(c.robot, [True, 0.1, 0.1], [0.5] * 3, 0.4),
        ProblemError,
        r"q0 = \[True, 0\.1, 0\.1\] holds a bool: give 3 numbers",
    ),
    "bounds-bool": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, u_max=np.array([True] * 3)),
        ProblemError,
        r"u_max = array\(\[ True,  True,  True\]\) holds a bool",
    ),
    "simulate-substeps-not-rk4": (
        lambda c: simulate_closed_loop(c.regulator, c.robot, method="solve_ivp", substeps=5),
        ProblemError,
        r"substeps = 5 is for method='rk4'; method='solve_ivp' chooses its own steps",
    ),
    "robot-empty": (
        lambda c: load_robot(""),
        RobotError,
        r"robot '' is empty: give a URDF path or one of cartesian, ma23",
    ),
    # solve: the initial guess
    "guess-shape": (
        lambda c: solve(c.problem, initial_guess=np.zeros((3, 3))),
        ProblemError,
        r"initial guess has shape \(3, 3\); expected \(N, nv\) = \(40, 3\)",
    ),
    "guess-nan": (_nan_guess, ProblemError, "initial guess has non-finite torques"),
    "guess-not-numbers": (
        lambda c: solve(c.problem, initial_guess="abc"),
        ProblemError,
        r"initial guess 'abc' is not torques: give an array \(N, nv\) = \(40, 3\)",
    ),
    "solve-not-a-problem": (
        lambda c: solve("cartesian"),
        ProblemError,
        r"problem = 'cartesian' \(str\): give a TransferProblem",
    ),
    "solve-options-dict": (
        lambda c: solve(c.problem, options={"max_iter": 3}),
        ProblemError,
        r"options = \{'max_iter': 3\} is a dict: give SolverOptions\(\.\.\.\) or the options "
        r"as keywords",
    ),
    # TransferProblem: the torque weight R
    "R-not-numbers": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, R="abc"),
        ProblemError,
        r"R = 'abc' is not a matrix of numbers; give a symmetric positive definite 3x3",
    ),
    "R-scalar": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, R=2.0),
        ProblemError,
        r"R has shape \(\); give .* 3x3 matrix \(default: the identity\), e\.g\. 2 \* np\.eye",
    ),
    "R-indefinite": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, R=np.diag([1.0, -2.0, 1.0])),
        ProblemError,
        r"is not positive definite \(smallest eigenvalue -2\)",
    ),
    "velocity-limits-not-numbers": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, velocity_limits=["a"] * 3),
        ProblemError,
        r"velocity_limits = \['a', 'a', 'a'\]: give 'urdf', 3 numbers > 0",
    ),
    "steps-overflow": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.4, dt=1e-320),
        ProblemError,
        r"= inf steps, more than 1e\+09 \(a solve stores every step\): use a larger dt",
    ),
    "guess-inf-result": (
        lambda c: solve(
            c.problem,
            initial_guess=dataclasses.replace(c.result, u=np.full_like(c.result.u, np.inf)),
        ),
        ProblemError,
        "initial guess has non-finite torques",
    ),
    # TransferProblem
    "duration-zero": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, 0.0),
        ProblemError,
        r"duration = 0\.0 s: must be > 0",
    ),
    "duration-negative": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, -0.4),
        ProblemError,
        r"duration = -0\.4 s: must be > 0",
    ),
    "duration-nan": (
        lambda c: make_problem(c.robot, [0.1] * 3, [0.5] * 3, float("nan")),
        ProblemError,
        "must be > 0",
    ),
    "effort-missing": (
        _missing_effort,
        ProblemError,
        r"no effort limit for joints \['slide \(effort 0\)'\] \(effort 0 means none in URDF "
        r"terms\); give the torque bounds u_min/u_max \(--umin/--umax on the command line\)",
    ),
    "effort-infinite": (
        _infinite_effort,
        ProblemError,
        r"no effort limit for joints \['j1 \(no <limit>\)'\] \(effort 0 means none in URDF "
        r"terms\); give the torque bounds",
    ),
    # load_robot
    "root-not-robot": (
        lambda c: load_robot(c.file("model.urdf", '<?xml version="1.0"?>\n<sdf></sdf>')),
        RobotError,
        r"root element is <sdf>, a URDF needs <robot>",
    ),
    "locked-without-joints": (
        lambda c: load_robot("cartesian", locked_configuration={"z": 0.2}),
        RobotError,
        "locked_configuration given without joints: nothing is locked",
    ),
    "locked-unknown-joint": (
        lambda c: load_robot("cartesian", joints=["x", "y"], locked_configuration={"w": 0.2}),
        RobotError,
        "locked_configuration names unknown joint 'w' on 'cartesian'",
    ),
    "locked-vector-size": (
        lambda c: load_robot("cartesian", joints=["x", "y"], locked_configuration=[0.1, 0.2]),
        RobotError,
        r"locked_configuration has 2 entries; 'cartesian' needs nq=3",
    ),
    # a continuous joint locked by name takes an angle (issue 11 item 7); a full
    # configuration must hold a unit (cos, sin) pair
    "locked-continuous-not-unit": (
        lambda c: load_robot(
            "double_pendulum_continuous",
            joints=["joint1"],
            locked_configuration=[1.0, 0.0, 0.3, 0.3],
        ),
        RobotError,
        r"continuous joint 'joint2' at \(cos, sin\) = \(0\.3, 0\.3\), not a unit",
    ),
    # Robot copies
    "body-mass-unknown-joint": (
        lambda c: c.robot.with_body_mass("w", 2.0),
        RobotError,
        r"unknown joint 'w' on 'cartesian'; joints are \['x', 'y', 'z'\]",
    ),
    "body-mass-negative": (
        lambda c: c.robot.with_body_mass("z", -1.0),
        RobotError,
        r"mass for joint 'z' must be > 0 kg, got -1\.0",
    ),
    "body-mass-zero": (
        lambda c: c.robot.with_body_mass("z", 0.0),
        RobotError,
        r"mass for joint 'z' must be > 0 kg, got 0\.0",
    ),
    "body-scaled-unknown-joint": (
        lambda c: c.robot.with_body_scaled("w", 2.0),
        RobotError,
        r"unknown joint 'w'",
    ),
    "payload-unknown-frame": (
        lambda c: c.robot.with_payload(1.0, frame="gripper"),
        RobotError,
        r"unknown frame 'gripper' for payload on 'cartesian'",
    ),
    "payload-removes-the-body": (
        # the z body has 4 kg (ram 3 kg + load 1 kg, merged by Pinocchio)
        lambda c: c.robot.with_payload(-5.0),
        RobotError,
        r"payload -5\.0 kg leaves body of joint 'z' with mass -1 kg",
    ),
    # SolveResult files
    "save-bad-suffix": (
        lambda c: c.result.save(c.tmp / "r.txt"),
        DdpPinError,
        r"cannot write '.*r\.txt': use a \.json or \.npz file",
    ),
    "load-bad-suffix": (
        lambda c: SolveResult.load(c.file("r.csv", "1,2\n")),
        DdpPinError,
        r"cannot load '.*r\.csv': use a \.json or \.npz file",
    ),
    "load-missing-file": (
        lambda c: SolveResult.load(c.tmp / "missing.json"),
        DdpPinError,
        r"result file '.*missing\.json' does not exist",
    ),
    "load-bad-json": (
        lambda c: SolveResult.load(c.file("bad.json", '{"problem": ')),
        DdpPinError,
        r"bad\.json: not a ddp-pin result \(",
    ),
    "load-json-missing-key": (
        lambda c: SolveResult.load(c.file("partial.json", '{"problem": {}, "method": "x"}')),
        DdpPinError,
        r"partial\.json: not a ddp-pin result \(missing or bad 't'\)",
    ),
    "load-json-bad-status": (
        lambda c: SolveResult.load(c.file("status.json", _with(c, status="done"))),
        DdpPinError,
        r"status\.json: not a ddp-pin result \(missing or bad 'done' is not",
    ),
    "load-json-min-duration": (
        lambda c: SolveResult.load(
            c.file("md.json", json.dumps({"t_min": 0.3, "result": c.result.to_dict()}))
        ),
        DdpPinError,
        r"md\.json: a minimum-duration search \(ddp-pin min-duration --out\), not one solve",
    ),
    "load-json-x-short": (
        lambda c: SolveResult.load(c.file("short.json", _with(c, x=c.result.to_dict()["x"][:-3]))),
        DdpPinError,
        r"short\.json: broken result: x has shape \(38, 6\), its problem \(N = 40, nq = 3, "
        r"nv = 3\) needs \(41, 6\)",
    ),
    "load-json-u-null": (
        lambda c: SolveResult.load(
            c.file("unull.json", _with(c, u=[[None] * 3] + c.result.to_dict()["u"][1:]))
        ),
        DdpPinError,
        r"unull\.json: broken result: u has non-finite entries",
    ),
    # payloads
    "payload-negative-inertia": (
        lambda c: load_robot("ur5").with_payload(-0.18),
        RobotError,
        r"leaves body of joint 'wrist_3_joint' with principal moments .* a negative one",
    ),
    "payload-on-the-universe": (
        lambda c: load_robot("ma23").with_payload(1.0, frame="universe"),
        RobotError,
        r"frame 'universe' is fixed to the universe: a payload there moves with no joint",
    ),
    # Regulator and closed loop
    "hold-horizon-nan": (
        lambda c: design_regulator(c.result, hold_horizon=float("nan")),
        ProblemError,
        r"hold_horizon = nan s must be at least one period dt = 0\.01 s",
    ),
    "hold-horizon-huge": (
        lambda c: design_regulator(c.result, hold_horizon=1e4),
        ProblemError,
        r"hold_horizon = 10000\.0 s is 1000000 periods, more than 100000",
    ),
    "closed-loop-x0-nan": (
        lambda c: simulate_closed_loop(c.regulator, c.robot, x0=[float("nan")] * 6),
        ProblemError,
        r"x0 = \[nan, nan, nan, nan, nan, nan\] has non-finite entries",
    ),
    "settle-time-none": (
        lambda c: simulate_closed_loop(c.regulator, c.robot, settle_time=None),
        ProblemError,
        r"settle_time = None s must be a number >= 0",
    ),
    "regulator-u-min-above-u-max": (
        lambda c: dataclasses.replace(c.regulator, u_min=c.regulator.u_max + 1.0),
        ProblemError,
        r"u_min \[101\.0, 101\.0, 101\.0\] > u_max \[100\.0, 100\.0, 100\.0\]",
    ),
    "regulator-result-of-another-robot": (
        lambda c: design_regulator(
            c.problem,
            dataclasses.replace(c.result, problem=make_problem("ma23", [0.1] * 3, [0.5] * 3, 0.4)),
        ),
        ProblemError,
        r"result was solved for robot 'ma23' with dt = 0\.01 s; the problem is "
        r"robot 'cartesian'",
    ),
}


@pytest.mark.parametrize(("call", "kind", "message"), ROWS.values(), ids=ROWS.keys())
def test_documented_error_is_raised(shared, call, kind, message):
    with pytest.raises(kind, match=message) as info:
        call(shared)
    assert isinstance(info.value, DdpPinError)  # one root for every deliberate error


def test_the_rows_are_good_inputs_but_for_the_fault(shared):
    """The same calls with the fault removed succeed, so each row tests only its fault."""
    c = shared
    assert solve(c.problem, initial_guess=c.result.u).converged
    ok = load_robot(c.file("effort.urdf", slide_urdf("10")))
    assert make_problem(ok, [0.0], [0.5], 0.4).u_max.tolist() == [10.0]
    assert (
        make_problem(
            load_robot(c.file("noeffort2.urdf", slide_urdf("0"))),
            [0.0],
            [0.5],
            0.4,
            u_min=-1.0,
            u_max=1.0,
        ).N
        == 40
    )
    assert load_robot("cartesian", joints=["x", "y"], locked_configuration={"z": 0.2}).nv == 2
    assert c.robot.with_payload(-3.0).model.inertias[3].mass == pytest.approx(1.0)
    assert dataclasses.replace(c.regulator, u_min=c.regulator.u_max).N == 40


def test_every_exception_class_lives_in_errors_py():
    """One home for the exception classes (issue 12): a class deriving from an exception
    anywhere else in the package is a defect; errors.py's are all DdpPinError's."""
    import ast
    import inspect
    from pathlib import Path

    import ddp_pin.errors as errors

    root = Path(errors.__file__).parent
    outside = []
    for path in root.rglob("*.py"):
        if path.name == "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = {getattr(b, "id", getattr(b, "attr", "")) for b in node.bases}
                if any(b.endswith(("Error", "Exception")) for b in bases):
                    outside.append(f"{path.relative_to(root)}: {node.name}")
    assert not outside, outside
    classes = [
        c for _, c in inspect.getmembers(errors, inspect.isclass) if c.__module__ == errors.__name__
    ]
    assert len(classes) >= 8 and all(issubclass(c, errors.DdpPinError) for c in classes)
