"""The minimum-energy transfer (paper eqns 10-13) as a validated, frozen problem.

``min L(u) = 1/2 sum_k u_k' R u_k`` over ``N = duration / dt`` torque steps, subject to the
discrete dynamics, ``u_min <= u_k <= u_max`` and the two-point boundary ``x_0 = (q0, v0)``,
``x_N = (q_end, v_end)``.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .dynamics import (
    INTEGRATORS,
    RK4_DAMPING_STEPS,
    DiscreteModel,
    Integrator,
    damping_time_constant,
)
from .errors import ProblemError, RobotError
from .robot import Robot

#: The default of a `TransferProblem` field that `TransferProblem.__post_init__` replaces
#: (zeros, the effort limits, the identity): the field's annotation is what it holds after.
_FILLED_IN: Any = None

#: Version of the saved problem (and result) layout. 1: the robot by name or path, q in
#: Pinocchio's form; 2: the robot's recipe (URDF path, locked joints, mass changes) and
#: fingerprint, one angle per continuous joint.
FORMAT_VERSION = 2


def solve_memory(N: int, nq: int, nv: int) -> int:
    """Estimate of the memory a solve of N steps needs [bytes] (workspace and result).

    ``5 ndx^2 + 5 nv ndx + 33 nx`` floats a knot, plus the second-derivative tensors of the
    Newton pass (``ndx^3 + nv ndx^2 + nv^2 ndx``), plus 50 MB. Without the tensors it was
    measured with tracemalloc (peak of a solve, both methods) at 3.3 kB a knot on ma23
    (ndx = 6), where it is exact, and 10.8 kB on Panda (ndx = 14), overestimated by 20 %;
    the tensors and their difference quotients' scratch add what they hold. At least the
    position-space solver's ``10 (3 nv)^2 + 40 nv`` (`SolverOptions.position_space_fallback`
    runs it after the box DDP's workspace is released; measured 8.4-10.2 (3 nv)^2 on
    ma23, UR10 and Panda).
    """
    ndx, nx = 2 * nv, nq + nv
    per_knot = 5 * ndx * ndx + 5 * nv * ndx + 33 * nx + ndx**3 + nv * ndx * ndx + nv * nv * ndx
    per_knot = max(per_knot, 10 * (3 * nv) ** 2 + 40 * nv)
    return int(8 * (N + 1) * per_knot) + 50_000_000


def available_memory() -> int | None:
    """Memory this process can still get [bytes].

    ``MemAvailable`` of /proc/meminfo, else the physical memory; None when unknown (then
    no horizon is refused for its size).
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _scalar(name: str, value, unit: str) -> float:
    """A real number given as a Python or numpy scalar (not a string, bool or array)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) or (
        isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"
    )
    if isinstance(value, (bool, np.bool_)) or not ok:
        raise ProblemError(f"{name} = {value!r} ({type(value).__name__}); give a number [{unit}]")
    return float(value)


def _weight(R, nv: int) -> np.ndarray:
    """The torque weight R of ``L = 1/2 sum u' R u``: identity if None, else checked."""
    if R is None:
        return np.eye(nv)
    need = f"give a symmetric positive definite {nv}x{nv} matrix (default: the identity)"
    try:
        arr = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"R = {R!r} is not a matrix of numbers; {need}") from None
    if arr.shape != (nv, nv):
        hint = f", e.g. {arr.item():g} * np.eye({nv})" if arr.size == 1 else ""
        raise ProblemError(f"R has shape {arr.shape}; {need}{hint}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"R = {arr.tolist()} has non-finite entries; {need}")
    if not np.allclose(arr, arr.T):
        raise ProblemError(f"R = {arr.tolist()} is not symmetric; {need}")
    smallest = float(np.linalg.eigvalsh(arr).min())
    if smallest <= 0:
        raise ProblemError(
            f"R = {arr.tolist()} is not positive definite (smallest eigenvalue {smallest:g}); "
            + need
        )
    return arr


def _has_bool(value) -> bool:
    """Whether ``value`` holds a bool (``True`` would be taken as 1.0): a likely slip."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == bool
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


def _vector(name: str, value, size: int, what: str) -> np.ndarray:
    if value is None:
        raise ProblemError(f"{name} is None; give {size} numbers ({what})")
    if _has_bool(value):
        raise ProblemError(f"{name} = {value!r} holds a bool: give {size} numbers ({what})")
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ProblemError(f"{name} = {value!r}: give {size} numbers ({what})") from None
    if arr.size == 1 and size > 1 and name in ("u_min", "u_max"):
        arr = np.full(size, arr[0])
    if arr.shape != (size,):
        raise ProblemError(
            f"{name} has {arr.size} entries {arr.tolist()}; expected {size} ({what})"
        )
    if not np.all(np.isfinite(arr)):
        hint = (
            "; torque bounds must be finite: for a joint with no practical bound give a large "
            "value (e.g. 1e6)"
            if name in ("u_min", "u_max") and not np.any(np.isnan(arr))
            else ""
        )
        raise ProblemError(f"{name} = {arr.tolist()} has non-finite entries{hint}")
    return arr


def _configuration(name: str, value, robot: Robot) -> np.ndarray:
    """A configuration in Pinocchio's form, from one value per joint or from that form.

    One value per joint is an angle for a continuous joint; Pinocchio's form is accepted
    when each continuous joint's (cos, sin) pair is a unit vector.
    """
    if value is None:
        raise ProblemError(
            f"{name} is None; give {robot.nv} values, one per joint of "
            f"{', '.join(robot.joint_names)}"
        )
    if _has_bool(value):
        raise ProblemError(f"{name} = {value!r} holds a bool: give {robot.nv} numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name} = {value!r}: give {robot.nv} numbers") from None
    try:
        return robot.q_from_angles(arr, name)
    except RobotError as exc:
        raise ProblemError(str(exc)) from None


@dataclasses.dataclass(frozen=True)
class PathBounds:
    """State bounds held at every knot k = 1..N: ``lower <= x_k[ix] <= upper``.

    Attributes:
        it: index of each bounded entry in the tangent space (dq, dv), shape (nb,).
        ix: its index in the state x = (q, v), shape (nb,).
        lower: lower bound [m, rad, m/s or rad/s], shape (nb,).
        upper: upper bound, shape (nb,).
        labels: ``"<joint> position"`` or ``"<joint> velocity"``, one per entry.
    """

    it: np.ndarray
    ix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    labels: tuple[str, ...]


#: most time steps a problem may have (far past any memory: the memory check refuses less)
MAX_STEPS = 10**9
#: smallest joint scale (`TransferProblem.joint_scales`), relative to the robot's own: 1 rad
#: for angles, `Robot.length_scale` for lengths; far below the moves of a transfer (a tenth
#: of the largest joint's), far above rounding
MOVE_FLOOR = 1e-3


@dataclasses.dataclass(frozen=True)
class TransferProblem:
    """A rest-to-rest (or given-velocity) transfer of a robot in fixed time.

    Continuous joints: ``q0`` and ``q_end`` take one angle [rad] per continuous joint, as
    for every other joint (shape (nv,)); Pinocchio's form, a (cos, sin) pair per
    continuous joint (shape (nq,)), is accepted when each pair is a unit vector. The
    fields hold Pinocchio's form; `summary` writes the angles.

    The horizon must fit in memory: a problem whose solve would need more than the
    machine has available (`solve_memory` against `available_memory`) is refused.

    Args:
        robot: the `Robot` (its controlled joints define q and u), or a name or URDF path
            that `ddp_pin.load_robot` loads.
        q0: start configuration [m or rad], shape (nv,) (or (nq,), see above).
        q_end: goal configuration [m or rad], shape (nv,) (or (nq,)).
        duration: transfer time t_sim [s], a whole number of periods dt.
        dt: sampling period T [s], default 10 ms as in the paper.
        v0: start velocity [m/s or rad/s], shape (nv,), default 0.
        v_end: goal velocity, shape (nv,), default 0.
        u_min: lower torque bounds [N or N m], shape (nv,) or scalar, default -effort limit.
        u_max: upper torque bounds, shape (nv,) or scalar, default +effort limit.
        integrator: ``euler`` (paper, default), ``semi-implicit`` or ``rk4``.
        R: torque weight, shape (nv, nv), symmetric positive definite, default identity.
        position_limits: keep every knot's configuration inside the URDF joint limits
            (default True; continuous joints have none). False solves the paper's problem
            as stated, which has no limits: on 3-D arms its optimum may spin a light wrist
            through several turns.
        velocity_limits: bounds on |q'| at every knot [m/s or rad/s]: None (default, the
            paper's problem), ``"urdf"`` (the URDF's velocity limits; a joint with 0 has
            none), or one value per joint (``inf`` for none).
        terminal_penalty: the terminal condition. None (default): ``x_N = x_end`` exactly
            (to the solver's ``terminal_tol``). A number p > 0: the paper's and
            Crocoddyl's relaxation, the cost ``p |x_N - x_end|^2`` added to L and no
            constraint (the default method then runs without a multiplier, and the
            paper's method uses this p).
        damping: viscous joint damping in the dynamics [N m s/rad or N s/m], the torque
            ``-d q'`` beside the actuators': None (default, the paper's model, and
            Pinocchio's ``aba``, which leaves ``model.damping`` out), ``"urdf"`` (the
            URDF's ``<dynamics damping>``; None when it gives none), or one value >= 0
            per joint. Both Euler steps take it implicitly (stable at any dt); RK4
            explicitly, refused where a joint's damping time constant is below dt / 2.5
            at a configuration the path may reach (`_damping_configurations`: the ends,
            the straight path between them, seeded samples in the joint ranges;
            `DiscreteModel`). Coulomb friction stays out (the message notes it).
    """

    # The fields as validated (arrays of floats, Pinocchio's form); the types accepted are
    # those of __init__ below.
    robot: Robot
    q0: np.ndarray
    q_end: np.ndarray
    duration: float
    dt: float = 0.01
    v0: np.ndarray = _FILLED_IN
    v_end: np.ndarray = _FILLED_IN
    u_min: np.ndarray = _FILLED_IN
    u_max: np.ndarray = _FILLED_IN
    integrator: Integrator = "euler"
    R: np.ndarray = _FILLED_IN
    position_limits: bool = True
    velocity_limits: np.ndarray | None = None
    terminal_penalty: float | None = None
    damping: np.ndarray | None = None

    if TYPE_CHECKING:
        # What the generated __init__ accepts (__post_init__ converts and checks it); the
        # same fields, in the same order (tests/test_types.py checks).
        def __init__(
            self,
            robot: Robot | str | Path,
            q0: ArrayLike,
            q_end: ArrayLike,
            duration: float,
            dt: float = 0.01,
            v0: ArrayLike | None = None,
            v_end: ArrayLike | None = None,
            u_min: ArrayLike | None = None,
            u_max: ArrayLike | None = None,
            integrator: Integrator = "euler",
            R: ArrayLike | None = None,
            position_limits: bool = True,
            velocity_limits: Literal["urdf"] | ArrayLike | None = None,
            terminal_penalty: float | None = None,
            damping: Literal["urdf"] | ArrayLike | None = None,
        ) -> None: ...

    def __post_init__(self) -> None:
        setf = functools.partial(object.__setattr__, self)
        if isinstance(self.robot, (str, Path)):
            from .robot import load_robot

            setf("robot", load_robot(self.robot))
        elif not isinstance(self.robot, Robot):
            raise ProblemError(
                f"robot = {self.robot!r}: give a Robot (ddp_pin.load_robot) or a robot name or "
                "URDF path"
            )
        r = self.robot
        nq, nv = r.nq, r.nv
        joints = ", ".join(r.joint_names)
        setf("dt", _scalar("dt", self.dt, "s"))
        setf("duration", _scalar("duration", self.duration, "s"))
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ProblemError(f"dt = {self.dt} s: the sampling period must be > 0")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ProblemError(f"duration = {self.duration} s: must be > 0")
        n_steps = self.duration / self.dt
        if not n_steps <= MAX_STEPS:
            raise ProblemError(
                f"duration {self.duration:g} s / dt {self.dt:g} s = {n_steps:.3g} steps, more "
                f"than {MAX_STEPS:.0e} (a solve stores every step): use a larger dt"
            )
        if abs(n_steps - round(n_steps)) > 1e-6 or round(n_steps) < 1:
            raise ProblemError(
                f"duration {self.duration} s is not a whole number of periods dt = {self.dt} s "
                f"({n_steps:.6g} periods); use e.g. {max(1, round(n_steps)) * self.dt:.6g} s"
            )
        need, have = solve_memory(round(n_steps), nq, nv), available_memory()
        if have is not None and need > have:
            raise ProblemError(
                f"N = {round(n_steps)} steps ({self.duration:g} s / {self.dt:g} s) would need "
                f"about {need / 1e9:.3g} GB to solve, more than the {have / 1e9:.3g} GB "
                "available: use a larger dt or a shorter duration"
            )
        if self.integrator not in INTEGRATORS:
            raise ProblemError(
                f"unknown integrator {self.integrator!r}; valid: {', '.join(INTEGRATORS)}"
            )
        setf("q0", _configuration("q0", self.q0, r))
        setf("q_end", _configuration("q_end", self.q_end, r))
        setf("v0", np.zeros(nv) if self.v0 is None else _vector("v0", self.v0, nv, joints))
        v_end = np.zeros(nv) if self.v_end is None else _vector("v_end", self.v_end, nv, joints)
        setf("v_end", v_end)
        lo, hi = r.lower_limit, r.upper_limit
        # position_limits=False solves the paper's problem, which has no joint limits: its
        # ends may lie outside them too (an audit: --ignore-position-limits refused them)
        for label, q in (("q0", self.q0), ("q_end", self.q_end)) if self.position_limits else ():
            outside = [
                i
                for i in range(nq)
                if np.isfinite(lo[i])
                and np.isfinite(hi[i])
                and lo[i] < hi[i]
                and not lo[i] - 1e-12 <= q[i] <= hi[i] + 1e-12
            ]
            if outside:
                i = outside[0]
                raise ProblemError(
                    f"{label}[{i}] = {q[i]:g} ({_qname(r, i)}) is outside the joint limits "
                    f"[{lo[i]:g}, {hi[i]:g}]"
                )
        effort = r.effort_limit
        if self.u_max is None or self.u_min is None:
            missing = [f"{name} ({why})" for name, why in r.unlimited_effort()]
            if missing:
                raise ProblemError(
                    f"the URDF gives no effort limit for joints {missing} (effort 0 means none "
                    "in URDF terms); give the torque bounds u_min/u_max (--umin/--umax on the "
                    "command line)"
                )
        u_max = effort if self.u_max is None else _vector("u_max", self.u_max, nv, joints)
        u_min = -effort if self.u_min is None else _vector("u_min", self.u_min, nv, joints)
        bad = np.flatnonzero(u_min > u_max)
        if bad.size:
            i = bad[0]
            raise ProblemError(
                f"u_min = {u_min[i]:g} > u_max = {u_max[i]:g} for joint {r.joint_names[i]!r}; "
                "need u_min <= u_max"
            )
        setf("u_min", u_min)
        setf("u_max", u_max)
        setf("R", _weight(self.R, nv))
        if not isinstance(self.position_limits, (bool, np.bool_)):
            raise ProblemError(
                f"position_limits must be True or False, got {self.position_limits!r}"
            )
        vl: Any = self.velocity_limits  # as given: "urdf", one value per joint, or None
        if vl is not None:
            if isinstance(vl, str):
                if vl != "urdf":
                    raise ProblemError(
                        f"velocity_limits = {vl!r}: give 'urdf', one value per joint, or None"
                    )
                vmax = r.velocity_limit
                vmax = np.where(vmax > 0, vmax, np.inf)
            else:
                try:
                    vmax = np.atleast_1d(np.asarray(vl, dtype=float)).ravel()
                except (TypeError, ValueError):
                    raise ProblemError(
                        f"velocity_limits = {vl!r}: give 'urdf', {nv} numbers > 0 (one per "
                        f"joint of {joints}, inf for none), or None"
                    ) from None
                if vmax.shape != (nv,) or np.any(np.isnan(vmax)) or np.any(vmax <= 0):
                    raise ProblemError(
                        f"velocity_limits = {vmax.tolist()}: need {nv} values > 0 "
                        f"(inf for none), one per joint of {joints}"
                    )
            for label, v in (("v0", self.v0), ("v_end", self.v_end)):
                bad = np.flatnonzero(np.abs(v) > vmax * (1 + 1e-12))
                if bad.size:
                    i = bad[0]
                    raise ProblemError(
                        f"{label}[{i}] = {v[i]:g} (joint {r.joint_names[i]!r}) is outside its "
                        f"velocity limit {vmax[i]:g}"
                    )
            setf("velocity_limits", vmax)
        tp = self.terminal_penalty
        if tp is not None:
            if isinstance(tp, bool) or not isinstance(tp, (int, float, np.integer, np.floating)):
                raise ProblemError(
                    f"terminal_penalty = {tp!r}: give None (x_N = x_end exactly) or a number > 0"
                )
            if not (np.isfinite(tp) and tp > 0):
                raise ProblemError(
                    f"terminal_penalty = {tp!r}: give None (x_N = x_end exactly) or a finite "
                    "number > 0"
                )
            setf("terminal_penalty", float(tp))
        setf("damping", _damping_of(self.damping, r, self))

    # ------------------------------------------------------------------ derived data
    @property
    def N(self) -> int:
        """Number of torque steps (N + 1 states)."""
        return int(round(self.duration / self.dt))

    @property
    def x0(self) -> np.ndarray:
        """Initial state (q0, v0), shape (nq + nv,)."""
        return np.concatenate([self.q0, self.v0])

    @property
    def x_end(self) -> np.ndarray:
        """Goal state (q_end, v_end), shape (nq + nv,)."""
        return np.concatenate([self.q_end, self.v_end])

    @property
    def times(self) -> np.ndarray:
        """Sampling instants k T [s], shape (N + 1,)."""
        return np.arange(self.N + 1) * self.dt

    @functools.cached_property
    def model(self) -> DiscreteModel:
        """The discrete model of the robot for this dt and integrator."""
        return DiscreteModel(self.robot.model, self.dt, self.integrator, damping=self.damping)

    @functools.cached_property
    def joint_scales(self) -> np.ndarray:
        """Each joint's displacement ``|q_end (-) q0|`` [m or rad], shape (nv,).

        At least a tenth of the largest of its unit (a joint that barely moves is measured
        against the transfer, not against its own tiny move), and at least MOVE_FLOOR of
        the robot's own scale of that unit (`Robot.length_scale` for m, 1 rad): a transfer
        that barely moves, or not at all, is measured against the robot, continuously in
        the move (was 1e-9 where a move of 1e-9 rad was asked and 1 where none was: the
        solver's terminal metric, scaled by it, then differed by 1e18 between the two).
        """
        dq = np.abs(self.model.difference_q(self.q0, self.q_end))
        units = np.array(self.robot.units())
        s = np.ones_like(dq)
        for unit in set(units):
            mask = units == unit
            floor = MOVE_FLOOR * (self.robot.length_scale if unit == "m" else 1.0)
            s[mask] = np.maximum(np.maximum(dq[mask], 0.1 * dq[mask].max()), floor)
        return s

    @functools.cached_property
    def path_bounds(self) -> PathBounds:
        """The state bounds held at every knot: position limits, then velocity limits."""
        r = self.robot
        m = r.model
        nq, nv = r.nq, r.nv
        it, ix, lo, hi, labels = [], [], [], [], []
        if self.position_limits:
            qlo, qhi = r.lower_limit, r.upper_limit
            for jid in range(1, m.njoints):
                j = m.joints[jid]
                if j.nq == 1 and j.nv == 1:
                    a, b = qlo[j.idx_q], qhi[j.idx_q]
                    if np.isfinite(a) and np.isfinite(b) and a < b:
                        it.append(j.idx_v)
                        ix.append(j.idx_q)
                        lo.append(a)
                        hi.append(b)
                        labels.append(f"{m.names[jid]} position")
        if self.velocity_limits is not None:
            for i in np.flatnonzero(np.isfinite(self.velocity_limits)):
                it.append(nv + i)
                ix.append(nq + i)
                lo.append(-self.velocity_limits[i])
                hi.append(self.velocity_limits[i])
                labels.append(f"{r.joint_names[i]} velocity")
        return PathBounds(
            np.array(it, dtype=int),
            np.array(ix, dtype=int),
            np.array(lo, dtype=float),
            np.array(hi, dtype=float),
            tuple(labels),
        )

    def limit_violation(self, xs: np.ndarray) -> float:
        """Largest excursion of the states xs (K, nq+nv) past the path bounds [m, rad, /s]."""
        b = self.path_bounds
        if b.ix.size == 0:
            return 0.0
        z = xs[:, b.ix]
        return float(max(0.0, (z - b.upper).max(), (b.lower - z).max()))

    def worst_limit(self, xs: np.ndarray) -> str:
        """Which path bound the states xs (K, nq+nv) leave farthest, in words ("" if none).

        E.g. ``"j1 velocity at 1.45 (limit 1)"``: a position or a velocity limit.
        """
        b = self.path_bounds
        if b.ix.size == 0:
            return ""
        z = xs[:, b.ix]
        over = np.maximum(z - b.upper, b.lower - z).max(axis=0)
        i = int(np.argmax(over))
        if not over[i] > 0:
            return ""
        k = int(np.argmax(np.maximum(z[:, i] - b.upper[i], b.lower[i] - z[:, i])))
        bound = b.upper[i] if z[k, i] > b.upper[i] else b.lower[i]
        return f"{b.labels[i]} at {z[k, i]:.4g} (limit {bound:.4g})"

    def cost(self, us: np.ndarray) -> float:
        """``L(u) = 1/2 sum u' R u`` of a torque sequence (N, nv)."""
        return 0.5 * float(np.einsum("ki,ij,kj->", us, self.R, us))

    def with_(self, **changes) -> TransferProblem:
        """A copy with some fields changed (validated again)."""
        fields = [f.name for f in dataclasses.fields(self) if f.init]
        unknown = [k for k in changes if k not in fields]
        if unknown:
            raise ProblemError(
                f"TransferProblem has no field {unknown[0]!r}; the fields: {', '.join(fields)}"
            )
        return dataclasses.replace(self, **changes)

    def summary(self) -> ProblemSummary:
        """JSON-ready description of the problem (`problem_from_summary` inverts it).

        ``q0`` and ``q_end`` hold one value per joint (an angle for a continuous joint);
        ``robot_recipe`` says how to rebuild the robot (URDF path, locked joints, mass
        changes), ``fingerprint`` and ``body_masses`` identify its model
        (`Robot.fingerprint`). The dict also carries the problem itself, as its
        ``problem`` attribute (not saved).
        """
        out = ProblemSummary(
            {
                "format": FORMAT_VERSION,
                "robot": self.robot.name,
                "urdf": str(self.robot.urdf_path),
                "joints": list(self.robot.joint_names),
                "robot_recipe": self.robot.recipe(),
                "fingerprint": self.robot.fingerprint(),
                "body_masses": self.robot.body_masses(),
                "q0": self.robot.angles_from_q(self.q0).tolist(),
                "q_end": self.robot.angles_from_q(self.q_end).tolist(),
                "v0": self.v0.tolist(),
                "v_end": self.v_end.tolist(),
                "duration": self.duration,
                "dt": self.dt,
                "N": self.N,
                "u_min": self.u_min.tolist(),
                "u_max": self.u_max.tolist(),
                "q_lower": self.robot.lower_limit.tolist(),
                "q_upper": self.robot.upper_limit.tolist(),
                "integrator": self.integrator,
                "R": self.R.tolist(),
                "position_limits": bool(self.position_limits),
                "velocity_limits": (
                    None
                    if self.velocity_limits is None
                    else [float(v) if np.isfinite(v) else None for v in self.velocity_limits]
                ),
                "terminal_penalty": self.terminal_penalty,
                "damping": None if self.damping is None else self.damping.tolist(),
            }
        )
        out.problem = self
        return out

    def same_as(self, other: TransferProblem) -> bool:
        """True when ``other`` is the same transfer of the same model.

        The summaries agree: robot fingerprint, boundary states, horizon, bounds, weights,
        floats to 1e-12.
        """
        if other is self:
            return True
        if not isinstance(other, TransferProblem):
            return False
        return not self.differences(other)

    def differences(self, other: TransferProblem) -> list[str]:
        """The `summary` entries in which ``other`` differs (floats to 1e-12), sorted."""
        a, b = self.summary(), other.summary()
        return sorted(k for k in set(a) | set(b) if not (k in a and k in b and _same(a[k], b[k])))

    # backwards compatibility: a result's ``problem`` used to be the summary dict
    def __getitem__(self, key: str):
        """``problem["u_min"]``: the entry of `summary` (results held the summary dict)."""
        return self.summary()[key]

    def get(self, key: str, default=None):
        """``problem.get(key)``: the entry of `summary`, or ``default``."""
        return self.summary().get(key, default)


class ProblemSummary(dict):
    """`TransferProblem.summary`: a plain JSON-ready dict that also knows its problem.

    Attributes:
        problem: the `TransferProblem` it describes (None when read from a file).
    """

    problem: TransferProblem | None = None


def _same(a, b) -> bool:
    """Equality of two summaries, floats to 1e-12 (relative) and None as NaN."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        keys = set(a) | set(b)
        return all(k in a and k in b and _same(a[k], b[k]) for k in keys)
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    if a is None or b is None:
        return a is b
    try:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return a == b
    return x.shape == y.shape and bool(np.allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True))


def _qname(robot: Robot, iq: int) -> str:
    m = robot.model
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.idx_q <= iq < j.idx_q + j.nq:
            return f"joint {m.names[jid]!r}"
    return "?"


#: seeded configurations in the joint ranges at which RK4's damped stability is checked
DAMPING_SAMPLES = 64


def _damping_configurations(robot: Robot, p: TransferProblem) -> np.ndarray:
    """Where a path of ``p`` may go, for RK4's damping check: (K, nq) configurations.

    q0, q_end, 9 points of the straight (tangent) path between them, and `DAMPING_SAMPLES`
    seeded configurations in the joint ranges (a continuous or unlimited joint anywhere on
    its circle; an unlimited prismatic joint between its q0 and q_end): a path may leave
    the ends' neighbourhood (a planar arm folded on the way, its elbow's inertia 3.5 times
    smaller than at both ends, was accepted and came back "converged" on a path RK4 cannot
    integrate).
    """
    m = robot.model
    qs = [pin.interpolate(m, p.q0, p.q_end, s) for s in np.linspace(0.0, 1.0, 11)]
    a0, a1 = robot.angles_from_q(p.q0), robot.angles_from_q(p.q_end)
    lo, hi = np.minimum(a0, a1), np.maximum(a0, a1)
    units = robot.units()
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.nv != 1:
            continue
        i = j.idx_v
        a, b = m.lowerPositionLimit[j.idx_q], m.upperPositionLimit[j.idx_q]
        if j.nq == 1 and np.isfinite(a) and np.isfinite(b) and a < b:
            lo[i], hi[i] = a, b
        elif units[i] == "rad":
            lo[i], hi[i] = -np.pi, np.pi
    rng = np.random.default_rng(0)
    for _ in range(DAMPING_SAMPLES):
        qs.append(robot.q_from_angles(rng.uniform(lo, hi)))
    return np.array(qs)


def _damping_of(value: Any, robot: Robot, p: TransferProblem) -> np.ndarray | None:
    """The damping setting as validated: None, or (nv,) values >= 0 (read-only)."""
    if value is None:
        return None
    nv, joints = robot.nv, ", ".join(robot.joint_names)
    if isinstance(value, str):
        if value != "urdf":
            raise ProblemError(f"damping = {value!r}: give 'urdf', one value per joint, or None")
        d = np.asarray(robot.model.damping, dtype=float).copy()
        if not np.any(d > 0):
            return None  # the URDF gives none: the paper's model
    else:
        try:
            d = np.atleast_1d(np.asarray(value, dtype=float)).ravel().copy()
        except (TypeError, ValueError):
            raise ProblemError(
                f"damping = {value!r}: give 'urdf', {nv} numbers >= 0 [N m s/rad or N s/m] "
                f"(one per joint of {joints}), or None"
            ) from None
        if d.shape != (nv,) or not np.all(np.isfinite(d)) or np.any(d < 0):
            raise ProblemError(
                f"damping = {d.tolist()}: need {nv} finite values >= 0 [N m s/rad or N s/m], "
                f"one per joint of {joints}"
            )
    if p.integrator == "rk4" and np.any(d > 0):
        tau, q = damping_time_constant(robot.model, d, _damping_configurations(robot, p))
        if p.dt > RK4_DAMPING_STEPS * tau:
            raise ProblemError(
                f"damping = {d.tolist()} with integrator 'rk4' and dt = {p.dt:g} s: the "
                f"fastest damped motion has a time constant of {tau:.3g} s (at q = "
                f"{np.round(robot.angles_from_q(q), 4).tolist()}), and RK4 takes the damping "
                f"explicitly, unstable above dt = {RK4_DAMPING_STEPS:g} time constants: use "
                f"dt <= {RK4_DAMPING_STEPS * tau:.3g} s, or integrator 'euler' or "
                "'semi-implicit' (the damping implicit, stable at any dt)"
            )
    d.setflags(write=False)
    return d


def make_problem(
    robot: Robot | str | Path,
    q0: ArrayLike,
    q_end: ArrayLike,
    duration: float,
    **kwargs: Any,
) -> TransferProblem:
    """Shorthand for `TransferProblem` (same arguments; ``robot`` may be a name or path)."""
    return TransferProblem(robot, q0, q_end, duration, **kwargs)


def problem_from_summary(summary: Mapping, where: str = "summary") -> TransferProblem:
    """The `TransferProblem` of a saved result's ``problem`` summary (`TransferProblem.summary`).

    Format 2 (``robot_recipe``): the robot is rebuilt from its URDF path first (a known
    name only when it names the same file, or when the path has gone), with its locked
    joints and mass changes, and its fingerprint must match the saved one. Format 1 (no
    recipe): the saved URDF path first, else the name, with a warning that the model
    cannot be checked.

    Args:
        summary: the ``problem`` entry of a saved result.
        where: what to name in messages (e.g. the result file).

    Raises:
        ProblemError: a malformed summary, or a robot whose model differs from the one
            solved (the URDF changed since).
        RobotError: the robot cannot be loaded.
    """
    from .robot import load_robot, resolve_spec, robot_from_recipe

    if isinstance(summary, TransferProblem):  # a result's problem already
        return summary
    if isinstance(summary, ProblemSummary) and summary.problem is not None:
        return summary.problem
    if not isinstance(summary, Mapping):
        raise ProblemError(
            f"{where}: 'problem' is a {type(summary).__name__}, not a problem description"
        )
    try:
        recipe = summary.get("robot_recipe")
        if recipe is not None:
            robot = robot_from_recipe(recipe)
            saved = summary.get("fingerprint")
            if saved != robot.fingerprint():
                message = _changed_model_message(where, summary, robot)
                urdf = str(recipe.get("urdf", "?"))
                if not Path(urdf).is_file():
                    message = message.replace(
                        f"{where}: ", f"{where}: its URDF {urdf!r} no longer exists, and ", 1
                    )
                raise ProblemError(message)
        else:
            name, saved_urdf = str(summary["robot"]), summary.get("urdf")
            spec = (
                saved_urdf if saved_urdf is not None and Path(str(saved_urdf)).is_file() else name
            )
            if spec == name:
                resolve_spec(name)  # a clear error for a name that is not a robot
            robot = load_robot(spec, joints=summary.get("joints"))
        keys = (
            "dt",
            "v0",
            "v_end",
            "u_min",
            "u_max",
            "integrator",
            "R",
            "position_limits",
            "terminal_penalty",
            "damping",
        )
        kwargs = {k: summary[k] for k in keys if k in summary}
        if summary.get("velocity_limits") is not None:
            kwargs["velocity_limits"] = [
                np.inf if v is None else v for v in summary["velocity_limits"]
            ]
        problem = make_problem(
            robot, summary["q0"], summary["q_end"], summary["duration"], **kwargs
        )
        if recipe is None:
            warnings.warn(
                f"{where}: saved without the robot's fingerprint (format 1): cannot check that "
                f"{robot.urdf_path} is the model it was solved on, nor restore mass changes",
                UserWarning,
                stacklevel=2,
            )
        return problem
    except KeyError as exc:
        raise ProblemError(f"{where}: the problem description lacks {exc}") from None
    except (TypeError, AttributeError, ValueError) as exc:
        if isinstance(exc, (ProblemError, RobotError)):
            raise
        raise ProblemError(f"{where}: malformed problem description ({exc})") from None


def _changed_model_message(where: str, summary: Mapping, robot: Robot) -> str:
    """Why a rebuilt robot is refused: the first body whose mass changed, if any."""
    saved = summary.get("body_masses") or {}
    now = robot.body_masses()
    what = "inertia, joint axis, placement or limits"
    if isinstance(saved, Mapping):
        for joint, m in saved.items():
            if joint in now and not np.isclose(now[joint], m, rtol=1e-12, atol=0):
                what = f"the body moved by joint {joint!r} is {now[joint]:g} kg, was {m:g} kg"
                break
    return (
        f"{where}: the robot {robot.name!r} ({robot.urdf_path}) is not the model this was "
        f"solved on ({what}): its URDF has changed since; solve again"
    )
