"""Robot descriptions: bundled URDFs, user URDFs and example-robot-data arms, as Pinocchio models.

`load_robot` checks the URDF itself before Pinocchio sees it (`check_urdf`: parsed and
validated by yourdfpy, then the tree, joints and inertias checked), so that a bad file gets
a message naming the file, the joint or the link at fault, instead of a C++ exception or,
worse, a model with zero masses or a non-physical inertia. Pinocchio builds the model.

example-robot-data: we depend on the PyPI release 6.0.0, which ships the URDFs and meshes
under ``site-packages/cmeel.prefix/share/example-robot-data/robots`` but no Python module.
The ``example_robot_data`` loaders live in ``example-robot-data-loaders`` 5.0.0, which pins
the older 5.0.0 data; we do not need them: the table `EXAMPLE_ROBOTS` below names the URDF
of each fixed-base arm, and Pinocchio resolves the ``package://`` mesh paths from the
share folder.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import io
import re
import sys
import threading
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .errors import RobotError

if TYPE_CHECKING:
    import yourdfpy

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
    "a1",
    "anymal",
    "anymal_c",
    "b1",
    "bolt",
    "cassie",
    "g1",
    "go1",
    "go2",
    "hector",
    "hyq",
    "icub",
    "iris",
    "laikago",
    "romeo",
    "simple_humanoid",
    "solo",
    "solo12",
    "talos",
    "tiago",
    "tiago_pro",
    "borinot",
    "centauro",
    "alex",
    "alexander",
    "human",
    "quadruped",
)

_MOVABLE = ("revolute", "continuous", "prismatic")


def joint_units_of(model: pin.Model, jid: int) -> str:
    """Unit of joint ``jid`` of a Pinocchio model: ``m`` (prismatic) or ``rad``."""
    kind = model.joints[jid].shortname()
    return "m" if kind.startswith("JointModelP") and "Planar" not in kind else "rad"


def joint_units(model: pin.Model) -> tuple[str, ...]:
    """Unit of each degree of freedom of a Pinocchio model: ``m`` (prismatic) or ``rad``."""
    out: list[str] = []
    for jid in range(1, model.njoints):
        out += [joint_units_of(model, jid)] * model.joints[jid].nv
    return tuple(out)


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
        locked_configuration: the full configuration of the unreduced model the locked
            joints were fixed at, shape (nq_full,); None when no joint is locked.
        edits: the mass changes made since loading, in order (`with_body_mass`,
            `with_payload`), as JSON-ready dicts; `recipe` and `robot_from_recipe` replay
            them.
        notes: what `load_robot` decided without being asked (mimic joints locked), one
            line each; `describe` shows them.
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel
    urdf_path: Path
    package_dirs: tuple[Path, ...]
    joint_names: tuple[str, ...]
    tool_frame: str
    locked_configuration: tuple[float, ...] | None = None
    edits: tuple[dict, ...] = ()
    notes: tuple[str, ...] = ()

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

    def unlimited_effort(self) -> list[tuple[str, str]]:
        """The joints whose URDF gives no finite effort limit, as ``(name, why)``.

        ``why`` is ``"effort 0"`` (no limit, in URDF terms) or ``"no <limit>"`` (Pinocchio
        then reads an infinite one; a continuous joint may omit the tag). A solve needs
        finite torque bounds there: ``u_min``/``u_max`` (`make_problem`, the CLI's
        ``--umin``/``--umax``, a sweep spec's keys).
        """
        return [
            (name, "effort 0" if e == 0 else "no <limit>")
            for name, e in zip(self.joint_names, self.effort_limit)
            if not 0 < e < np.inf
        ]

    @property
    def velocity_limit(self) -> np.ndarray:
        """Velocity limits of the URDF [m/s or rad/s], shape (nv,); 0 where none is given."""
        return np.array(self.model.velocityLimit, dtype=float)

    @property
    def lower_limit(self) -> np.ndarray:
        """Lower position limits [m or rad], shape (nq,)."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper_limit(self) -> np.ndarray:
        """Upper position limits [m or rad], shape (nq,)."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    @property
    def length_scale(self) -> float:
        """The robot's size [m], what a prismatic joint's move is measured against.

        Its joints' offsets along the chain, summed, or the longest finite range of a
        prismatic joint if that is larger; 1 when neither says
        (`TransferProblem.joint_scales`).
        """
        m = self.model
        chain = sum(float(np.linalg.norm(p.translation)) for p in m.jointPlacements[1:])
        ranges = [
            self.upper_limit[m.joints[j].idx_q] - self.lower_limit[m.joints[j].idx_q]
            for j in range(1, m.njoints)
            if joint_units_of(m, j) == "m"
        ]
        finite = [float(r) for r in ranges if np.isfinite(r) and r < 1e100]
        size = max([chain, *finite])
        return size if size > 0 else 1.0

    def units(self) -> tuple[str, ...]:
        """Unit of each degree of freedom: ``m`` (prismatic) or ``rad``, length nv."""
        return joint_units(self.model)

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration, shape (nq,)."""
        return pin.neutral(self.model)

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        """World position of the tool frame [m], shape (3,), for configuration q.

        One ``pin.Data`` and the tool's frame id are made on the first call and reused
        (one per thread), so a loop over a trajectory allocates only the results.
        """
        cache = self.__dict__.get("_tool_cache")
        if cache is None:
            cache = threading.local()
            object.__setattr__(self, "_tool_cache", cache)  # not a field: frozen, eq alike
        data = getattr(cache, "data", None)
        if data is None:
            data = cache.data = self.model.createData()
            cache.fid = self.model.getFrameId(self.tool_frame)
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[cache.fid].translation.copy()

    def __getstate__(self) -> dict:
        """The fields only (for pickle and copy): the `tool_position` cache is remade."""
        state = dict(self.__dict__)
        state.pop("_tool_cache", None)
        return state

    def __repr__(self) -> str:
        edits = f", edits={len(self.edits)}" if self.edits else ""
        return (
            f"Robot({self.name!r}, joints={self.joint_names}, tool_frame="
            f"{self.tool_frame!r}, urdf={self.urdf_path.name!r}{edits})"
        )

    def with_body_mass(self, joint: str, mass: float) -> Robot:
        """A copy whose body moved by ``joint`` has ``mass`` [kg], inertia scaled alike.

        The centre of mass stays where it is; the rotational inertia is scaled by the mass
        ratio (a uniformly denser body). Used for the paper's tests, third axis plus load
        of 2, 4 or 6 kg.
        """
        jid = self._joint_id(joint)
        if isinstance(mass, bool) or not isinstance(mass, (int, float, np.integer, np.floating)):
            raise RobotError(f"mass for joint {joint!r} must be a number [kg], got {mass!r}")
        if not (mass > 0 and np.isfinite(mass)):
            raise RobotError(f"mass for joint {joint!r} must be > 0 kg, got {mass}")
        model = self.model.copy()
        old = model.inertias[jid]
        ratio = mass / old.mass
        model.inertias[jid] = pin.Inertia(mass, old.lever.copy(), old.inertia * ratio)
        edit = {"kind": "body_mass", "joint": joint, "mass": float(mass)}
        return dataclasses.replace(self, model=model, edits=self.edits + (edit,))

    def with_body_scaled(self, joint: str, factor: float) -> Robot:
        """A copy whose body moved by ``joint`` has mass and inertia times ``factor``."""
        jid = self._joint_id(joint)
        if (
            isinstance(factor, bool)
            or not isinstance(factor, (int, float, np.integer, np.floating))
            or not (factor > 0 and np.isfinite(factor))
        ):
            raise RobotError(
                f"mass factor for joint {joint!r} must be a finite number > 0, got {factor!r}"
            )
        return self.with_body_mass(joint, self.model.inertias[jid].mass * factor)

    def with_payload(self, mass: float, frame: str | None = None) -> Robot:
        """A copy with a point mass ``mass`` [kg] (may be negative) added at ``frame``.

        Args:
            mass: added mass [kg]; negative removes mass, the body must stay positive.
            frame: frame where the payload sits; default the tool frame.
        """
        if frame is not None and not isinstance(frame, str):
            raise RobotError(f"payload frame must be a frame name (a string), got {frame!r}")
        frame = frame or self.tool_frame
        if isinstance(mass, bool) or not isinstance(mass, (int, float, np.integer, np.floating)):
            raise RobotError(f"payload mass must be a number [kg], got {mass!r}")
        if not np.isfinite(mass):
            raise RobotError(f"payload mass must be finite [kg], got {mass}")
        if not self.model.existFrame(frame):
            raise RobotError(f"unknown frame {frame!r} for payload on {self.name!r}")
        f = self.model.frames[self.model.getFrameId(frame)]
        model = self.model.copy()
        jid = f.parentJoint
        if jid == 0:
            raise RobotError(
                f"frame {frame!r} is fixed to the universe: a payload there moves with no joint "
                "and changes nothing; give a frame of a moving body (default the tool frame)"
            )
        point = pin.Inertia(abs(mass), np.zeros(3), np.zeros((3, 3)))
        placed = point.se3Action(f.placement)
        total = model.inertias[jid] + placed if mass >= 0 else model.inertias[jid] - placed
        if not total.mass > 0:
            raise RobotError(
                f"payload {mass} kg leaves body of joint {model.names[jid]!r} with mass "
                f"{total.mass:.3g} kg; it must stay > 0"
            )
        # removing mass the body does not have where the payload sits can leave an inertia
        # no rigid body has (a negative principal moment about its centre of mass); it
        # matters where a revolute joint turns the body (not on a Cartesian arm)
        turned = any(joint_units_of(model, j) == "rad" for j in list(model.supports[jid])[1:])
        moments = np.linalg.eigvalsh(total.inertia)
        if turned and moments.min() < -INERTIA_RTOL * max(moments.max(), np.finfo(float).tiny):
            raise RobotError(
                f"payload {mass} kg at {frame!r} leaves body of joint {model.names[jid]!r} with "
                f"principal moments {_fmt(moments)} kg m^2 about its centre of mass, a "
                "negative one: remove less mass, or where the body has it"
            )
        model.inertias[jid] = total
        edit = {"kind": "payload", "mass": float(mass), "frame": frame}
        return dataclasses.replace(self, model=model, edits=self.edits + (edit,))

    # ------------------------------------------------------------- continuous joints
    def continuous_joints(self) -> tuple[str, ...]:
        """The continuous (unbounded revolute) joints: nq = 2 (cos, sin), nv = 1 each."""
        m = self.model
        return tuple(
            m.names[i] for i in range(1, m.njoints) if m.joints[i].nq == 2 and m.joints[i].nv == 1
        )

    def q_from_angles(self, angles, name: str = "q") -> np.ndarray:
        """Pinocchio's configuration (nq,) from one value per joint (nv,) [m or rad].

        A continuous joint's angle theta becomes its (cos theta, sin theta) pair; the other
        joints' values are copied. ``angles`` of size nq (already in Pinocchio's form) is
        accepted too when every (cos, sin) pair is a unit vector, to 1e-9.

        Raises:
            RobotError: wrong size, non-finite values, or a (cos, sin) pair off the unit
                circle.
        """
        a = np.atleast_1d(np.asarray(angles, dtype=float)).ravel()
        m = self.model
        if not np.all(np.isfinite(a)):
            raise RobotError(f"{name} = {a.tolist()} has non-finite entries")
        if a.size == self.nq:
            for jid in range(1, m.njoints):
                j = m.joints[jid]
                if j.nq == 2 and j.nv == 1:
                    c, s = a[j.idx_q], a[j.idx_q + 1]
                    if abs(np.hypot(c, s) - 1.0) > 1e-9:
                        raise RobotError(
                            f"{name}[{j.idx_q}:{j.idx_q + 2}] = ({c:g}, {s:g}) for continuous "
                            f"joint {m.names[jid]!r} is not a unit (cos, sin) pair (norm "
                            f"{np.hypot(c, s):.6g}); give one angle per continuous joint "
                            f"({self.nv} values) instead"
                        )
            return a.copy()
        if a.size != self.nv:
            cont = self.continuous_joints()
            extra = (
                f" or {self.nq} in Pinocchio's form ((cos, sin) for {list(cont)})" if cont else ""
            )
            raise RobotError(
                f"{name} has {a.size} entries {a.tolist()}; expected {self.nv}, one per joint "
                f"of {', '.join(self.joint_names)}{extra}"
            )
        q = np.empty(self.nq)
        for jid in range(1, m.njoints):
            j = m.joints[jid]
            v = a[j.idx_v : j.idx_v + j.nv]
            if j.nq == 2 and j.nv == 1:
                q[j.idx_q : j.idx_q + 2] = np.cos(v[0]), np.sin(v[0])
            else:
                q[j.idx_q : j.idx_q + j.nq] = v
        return q

    def angles_from_q(self, q) -> np.ndarray:
        """One value per joint (nv,) from Pinocchio's configuration (nq,).

        The inverse of `q_from_angles`: each continuous joint's angle is
        atan2(sin, cos), in (-pi, pi].
        """
        q = np.asarray(q, dtype=float).ravel()
        m = self.model
        out = np.empty(self.nv)
        for jid in range(1, m.njoints):
            j = m.joints[jid]
            if j.nq == 2 and j.nv == 1:
                a = np.arctan2(q[j.idx_q + 1], q[j.idx_q])
                out[j.idx_v] = np.pi if a == -np.pi else a  # (-pi, pi]: sin(-pi) is -1e-16
            else:
                out[j.idx_v : j.idx_v + j.nv] = q[j.idx_q : j.idx_q + j.nq]
        return out

    # ------------------------------------------------------------------ provenance
    def recipe(self) -> dict:
        """How to build this robot again (JSON-ready): `robot_from_recipe` replays it.

        ``{name, urdf, joints, locked_configuration, edits}``: the URDF path, the
        controlled joints and the full configuration of the locked ones (None when none
        is locked), and the mass changes in order.
        """
        locked = self.locked_configuration
        return {
            "name": self.name,
            "urdf": str(self.urdf_path),
            "joints": list(self.joint_names) if locked is not None else None,
            "locked_configuration": None if locked is None else [float(v) for v in locked],
            "edits": [dict(e) for e in self.edits],
        }

    def body_masses(self) -> dict[str, float]:
        """Mass of the body moved by each joint [kg] (what is locked to it included)."""
        m = self.model
        return {m.names[i]: float(m.inertias[i].mass) for i in range(1, m.njoints)}

    def fingerprint(self) -> str:
        """A SHA-256 of the dynamic model, as a hex string.

        It covers every body's mass, centre of mass and inertia, every joint's type, axis
        (motion subspace), placement and limits, and gravity.

        Two robots with the same fingerprint have the same dynamics to 12 significant
        digits; a result stores it to detect a URDF changed since the solve.
        """
        import hashlib

        m = self.model
        parts: list[np.ndarray | str] = [np.asarray(m.gravity.vector)]
        q = pin.neutral(m)
        for i in range(1, m.njoints):
            j = m.joints[i]
            jd = j.createData()
            j.calc(jd, q)
            inertia = m.inertias[i]
            parts += [
                m.names[i],
                j.shortname(),
                np.asarray(jd.S),
                m.jointPlacements[i].homogeneous,
                np.array([inertia.mass]),
                np.asarray(inertia.lever),
                np.asarray(inertia.inertia),
            ]
        parts += [self.lower_limit, self.upper_limit, self.velocity_limit, self.effort_limit]
        h = hashlib.sha256()
        for part in parts:
            if isinstance(part, str):
                h.update(part.encode() + b"\0")
            else:
                h.update(" ".join(f"{v:.12g}" for v in np.ravel(part) + 0.0).encode() + b"\0")
        return h.hexdigest()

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
            lo, hi = self.lower_limit[sl], self.upper_limit[sl]
            if j.nq == 2:  # a continuous joint: its bounds are Pinocchio's on (cos, sin)
                q_range = "q any angle (continuous)"
            elif (value := _equal_limits(self.model, jid)) is not None:
                q_range = f"q unlimited (URDF lower = upper = {value:g})"
            elif not (np.isfinite(lo).all() and np.isfinite(hi).all()) or np.all(lo >= hi):
                q_range = "q unlimited"  # no limit, or lower == upper == 0 in the URDF
            else:
                q_range = f"q in [{_fmt(lo)}, {_fmt(hi)}]"
            effort = self.effort_limit[vs]
            u_range = (
                f"|u| <= {effort:g}"
                if 0 < effort < np.inf
                else f"|u| no URDF limit (effort {effort:g})"
            )
            lines.append(
                f"  {self.model.names[jid]:<22s} {j.shortname():<22s} {q_range}  "
                f"{u_range}  body mass {self.model.inertias[jid].mass:g} kg"
            )
        lines.append(f"  tool frame {self.tool_frame!r}, total mass {_total_mass(self.model):g} kg")
        lines += [f"  {note}" for note in self.notes]
        m = self.model
        if np.any(m.damping != 0.0) or np.any(m.friction != 0.0):
            lines.append(
                f"  URDF <dynamics>: damping [{_fmt(m.damping)}], friction [{_fmt(m.friction)}]"
                " (left out of the dynamics unless damping='urdf', --damping urdf; friction"
                " always: the solve's message says when they matter)"
            )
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
    if not s.strip():
        raise RobotError(
            f"robot {s!r} is empty: give a URDF path or one of {', '.join(known_robot_names())}"
        )
    if s in BUNDLED_ROBOTS:
        d = bundled_robots_dir()
        return s, d / f"{s}.urdf", (d,)
    if s in EXAMPLE_ROBOTS:
        d = example_robot_data_dir()
        # package://example-robot-data/robots/... resolves against the share folder.
        return s, d / EXAMPLE_ROBOTS[s], (d.parent.parent, d.parent, d)
    path = Path(s).expanduser()
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or "/" in s or path.exists()
    # a name, not a path: a user's own "human_arm.urdf" is no example-robot-data human
    if not looks_like_path and (
        s.split("_")[0] in FLOATING_BASE_ROBOTS or s in FLOATING_BASE_ROBOTS
    ):
        raise RobotError(
            f"robot {s!r} has a floating base; ddp-pin handles fixed-base arms in free space "
            f"(the paper's setting). Fixed-base arms: {', '.join(known_robot_names())}"
        )
    if not looks_like_path:
        raise RobotError(
            f"unknown robot {s!r}: give a URDF path or one of {', '.join(known_robot_names())}"
        )
    if path.is_dir():
        raise RobotError(f"URDF path {str(path)!r} is a directory; give the .urdf file in it")
    if not path.is_file():
        raise RobotError(f"URDF file {str(path)!r} does not exist")
    path = path.resolve()
    # ``package://pkg/...`` resolves against a folder that holds ``pkg``: any ancestor of
    # the URDF (a ROS package's ``urdf/`` folder, or example-robot-data's share folder
    # for ``package://example-robot-data/robots/...``)
    return path.stem, path, tuple(path.parents)


#: Relative tolerance on a link's principal moments of inertia, as a fraction of their sum:
#: a moment may be as low as ``-rtol * sum`` and ``a + b`` as low as ``c - rtol * sum``.
#: 1e-4 lets values rounded to 4 significant digits through (the 4-digit disk 0.04166,
#: 0.04166, 0.08333 misses a + b = c by 6e-5 of the sum) and refuses any real violation.
INERTIA_RTOL = 1e-4

#: A joint axis shorter than this is taken as zero (Pinocchio normalises the others).
_AXIS_MIN_NORM = 1e-9

_INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def check_urdf(
    path: Path, joints: Sequence[str] | None = None, bodies: bool = True
) -> yourdfpy.Robot:
    """Check what Pinocchio would accept silently or fail on obscurely; return the robot.

    The file is read strictly as XML, then parsed and validated by yourdfpy (required
    attributes, joint types, numbers); the checks below run on yourdfpy's robot. Every
    refusal names the file and the link or joint at fault, and the value.

    Structure: a link or joint name used twice, a joint naming a missing link, a link with
    two parent joints, links not connected to the single root link, a floating or planar
    joint, no movable joint.

    Joints: a movable joint's axis must be 3 finite numbers, not zero; limits must not
    be NaN, effort and velocity must be >= 0, and a revolute or prismatic joint needs
    lower <= upper (lower == upper is accepted: example-robot-data writes 0, 0 for
    unlimited pendulum joints; a lower or upper left out is 0, with a warning, as the URDF
    format and urdfdom say: `_urdfdom_limits`). A ``<mimic>`` joint must mimic a defined
    joint; whether it is controlled is decided by `load_robot`.

    Inertia: an ``<inertial>`` needs ``<mass value>`` and ``<inertia>`` with all six
    ``ixx .. iyz`` (as urdfdom, the reference parser, requires; yourdfpy and Pinocchio
    would fill in defaults silently). The mass must be finite and >= 0 [kg], and > 0 for
    a body moved by a joint (itself or with what is fixed to it). The inertia matrix,
    symmetric by construction, must be finite and physically consistent: principal
    moments a <= b <= c with a >= 0 and a + b >= c (triangle inequality), both to the
    relative tolerance `INERTIA_RTOL`. Decision: an all-zero inertia with positive mass
    is accepted, as a point mass (what many hand-written URDFs write; example-robot-data's
    tool frames write zero mass and zero inertia), and so are thin rods (a = 0) and flat
    plates (a + b = c); a negative, non-finite or triangle-violating inertia is refused.
    Mass and inertia are checked on the links that move, those with a controlled joint
    between them and the root: a link fixed to the root (Tiago's antennas) or moved only by
    locked joints never enters the dynamics, and its inertia is only noted
    (`inertia_notes`), not refused.

    Args:
        path: the URDF file.
        joints: the controlled joints (None: every movable joint); names not in the file
            are left to `load_robot` to refuse.
        bodies: False leaves out the mass and inertia checks (`check_bodies`), for a
            caller that runs them once it knows the controlled joints.

    Returns:
        The robot as parsed by yourdfpy (links, joints, inertials, mimic data).

    Raises:
        RobotError: the first problem found, on one line.
    """
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotError(f"{path}: not valid XML ({exc})") from None
    try:
        path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        # valid XML in another encoding: Pinocchio reads the names as UTF-8 and fails
        raise RobotError(
            f"{path}: not UTF-8 (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
            "Pinocchio reads URDF names as UTF-8: save the file as UTF-8"
        ) from None
    if root.tag != "robot":
        raise RobotError(f"{path}: root element is <{root.tag}>, a URDF needs <robot>")
    _check_xacro(path, root)
    with _xacro_hinted(path):
        robot = _check_parsed(path, root)
        if bodies:
            check_bodies(path, robot, joints)
    return robot


@contextlib.contextmanager
def _xacro_hinted(path: Path) -> Iterator[None]:
    """A `RobotError` raised inside gets the hint to run xacro, when the file looks like xacro."""
    try:
        yield
    except RobotError as exc:
        hint = _xacro_hint(path)
        if hint is None:
            raise
        raise RobotError(f"{exc}; {hint}") from None


def _check_parsed(path: Path, root: ET.Element) -> yourdfpy.Robot:
    """The structure checks of `check_urdf` (elements, tree, joints); the robot yourdfpy reads."""
    _check_elements(path, root)
    robot = _parse_with_yourdfpy(path, root, _urdfdom_limits(path, root))
    _check_tree(path, robot)
    for j in robot.joints:
        _check_joint(path, j, robot)
    return robot


def _controlled(robot: yourdfpy.Robot, joints: Sequence[str] | None) -> set[str]:
    """The movable joints of ``robot`` named in ``joints`` (None: all of them)."""
    controlled = {j.name for j in robot.joints if j.type in _MOVABLE}
    return controlled if joints is None else controlled & set(joints)


def moving_links(robot: yourdfpy.Robot, joints: Sequence[str] | None = None) -> set[str]:
    """The links a controlled joint moves (``joints``; None: every movable joint)."""
    controlled = _controlled(robot, joints)
    return {ln.name for ln in robot.links if _movers(robot, ln.name, controlled)}


def check_bodies(path: Path, robot: yourdfpy.Robot, joints: Sequence[str] | None = None) -> None:
    """Mass and inertia of the links that ``joints`` move (`check_urdf`); RobotError if not."""
    moving = moving_links(robot, joints)
    raw = {ln.get("name"): ln for ln in ET.parse(path).getroot().findall("link")}
    controlled = _controlled(robot, joints)
    for ln in robot.links:
        if ln.inertial is None:
            continue
        _check_inertial(path, ln, raw[ln.name])
        fault = _inertia_fault(np.asarray(ln.inertial.inertia, dtype=float))
        if fault is not None and ln.name in moving:
            attrs = raw[ln.name].find("inertial/inertia").attrib  # type: ignore[union-attr]
            values = " ".join(f"{k}={attrs[k]}" for k in _INERTIA_KEYS)
            raise RobotError(
                f"{path}: link {ln.name!r} has inertia {values} {fault}; correct it in the "
                f"URDF, or leave {_listed(_movers(robot, ln.name, controlled))} out of the "
                "controlled joints (joints=..., --joints): a link that does not move does "
                "not enter the dynamics"
            )
    _check_moving_masses(path, robot, controlled)


def _listed(names: Sequence[str]) -> str:
    """'a', 'b' and 'c'."""
    quoted = [repr(n) for n in names]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} and {quoted[-1]}"


def _movers(robot: yourdfpy.Robot, link: str, controlled: set[str]) -> list[str]:
    """The controlled joints between ``link`` and the root, nearest first."""
    parent = {j.child: j for j in robot.joints}
    movers = []
    while link in parent:
        if parent[link].name in controlled:
            movers.append(parent[link].name)
        link = parent[link].parent
    return movers


def inertia_notes(robot: yourdfpy.Robot, joints: Sequence[str] | None = None) -> list[str]:
    """One note per link that does not move and whose inertia `check_urdf` would refuse."""
    moving = moving_links(robot, joints)
    notes = []
    for ln in robot.links:
        if ln.inertial is None or ln.name in moving:
            continue
        fault = _inertia_fault(np.asarray(ln.inertial.inertia, dtype=float))
        if fault is not None:
            fault = fault.split("; ", 1)[0]
            notes.append(
                f"link {ln.name!r} has an inertia {fault}, which no rigid body has; it does "
                "not move (no controlled joint between it and the root), so the dynamics "
                "do not use it"
            )
    return notes


#: the joint types of the URDF format; ddp-pin refuses floating and planar (`_check_tree`).
_URDF_JOINT_TYPES = _MOVABLE + ("fixed", "floating", "planar")


def _run_xacro(path: Path) -> str:
    """The hint to run xacro on ``path``, with an output name that is not the input's."""
    if path.suffix.lower() == ".xacro":
        out = Path(path.stem).stem + ".urdf"  # arm.urdf.xacro -> arm.urdf
    else:
        out = path.stem + "_expanded.urdf"
    return f"it looks like an unexpanded xacro file: run xacro first (xacro {path.name} > {out})"


def _xacro_hint(path: Path) -> str | None:
    """The hint to run xacro, when the file has signs of xacro; None otherwise.

    The signs: a ``.xacro`` name, or ``${`` / ``$(`` outside XML comments. Not the
    ``xmlns:xacro`` declaration, which xacro keeps in its output, nor expressions in
    comments, which it leaves there: every expanded URDF of example-robot-data (PR2,
    Tiago, Allegro, ANYmal with Kinova) has one or both, and their inertia errors were
    given the false hint to run xacro on them.
    """
    text = re.sub(rb"<!--.*?-->", b"", path.read_bytes(), flags=re.DOTALL)
    if path.suffix.lower() == ".xacro" or b"${" in text or b"$(" in text:
        return _run_xacro(path)
    return None


def _check_xacro(path: Path, root: ET.Element) -> None:
    """Refuse a file that xacro has not expanded: ``${...}`` values or xacro elements.

    A mere ``xmlns:xacro`` declaration is no proof (xacro keeps it in its output), nor a hint
    (`_xacro_hint`).
    """
    for el in root.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if tag.startswith("{") and "xacro" in tag:
            local = tag.split("}", 1)[1]
            raise RobotError(f"{path}: has a <xacro:{local}> element; {_run_xacro(path)}")
        for key, value in el.attrib.items():
            if "${" in value or "$(" in value:
                where = f"<{tag} name={el.get('name')!r}>" if el.get("name") else f"<{tag}>"
                raise RobotError(f'{path}: {where} has {key}="{value}"; {_run_xacro(path)}')


def _check_elements(path: Path, root: ET.Element) -> None:
    """What yourdfpy needs to parse at all, and what it would fill in with defaults."""
    if not root.findall("link"):
        # example-robot-data's ur3.urdf: xacro's output of a macro file, an empty <robot>
        # (was "yourdfpy cannot read it: 'name'")
        raise RobotError(f"{path}: the <robot> element has no <link>: there is no robot to load")
    if not root.get("name"):
        raise RobotError(f"{path}: the <robot> element has no name attribute; a URDF needs one")
    for tag in ("link", "joint"):
        for el in root.findall(tag):
            if not el.get("name"):
                raise RobotError(f"{path}: a <{tag}> has no name attribute")
    for j in root.findall("joint"):
        jtype = j.get("type")
        if jtype not in _URDF_JOINT_TYPES:
            given = "no type attribute" if jtype is None else f'type="{jtype}"'
            case = (
                f' (URDF joint types are lower case: type="{jtype.lower()}")'
                if jtype is not None and jtype.lower() in _URDF_JOINT_TYPES
                else ""
            )
            raise RobotError(
                f"{path}: joint {j.get('name')!r} has {given}{case}; ddp-pin accepts "
                f"type {', '.join(repr(t) for t in _MOVABLE + ('fixed',))}"
            )
    for j in root.findall("joint"):
        for role in ("parent", "child"):
            ref = j.find(role)
            if ref is None or not ref.get("link"):
                raise RobotError(f'{path}: joint {j.get("name")!r} has no <{role} link="..."/>')
    for ln in root.findall("link"):
        inertial = ln.find("inertial")
        if inertial is None:
            continue
        where = f"{path}: link {ln.get('name')!r} has an <inertial>"
        mass = inertial.find("mass")
        if mass is None or mass.get("value") is None:
            raise RobotError(f'{where} with no <mass value="..."/> [kg]')
        inertia = inertial.find("inertia")
        if inertia is None:
            raise RobotError(
                f"{where} with no <inertia>; write <inertia ixx=... iyz=.../> (all zero "
                "for a point mass)"
            )
        missing = [k for k in _INERTIA_KEYS if inertia.get(k) is None]
        if missing:
            raise RobotError(
                f"{where} whose <inertia> lacks {', '.join(missing)}; all six of "
                f"{', '.join(_INERTIA_KEYS)} are required [kg m^2]"
            )


def _yourdfpy():
    """yourdfpy, imported on first use: it imports trimesh, which takes about 2 s."""
    import yourdfpy

    return yourdfpy


def _urdfdom_limits(path: Path, root: ET.Element) -> bytes | None:
    """The file with the ``lower``/``upper`` a revolute or prismatic ``<limit>`` leaves out.

    The URDF format makes both optional, 0 by default, and urdfdom (Pinocchio's parser)
    reads them so; yourdfpy refuses the joint (example-robot-data's Centauro wheels,
    "actually continuous"). The missing ones are written as 0 in a copy for yourdfpy, with
    a warning that names them: lower = upper = 0 is no limit to ddp-pin. None: nothing
    missing.
    """
    filled = []
    for j in root.findall("joint"):
        lim = j.find("limit")
        if j.get("type") not in ("revolute", "prismatic") or lim is None:
            continue
        missing = [k for k in ("lower", "upper") if k not in lim.attrib]
        for key in missing:
            lim.set(key, "0")
        if missing:
            filled.append(f"{j.get('name')!r} ({' and '.join(missing)})")
    if not filled:
        return None
    warnings.warn(
        f"{path}: the <limit> of joint(s) {', '.join(filled)} gives no lower or upper "
        "limit; read as 0, as the URDF format and Pinocchio's parser do (lower = upper = 0 "
        'is no limit to ddp-pin: give both, or type="continuous", to say what is meant)',
        stacklevel=5,
    )
    return ET.tostring(root)


def _parse_with_yourdfpy(path: Path, root: ET.Element, text: bytes | None) -> yourdfpy.Robot:
    """The robot as yourdfpy reads and validates it; a failure names the element at fault.

    ``text``: the file as yourdfpy should read it, when not the file itself.
    """
    error: object
    source = str(path) if text is None else io.BytesIO(text)
    try:
        with np.errstate(all="ignore"):  # an inf in an <origin> warns in trimesh
            urdf = _yourdfpy().URDF.load(source, **_YOURDFPY_LOAD)
        if urdf.validate():
            return urdf.robot
        error = urdf.errors[0]
    # yourdfpy raises whatever its parsing hits (ValueError from float(), KeyError, ...)
    except Exception as exc:  # noqa: BLE001
        error = exc
    for el in root:
        if el.tag in ("link", "joint", "material"):
            problem = _yourdfpy_problem(el)
            if problem is not None:
                raise RobotError(
                    f"{path}: {el.tag} {el.get('name')!r} cannot be read by yourdfpy: {problem}"
                )
    raise RobotError(f"{path}: yourdfpy cannot read it: {_one_line(error)}")


_YOURDFPY_LOAD = {
    "build_scene_graph": False,
    "build_collision_scene_graph": False,
    "load_meshes": False,
    "load_collision_meshes": False,
}


def _yourdfpy_problem(el: ET.Element) -> str | None:
    """What yourdfpy finds wrong with one element, read alone in a robot, or None."""
    text = f'<robot name="check">{ET.tostring(el, encoding="unicode")}</robot>'
    try:
        with np.errstate(all="ignore"):
            urdf = _yourdfpy().URDF.load(io.BytesIO(text.encode()), **_YOURDFPY_LOAD)
    except Exception as exc:  # noqa: BLE001 (see _parse_with_yourdfpy)
        return _one_line(exc)
    if urdf.validate():
        return None
    return _one_line(urdf.errors[0])


def _one_line(error: object) -> str:
    return " ".join(str(error).split())


def _check_tree(path: Path, robot: yourdfpy.Robot) -> None:
    links = [ln.name for ln in robot.links]
    for kind, names in (("link", links), ("joint", [j.name for j in robot.joints])):
        for name in dict.fromkeys(names):
            if names.count(name) > 1:
                raise RobotError(
                    f"{path}: {kind} name {name!r} is used {names.count(name)} times; "
                    f"{kind} names must be unique"
                )
    parents: dict[str, list[yourdfpy.Joint]] = {}
    for j in robot.joints:
        for role, ref in (("parent", j.parent), ("child", j.child)):
            if ref not in links:
                raise RobotError(
                    f"{path}: joint {j.name!r} names {role} link {ref!r}, which is not defined "
                    f"(links: {sorted(links)})"
                )
        if j.type in ("floating", "planar"):
            raise RobotError(
                f"{path}: joint {j.name!r} is {j.type}; ddp-pin handles fixed-base arms "
                "(revolute, continuous, prismatic and fixed joints) only"
            )
        parents.setdefault(j.child, []).append(j)
    for child, js in parents.items():
        if len(js) > 1:
            which = " and ".join(f"{j.name!r} (from {j.parent!r})" for j in js)
            raise RobotError(
                f"{path}: link {child!r} has {_count(len(js))} parents: joints {which}; "
                "a URDF is a tree, each link has at most one parent joint"
            )
    roots = [ln for ln in links if ln not in parents]
    if len(roots) != 1:
        raise RobotError(
            f"{path}: {len(roots)} root links {roots} (links that no joint has as child); "
            "a URDF has exactly one"
        )
    reached, todo = set(roots), list(roots)
    while todo:
        parent = todo.pop()
        for j in robot.joints:
            if j.parent == parent and j.child not in reached:
                reached.add(j.child)
                todo.append(j.child)
    lost = [ln for ln in links if ln not in reached]
    if lost:
        raise RobotError(
            f"{path}: links {lost} are not connected to the root link {roots[0]!r}: "
            "their joints form a cycle"
        )
    if not any(j.type in _MOVABLE for j in robot.joints):
        raise RobotError(f"{path}: no movable joint (revolute, continuous or prismatic)")


def _count(n: int) -> str:
    return {2: "two", 3: "three"}.get(n, str(n))


def _check_joint(path: Path, j: yourdfpy.Joint, robot: yourdfpy.Robot) -> None:
    where = f"{path}: joint {j.name!r}"
    if j.origin is not None and not np.all(np.isfinite(j.origin)):
        raise RobotError(f"{where} has an <origin> that is not finite (xyz, rpy: NaN or inf)")
    if j.type not in _MOVABLE:
        return
    axis = np.asarray(j.axis, dtype=float)
    if axis.shape != (3,):
        raise RobotError(f"{where} has axis ({_fmt(axis.ravel())}); an axis is 3 numbers")
    if not np.all(np.isfinite(axis)):
        raise RobotError(f"{where} has axis ({_fmt(axis)}), which is not finite")
    if not np.linalg.norm(axis) >= _AXIS_MIN_NORM:
        raise RobotError(
            f"{where} has a zero axis ({_fmt(axis)}); give the direction it moves along, "
            'e.g. <axis xyz="0 0 1"/>'
        )
    lim = j.limit
    if lim is not None:
        for key in ("lower", "upper", "effort", "velocity"):
            value = getattr(lim, key)
            if value is None:
                continue
            if np.isnan(value) or (key in ("effort", "velocity") and value < 0):
                raise RobotError(
                    f"{where} has limit {key}={value:g}; "
                    + ("it must be a number" if key in ("lower", "upper") else "it must be >= 0")
                )
            if np.isinf(value):
                # urdfdom, Pinocchio's URDF parser, cannot read inf (six lines of C++
                # errors, then "not a valid URDF model")
                raise RobotError(
                    f"{where} has limit {key}={value:g}; Pinocchio's URDF parser reads only "
                    "finite numbers: "
                    + (
                        'give a finite limit, or make an unlimited revolute joint type="continuous"'
                        if key in ("lower", "upper")
                        else "give a finite value, or 0 and the bounds to the problem "
                        "(u_min/u_max, velocity_limits)"
                    )
                )
        if (
            j.type in ("revolute", "prismatic")
            and lim.lower is not None
            and lim.upper is not None
            and lim.lower > lim.upper
        ):
            raise RobotError(
                f"{where} has lower limit {lim.lower:g} > upper limit {lim.upper:g}; "
                "it needs lower <= upper"
            )
    if j.mimic is not None:
        names = [k.name for k in robot.joints]
        if j.mimic.joint not in names:
            raise RobotError(
                f"{where} mimics joint {j.mimic.joint!r}, which is not defined (joints: {names})"
            )
        for key in ("multiplier", "offset"):
            value = getattr(j.mimic, key)
            if value is not None and not np.isfinite(value):
                raise RobotError(f"{where} has <mimic {key}={value:g}>; it must be finite")


def _check_inertial(path: Path, link: yourdfpy.Link, raw: ET.Element) -> None:
    """Mass and inertia of one link are numbers: finite, the mass >= 0.

    Their presence is checked by `_check_elements`, whether the inertia is a rigid body's
    by `_inertia_fault` (`check_bodies`: on the links that move).
    """
    inertial = link.inertial
    where = f"{path}: link {link.name!r}"
    text = raw.find("inertial/mass").get("value", "")  # type: ignore[union-attr]
    m = inertial.mass
    if not (np.isfinite(m) and m >= 0):
        shown = f"{text!r}" if text.strip() == f"{m:g}" else f"{text!r} ({m:g})"
        raise RobotError(f"{where} has mass {shown}; a mass must be a finite number >= 0 [kg]")
    if inertial.origin is not None and not np.all(np.isfinite(inertial.origin)):
        raise RobotError(f"{where} has an <inertial> <origin> that is not finite (NaN or inf)")
    attrs = raw.find("inertial/inertia").attrib  # type: ignore[union-attr]
    values = " ".join(f"{k}={attrs[k]}" for k in _INERTIA_KEYS)
    I = np.asarray(inertial.inertia, dtype=float)
    if not np.all(np.isfinite(I)):
        bad = next(k for k in _INERTIA_KEYS if not np.isfinite(float(attrs[k])))
        raise RobotError(
            f"{where} has inertia {bad}={attrs[bad]!r}; every one of {values} must be a "
            "finite number [kg m^2]"
        )


def _inertia_fault(I: np.ndarray) -> str | None:
    """What makes a finite 3 x 3 inertia [kg m^2] one no rigid body has; None if it is one."""
    moments = np.linalg.eigvalsh(I)  # ascending: a <= b <= c
    scale = float(np.abs(moments).sum())
    if scale == 0.0:
        return None  # a point mass
    a, b, c = moments
    if a < -INERTIA_RTOL * scale:
        return (
            f"with principal moment {a:.3g} kg m^2 < 0 (moments {_fmt(moments)}); an inertia "
            "matrix must be positive semidefinite"
        )
    if a + b < c - INERTIA_RTOL * scale:
        return (
            f"whose principal moments break the triangle inequality: {a:.3g} + {b:.3g} < "
            f"{c:.3g} kg m^2; no rigid body has such moments"
        )
    return None


def _check_moving_masses(path: Path, robot: yourdfpy.Robot, controlled: set[str]) -> None:
    """A body moved by a controlled joint has mass, itself or through links fixed to it.

    ``controlled``: the controlled joints; the others are fixed (locked) like fixed joints.
    """
    links = {ln.name: ln for ln in robot.links}
    children: dict[str, list[yourdfpy.Joint]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)

    def mass(name: str) -> float:
        inertial = links[name].inertial
        return inertial.mass if inertial is not None else 0.0

    def rigid_mass(name: str) -> float:
        """Mass of a link plus everything fixed to it (the tree is checked: no cycle)."""
        return mass(name) + sum(
            rigid_mass(j.child) for j in children.get(name, []) if j.name not in controlled
        )

    for j in robot.joints:
        if j.name not in controlled:
            continue
        if not rigid_mass(j.child) > 0:
            has = "no <inertial>" if links[j.child].inertial is None else "mass 0"
            raise RobotError(
                f"{path}: link {j.child!r} moved by joint {j.name!r} has {has} "
                "(and nothing with mass is fixed to it); a moving link needs mass > 0"
            )


def load_robot(
    spec: str | Path,
    joints: Sequence[str] | None = None,
    locked_configuration: Mapping[str, float] | np.ndarray | None = None,
) -> Robot:
    """Load a fixed-base arm as a Pinocchio model, with a subset of joints controlled.

    The URDF is checked first (`check_urdf`); Pinocchio then builds the model.

    Mimic joints (``<mimic>``) are not supported as controlled joints: Pinocchio would
    make each an independent actuated joint. A mimic joint and the joint it mimics are
    therefore locked by default (Panda's gripper: ``load_robot("panda")`` controls the
    seven arm joints), and naming either in ``joints`` is refused. The locked mimic joint
    is placed where its relation puts it: multiplier * (locked value of the mimicked
    joint) + offset.

    Args:
        spec: a bundled name (``cartesian``, ``ma23``), an example-robot-data name
            (``ur5``, ``panda``, ...) or a path to a URDF file.
        joints: names of the joints to control, in the model's tree order (the order of
            `Robot.joint_names` of the full robot), which is the order of ``q`` and
            ``u``; default all movable joints except mimic joints and the joints they
            mimic. The others are locked (Pinocchio's reduced model).
        locked_configuration: where locked joints stay: a full configuration of the
            unreduced model, shape (nq_full,), or a mapping joint name -> value for
            one-dof joints; default the neutral configuration.

    Returns:
        The `Robot`.

    Raises:
        RobotError: the spec, file, joint list or locked configuration is unusable; a
            joint list out of tree order, with a duplicate, or with a mimic joint.
    """
    name, path, package_dirs = resolve_spec(spec)
    urdf = check_urdf(path, bodies=False)  # bodies once the controlled joints are known
    dirs = [str(d) for d in package_dirs]
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: Pinocchio could not load it: {_one_line(exc)}") from None
    visual = _load_visuals(model, path, dirs)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81, 0.0, 0.0, 0.0]))
    all_joints = [model.names[i] for i in range(1, model.njoints)]
    mimic = {j.name: j.mimic for j in urdf.joints if j.mimic is not None and j.type in _MOVABLE}
    coupled = set(mimic) | {m.joint for m in mimic.values()}
    if joints is not None:
        joints = _check_joint_list(name, joints, all_joints, mimic)
    elif coupled:
        joints = [j for j in all_joints if j not in coupled]
        if not joints:
            j, m = next(iter(mimic.items()))
            raise RobotError(
                f"{path}: joint {j!r} mimics joint {m.joint!r}; mimic joints are not "
                "supported, so they and the joints they mimic are locked, which leaves no "
                f"joint to control (movable joints: {all_joints})"
            )
    with _xacro_hinted(path):
        check_bodies(path, urdf, joints)
    locked_q = None
    notes = inertia_notes(urdf, joints)
    if joints is not None:
        q_ref = _locked_configuration(model, name, locked_configuration, joints)
        _place_mimic_joints(model, name, q_ref, mimic, locked_configuration)
        lock = [model.getJointId(j) for j in all_joints if j not in joints]
        if coupled:
            at = ", ".join(
                f"{j} = {_fmt(q_ref[model.idx_qs[model.getJointId(j)]][None])}"
                for j in all_joints
                if j in coupled
            )
            relations = ", ".join(f"{j!r} mimics {m.joint!r}" for j, m in mimic.items())
            notes.append(
                f"locked: {at} ({relations}; mimic joints are not supported as controlled joints)"
            )
        if lock:
            model, visual = pin.buildReducedModel(model, visual, lock, q_ref)
            locked_q = tuple(float(v) for v in q_ref)
    elif locked_configuration is not None:
        raise RobotError("locked_configuration given without joints: nothing is locked")
    _check_mass_matrix(path, model)
    _warn_equal_limits(path, model)
    tool = _tool_frame(model)
    return Robot(
        name=name,
        model=model,
        visual_model=visual,
        urdf_path=path,
        package_dirs=tuple(package_dirs),
        joint_names=tuple(model.names[i] for i in range(1, model.njoints)),
        tool_frame=tool,
        locked_configuration=locked_q,
        notes=tuple(notes),
    )


def _equal_limits(model: pin.Model, jid: int) -> float | None:
    """The value of a one-dof joint's URDF limits when lower == upper != 0, else None.

    ddp-pin takes lower == upper as no limit: example-robot-data writes 0, 0 for its
    unlimited pendulum joints; another equal pair more likely meant a fixed joint.
    """
    j = model.joints[jid]
    if j.nq != 1:
        return None
    lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
    return float(lo) if lo == hi and lo != 0.0 and np.isfinite(lo) else None


def _warn_equal_limits(path: Path, model: pin.Model) -> None:
    """Warn about controlled joints whose limits are equal and not 0 (taken as unlimited)."""
    for jid in range(1, model.njoints):
        value = _equal_limits(model, jid)
        if value is None:
            continue
        jname, unit = model.names[jid], joint_units_of(model, jid)
        warnings.warn(
            f"{path}: joint {jname!r} has equal limits lower = upper = {value:g} {unit}; "
            "ddp-pin treats equal limits as no limit (example-robot-data writes 0, 0 for "
            f"unlimited joints), so {jname!r} moves freely; if it is meant to stay at "
            f"{value:g}, make it a fixed joint in the URDF, or leave it out of joints and give "
            f"locked_configuration={{{jname!r}: {value:g}}}",
            stacklevel=3,
        )


def _mesh_found(filename: str, dirs: Sequence[str]) -> bool:
    """Whether Pinocchio finds a ``<mesh filename>``, by its own rule.

    ``package://`` and ``model://`` paths are looked up under each folder of ``dirs`` and
    of ``ROS_PACKAGE_PATH``, ``file://`` and absolute paths as they are, relative ones
    under each folder (the first is the URDF's); another scheme is not handled.
    """
    import os

    folders = list(dirs) + [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(":") if d]
    scheme, sep, rest = filename.partition("://")
    if sep:
        if scheme in ("package", "model"):
            return any(Path(d, rest).is_file() for d in folders)
        return scheme == "file" and Path(rest).is_file()
    if Path(filename).is_absolute():
        return Path(filename).is_file()
    return any(Path(d, filename).is_file() for d in folders)


def _load_visuals(model: pin.Model, path: Path, dirs: list[str]) -> pin.GeometryModel:
    """The URDF's visual geometry; a mesh that is not found drops its own ``<visual>`` only.

    The meshes only serve playback (the dynamics do not need them): the visuals whose mesh
    file is missing are left out of a copy of the URDF, with a warning naming the files,
    and the others load. A failure of the rest (a mesh Pinocchio cannot read) drops them
    all, with a warning.
    """
    root = ET.parse(path).getroot()
    missing: list[str] = []
    for ln in root.findall("link"):
        for vis in ln.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is not None and not _mesh_found(mesh.get("filename", ""), dirs):
                ln.remove(vis)
                missing.append(f"{mesh.get('filename', '')!r} (link {ln.get('name')!r})")
    where = (
        "Put the meshes where the URDF's package:// paths point (searched from the URDF's "
        "folders up)"
    )
    visual_type = pin.GeometryType.VISUAL
    try:
        if missing:
            text = ET.tostring(root, encoding="unicode")
            visual = pin.buildGeomFromUrdfString(model, text, visual_type, None, dirs)
        else:
            visual = pin.buildGeomFromUrdf(model, str(path), visual_type, None, dirs)
    except (RuntimeError, ValueError) as exc:
        warnings.warn(
            f"{path}: its visual meshes could not be loaded ({_one_line(exc)}); the robot "
            f"loads without them, so playback shows no geometry of its own. {where}",
            stacklevel=3,
        )
        return pin.GeometryModel()
    if missing:
        warnings.warn(
            f"{path}: visual mesh(es) not found: {', '.join(missing)}; those visuals are "
            f"left out (the other {visual.ngeoms} load), the dynamics do not need them. "
            f"{where}",
            stacklevel=3,
        )
    return visual


#: a mass matrix whose Cholesky pivot falls below this, relative to its largest diagonal
#: entry, is singular: the articulated-body algorithm divides by that pivot
MASS_PIVOT_RTOL = 1e-12


def _check_mass_matrix(path: Path, model: pin.Model, samples: int = 3) -> None:
    """Check that the joint-space inertia matrix is positive definite.

    At the neutral configuration and at ``samples`` random ones (seeded): a joint that
    moves no inertia about its own axis (a point mass on it) makes it singular
    everywhere, and `aba` then divides by zero.

    Raises `RobotError` naming the first joint whose pivot vanishes and the link it moves.
    """
    if model.nv == 0:
        return
    data = model.createData()
    rng = np.random.default_rng(0)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    configurations = [pin.neutral(model)]
    for _ in range(samples):
        q = pin.neutral(model)
        for j in model.joints[1:]:
            if j.nq == 1:
                a, b = (lo[j.idx_q], hi[j.idx_q]) if lo[j.idx_q] < hi[j.idx_q] else (-1.0, 1.0)
                q[j.idx_q] = rng.uniform(a, b)
            elif j.nq == 2 and j.nv == 1:  # continuous: (cos, sin)
                t = rng.uniform(-np.pi, np.pi)
                q[j.idx_q : j.idx_q + 2] = np.cos(t), np.sin(t)
        configurations.append(q)
    for q in configurations:
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        scale = float(np.abs(np.diag(M)).max())
        # Cholesky pivots in turn: the first one that vanishes names its joint
        L = np.zeros_like(M)
        for i in range(model.nv):
            d = M[i, i] - L[i, :i] @ L[i, :i]
            if not d > MASS_PIVOT_RTOL * scale:
                jid = next(
                    k
                    for k in range(1, model.njoints)
                    if model.joints[k].idx_v <= i < model.joints[k].idx_v + model.joints[k].nv
                )
                link = next(
                    (f.name for f in model.frames if f.parentJoint == jid and f.type == pin.BODY),
                    "?",
                )
                raise RobotError(
                    f"{path}: joint {model.names[jid]!r} moves no inertia about its own axis "
                    f"(link {link!r} and what it carries): the mass matrix is singular at "
                    f"q = ({_fmt(q)}) (pivot {d:.3g} against {scale:.3g}), and the "
                    "dynamics divide by it. Give that link an <inertia> about the axis, or "
                    "put its mass off the axis"
                )
            L[i, i] = np.sqrt(d)
            L[i + 1 :, i] = (M[i + 1 :, i] - L[i + 1 :, :i] @ L[i, :i]) / L[i, i]


def robot_from_recipe(recipe: Mapping) -> Robot:
    """The robot a `Robot.recipe` describes: its URDF, locked joints and mass changes.

    The saved URDF path comes first: a user's ``.../ma23.urdf`` is loaded from that path,
    not as the bundled ``ma23``. A known name is used instead when it names that same file
    (example-robot-data needs its package folders) or when the path no longer exists (a
    result moved to another machine); the caller checks the fingerprint.

    Raises:
        RobotError: the recipe is malformed, or neither the path nor the name loads.
    """
    if not isinstance(recipe, Mapping):
        raise RobotError(f"robot recipe must be a mapping, got {type(recipe).__name__}")
    try:
        name, urdf = str(recipe["name"]), Path(str(recipe["urdf"]))
        joints = recipe.get("joints")
        locked = recipe.get("locked_configuration")
        edits = list(recipe.get("edits") or [])
    except (KeyError, TypeError) as exc:
        raise RobotError(f"robot recipe lacks or mangles {exc}") from None
    spec: str | Path = urdf
    if name in known_robot_names():
        try:
            _, named_path, _ = resolve_spec(name)
        except RobotError:
            named_path = None
        if named_path is not None and (
            not urdf.is_file() or named_path.resolve() == urdf.resolve()
        ):
            spec = name
    if spec == urdf and not urdf.is_file():
        raise RobotError(
            f"the URDF {str(urdf)!r} of robot {name!r} no longer exists (moved or deleted)"
        )
    robot = load_robot(
        spec,
        joints=None if joints is None else [str(j) for j in joints],
        locked_configuration=None if locked is None else np.asarray(locked, dtype=float),
    )
    for e in edits:
        if not isinstance(e, Mapping):
            raise RobotError(f"robot recipe has a bad mass change {e!r}")
        kind = e.get("kind")
        if kind == "body_mass":
            robot = robot.with_body_mass(str(e["joint"]), float(e["mass"]))
        elif kind == "payload":
            robot = robot.with_payload(float(e["mass"]), frame=str(e["frame"]))
        else:
            raise RobotError(f"robot recipe has an unknown change {kind!r} (body_mass, payload)")
    return robot


def _check_joint_list(
    name: str, joints: Sequence[str], all_joints: list[str], mimic: Mapping[str, yourdfpy.Mimic]
) -> list[str]:
    """The controlled joints: known, distinct, in tree order, none coupled by a mimic."""
    if isinstance(joints, str):
        raise RobotError(
            f"joints must be a sequence of joint names, got the string {joints!r}; "
            f"write [{joints!r}]"
        )
    joints = list(joints)
    if not joints:
        raise RobotError(f"empty joint list for {name!r}; its joints are {all_joints}")
    for j in dict.fromkeys(joints):
        if joints.count(j) > 1:
            raise RobotError(f"duplicate joint {j!r} in joints {joints}; name each joint once")
    unknown = [j for j in joints if j not in all_joints]
    if unknown:
        raise RobotError(f"unknown joint(s) {unknown} on {name!r}; its joints are {all_joints}")
    for j, m in mimic.items():
        for asked in (j, m.joint):
            if asked in joints:
                raise RobotError(
                    f"joint {j!r} mimics joint {m.joint!r} on {name!r}; "
                    f"mimic joints are not supported, so {asked!r} cannot be controlled: "
                    "leave both out of joints and they stay locked"
                )
    ordered = [j for j in all_joints if j in joints]
    if joints != ordered:
        raise RobotError(
            f"joints {joints} are not in the tree order of {name!r}; give them as {ordered} "
            "(q, u, --q0 and --q-end follow this order)"
        )
    return joints


def _place_mimic_joints(
    model: pin.Model,
    name: str,
    q: np.ndarray,
    mimic: Mapping[str, yourdfpy.Mimic],
    locked: Mapping[str, float] | np.ndarray | None,
) -> None:
    """Set each locked mimic joint of ``q`` from the joint it mimics, in place.

    A value given for the mimic joint itself (a mapping entry, or any full vector) must
    agree with the relation, to 1e-9 (relative): otherwise the locked body would sit where
    the real mechanism cannot put it.
    """
    for jname, m in mimic.items():
        j = model.joints[model.getJointId(jname)]
        p = model.joints[model.getJointId(m.joint)]
        if j.nq != 1 or p.nq != 1:
            raise RobotError(
                f"joint {jname!r} on {name!r} mimics {m.joint!r} and one of them is "
                "continuous; mimic joints are supported locked, on one-dof joints only"
            )
        value = m.multiplier * q[p.idx_q] + m.offset
        given = locked is not None and (not isinstance(locked, Mapping) or jname in locked)
        if given and abs(q[j.idx_q] - value) > 1e-9 * (1.0 + abs(value)):
            raise RobotError(
                f"locked_configuration puts joint {jname!r} at {q[j.idx_q]:g}, but it mimics "
                f"{m.joint!r} at {q[p.idx_q]:g}: it must be "
                f"{m.multiplier:g} * {q[p.idx_q]:g} + {m.offset:g} = {value:g}"
            )
        lo = model.lowerPositionLimit[j.idx_q]
        hi = model.upperPositionLimit[j.idx_q]
        if not given and lo < hi and not lo - 1e-9 <= value <= hi + 1e-9:
            warnings.warn(
                f"{name!r}: locked mimic joint {jname!r} sits at {m.multiplier:g} * "
                f"{q[p.idx_q]:g} + {m.offset:g} = {value:g}, outside its URDF limits "
                f"[{lo:g}, {hi:g}] (its <mimic> relation and limits disagree); "
                "give locked_configuration to place the joint it mimics elsewhere",
                stacklevel=3,
            )
        q[j.idx_q] = value


def _locked_configuration(
    model: pin.Model,
    name: str,
    locked: Mapping[str, float] | np.ndarray | None,
    controlled: Sequence[str] = (),
) -> np.ndarray:
    """The full configuration the locked joints are fixed at, checked.

    A mapping gives one value per one-dof joint, or an angle [rad] for a continuous joint;
    a vector is a full configuration (nq_full,), (cos, sin) for continuous joints. Each
    locked joint's value must be finite, inside its URDF limits (when it has some), and a
    continuous joint's pair a unit vector.
    """
    q = pin.neutral(model)
    given: set[str] = set()  # the joints the caller placed (the others: neutral, clipped)
    if locked is None:
        pass
    elif isinstance(locked, Mapping):
        for jname, value in locked.items():
            if not isinstance(jname, str) or not model.existJointName(jname):
                raise RobotError(f"locked_configuration names unknown joint {jname!r} on {name!r}")
            j = model.joints[model.getJointId(jname)]
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise RobotError(
                    f"locked_configuration for {jname!r} is {value!r}; give a number"
                ) from None
            if j.nq == 2 and j.nv == 1:  # continuous: an angle
                if not np.isfinite(v):
                    raise RobotError(
                        f"locked_configuration for {jname!r} is {v:g}; give a finite angle [rad]"
                    )
                q[j.idx_q : j.idx_q + 2] = np.cos(v), np.sin(v)
                given.add(jname)
                continue
            if j.nq != 1:
                raise RobotError(
                    f"locked_configuration for {jname!r}: joint has nq={j.nq}; pass a full "
                    "configuration vector instead"
                )
            q[j.idx_q] = v
            given.add(jname)
    else:
        try:
            arr = np.asarray(locked, dtype=float).ravel()
        except (TypeError, ValueError):
            raise RobotError(
                f"locked_configuration must be numbers or a mapping joint -> value, got {locked!r}"
            ) from None
        if arr.shape != (model.nq,):
            raise RobotError(
                f"locked_configuration has {arr.size} entries; {name!r} needs nq={model.nq}"
            )
        q = arr.copy()
        given = {model.names[jid] for jid in range(1, model.njoints)}
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    moved = []
    for jid in range(1, model.njoints):
        jname = model.names[jid]
        if jname in controlled:
            continue
        j = model.joints[jid]
        vals = q[j.idx_q : j.idx_q + j.nq]
        if jname not in given and j.nq == 1:
            # a joint nobody placed sits at its neutral 0, or at the nearest end of its
            # range when 0 is outside it (a finger whose limits are [0.01, 0.04])
            a, b = lo[j.idx_q], hi[j.idx_q]
            if np.isfinite(a) and np.isfinite(b) and a < b and not a <= vals[0] <= b:
                vals[0] = min(max(vals[0], a), b)
                moved.append(f"{jname!r} at {vals[0]:g} (limits [{a:g}, {b:g}])")
        if not np.all(np.isfinite(vals)):
            raise RobotError(
                f"locked_configuration puts joint {jname!r} at {_fmt(vals)}; give a finite value"
            )
        if j.nq == 2 and j.nv == 1:
            if abs(np.hypot(*vals) - 1.0) > 1e-9:
                raise RobotError(
                    f"locked_configuration puts continuous joint {jname!r} at (cos, sin) = "
                    f"({_fmt(vals)}), not a unit vector"
                )
            continue
        for k in range(j.nq):
            a, b, v = lo[j.idx_q + k], hi[j.idx_q + k], vals[k]
            if np.isfinite(a) and np.isfinite(b) and a < b and not a - 1e-12 <= v <= b + 1e-12:
                raise RobotError(
                    f"locked_configuration puts joint {jname!r} at {v:g}, outside its limits "
                    f"[{a:g}, {b:g}]"
                )
    if moved:
        warnings.warn(
            f"{name}: locked joint(s) {', '.join(moved)} put at the end of their range "
            "nearest their neutral 0, which is outside it; give locked_configuration to "
            "choose where they sit",
            stacklevel=3,
        )
    return q


def _tool_frame(model: pin.Model) -> str:
    """The frame taken as the tool: a frame named ``tool`` if any, else the last body frame."""
    for cand in ("tool", "tool0", "ee_link", "panda_hand", "panda_link8"):
        if model.existFrame(cand):
            return cand
    last_joint = model.njoints - 1
    frames = [f for f in model.frames if f.parentJoint == last_joint]
    return frames[-1].name if frames else model.frames[-1].name
