"""The minimum-energy transfer (paper eqns 10-13) as a validated, frozen problem.

``min L(u) = 1/2 sum_k u_k' R u_k`` over ``N = duration / dt`` torque steps, subject to the
discrete dynamics, ``u_min <= u_k <= u_max`` and the two-point boundary ``x_0 = (q0, v0)``,
``x_N = (q_end, v_end)``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from .dynamics import INTEGRATORS, DiscreteModel
from .errors import ProblemError
from .robot import Robot


def _vector(name: str, value, size: int, what: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if arr.size == 1 and size > 1 and name in ("u_min", "u_max"):
        arr = np.full(size, arr[0])
    if arr.shape != (size,):
        raise ProblemError(
            f"{name} has {arr.size} entries {arr.tolist()}; expected {size} ({what})"
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{name} = {arr.tolist()} has non-finite entries")
    return arr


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


@dataclasses.dataclass(frozen=True)
class TransferProblem:
    """A rest-to-rest (or given-velocity) transfer of a robot in fixed time.

    Args:
        robot: the `Robot` (its controlled joints define q and u).
        q0: start configuration [m or rad], shape (nq,).
        q_end: goal configuration [m or rad], shape (nq,).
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
    """

    robot: Robot
    q0: np.ndarray
    q_end: np.ndarray
    duration: float
    dt: float = 0.01
    v0: np.ndarray | None = None
    v_end: np.ndarray | None = None
    u_min: np.ndarray | float | None = None
    u_max: np.ndarray | float | None = None
    integrator: str = "euler"
    R: np.ndarray | None = None
    position_limits: bool = True
    velocity_limits: str | np.ndarray | Sequence[float] | None = None

    def __post_init__(self):
        r = self.robot
        nq, nv = r.nq, r.nv
        joints = ", ".join(r.joint_names)
        setf = functools.partial(object.__setattr__, self)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ProblemError(f"dt = {self.dt} s: the sampling period must be > 0")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ProblemError(f"duration = {self.duration} s: must be > 0")
        n_steps = self.duration / self.dt
        if abs(n_steps - round(n_steps)) > 1e-6 or round(n_steps) < 1:
            raise ProblemError(
                f"duration {self.duration} s is not a whole number of periods dt = {self.dt} s "
                f"({n_steps:.6g} periods); use e.g. {max(1, round(n_steps)) * self.dt:.6g} s"
            )
        if self.integrator not in INTEGRATORS:
            raise ProblemError(
                f"unknown integrator {self.integrator!r}; valid: {', '.join(INTEGRATORS)}"
            )
        setf("q0", _vector("q0", self.q0, nq, f"one per configuration entry of {joints}"))
        setf("q_end", _vector("q_end", self.q_end, nq, f"one per configuration entry of {joints}"))
        setf("v0", np.zeros(nv) if self.v0 is None else _vector("v0", self.v0, nv, joints))
        v_end = np.zeros(nv) if self.v_end is None else _vector("v_end", self.v_end, nv, joints)
        setf("v_end", v_end)
        lo, hi = r.lower_limit, r.upper_limit
        for label, q in (("q0", self.q0), ("q_end", self.q_end)):
            bad = [
                i for i in range(nq)
                if np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i]
                and not lo[i] - 1e-12 <= q[i] <= hi[i] + 1e-12
            ]
            if bad:
                i = bad[0]
                raise ProblemError(
                    f"{label}[{i}] = {q[i]:g} ({_qname(r, i)}) is outside the joint limits "
                    f"[{lo[i]:g}, {hi[i]:g}]"
                )
        effort = r.effort_limit
        if self.u_max is None or self.u_min is None:
            missing = [r.joint_names[i] for i in range(nv) if not effort[i] > 0]
            if missing:
                raise ProblemError(
                    f"the URDF gives no effort limit (0) for joints {missing}; give u_min/u_max"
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
        R = np.eye(nv) if self.R is None else np.asarray(self.R, dtype=float)
        if R.shape != (nv, nv) or not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
            raise ProblemError(f"R must be a symmetric positive definite {nv}x{nv} matrix")
        setf("R", R)
        if not isinstance(self.position_limits, (bool, np.bool_)):
            raise ProblemError(
                f"position_limits must be True or False, got {self.position_limits!r}"
            )
        vl = self.velocity_limits
        if vl is not None:
            if isinstance(vl, str):
                if vl != "urdf":
                    raise ProblemError(
                        f"velocity_limits = {vl!r}: give 'urdf', one value per joint, or None"
                    )
                vmax = r.velocity_limit
                vmax = np.where(vmax > 0, vmax, np.inf)
            else:
                vmax = np.atleast_1d(np.asarray(vl, dtype=float)).ravel()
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
        return DiscreteModel(self.robot.model, self.dt, self.integrator)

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
            np.array(it, dtype=int), np.array(ix, dtype=int), np.array(lo, dtype=float),
            np.array(hi, dtype=float), tuple(labels),
        )

    def limit_violation(self, xs: np.ndarray) -> float:
        """Largest excursion of the states xs (K, nq+nv) past the path bounds [m, rad, /s]."""
        b = self.path_bounds
        if b.ix.size == 0:
            return 0.0
        z = xs[:, b.ix]
        return float(max(0.0, (z - b.upper).max(), (b.lower - z).max()))

    def cost(self, us: np.ndarray) -> float:
        """``L(u) = 1/2 sum u' R u`` of a torque sequence (N, nv)."""
        return 0.5 * float(np.einsum("ki,ij,kj->", us, self.R, us))

    def with_(self, **changes) -> TransferProblem:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict:
        """JSON-ready description of the problem."""
        return {
            "robot": self.robot.name,
            "urdf": str(self.robot.urdf_path),
            "joints": list(self.robot.joint_names),
            "q0": self.q0.tolist(),
            "q_end": self.q_end.tolist(),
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
                None if self.velocity_limits is None
                else [float(v) if np.isfinite(v) else None for v in self.velocity_limits]
            ),
        }


def _qname(robot: Robot, iq: int) -> str:
    m = robot.model
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.idx_q <= iq < j.idx_q + j.nq:
            return f"joint {m.names[jid]!r}"
    return "?"


def make_problem(
    robot: Robot,
    q0: Sequence[float],
    q_end: Sequence[float],
    duration: float,
    **kwargs,
) -> TransferProblem:
    """Shorthand for `TransferProblem` (same arguments)."""
    q0, q_end = np.asarray(q0, float), np.asarray(q_end, float)
    return TransferProblem(robot, q0, q_end, duration, **kwargs)


def problem_from_summary(summary: dict) -> TransferProblem:
    """The `TransferProblem` of a saved result's ``problem`` summary (`TransferProblem.summary`).

    The robot is loaded by name when it is a known one, else from the saved URDF path.
    """
    from .robot import known_robot_names, load_robot

    name = summary["robot"]
    spec = name if name in known_robot_names() else summary.get("urdf", name)
    robot = load_robot(spec, joints=summary.get("joints"))
    keys = ("dt", "v0", "v_end", "u_min", "u_max", "integrator", "R", "position_limits")
    kwargs = {k: summary[k] for k in keys if k in summary}
    if summary.get("velocity_limits") is not None:
        kwargs["velocity_limits"] = [np.inf if v is None else v for v in summary["velocity_limits"]]
    return make_problem(robot, summary["q0"], summary["q_end"], summary["duration"], **kwargs)
