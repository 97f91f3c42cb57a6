"""Robots and transfers of example-robot-data that the suite had not solved (session 16's audit).

Each test failed before its fix: an infeasible verdict on a finger_edu transfer that SciPy
SLSQP solves inside the bounds and the position limits, the hint to run xacro on expanded
URDFs (every example-robot-data URDF keeps ``xmlns:xacro``, some ``${...}`` in comments),
and an empty ``<robot>`` reported as "yourdfpy cannot read it: 'name'".
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ddp_pin import load_robot, make_problem, solve
from ddp_pin.errors import RobotError
from ddp_pin.robot import example_robot_data_dir


def test_a_finger_transfer_slsqp_solves_is_not_called_infeasible():
    """finger_edu at 0.41 of its free optimum's torques, the middle joint's goal 0.05 rad
    from its limit, semi-implicit, 0.92 s: the verdict was infeasible (SciPy's TRF, 30
    evaluations a start, ended 1.2 from the goal); SLSQP on the same residual reaches it,
    and torques found so end at the goal inside the bounds and the limits."""
    robot = load_robot(example_robot_data_dir() / "finger_edu_description/robots/finger_edu.urdf")
    ub = np.array([0.019225914859539228, 0.010512370736660448, 0.030004514767087417])
    p = make_problem(
        robot,
        [0.6037926113997181, -0.15650788511059233, 1.8483982682591185],
        [0.8304299543793466, 1.52079632679, 1.1984886237179033],
        0.92,
        dt=0.02,
        integrator="semi-implicit",
        u_min=-ub,
        u_max=ub,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = solve(p)
    assert res.status.value != "infeasible", res.message
    assert "infeasible" not in res.message
    xs = p.model.rollout(p.x0, res.u)
    assert np.abs(p.model.state_difference(p.x_end, xs[-1])).max() <= 1e-7
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
    assert p.limit_violation(xs) <= 1e-8


BAD_INERTIA = '<inertia ixx="0.001" iyy="0.001" izz="0.01" ixy="0" ixz="0" iyz="0"/>'


def _urdf(header: str, comment: str) -> str:
    return (
        f'<?xml version="1.0"?>{header}{comment}<link name="base"/>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
        f'<link name="l1"><inertial><mass value="1"/>{BAD_INERTIA}</inertial></link></robot>'
    )


def test_an_expanded_urdf_is_not_told_to_run_xacro(tmp_path):
    """xacro's output keeps xmlns:xacro and the ``${...}`` of comments (PR2, Tiago, Allegro,
    ANYmal-Kinova of example-robot-data): their inertia errors ended with "it looks like an
    unexpanded xacro file: run xacro first", which xacro would not change."""
    path = tmp_path / "expanded.urdf"
    path.write_text(
        _urdf(
            '<robot name="t" xmlns:xacro="http://wiki.ros.org/xacro">',
            '<!-- <origin xyz="${0.09/2.0} 0 0"/> -->',
        )
    )
    with pytest.raises(RobotError) as err:
        load_robot(path)
    assert "triangle inequality" in str(err.value)
    assert "xacro" not in str(err.value)
    xacro = tmp_path / "arm.urdf.xacro"  # a .xacro name still gets the hint
    xacro.write_text(_urdf('<robot name="t">', ""))
    with pytest.raises(RobotError, match="triangle inequality.*run xacro first"):
        load_robot(xacro)


def test_an_empty_robot_is_refused_saying_so(tmp_path):
    """example-robot-data's ur_description/urdf/ur3.urdf is an empty, nameless <robot>."""
    path = tmp_path / "empty.urdf"
    path.write_text('<?xml version="1.0"?><robot xmlns:xacro="http://wiki.ros.org/xacro"></robot>')
    with pytest.raises(RobotError, match=r"has no <link>: there is no robot to load"):
        load_robot(path)
    named = tmp_path / "nameless.urdf"
    named.write_text(
        _urdf("<robot>", "").replace(BAD_INERTIA, BAD_INERTIA.replace("0.01", "0.001"))
    )
    with pytest.raises(RobotError, match=r"<robot> element has no name attribute"):
        load_robot(named)


TIAGO_ARM = [f"arm_{i}_joint" for i in range(1, 8)]
PR2_RIGHT_ARM = [
    "r_shoulder_pan_joint", "r_shoulder_lift_joint", "r_upper_arm_roll_joint",
    "r_elbow_flex_joint", "r_forearm_roll_joint", "r_wrist_flex_joint", "r_wrist_roll_joint",
]  # fmt: skip


def test_tiago_and_the_pr2_arm_load_around_inertias_that_never_move():
    """Both were refused whole (session 22's audit): Tiago for its antennas, fixed to the
    base, PR2 for two head sensors; neither link moves with the arm's joints."""
    erd = example_robot_data_dir()
    tiago = load_robot(erd / "tiago_description/robots/tiago_no_hand.urdf", joints=TIAGO_ARM)
    assert tiago.joint_names == tuple(TIAGO_ARM)
    assert [n.split("'")[1] for n in tiago.notes] == [
        "base_antenna_left_link",
        "base_antenna_right_link",
    ]
    pr2_path = erd / "pr2_description/urdf/pr2.urdf"
    with pytest.raises(
        RobotError, match=r"'sensor_mount_link'.*leave 'head_tilt_joint', 'head_pan_joint'"
    ):
        load_robot(pr2_path)
    pr2 = load_robot(pr2_path, joints=PR2_RIGHT_ARM)
    assert pr2.model.nv == 7
    assert any("sensor_mount_link" in n and "does not move" in n for n in pr2.notes)
    # and a transfer of the Tiago arm solves to its goal inside the bounds
    q0 = np.array([0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    p = make_problem(tiago, q0, q0 + 0.2, 0.4, dt=0.02, integrator="semi-implicit")
    res = solve(p)
    assert res.converged, res.message
    assert np.all(res.u <= p.u_max) and np.all(res.u >= p.u_min)
