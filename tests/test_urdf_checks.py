"""Bad URDFs are refused by `load_robot` with a `RobotError` naming the link or joint (#11).

Each row of `BAD` is a small URDF, written into ``tmp_path``, that Pinocchio alone would
turn into a wrong model (or fail on obscurely), and a fragment of the message expected.
"""

import re

import numpy as np
import pytest

from ddp_pin import RobotError, load_robot
from ddp_pin.cli import main
from ddp_pin.robot import EXAMPLE_ROBOTS, known_robot_names

INERTIA = 'ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"'


def link(name="l1", mass="1", inertia=INERTIA, inertial=None):
    """A link element; ``inertial`` replaces the whole <inertial> body when given."""
    if inertial is None:
        inertial = f'<mass value="{mass}"/><inertia {inertia}/>'
    return f'<link name="{name}"><inertial>{inertial}</inertial></link>'


def joint(
    name="j1",
    parent="base",
    child="l1",
    jtype="revolute",
    axis="0 0 1",
    limit='lower="-1" upper="1" effort="10" velocity="1"',
    extra="",
):
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/>'
        f'<child link="{child}"/><axis xyz="{axis}"/><limit {limit}/>{extra}</joint>'
    )


def robot(*elements):
    return (
        '<?xml version="1.0"?>\n<robot name="t"><link name="base"/>'
        + "".join(elements)
        + "</robot>"
    )


def one_link(**kwargs):
    return robot(link(**kwargs), joint())


def one_joint(**kwargs):
    return robot(link(), joint(**kwargs))


def inertia(ixx=0.1, iyy=0.1, izz=0.1, ixy=0, ixz=0, iyz=0):
    return f'ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"'


CHAIN = robot(link("l1"), link("l2"), joint("j1", "base", "l1"), joint("j2", "l1", "l2"))

#: id -> (URDF text, regular expression the message must match)
BAD = {
    # item 1: inertial data
    "mass-nan": (one_link(mass="nan"), r"link 'l1' has mass 'nan'"),
    "mass-inf": (one_link(mass="inf"), r"link 'l1' has mass 'inf'"),
    "mass-overflow": (one_link(mass="1e400"), r"link 'l1' has mass '1e400' \(inf\)"),
    "mass-negative": (one_link(mass="-2"), r"link 'l1' has mass '-2'.*>= 0"),
    "mass-not-a-number": (one_link(mass="abc"), r"link 'l1'.*'abc'"),
    "mass-missing": (one_link(inertial=f"<inertia {INERTIA}/>"), r"link 'l1'.*no <mass value"),
    "iyy-nan": (one_link(inertia=inertia(iyy="nan")), r"link 'l1'.*iyy='nan'"),
    "iyy-abc": (one_link(inertia=inertia(iyy="abc")), r"link 'l1'.*'abc'"),
    "iyy-missing": (
        one_link(inertia='ixx="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"'),
        r"link 'l1'.*<inertia> lacks iyy",
    ),
    "no-inertia": (one_link(inertial='<mass value="1"/>'), r"link 'l1'.*no <inertia>"),
    "iyy-negative": (one_link(inertia=inertia(iyy=-0.1)), r"link 'l1'.*iyy=-0.1.*moment -0.1"),
    "not-positive-semidefinite": (
        one_link(inertia=inertia(ixy=0.2)),
        r"link 'l1'.*ixy=0.2.*moment -0.1",
    ),
    "triangle": (
        one_link(inertia=inertia(0.1, 0.1, 0.3)),
        r"link 'l1'.*triangle inequality.*0.1 \+ 0.1 < 0.3",
    ),
    "inertial-origin-nan": (
        one_link(inertial=f'<origin xyz="0 nan 0"/><mass value="1"/><inertia {INERTIA}/>'),
        r"link 'l1'.*<inertial> <origin>.*not finite",
    ),
    # item 2: joints
    "zero-axis": (one_joint(axis="0 0 0"), r"joint 'j1' has a zero axis"),
    "nan-axis": (one_joint(axis="0 nan 1"), r"joint 'j1' has axis .*not finite"),
    "short-axis": (one_joint(axis="0 1"), r"joint 'j1' has axis .*3 numbers"),
    "lower-gt-upper": (
        one_joint(limit='lower="1" upper="-1" effort="10" velocity="1"'),
        r"joint 'j1' has lower limit 1 > upper limit -1",
    ),
    "limit-nan": (
        one_joint(limit='lower="nan" upper="1" effort="10" velocity="1"'),
        r"joint 'j1' has limit lower=nan",
    ),
    "effort-negative": (
        one_joint(limit='lower="-1" upper="1" effort="-10" velocity="1"'),
        r"joint 'j1' has limit effort=-10",
    ),
    "velocity-negative": (
        one_joint(limit='lower="-1" upper="1" effort="10" velocity="-1"'),
        r"joint 'j1' has limit velocity=-1",
    ),
    "limit-not-a-number": (
        one_joint(limit='lower="-1" upper="one" effort="10" velocity="1"'),
        r"joint 'j1'.*'one'",
    ),
    "joint-origin-inf": (
        one_joint(extra='<origin xyz="0 0 inf"/>'),
        r"joint 'j1' has an <origin>.*not finite",
    ),
    "mimic": (
        robot(
            link("l1"),
            link("l2"),
            joint("j1", "base", "l1"),
            joint("j2", "l1", "l2", extra='<mimic joint="j1"/>'),
        ),
        r"joint 'j2' mimics joint 'j1'.*mimic joints are not supported",
    ),
    "mimic-unknown": (
        robot(
            link("l1"),
            link("l2"),
            joint("j1", "base", "l1"),
            joint("j2", "l1", "l2", extra='<mimic joint="j9"/>'),
        ),
        r"joint 'j2' mimics joint 'j9', which is not defined",
    ),
    "two-parents": (
        robot(
            link("l1"),
            link("l2"),
            joint("j1", "base", "l1"),
            joint("j2", "l1", "l2"),
            joint("j3", "base", "l2"),
        ),
        r"link 'l2' has two parents: joints 'j2' \(from 'l1'\) and 'j3' \(from 'base'\)",
    ),
    "missing-parent-link": (one_joint(parent="nolink"), r"joint 'j1'.*parent link 'nolink'"),
    "missing-child-link": (one_joint(child="nolink"), r"joint 'j1'.*child link 'nolink'"),
    "no-parent-element": (
        robot(
            link(),
            '<joint name="j1" type="revolute"><child link="l1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
        ),
        r"joint 'j1' has no <parent link=",
    ),
    "duplicate-joint-name": (
        robot(link("l1"), link("l2"), joint("j1", "base", "l1"), joint("j1", "l1", "l2")),
        r"joint name 'j1' is used 2 times",
    ),
    "duplicate-link-name": (robot(link(), link(), joint()), r"link name 'l1' is used 2 times"),
    "cycle": (
        robot(
            link("l1"),
            link("l2"),
            link("l3"),
            joint("j1", "base", "l1"),
            joint("j2", "l3", "l2"),
            joint("j3", "l2", "l3"),
        ),
        r"links \['l2', 'l3'\] are not connected to the root link 'base'",
    ),
    "two-roots": (robot(link(), link("l2"), joint()), r"2 root links \['base', 'l2'\]"),
    "unknown-joint-type": (one_joint(jtype="ball"), r"joint 'j1'.*type"),
    # yourdfpy's message named neither the value nor ddp-pin's types (it offered floating
    # and planar, which ddp-pin refuses)
    "spherical-type": (
        one_joint(jtype="spherical"),
        r"joint 'j1' has type=\"spherical\"; ddp-pin accepts type 'revolute', 'continuous', "
        r"'prismatic', 'fixed'$",
    ),
    "capitalised-type": (
        one_joint(jtype="Revolute"),
        r"joint 'j1' has type=\"Revolute\" \(URDF joint types are lower case: "
        r"type=\"revolute\"\); ddp-pin accepts type 'revolute'",
    ),
    # an unexpanded xacro file: "could not convert string to float: '${L}'"
    "xacro-value": (
        one_joint(extra='<origin xyz="0 0 ${L}"/>'),
        r"<origin> has xyz=\"0 0 \$\{L\}\"; it looks like an unexpanded xacro file: "
        r"run xacro first \(xacro bad.urdf > bad_expanded.urdf\)",
    ),
    "xacro-element": (
        one_joint().replace(
            '<robot name="t">',
            '<robot name="t" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<xacro:property name="L" value="0.5"/>',
        ),
        r"has a <xacro:property> element; it looks like an unexpanded xacro file",
    ),
    # a point mass on its joint's own axis: the mass matrix is 0, and `aba` divided by it
    # (ZeroDivisionError from the compiled rollout)
    "point-mass-on-its-axis": (
        one_link(inertia=inertia(0, 0, 0)),
        r"joint 'j1' moves no inertia about its own axis \(link 'l1'.*singular",
    ),
    # urdfdom cannot read inf: six lines of C++ errors, then "not a valid URDF model"
    "inf-lower-limit": (
        one_joint(limit='lower="-inf" upper="1" effort="10" velocity="1"'),
        r"joint 'j1' has limit lower=-inf; .*finite.*continuous",
    ),
    "inf-effort": (
        one_joint(limit='lower="-1" upper="1" effort="inf" velocity="1"'),
        r"joint 'j1' has limit effort=inf; .*u_min/u_max",
    ),
}


@pytest.mark.parametrize("text, match", list(BAD.values()), ids=list(BAD))
def test_bad_urdf_is_refused(tmp_path, text, match):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(RobotError, match=match) as info:
        load_robot(path)
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)


#: id -> URDF text that real files contain and that must stay accepted
GOOD = {
    "zero-inertia-point-mass": one_link(
        inertial=f'<origin xyz="0.5 0 0"/><mass value="1"/><inertia {inertia(0, 0, 0)}/>'
    ),
    "thin-rod": one_link(inertia=inertia(0, 0.1, 0.1)),  # along x, turning about z
    "flat-plate": one_link(inertia=inertia(0.1, 0.2, 0.3)),
    # 1/24, 1/24, 1/12 rounded down to 4 digits: a + b < c by 6e-5 of the trace
    "rounded-disk": one_link(inertia=inertia(0.04166, 0.04166, 0.08333)),
    "lower-eq-upper": one_joint(limit='lower="0" upper="0" effort="0" velocity="0"'),
    "unaligned-axis": one_joint(axis="0 1 1"),
    "continuous-no-limit": robot(
        link(),
        '<joint name="j1" type="continuous"><parent link="base"/>'
        '<child link="l1"/><axis xyz="0 0 1"/></joint>',
    ),
}


@pytest.mark.parametrize("text", list(GOOD.values()), ids=list(GOOD))
def test_legitimate_quirks_are_accepted(tmp_path, text):
    path = tmp_path / "good.urdf"
    path.write_text(text)
    assert load_robot(path).nv == 1


@pytest.mark.parametrize("name", known_robot_names())
def test_every_known_robot_loads(name):
    r = load_robot(name)
    assert r.nv >= 1 and r.model.existFrame(r.tool_frame)


def test_example_robots_are_all_known():
    assert set(EXAMPLE_ROBOTS) <= set(known_robot_names())


def test_cli_refuses_bad_urdf_with_one_line(tmp_path, capsys):
    path = tmp_path / "bad.urdf"
    path.write_text(one_link(mass="nan"))
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.match(r"ddp-pin: error: .*link 'l1' has mass 'nan'", err)


def test_directory_is_not_a_file(tmp_path):
    with pytest.raises(RobotError, match="is a directory"):
        load_robot(tmp_path)
    with pytest.raises(RobotError, match="does not exist"):
        load_robot(tmp_path / "missing.urdf")


# item 5 and 13: the joints argument


def test_joints_out_of_tree_order_are_refused(ma23):
    assert ma23.joint_names == ("shoulder_azimuth", "shoulder_elevation", "elbow")
    with pytest.raises(RobotError, match=r"tree order.*\['shoulder_elevation', 'elbow'\]"):
        load_robot("ma23", joints=["elbow", "shoulder_elevation"])
    r = load_robot("ma23", joints=["shoulder_elevation", "elbow"])
    assert r.joint_names == ("shoulder_elevation", "elbow")


def test_duplicate_joints_are_refused():
    with pytest.raises(RobotError, match="duplicate joint 'elbow'"):
        load_robot("ma23", joints=["elbow", "elbow"])


def test_joints_as_one_string_is_refused():
    with pytest.raises(RobotError, match="sequence of joint names.*'elbow'"):
        load_robot("ma23", joints="elbow")


# mimic joints: refused when controlled, locked by default


def test_panda_locks_its_mimic_gripper_by_default():
    r = load_robot("panda")
    assert r.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))


@pytest.mark.parametrize("finger", ["panda_finger_joint1", "panda_finger_joint2"])
def test_controlling_a_mimic_pair_is_refused(finger):
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    with pytest.raises(RobotError, match="panda_finger_joint2' mimics.*not supported"):
        load_robot("panda", joints=[*arm, finger])


def test_locked_mimic_joint_follows_its_primary():
    """Panda's fingers (0.015 kg each) open symmetrically along y when finger 1 is locked open.

    Both fingers at 0.03 m keep the centre of mass of the last body where it is with
    both closed (to rounding, 1e-12 m) and raise its inertia; finger 2 left at 0 would
    move the centre of mass by 0.015 * 0.03 / m sideways.
    """
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    closed = load_robot("panda", joints=arm)
    opened = load_robot("panda", joints=arm, locked_configuration={"panda_finger_joint1": 0.03})
    body_closed, body_open = closed.model.inertias[7], opened.model.inertias[7]
    assert np.allclose(body_closed.lever, body_open.lever, rtol=0, atol=1e-12)
    assert np.all(np.diag(body_open.inertia) > np.diag(body_closed.inertia) + 1e-5)
    with pytest.raises(RobotError, match="panda_finger_joint2' at 0.01.*mimics.*= 0.03"):
        load_robot(
            "panda",
            joints=arm,
            locked_configuration={"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.01},
        )


@pytest.mark.parametrize(
    "joints, match",
    [
        (["elbow", "elbow"], "duplicate joint 'elbow'"),
        (["elbow", "shoulder_elevation"], r"give them as \['shoulder_elevation', 'elbow'\]"),
    ],
    ids=["duplicate", "order"],
)
def test_cli_refuses_bad_joint_list_with_one_line(capsys, joints, match):
    assert main(["info", "ma23", "--joints", *joints]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.search(match, err)


def test_a_file_named_like_a_floating_base_robot_loads_as_a_file(tmp_path, monkeypatch):
    """'human_arm.urdf' is a user's file, not example-robot-data's floating-base 'human'
    (the name's prefix was checked before the path)."""
    (tmp_path / "human_arm.urdf").write_text(one_joint())
    monkeypatch.chdir(tmp_path)
    assert load_robot("human_arm.urdf").nv == 1
    with pytest.raises(RobotError, match="'human' has a floating base"):
        load_robot("human")


def test_a_mimic_joint_placed_outside_its_limits_is_warned_about(tmp_path):
    """Locked where its <mimic> relation puts it (10 * 0 + 5 = 5 rad), outside its own
    limits [-1, 1]: the same value given explicitly is refused, so the default says so."""
    mimic = '<mimic joint="j1" multiplier="10" offset="5"/>'
    text = robot(
        link("l1"),
        link("l2"),
        link("l3"),
        joint("j0", "base", "l3"),
        joint("j1", "l3", "l1", axis="0 1 0"),
        joint("j2", "l1", "l2", axis="0 1 0", extra=mimic),
    )
    path = tmp_path / "mimic.urdf"
    path.write_text(text)
    with pytest.warns(UserWarning, match=r"'j2' sits at 10 \* 0 \+ 5 = 5, outside its URDF"):
        r = load_robot(path)
    assert r.joint_names == ("j0",)


def test_a_locked_joint_whose_neutral_is_outside_its_limits_sits_at_the_nearest_end(tmp_path):
    """Locked at 0 where its limits are [0.5, 1] (session 14's audit: silently outside,
    while the same 0 given explicitly is refused): now at 0.5, and a warning says so."""
    text = robot(
        link("l1"),
        link("l2"),
        joint("j1", "base", "l1", limit='lower="0.5" upper="1" effort="10" velocity="1"'),
        joint("j2", "l1", "l2", axis="0 1 0"),
    )
    path = tmp_path / "offset.urdf"
    path.write_text(text)
    with pytest.warns(UserWarning, match=r"'j1' at 0.5 \(limits \[0.5, 1\]\) put at the end"):
        r = load_robot(path, joints=["j2"])
    assert r.locked_configuration == (0.5, 0.0)
    with pytest.raises(RobotError, match="puts joint 'j1' at 0, outside its limits"):
        load_robot(path, joints=["j2"], locked_configuration={"j1": 0.0})


def test_a_urdf_in_another_encoding_is_refused_naming_the_byte(tmp_path):
    """Valid XML in Latin-1 (a joint 'gelénk'): Pinocchio's names are UTF-8, and reading
    them raised a bare UnicodeDecodeError; now a RobotError, and the CLI exits 2."""
    text = robot(link(), joint(name="gelénk")).replace(
        '<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>'
    )
    path = tmp_path / "latin1.urdf"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(RobotError, match=r"not UTF-8 \(byte 0xe9 at offset \d+\).*as UTF-8"):
        load_robot(path)
    assert main(["info", str(path)]) == 2


def test_urdf_damping_left_out_of_the_dynamics_is_named_where_it_matters(tmp_path):
    """Pinocchio reads <dynamics damping friction> and its aba leaves them out: `info`
    lists them, and a solve along which they would take more than 1 % of a joint's peak
    torque says so, naming the joint (damping 0.5 on a 2R arm: 112 % on j2)."""
    from ddp_pin import make_problem, solve

    dyn = '<dynamics damping="0.5" friction="0"/>'
    text = robot(
        link("l1"),
        link("l2"),
        joint("j1", "base", "l1", axis="0 1 0", extra=dyn),
        joint("j2", "l1", "l2", axis="0 1 0", extra=dyn),
    )
    path = tmp_path / "damped.urdf"
    path.write_text(text)
    r = load_robot(path)
    assert "URDF <dynamics>: damping [0.5, 0.5], friction [0, 0]" in r.describe()
    res = solve(make_problem(r, [0.0, 0.0], [0.5, 0.5], 1.0, dt=0.02))
    m = re.search(
        r"joint '(j\d)' damping 0.5 and friction 0, .* up to ([\d.]+) N m more", res.message
    )
    assert m, res.message
    i = r.joint_names.index(m.group(1))
    assert float(m.group(2)) == pytest.approx(0.5 * np.abs(res.v[:, i]).max(), rel=1e-2)
    (tmp_path / "plain.urdf").write_text(text.replace(dyn, ""))
    plain = solve(
        make_problem(load_robot(tmp_path / "plain.urdf"), [0.0, 0.0], [0.5, 0.5], 1.0, dt=0.02)
    )
    assert "damping" not in plain.message


def test_xacro_signs_add_the_hint_to_another_error(tmp_path):
    """A .xacro file (xacro keeps xmlns:xacro in its output, so that alone is no proof)
    whose error is another one: the message names it and adds the hint."""
    path = tmp_path / "arm.urdf.xacro"
    path.write_text(one_link(mass="-2"))
    with pytest.raises(RobotError, match=r"mass '-2'.*; it looks like an unexpanded xacro file: "
                       r"run xacro first \(xacro arm.urdf.xacro > arm.urdf\)"):  # fmt: skip
        load_robot(path)
    expanded = tmp_path / "expanded.urdf"
    expanded.write_text(
        one_joint().replace('<robot name="t">', '<robot name="t" xmlns:xacro="http://x/xacro">')
    )
    assert load_robot(expanded).nv == 1  # an expanded file that kept the declaration


def test_equal_limits_other_than_zero_are_warned_about(tmp_path):
    """lower = upper = 0.5 was shown as 'q unlimited' and solved unlimited without a word;
    0, 0 (example-robot-data's unlimited pendulum joints) stays silent."""
    import warnings

    path = tmp_path / "equal.urdf"
    path.write_text(one_joint(limit='lower="0.5" upper="0.5" effort="10" velocity="1"'))
    with pytest.warns(
        UserWarning,
        match=r"joint 'j1' has equal limits lower = upper = 0.5 rad; ddp-pin treats equal "
        r"limits as no limit.*locked_configuration=\{'j1': 0.5\}",
    ):
        r = load_robot(path)
    assert "q unlimited (URDF lower = upper = 0.5)" in r.describe()
    zero = tmp_path / "zero.urdf"
    zero.write_text(one_joint(limit='lower="0" upper="0" effort="10" velocity="1"'))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "q unlimited  " in load_robot(zero).describe()


def test_locked_mimic_joints_are_named_by_describe(tmp_path):
    """A mimic joint and the joint it mimics are locked by default: `info` said '1 joints'
    and nothing else, so the user's j2 and j3 disappeared."""
    text = robot(
        link("l1"),
        link("l2"),
        link("l3"),
        joint("j1", "base", "l1"),
        joint("j2", "l1", "l2"),
        joint("j3", "l2", "l3", extra='<mimic joint="j2" multiplier="-1"/>'),
    )
    path = tmp_path / "mimic.urdf"
    path.write_text(text)
    r = load_robot(path)
    assert r.joint_names == ("j1",)
    assert "locked: j2 = 0, j3 = 0 ('j3' mimics 'j2'; mimic joints are not supported" in (
        r.describe()
    )
    assert load_robot(path, locked_configuration={"j2": 0.5}, joints=["j1"]).notes == (
        "locked: j2 = 0.5, j3 = -0.5 ('j3' mimics 'j2'; mimic joints are not supported as "
        "controlled joints)",
    )
    assert load_robot("ma23").notes == ()


BAD_MOMENTS = inertia(ixx=0.001, iyy=0.001, izz=0.01)  # 0.001 + 0.001 < 0.01: PR2's sensor mount


def test_a_bad_inertia_that_never_moves_is_noted_not_refused(tmp_path):
    """Tiago's antennas (fixed to its base) have a negative principal moment, PR2's head
    sensors break the triangle inequality: refused, those robots did not load at all,
    although a link that does not move never enters the dynamics."""
    path = tmp_path / "arm.urdf"
    fixed = '<joint name="f" type="fixed"><parent link="base"/><child link="antenna"/></joint>'
    path.write_text(
        robot(
            link(),
            joint(),
            link("antenna", inertia=inertia(ixx=1e-8, iyy=1e-8, izz=1e-8, ixy=6e-8)),
            fixed,
            link("head", inertia=BAD_MOMENTS),
            joint("head_j", parent="base", child="head"),
        )
    )
    with pytest.raises(RobotError) as err:  # the head moves: refused, saying what to do
        load_robot(path)
    assert re.search(
        r"link 'head'.*triangle inequality.*leave 'head_j' out of the controlled", str(err.value)
    )
    r = load_robot(path, joints=["j1"])  # the head locked: it no longer moves
    assert r.joint_names == ("j1",)
    notes = "\n".join(r.notes)
    assert re.search(
        r"link 'antenna' has an inertia with principal moment -5e-08 kg m\^2 < 0", notes
    )
    assert re.search(r"link 'head' has an inertia whose principal moments break", notes)
    assert "link 'l1'" not in notes
    # the dynamics are those of the arm alone: the locked head's inertia is nowhere in them
    alone = tmp_path / "alone.urdf"
    alone.write_text(robot(link(), joint()))
    assert np.allclose(
        r.model.inertias[1].inertia, load_robot(alone).model.inertias[1].inertia, atol=1e-15
    )
    assert r.describe().count("does not move") == 2


def test_a_massless_link_moved_only_by_a_locked_joint_loads(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(
        robot(link(), joint(), '<link name="flag"/>', joint("flag_j", parent="l1", child="flag"))
    )
    with pytest.raises(RobotError, match=r"link 'flag' moved by joint 'flag_j' has no <inertial>"):
        load_robot(path)
    assert load_robot(path, joints=["j1"]).joint_names == ("j1",)


def test_a_limit_without_lower_or_upper_is_read_as_urdfdom_reads_it(tmp_path):
    """The URDF format makes both optional (0); yourdfpy refused the joint, so Centauro
    of example-robot-data did not load ("Tag <limit> of joint is missing attribute
    'upper'"), while Pinocchio reads 0."""
    path = tmp_path / "arm.urdf"
    path.write_text(one_joint(limit='effort="10" velocity="1"'))
    with pytest.warns(UserWarning, match=r"joint\(s\) 'j1' \(lower and upper\).*read as 0"):
        r = load_robot(path)
    assert r.model.lowerPositionLimit[0] == r.model.upperPositionLimit[0] == 0.0
    assert "unlimited" in r.describe()  # lower = upper = 0: no limit
    path.write_text(one_joint(limit='lower="-1" effort="10" velocity="1"'))
    with pytest.warns(UserWarning, match=r"'j1' \(upper\)"):
        r = load_robot(path)
    assert (r.model.lowerPositionLimit[0], r.model.upperPositionLimit[0]) == (-1.0, 0.0)


def test_a_massless_link_with_mass_fixed_to_it_loads(tmp_path):
    """A link of mass 0 whose fixed child has the mass was refused ("has mass 0"), though
    Pinocchio puts the child's 1 kg on the joint (session 22's audit)."""
    fixed = '<joint name="f" type="fixed"><parent link="l1"/><child link="l1b"/></joint>'
    path = tmp_path / "arm.urdf"
    path.write_text(robot(link(mass="0", inertia=inertia(0, 0, 0)), joint(), link("l1b"), fixed))
    r = load_robot(path)
    assert r.model.inertias[1].mass == pytest.approx(1.0)
    path.write_text(robot(link(mass="0", inertia=inertia(0, 0, 0)), joint()))
    with pytest.raises(RobotError, match=r"link 'l1' moved by joint 'j1' has mass 0 \(and nothing"):
        load_robot(path)
