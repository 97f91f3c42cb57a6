"""Robot descriptions: bundled URDFs, user URDFs and example-robot-data arms, as Pinocchio models.

`load_robot` checks the URDF itself before Pinocchio sees it, so that a bad file gets a
message naming the file, the joint or the link at fault, instead of a C++ exception or,
worse, a model with zero masses.

example-robot-data: we depend on the PyPI release 6.0.0, which ships the URDFs and meshes
under ``site-packages/cmeel.prefix/share/example-robot-data/robots`` but no Python module.
The ``example_robot_data`` loaders live in ``example-robot-data-loaders`` 5.0.0, which pins
the older 5.0.0 data; we do not need them: the table `EXAMPLE_ROBOTS` below names the URDF
of each fixed-base arm, and Pinocchio resolves the ``package://`` mesh paths from the
share folder.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import RobotError

BUNDLED_ROBOTS = ("cartesian", "ma23")

#: example-robot-data fixed-base arms: name -> URDF path inside the ``robots`` share folder.
EXAMPLE_ROBOTS: dict[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous": (
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf"
    ),
}

#: example-robot-data robots with a floating base: refused, the paper is about fixed arms.
FLOATING_BASE_ROBOTS = (
    "a1", "anymal", "anymal_c", "b1", "bolt", "cassie", "g1", "go1", "go2", "hector", "hyq",
    "icub", "iris", "laikago", "romeo", "simple_humanoid", "solo", "solo12", "talos",
    "tiago", "tiago_pro", "borinot", "centauro", "alex", "alexander", "human", "quadruped",
)

_MOVABLE = ("revolute", "continuous", "prismatic")


@dataclasses.dataclass(frozen=True)
class Robot:
    """A fixed-base arm ready for the discrete model.

    Attributes:
        name: short name (the bundled or example-robot-data name, or the URDF's stem).
        model: Pinocchio model of the controlled joints (others locked), gravity -z 9.81.
        visual_model: Pinocchio geometry model of the visuals, mesh paths resolved.
        urdf_path: the URDF file the model came from.
        package_dirs: folders used to resolve ``package://`` paths.
        joint_names: the controlled joints, in the order of ``q`` and ``u``.
        tool_frame: name of the frame taken as the tool (the last frame of the chain).
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel
    urdf_path: Path
    package_dirs: tuple[Path, ...]
    joint_names: tuple[str, ...]
    tool_frame: str

    @property
    def nq(self) -> int:
        """Size of the configuration vector ``q``."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of degrees of freedom (size of ``q'`` and ``u``)."""
        return self.model.nv

    @property
    def effort_limit(self) -> np.ndarray:
        """Torque bounds of the URDF [N or N m], shape (nv,)."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def lower_limit(self) -> np.ndarray:
        """Lower position limits [m or rad], shape (nq,)."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper_limit(self) -> np.ndarray:
        """Upper position limits [m or rad], shape (nq,)."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    def units(self) -> tuple[str, ...]:
        """Unit of each degree of freedom: ``m`` (prismatic) or ``rad``, length nv."""
        out = []
        for jid in range(1, self.model.njoints):
            j = self.model.joints[jid]
            kind = j.shortname()
            prismatic = kind.startswith("JointModelP") and "Planar" not in kind
            out += ["m" if prismatic else "rad"] * j.nv
        return tuple(out)

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration, shape (nq,)."""
        return pin.neutral(self.model)

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        """World position of the tool frame [m], shape (3,), for configuration q."""
        data = self.model.createData()
        fid = self.model.getFrameId(self.tool_frame)
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[fid].translation.copy()

    def with_body_mass(self, joint: str, mass: float) -> Robot:
        """A copy whose body moved by ``joint`` has ``mass`` [kg], inertia scaled alike.

        The centre of mass stays where it is; the rotational inertia is scaled by the mass
        ratio (a uniformly denser body). Used for the paper's tests, third axis plus load
        of 2, 4 or 6 kg.
        """
        jid = self._joint_id(joint)
        if not mass > 0:
            raise RobotError(f"mass for joint {joint!r} must be > 0 kg, got {mass}")
        model = self.model.copy()
        old = model.inertias[jid]
        ratio = mass / old.mass
        model.inertias[jid] = pin.Inertia(mass, old.lever.copy(), old.inertia * ratio)
        return dataclasses.replace(self, model=model)

    def with_body_scaled(self, joint: str, factor: float) -> Robot:
        """A copy whose body moved by ``joint`` has mass and inertia times ``factor``."""
        jid = self._joint_id(joint)
        return self.with_body_mass(joint, self.model.inertias[jid].mass * factor)

    def with_payload(self, mass: float, frame: str | None = None) -> Robot:
        """A copy with a point mass ``mass`` [kg] (may be negative) added at ``frame``.

        Args:
            mass: added mass [kg]; negative removes mass, the body must stay positive.
            frame: frame where the payload sits; default the tool frame.
        """
        frame = frame or self.tool_frame
        if not self.model.existFrame(frame):
            raise RobotError(f"unknown frame {frame!r} for payload on {self.name!r}")
        f = self.model.frames[self.model.getFrameId(frame)]
        model = self.model.copy()
        jid = f.parentJoint
        point = pin.Inertia(abs(mass), np.zeros(3), np.zeros((3, 3)))
        placed = point.se3Action(f.placement)
        total = model.inertias[jid] + placed if mass >= 0 else model.inertias[jid] - placed
        if not total.mass > 0:
            raise RobotError(
                f"payload {mass} kg leaves body of joint {model.names[jid]!r} with mass "
                f"{total.mass:.3g} kg; it must stay > 0"
            )
        model.inertias[jid] = total
        return dataclasses.replace(self, model=model)

    def _joint_id(self, joint: str) -> int:
        if not self.model.existJointName(joint):
            raise RobotError(
                f"unknown joint {joint!r} on {self.name!r}; joints are {list(self.joint_names)}"
            )
        return self.model.getJointId(joint)

    def describe(self) -> str:
        """A few lines that describe the model: joints, limits, masses."""
        lines = [f"robot {self.name!r}: {self.nv} joints, nq={self.nq}, urdf {self.urdf_path}"]
        for jid in range(1, self.model.njoints):
            j = self.model.joints[jid]
            sl = slice(j.idx_q, j.idx_q + j.nq)
            vs = j.idx_v
            lines.append(
                f"  {self.model.names[jid]:<22s} {j.shortname():<22s} "
                f"q in [{_fmt(self.lower_limit[sl])}, {_fmt(self.upper_limit[sl])}]  "
                f"|u| <= {self.effort_limit[vs]:g}  body mass {self.model.inertias[jid].mass:g} kg"
            )
        lines.append(f"  tool frame {self.tool_frame!r}, total mass {_total_mass(self.model):g} kg")
        return "\n".join(lines)


def _fmt(a: np.ndarray) -> str:
    return ", ".join(f"{x:.3g}" for x in a)


def _total_mass(model: pin.Model) -> float:
    return float(sum(model.inertias[i].mass for i in range(1, model.njoints)))


def bundled_robots_dir() -> Path:
    """The folder of the bundled URDFs: inside the wheel, or the repository's ``robots/``."""
    here = Path(__file__).resolve().parent
    for cand in (here / "robots", here.parent / "robots"):
        if (cand / "cartesian.urdf").is_file():
            return cand
    raise RobotError(f"bundled robots not found next to {here} (looked for robots/cartesian.urdf)")


def example_robot_data_dir() -> Path:
    """The ``robots`` share folder of the example-robot-data package (6.x layout)."""
    candidates = []
    for p in sys.path:
        candidates.append(Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    spec = importlib.util.find_spec("cmeel")
    if spec and spec.origin:
        base = Path(spec.origin).resolve().parent.parent
        candidates.append(base / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    for c in candidates:
        if c.is_dir():
            return c
    raise RobotError(
        "example-robot-data is not installed (no cmeel.prefix/share/example-robot-data); "
        "install it by `pip install example-robot-data`"
    )


def known_robot_names() -> list[str]:
    """Every name `load_robot` accepts besides a path."""
    return list(BUNDLED_ROBOTS) + sorted(EXAMPLE_ROBOTS)


def resolve_spec(spec: str | Path) -> tuple[str, Path, tuple[Path, ...]]:
    """Turn a robot spec into (name, URDF path, package dirs), or raise `RobotError`."""
    s = str(spec)
    if s in BUNDLED_ROBOTS:
        d = bundled_robots_dir()
        return s, d / f"{s}.urdf", (d,)
    if s in EXAMPLE_ROBOTS:
        d = example_robot_data_dir()
        # package://example-robot-data/robots/... resolves against the share folder.
        return s, d / EXAMPLE_ROBOTS[s], (d.parent.parent, d.parent, d)
    if s.split("_")[0] in FLOATING_BASE_ROBOTS or s in FLOATING_BASE_ROBOTS:
        raise RobotError(
            f"robot {s!r} has a floating base; ddp-pin handles fixed-base arms in free space "
            f"(the paper's setting). Fixed-base arms: {', '.join(known_robot_names())}"
        )
    path = Path(s).expanduser()
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or "/" in s or path.exists()
    if not looks_like_path:
        raise RobotError(
            f"unknown robot {s!r}: give a URDF path or one of {', '.join(known_robot_names())}"
        )
    if not path.is_file():
        raise RobotError(f"URDF file {str(path)!r} does not exist")
    path = path.resolve()
    return path.stem, path, (path.parent, path.parent.parent)


def check_urdf(path: Path) -> ET.Element:
    """Check what Pinocchio would accept silently or fail on obscurely; return the root.

    Raises:
        RobotError: not XML, not a <robot>, a joint naming a missing link, a moving link
            with no <inertial> or a non-positive mass, a floating joint, no movable joint.
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotError(f"{path}: not valid XML ({exc})") from None
    if root.tag != "robot":
        raise RobotError(f"{path}: root element is <{root.tag}>, a URDF needs <robot>")
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = root.findall("joint")
    children: dict[str, list[ET.Element]] = {}
    for j in joints:
        name, jtype = j.get("name"), j.get("type")
        for role in ("parent", "child"):
            el = j.find(role)
            ref = el.get("link") if el is not None else None
            if ref not in links:
                raise RobotError(
                    f"{path}: joint {name!r} names {role} link {ref!r}, which is not defined "
                    f"(links: {sorted(links)})"
                )
        if jtype in ("floating", "planar"):
            raise RobotError(
                f"{path}: joint {name!r} is {jtype}; ddp-pin handles fixed-base arms "
                "(revolute, continuous, prismatic and fixed joints) only"
            )
        children.setdefault(j.find("parent").get("link"), []).append(j)
    movable = [j for j in joints if j.get("type") in _MOVABLE]
    if not movable:
        raise RobotError(f"{path}: no movable joint (revolute, continuous or prismatic)")

    def rigid_mass(link_name: str) -> float:
        """Mass of a link plus everything fixed to it."""
        m = _link_mass(path, links[link_name])
        for j in children.get(link_name, []):
            if j.get("type") == "fixed":
                m += rigid_mass(j.find("child").get("link"))
        return m

    for j in movable:
        child = j.find("child").get("link")
        inertial = links[child].find("inertial")
        if inertial is not None and _link_mass(path, links[child]) <= 0:
            raise RobotError(
                f"{path}: link {child!r} moved by joint {j.get('name')!r} has mass "
                f"{_link_mass(path, links[child])}; a moving link needs mass > 0"
            )
        if rigid_mass(child) <= 0:
            raise RobotError(
                f"{path}: link {child!r} moved by joint {j.get('name')!r} has no <inertial> "
                "(and nothing with mass is fixed to it); a moving link needs mass > 0"
            )
    return root


def _link_mass(path: Path, link: ET.Element) -> float:
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    mass = inertial.find("mass")
    try:
        return float(mass.get("value"))  # type: ignore[union-attr]
    except (AttributeError, TypeError, ValueError):
        raise RobotError(
            f"{path}: link {link.get('name')!r} has an <inertial> without a numeric <mass value>"
        ) from None


def load_robot(
    spec: str | Path,
    joints: Sequence[str] | None = None,
    locked_configuration: Mapping[str, float] | np.ndarray | None = None,
) -> Robot:
    """Load a fixed-base arm as a Pinocchio model, with a subset of joints controlled.

    Args:
        spec: a bundled name (``cartesian``, ``ma23``), an example-robot-data name
            (``ur5``, ``panda``, ...) or a path to a URDF file.
        joints: names of the joints to control, default all movable joints; the others
            are locked (Pinocchio's reduced model).
        locked_configuration: where locked joints stay: a full configuration of the
            unreduced model, shape (nq_full,), or a mapping joint name -> value for
            one-dof joints; default the neutral configuration.

    Returns:
        The `Robot`.

    Raises:
        RobotError: the spec, file, joint list or locked configuration is unusable.
    """
    name, path, package_dirs = resolve_spec(spec)
    check_urdf(path)
    dirs = [str(d) for d in package_dirs]
    try:
        model = pin.buildModelFromUrdf(str(path))
        visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, None, dirs)
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: Pinocchio could not load it: {exc}") from None
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81, 0.0, 0.0, 0.0]))
    all_joints = [model.names[i] for i in range(1, model.njoints)]
    if joints is not None:
        joints = list(joints)
        unknown = [j for j in joints if j not in all_joints]
        if unknown:
            raise RobotError(
                f"unknown joint(s) {unknown} on {name!r}; its joints are {all_joints}"
            )
        if not joints:
            raise RobotError(f"empty joint list for {name!r}; its joints are {all_joints}")
        q_ref = _locked_configuration(model, name, locked_configuration)
        lock = [model.getJointId(j) for j in all_joints if j not in joints]
        if lock:
            model, visual = pin.buildReducedModel(model, visual, lock, q_ref)
    elif locked_configuration is not None:
        raise RobotError("locked_configuration given without joints: nothing is locked")
    tool = _tool_frame(model)
    return Robot(
        name=name,
        model=model,
        visual_model=visual,
        urdf_path=path,
        package_dirs=tuple(package_dirs),
        joint_names=tuple(model.names[i] for i in range(1, model.njoints)),
        tool_frame=tool,
    )


def _locked_configuration(
    model: pin.Model, name: str, locked: Mapping[str, float] | np.ndarray | None
) -> np.ndarray:
    q = pin.neutral(model)
    if locked is None:
        return q
    if isinstance(locked, Mapping):
        for jname, value in locked.items():
            if not model.existJointName(jname):
                raise RobotError(f"locked_configuration names unknown joint {jname!r} on {name!r}")
            j = model.joints[model.getJointId(jname)]
            if j.nq != 1:
                raise RobotError(
                    f"locked_configuration for {jname!r}: joint has nq={j.nq}; pass a full "
                    "configuration vector instead"
                )
            q[j.idx_q] = float(value)
        return q
    arr = np.asarray(locked, dtype=float).ravel()
    if arr.shape != (model.nq,):
        raise RobotError(
            f"locked_configuration has {arr.size} entries; {name!r} needs nq={model.nq}"
        )
    return arr


def _tool_frame(model: pin.Model) -> str:
    """The frame taken as the tool: a frame named ``tool`` if any, else the last body frame."""
    for cand in ("tool", "tool0", "ee_link", "panda_hand", "panda_link8"):
        if model.existFrame(cand):
            return cand
    last_joint = model.njoints - 1
    frames = [f for f in model.frames if f.parentJoint == last_joint]
    return frames[-1].name if frames else model.frames[-1].name
