import subprocess
import sys
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import RobotError, load_robot, make_problem, solve
from ddp_pin.robot import known_robot_names

GOOD_LINKS = """
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
"""


def write(tmp_path, body, name="r.urdf"):
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="t">{body}</robot>')
    return path


def raw(tmp_path, text):
    path = tmp_path / "raw.urdf"
    path.write_text(text)
    return path


def joint(name="j1", parent="base", child="l1", jtype="revolute"):
    return textwrap.dedent(f"""
      <joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>""")


def test_bundled_robots_load(cartesian, ma23):
    assert cartesian.joint_names == ("x", "y", "z")
    assert ma23.joint_names == ("shoulder_azimuth", "shoulder_elevation", "elbow")
    for r in (cartesian, ma23):
        assert r.nq == r.nv == 3
        assert np.allclose(r.effort_limit, 100.0)
        assert len(r.visual_model.geometryObjects) > 3
        assert r.model.existFrame(r.tool_frame)


def test_cartesian_matches_analytic_model(cartesian):
    """D = diag(8, 6, 4) kg, h = 0, g = (0, 0, 4 * 9.81) N at random states (exact: 1e-12)."""
    rng = np.random.default_rng(1)
    data = cartesian.model.createData()
    for _ in range(20):
        q = rng.uniform(0.0, 1.5, 3)
        v = rng.normal(size=3)
        M = pin.crba(cartesian.model, data, q)
        assert np.allclose(np.triu(M) + np.triu(M, 1).T, np.diag([8.0, 6.0, 4.0]), atol=1e-12)
        nle = pin.nonLinearEffects(cartesian.model, data, q, v)
        assert np.allclose(nle, [0.0, 0.0, 4 * 9.81], atol=1e-12)


def test_example_robot_data_arm_and_subset():
    ur5 = load_robot("ur5")
    assert ur5.nv == 6 and len(ur5.visual_model.geometryObjects) >= 6
    panda = load_robot("panda", joints=[f"panda_joint{i}" for i in range(1, 8)])
    assert panda.nv == 7 and "panda_finger_joint1" not in panda.joint_names


def test_locked_configuration_moves_the_locked_joint():
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
    a = load_robot("ur5", joints=joints)
    b = load_robot("ur5", joints=joints, locked_configuration={"wrist_1_joint": 1.0})
    q = np.zeros(3)
    assert a.nv == b.nv == 3
    assert not np.allclose(a.tool_position(q), b.tool_position(q))


def test_continuous_joint_robot_has_nq_ne_nv():
    r = load_robot("double_pendulum_continuous")
    assert r.nq == 2 * r.nv


def test_payload_and_body_mass(cartesian):
    heavy = cartesian.with_body_mass("z", 6.0)
    data = heavy.model.createData()
    g = pin.computeGeneralizedGravity(heavy.model, data, np.full(3, 0.3))
    assert np.isclose(g[2], 6 * 9.81)
    loaded = cartesian.with_payload(2.0)
    g2 = pin.computeGeneralizedGravity(loaded.model, loaded.model.createData(), np.zeros(3))
    assert np.isclose(g2[2], 6 * 9.81)
    # the nominal robot is untouched
    g0 = pin.computeGeneralizedGravity(cartesian.model, cartesian.model.createData(), np.zeros(3))
    assert np.isclose(g0[2], 4 * 9.81)


@pytest.mark.parametrize("factor", ["2", 0, -1.0, float("nan"), float("inf"), True, None])
def test_a_mass_factor_that_is_not_a_positive_number_is_named(cartesian, factor):
    with pytest.raises(RobotError, match=r"mass factor for joint 'z' must be a finite number > 0"):
        cartesian.with_body_scaled("z", factor)


@pytest.mark.parametrize("frame", [3, 1.5, ["tool"]])
def test_a_payload_frame_that_is_not_a_name_is_named(cartesian, frame):
    with pytest.raises(RobotError, match=r"payload frame must be a frame name \(a string\)"):
        cartesian.with_payload(1.0, frame=frame)


def test_a_scaled_body_has_its_mass_times_the_factor(cartesian):
    g = pin.computeGeneralizedGravity
    scaled = cartesian.with_body_scaled("z", 1.5)
    assert np.isclose(g(scaled.model, scaled.model.createData(), np.zeros(3))[2], 6 * 9.81)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p / "missing.urdf", "does not exist"),
        (lambda p: raw(p, "<robot><link"), "not valid XML"),
        (lambda p: write(p, GOOD_LINKS + joint(child="nolink")), "child link 'nolink'"),
        (
            lambda p: write(p, '<link name="base"/><link name="l1"/>' + joint()),
            "has no <inertial>",
        ),
        (
            lambda p: write(
                p,
                '<link name="base"/><link name="l1"><inertial><mass value="0"/>'
                '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                + joint(),
            ),
            "mass 0",
        ),
        (lambda p: write(p, GOOD_LINKS + joint(jtype="fixed")), "no movable joint"),
        (lambda p: write(p, GOOD_LINKS + joint(jtype="floating")), "fixed-base"),
    ],
    ids=[
        "missing",
        "not-xml",
        "missing-link",
        "no-inertial",
        "zero-mass",
        "no-movable",
        "floating",
    ],
)
def test_bad_urdf_gets_a_clear_error(tmp_path, make, match):
    with pytest.raises(RobotError, match=match):
        load_robot(make(tmp_path))


def test_unknown_names():
    with pytest.raises(RobotError, match="unknown robot 'r2d2'.*cartesian.*ur5"):
        load_robot("r2d2")
    with pytest.raises(RobotError, match="floating base"):
        load_robot("solo")
    with pytest.raises(RobotError, match=r"unknown joint\(s\) \['elbow'\]"):
        load_robot("cartesian", joints=["x", "elbow"])


def test_wheel_ships_bundled_robots():
    """The robots folder is package data: importlib finds it from the installed package."""
    code = "import ddp_pin; print(ddp_pin.load_robot('cartesian').nv)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd="/", check=True
    )
    assert out.stdout.strip() == "3"


def test_known_names_listed():
    names = known_robot_names()
    assert {"cartesian", "ma23", "ur5", "panda"} <= set(names)


MESH_LINK = """
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://my_arm/meshes/l1.stl"/></geometry></visual>
  </link>
"""

# one triangle, binary STL: 80-byte header, count, normal + 3 vertices + attribute
_STL = (
    b"\0" * 80
    + np.uint32(1).tobytes()
    + np.array([0, 0, 1, 0, 0, 0, 0.1, 0, 0, 0, 0.1, 0], np.float32).tobytes()
    + b"\0\0"
)


def test_package_paths_resolve_from_any_folder_above_the_urdf(tmp_path):
    """``package://my_arm/...`` with the URDF in ``ws/src/my_arm/urdf/``: the package is
    found in ``ws/src`` (example-robot-data's own URDFs loaded by path need the same)."""
    pkg = tmp_path / "ws" / "src" / "my_arm"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    (pkg / "meshes" / "l1.stl").write_bytes(_STL)
    path = write(pkg / "urdf", MESH_LINK + joint(), name="my_arm.urdf")
    r = load_robot(path)
    assert r.visual_model.ngeoms == 1
    assert r.visual_model.geometryObjects[0].meshPath.endswith("l1.stl")


def test_missing_meshes_load_the_dynamics_with_a_warning(tmp_path):
    """The meshes only serve playback: a URDF whose meshes are absent still solves."""
    path = write(tmp_path, MESH_LINK + joint())
    with pytest.warns(UserWarning, match=r"visual mesh\(es\) not found: 'package://my_arm/m"):
        r = load_robot(path)
    assert r.nv == 1 and r.visual_model.ngeoms == 0
    p = make_problem(r, [0.0], [0.5], 1.0)
    assert solve(p).status.value == "converged"


def test_example_robot_data_urdf_by_path_loads_its_meshes():
    """An example-robot-data URDF outside the named arms, loaded by path (its meshes are
    ``package://example-robot-data/robots/...``)."""
    from ddp_pin.robot import example_robot_data_dir

    path = example_robot_data_dir() / "asr_twodof_description" / "urdf" / "TwoDofs.urdf"
    r = load_robot(path)
    assert r.nv == 2 and r.visual_model.ngeoms > 0


def test_a_missing_mesh_drops_only_its_own_visual(tmp_path):
    """Boxes on l1 and l2, and meshes that are not there beside them: Pinocchio's loader
    failed as a whole and the boxes went too (playback showed nothing); now only the
    meshes' visuals are left out, and the warning names their files."""
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" '
        'iyz="0"/></inertial>'
    )

    def visual(geometry):
        return f"<visual><geometry>{geometry}</geometry></visual>"

    box1, box2 = visual('<box size="0.1 0.1 0.5"/>'), visual('<box size="0.1 0.1 0.3"/>')
    mesh1 = visual('<mesh filename="package://my_arm/meshes/l1.stl"/>')
    mesh2 = visual('<mesh filename="meshes/l2.stl"/>')
    body = (
        f'<link name="base"/><link name="l1">{inertial}{box1}{mesh1}</link>'
        f'<link name="l2">{inertial}{box2}{mesh2}</link>' + joint() + joint("j2", "l1", "l2")
    )
    path = write(tmp_path, body)
    with pytest.warns(
        UserWarning,
        match=r"not found: 'package://my_arm/meshes/l1.stl' \(link 'l1'\), 'meshes/l2.stl' "
        r"\(link 'l2'\); those visuals are left out \(the other 2 load\)",
    ):
        r = load_robot(path)
    shown = r.visual_model.geometryObjects
    assert [type(g.geometry).__name__ for g in shown] == ["Box", "Box"]
    assert sorted(2 * g.geometry.halfSide[2] for g in shown) == pytest.approx([0.3, 0.5])
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "l2.stl").write_bytes(_STL)  # found beside the URDF: it loads
    with pytest.warns(UserWarning, match=r"not found: 'package://my_arm/meshes/l1.stl' \S+ "):
        assert load_robot(path).visual_model.ngeoms == 3


def test_unlimited_effort_names_the_joints_without_a_finite_effort_limit(tmp_path):
    """example-robot-data's double pendulum has effort 0; a continuous joint without
    <limit> reads inf; UR5's are all finite. One list serves make_problem, the CLI and
    the sweep spec's messages."""
    assert load_robot("double_pendulum").unlimited_effort() == [
        ("joint1", "effort 0"),
        ("joint2", "effort 0"),
    ]
    assert load_robot("ur5").unlimited_effort() == []
    urdf = tmp_path / "free.urdf"
    urdf.write_text(
        '<robot name="free"><link name="base"/><link name="l1"><inertial><mass value="1"/>'
        '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="spin" type="continuous"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 0 1"/></joint></robot>'
    )
    assert load_robot(urdf).unlimited_effort() == [("spin", "no <limit>")]


def test_a_continuous_joint_at_minus_pi_reads_pi():
    """angles_from_q says (-pi, pi]: atan2 of sin(-pi) = -1.2e-16 gave -pi (session 22's
    audit)."""
    from ddp_pin import load_robot

    r = load_robot("double_pendulum_continuous")
    a = r.angles_from_q(r.q_from_angles([-np.pi, -np.pi]))
    assert np.all(a == np.pi)
    assert np.allclose(r.angles_from_q(r.q_from_angles([3.0, -3.0])), [3.0, -3.0])
