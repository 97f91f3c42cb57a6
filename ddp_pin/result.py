"""What a solve returns: trajectory, gains, status and the iteration log; saved as JSON or NPZ."""

from __future__ import annotations

import dataclasses
import enum
import importlib.metadata
import json
import math
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from .errors import DdpPinError, ProblemError, RobotError
from .problem import FORMAT_VERSION, ProblemSummary, TransferProblem, problem_from_summary

#: The ddp-pin version written into results (the installed distribution's).
try:
    VERSION = importlib.metadata.version("ddp-pin")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover (run from a checkout)
    VERSION = "unknown"

#: A solve whose torques exceed the bounds by more than this, relative to each joint's
#: largest bound magnitude (no absolute floor: with bounds of 1e-4 N m a floor of 1 N m
#: let a torque 5.9 times its bound pass, an audit), is not converged. The default method clips to
#: the box (violation 0 to rounding); the paper method's multipliers meet the bounds only
#: in the limit: 5e-4 of the bound on its own Table 1 transfer (0.05 N at 100 N), which
#: passes, against 6 % (3.6 N m at 60 N m) on the MA23 transfer of issue 11, which does not.
BOUND_RTOL = 1e-3

#: A path whose integrator errors add up to more than this share of a joint's
#: displacement (`SolveResult.discretization_error`) is not resolved by its time step;
#: the solve's message says so. Measured at 10 ms (docs/findings.md): 1e-5-0.05 on RK4
#: paths, 0.2-0.4 on UR5 and MA23 paths of both Euler steps, 1.3-15 where a light wrist
#: whips at 100-1100 rad/s (and 0.6-1.4 for RK4 at 750-930 rad/s).
DISCRETIZATION_ERROR_MAX = 0.5

#: damping and friction torques (left out of the dynamics) above this share of a joint's
#: peak torque along a path get a note in the solve's message (`SolveResult.friction_note`)
FRICTION_SHARE_MAX = 0.01

#: A path whose open-loop gain (`SolveResult.open_loop_gain`) exceeds this is so
#: sensitive that rounding alone (1e-16 of the state) moves its end by about the terminal
#: tolerance (1e-8 of the move): the solve's message says to play it with its feedback.
#: Measured (session 11): 1e0.5-1e5.8 on the Cartesian arm, MA23, UR5, UR10, Panda and
#: xArm7 in 0.6 s, where Pinocchio's `aba` replays the torques to 1e-9 of the goal or
#: nearer; 1e10.6-1e11.5 on Kinova and xArm7 in 1 s, whose replays miss by 1e-6-1e-4.
OPEN_LOOP_GAIN_MAX = 1e8

#: A saved knot time may differ from k dt by this share of dt (the solver writes
#: ``arange(N + 1) * dt``, which JSON and NPZ keep exactly; 1e-6 leaves room for a
#: ``linspace`` elsewhere, ~1e-16 of the duration, and still refuses any edited time).
T_ATOL = 1e-6

_ARRAYS = ("t", "x", "u", "alpha", "beta", "terminal_multiplier")
_REQUIRED = (
    "problem",
    "method",
    *_ARRAYS,
    "cost",
    "terminal_error",
    "status",
    "message",
    "iterations",
    "solve_time",
)


class Status(str, enum.Enum):
    """How a solve ended."""

    CONVERGED = "converged"
    ITERATION_LIMIT = "iteration limit"
    STALLED = "stalled"
    INFEASIBLE = "infeasible"


@dataclasses.dataclass
class IterationRecord:
    """One row of the iteration log (the paper's Table 1 plus diagnostics).

    Attributes:
        iteration: the iteration's number in its `solve` call, from 1, counted on over
            all the call's runs (a result from a second start or a fallback starts after
            the runs before it).
        cost: L(u) = 1/2 sum u' R u after the iteration.
        merit: the function the line search decreases (L plus terminal and bound terms).
        rho: accepted step length (the paper's rho).
        decrease: merit before minus merit after (> 0 when accepted).
        terminal_error: max |x_N - x_end| after the iteration.
        bound_violation: largest excess of a torque over its bounds [N or N m].
        regularization: the mu added to Quu.
        penalty: terminal penalty weight (augmented Lagrangian mu, or the paper's p).
        step: largest feedforward step max |alpha_k| of the backward pass [N or N m];
            it vanishes with the gradient of the Lagrangian.
        updates: multiplier updates made before this iteration (default method).
        dual_residual: projected gradient of the Lagrangian in u over the torque scale,
            unit-free, at the backward pass before this iteration (default method).
        gap: largest multiple-shooting gap after the iteration (0 once the trajectory is
            dynamically consistent).
        newton: the step came from the backward pass with the dynamics' second
            derivatives (Newton); False: Gauss-Newton.
    """

    iteration: int
    cost: float
    merit: float
    rho: float
    decrease: float
    terminal_error: float
    bound_violation: float
    regularization: float
    penalty: float
    step: float = 0.0
    updates: int = 0
    dual_residual: float = 0.0
    gap: float = 0.0
    newton: bool = False


@dataclasses.dataclass
class SolveResult:
    """A solved (or failed) transfer.

    ``converged`` means inside the torque bounds (to `BOUND_RTOL`) as well as at the goal:
    a result made with status converged whose torques leave the bounds gets status
    stalled, and its message says by how much.

    Attributes:
        problem: the `TransferProblem` solved (same robot: URDF, locked joints, mass
            changes). Given its `TransferProblem.summary()`, the problem it carries is
            used; a summary read from a file is rebuilt (`problem_from_summary`).
        method: ``default`` or ``paper``.
        t: sampling instants [s], shape (N+1,).
        x: states (q, q'), shape (N+1, nq+nv).
        u: torques [N or N m], shape (N, nv).
        alpha: feedforward terms of the last backward pass, shape (N, nv).
        beta: feedback gains of the last backward pass (``du = alpha + beta dx``),
            shape (N, nv, 2nv).
        cost: L(u) = 1/2 sum u' R u.
        terminal_error: max |x_N - x_end| (tangent difference).
        status: how the solve ended.
        message: one line saying why, and for a failure how far it got.
        iterations: the iteration log.
        solve_time: wall time of the solve [s].
        terminal_multiplier: multiplier of x_N = x_end (augmented Lagrangian), shape (2nv,).
        dual_residual: final projected gradient of the Lagrangian in u, relative to the
            torque scale (the primal residual is ``terminal_error``).
        active_limits: the path bounds the solution touches (default method): one dict
            per bound, ``{limit, bound, value, knots, multiplier}``.
        derivatives_path: how the dynamics and their Jacobians were computed:
            ``compiled`` (the numba kernels of `ddp_pin._aba_derivatives`) or ``pinocchio``
            (``pin.computeABADerivatives``, for models the kernels do not cover).
    """

    problem: TransferProblem
    method: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    cost: float
    terminal_error: float
    status: Status
    message: str
    iterations: list[IterationRecord]
    solve_time: float
    terminal_multiplier: np.ndarray
    dual_residual: float = 0.0
    active_limits: list = dataclasses.field(default_factory=list)
    derivatives_path: str = "pinocchio"

    def __repr__(self) -> str:
        # the arrays (tens of kB) stay out: what a reader of a log wants is the verdict
        p = self.problem
        return (
            f"SolveResult({p.robot.name!r}, N={p.N}, method={self.method!r}, "
            f"status={self.status.value!r}, cost={self.cost:.10g}, "
            f"terminal_error={self.terminal_error:.3g}, iterations={self.iterations_done}, "
            f"solve_time={self.solve_time:.3g} s)"
        )

    def __post_init__(self):
        if not isinstance(self.problem, TransferProblem):
            if isinstance(self.problem, ProblemSummary) and self.problem.problem is not None:
                self.problem = self.problem.problem
            else:
                self.problem = problem_from_summary(self.problem)
        if not isinstance(self.status, Status):
            self.status = Status(self.status)
        if self.status is Status.CONVERGED and self.u.size:
            lo, hi = np.asarray(self.problem.u_min, float), np.asarray(self.problem.u_max, float)
            with np.errstate(invalid="ignore"):
                excess = np.maximum(np.max(self.u - hi, axis=0), np.max(lo - self.u, axis=0))
            excess = np.where(np.isnan(excess), np.inf, np.maximum(excess, 0.0))
            scale = np.maximum(np.abs(lo), np.abs(hi))
            with np.errstate(divide="ignore", invalid="ignore"):
                share = np.where(excess > 0, excess / scale, 0.0)
            j = int(np.argmax(share))
            if not share[j] <= BOUND_RTOL:
                self.status = Status.STALLED
                name = self.problem.robot.joint_names[j]
                self.message = (
                    f"stalled outside the bounds: torques exceed them by up to {excess[j]:.3g} "
                    f"on {name!r} ({share[j]:.3g} of its bound {scale[j]:.3g}; tolerance "
                    f"{BOUND_RTOL:g} of it), so not converged although the solver's stopping "
                    f"test was met ({self.message})"
                )

    @property
    def converged(self) -> bool:
        """True when the solve met its tolerances."""
        return self.status is Status.CONVERGED

    @property
    def iterations_done(self) -> int:
        """The iterations the solve took: its log's rows, less the paper method's first.

        The paper method's log starts with its initial guess (row 0 of the paper's Table
        1), which is no iteration; every other method logs one row per iteration.
        """
        return len(self.iterations) - (1 if self.method == "paper" and self.iterations else 0)

    @property
    def nv(self) -> int:
        """Number of controlled joints."""
        return self.u.shape[1]

    @property
    def q(self) -> np.ndarray:
        """Joint positions, shape (N+1, nq)."""
        return self.x[:, : self.x.shape[1] - self.nv]

    @property
    def v(self) -> np.ndarray:
        """Joint velocities, shape (N+1, nv)."""
        return self.x[:, self.x.shape[1] - self.nv :]

    @property
    def saturated_fraction(self) -> float:
        """Share of the torques at a bound, within 1e-6 of the bound range (unit-free)."""
        if self.u.size == 0:
            return 0.0
        lo, hi = np.asarray(self.problem.u_min), np.asarray(self.problem.u_max)
        tol = 1e-6 * np.maximum(hi - lo, np.finfo(float).tiny)
        return float(((self.u <= lo + tol) | (self.u >= hi - tol)).mean())

    @property
    def bound_violation(self) -> float:
        """Largest excess of a torque over its bounds (0 when inside)."""
        lo, hi = self.problem.u_min, self.problem.u_max
        if self.u.size == 0:
            return 0.0
        if np.isnan(self.u).any():
            return math.inf
        return float(max(0.0, (self.u - hi).max(), (lo - self.u).max()))

    @property
    def position_limit_violation(self) -> float:
        """Largest excursion of q beyond the URDF position limits along the path (0 if none).

        The paper's problem bounds the torques only; the joint ranges are checked at q0 and
        q_end, not along the way: this says whether the optimum leaves them.
        """
        lo, hi = self.problem.robot.lower_limit, self.problem.robot.upper_limit
        if lo.size != self.q.shape[1]:
            return 0.0
        with np.errstate(invalid="ignore"):
            over = np.where(np.isfinite(hi), self.q - hi, 0.0).max()
            under = np.where(np.isfinite(lo), lo - self.q, 0.0).max()
        return float(max(0.0, over, under))

    @property
    def turn_per_period(self) -> tuple[int, float]:
        """The revolute joint that turns most in one sampling period: (index, max |q'| T [rad]).

        The integrators model the motion between knots; a joint that turns a good part of
        a radian in one period (a light wrist whipped by its torque bound) is not
        resolved, and the least-energy path of the discrete model then exploits the
        integrator more than it describes the robot. ``(-1, 0.0)`` without revolute joints.
        """
        revolute = [i for i, unit in enumerate(self.problem.robot.units()) if unit == "rad"]
        if not revolute or self.v.shape[0] == 0:
            return -1, 0.0
        turns = np.abs(self.v[:, revolute]).max(axis=0) * self.problem.dt
        i = int(np.argmax(turns))
        return revolute[i], float(turns[i])

    @property
    def discretization_error(self) -> float:
        """How far the time step's errors along this path move a joint, over its displacement.

        ``max_i max_k |sum_(j<k) e_j,i| / s_i``: e the position part of
        `ddp_pin.dynamics.DiscreteModel.local_errors` (each step against a finer RK4 from
        the same state), carried unchanged along the path (without the growth an
        open-loop replay adds under gravity, and letting a first-order step's systematic
        error cancel as it does), s_i `ddp_pin.problem.TransferProblem.joint_scales`.
        Unit-free; near 1, the integrator alone moves a joint as far as the transfer, and
        the discrete model's least-energy path is not the robot's.
        """
        return self.measure_discretization()

    def measure_discretization(self, model=None, steps: np.ndarray | None = None) -> float:
        """`discretization_error`, computed once.

        ``model``: a `DiscreteModel` of the problem whose scratch memory it may use (the
        solver's own); default a copy of the problem's. ``steps``: the model's steps from
        ``x[k]`` under ``u[k]`` (N, nq+nv), when the caller knows them (``x[1:]`` for a
        path without gaps).
        """
        cached = self.__dict__.get("_discretization")
        if cached is not None:
            return cached
        p = self.problem
        if self.u.shape[0] == 0:
            value = 0.0
        elif not np.all(np.isfinite(self.x)):
            value = math.inf
        else:
            # scratch of its own: solves in threads share the problem's model
            dm = model if model is not None else p.model.copy()
            errors = dm.local_errors(self.x, self.u, steps=steps)
            drift = np.abs(np.cumsum(errors[:, : self.nv], axis=0))
            value = float((drift / p.joint_scales).max())
        self.__dict__["_discretization"] = value
        return value

    @property
    def open_loop_gain(self) -> float:
        """How much an error in the state at one knot grows by the goal, open loop.

        ``max_k |D^-1 Phi(N, k) D|`` (Frobenius), ``Phi(N, k)`` the product of the step
        Jacobians from knot k to N along this path and D the state's scales (each joint's
        move, over the duration for its velocity): unit-free. Above `OPEN_LOOP_GAIN_MAX`
        the torques alone do not reproduce the path outside the solver's own arithmetic
        (a gravity-unstable or whipping arm); its feedback (`beta`, `design_regulator`)
        does. inf when the gain overflows.
        """
        return self.measure_open_loop_gain()

    def measure_open_loop_gain(self, model=None, Fx: np.ndarray | None = None) -> float:
        """`open_loop_gain`, computed once.

        ``model``: a `DiscreteModel` of the problem whose scratch memory it may use;
        ``Fx`` (N, 2nv, 2nv): the step Jacobians along ``x``, ``u``, when the caller has
        them (the solver's nominal).
        """
        cached = self.__dict__.get("_open_loop_gain")
        if cached is not None:
            return cached
        p = self.problem
        if self.u.shape[0] == 0:
            value = 1.0
        elif not np.all(np.isfinite(self.x)):
            value = math.inf
        else:
            if Fx is None:
                dm = model if model is not None else p.model.copy()
                Fx = np.zeros((p.N, dm.ndx, dm.ndx))
                dm.linearize(self.x, self.u, Fx, np.zeros((p.N, dm.ndx, dm.nv)))
            s = p.joint_scales
            log_gain = _core.open_loop_gain(Fx, np.concatenate([s, s / p.duration]))
            value = 10.0**log_gain if log_gain < 300.0 else math.inf
        self.__dict__["_open_loop_gain"] = value
        return value

    def sensitivity_note(self, model=None, Fx: np.ndarray | None = None) -> str:
        """A note for the message when `open_loop_gain` exceeds `OPEN_LOOP_GAIN_MAX`.

        ``model``, ``Fx``: as for `measure_open_loop_gain`.
        """
        gain = self.measure_open_loop_gain(model, Fx)
        if not gain > OPEN_LOOP_GAIN_MAX:
            return ""
        return (
            f"; note: open loop these torques are hypersensitive: an error in the state at "
            f"one knot grows up to {gain:.2g} times by the goal (relative to the move), so "
            f"rounding alone can move x_N by more than the tolerance: play them with their "
            f"feedback, not open loop: design_regulator(result, gains='ddp') (the solver's "
            f"own feedback along this path: on a Kinova transfer with a gain of 7e8 it "
            f"tracked to 0.015 rad where the default Riccati weights lost 2-4 rad), checked "
            f"with simulate_closed_loop"
        )

    def friction_note(self) -> str:
        """A note when the URDF's joint damping or friction would matter along this path.

        Pinocchio's ``aba`` leaves ``model.damping`` and ``model.friction`` out, and so do
        the solves, but for a problem's own `TransferProblem.damping`. The note names the
        joint whose damping ``|d v|`` (unless modelled) plus friction ``f`` (while it
        moves) is the largest share of its peak torque, when that share is above
        `FRICTION_SHARE_MAX`.
        """
        m = self.problem.robot.model
        d, f = np.asarray(m.damping), np.asarray(m.friction)
        modelled = self.problem.damping is not None
        if modelled:
            d = np.zeros_like(d)  # in the dynamics (`TransferProblem.damping`): friction only
        if not (np.any(d != 0.0) or np.any(f != 0.0)):
            return ""
        v = self.v
        moving = np.abs(v).max(axis=0) > 0.0
        lost = np.abs(d * v).max(axis=0) + np.where(moving, np.abs(f), 0.0)
        peak = np.abs(self.u).max(axis=0)
        share = lost / np.maximum(peak, np.finfo(float).tiny)
        i = int(np.argmax(share))
        if not share[i] > FRICTION_SHARE_MAX:
            return ""
        robot = self.problem.robot
        unit = "N" if robot.units()[i] == "m" else "N m"
        if modelled:
            return (
                f"; note: the URDF gives joint {robot.joint_names[i]!r} friction {f[i]:g}, "
                f"which the dynamics leave out (its damping is in them): while it moves it "
                f"takes {lost[i]:.3g} {unit} more, {share[i]:.0%} of its peak torque, so on "
                "the real joint these torques fall short of the goal"
            )
        return (
            f"; note: the URDF gives joint {robot.joint_names[i]!r} damping {d[i]:g} and "
            f"friction {f[i]:g}, which the dynamics leave out: along this path they would "
            f"take up to {lost[i]:.3g} {unit} more, {share[i]:.0%} of its peak torque, so on "
            "the real joint these torques fall short of the goal (damping='urdf' models the "
            "damping)"
        )

    def resolution_note(self, model=None, steps: np.ndarray | None = None) -> str:
        """A note for the message when `discretization_error` exceeds the threshold.

        ``model``, ``steps``: as for `measure_discretization`.
        """
        ratio = self.measure_discretization(model, steps)
        if not ratio > DISCRETIZATION_ERROR_MAX:
            return ""
        i, turn = self.turn_per_period
        whip = ""
        if i >= 0:
            r, dt = self.problem.robot, self.problem.dt
            vmax = float(r.velocity_limit[i])
            urdf = f", URDF limit {vmax:g} rad/s" if vmax > 0 else ""
            speed = float(np.abs(self.v[:, i]).max())
            whip = (
                f"; joint {r.joint_names[i]!r} turns up to {turn:.3g} rad in one "
                f"{dt * 1e3:g} ms period ({speed:.4g} rad/s{urdf})"
            )
        pr = self.problem
        still = not np.abs(pr.model.difference_q(pr.q0, pr.q_end)).max() > 0
        # a transfer that does not move is measured against the robot (`joint_scales`)
        scale = "a joint's displacement"
        if still:
            scale = "the robot's own scale (the transfer does not move)"
        return (
            f"; note: the time step does not resolve this path: the integrator's errors "
            f"along it add up to {ratio:.3g} times {scale}{whip}; the "
            f"least-energy path of the discrete model is then not the robot's (try a smaller "
            f"dt, integrator='rk4' or velocity_limits='urdf')"
        )

    def to_dict(self) -> dict:
        """JSON-ready dictionary (arrays as nested lists, NaN and inf as None).

        Besides the result it holds ``format`` (the layout version), ``ddp_pin_version``
        and, in ``problem``, the robot's recipe and fingerprint (`TransferProblem.summary`).
        """
        return self._to_dict(arrays=True)

    def _to_dict(self, arrays: bool) -> dict:
        d = {
            "format": FORMAT_VERSION,
            "ddp_pin_version": VERSION,
            "problem": dict(self.problem.summary()),
            "method": self.method,
            "status": self.status.value,
            "message": self.message,
            "cost": self.cost,
            "terminal_error": self.terminal_error,
            "dual_residual": self.dual_residual,
            "bound_violation": self.bound_violation,
            "position_limit_violation": self.position_limit_violation,
            "solve_time": self.solve_time,
            "active_limits": self.active_limits,
            "derivatives_path": self.derivatives_path,
            "iterations": [dataclasses.asdict(r) for r in self.iterations],
        }
        if arrays:
            d.update({k: np.asarray(getattr(self, k), float).tolist() for k in _ARRAYS})
        return _strict(d)

    def save(self, path: str | Path) -> Path:
        """Write to ``.json`` or ``.npz`` (by the suffix); return the path.

        The JSON is strict (no NaN or Infinity tokens: `to_dict` writes them as null).

        Raises:
            DdpPinError: another suffix, or the file cannot be written (one line).
        """
        path = Path(path)
        check_writable(path, (".json", ".npz"))
        try:
            if path.suffix.lower() == ".json":
                path.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
            else:
                arrays = {k: np.asarray(getattr(self, k), float) for k in _ARRAYS}
                meta = np.asarray(json.dumps(self._to_dict(arrays=False), allow_nan=False))
                # mypy matches **arrays against the stub's allow_pickle: bool (numpy >= 2.1);
                # the keys are _ARRAYS, none of them allow_pickle
                np.savez_compressed(path, meta=meta, **arrays)  # type: ignore[arg-type]
        except OSError as exc:
            raise DdpPinError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
        return path

    def misfit(self) -> str:
        """The first array whose shape does not fit the problem, said in words, or ""."""
        p = self.problem
        N, nq, nv = p.N, p.robot.nq, p.robot.nv
        expected = {
            "t": (N + 1,),
            "x": (N + 1, nq + nv),
            "u": (N, nv),
            "alpha": (N, nv),
            "beta": (N, nv, 2 * nv),
            "terminal_multiplier": (2 * nv,),
        }
        for name, shape in expected.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                return (
                    f"{name} has shape {got}, its problem (N = {N}, nq = {nq}, nv = {nv}) "
                    f"needs {shape}"
                )
        return ""

    @classmethod
    def load(cls, path: str | Path) -> SolveResult:
        """Read a result written by `save`; its ``problem`` is rebuilt (`load_result`)."""
        path = Path(path)
        if path.is_dir():
            raise DdpPinError(f"result file {str(path)!r} is a directory")
        if not path.is_file():
            raise DdpPinError(f"result file {str(path)!r} does not exist")
        if path.suffix.lower() not in (".json", ".npz"):
            raise DdpPinError(f"cannot load {str(path)!r}: use a .json or .npz file")
        d = _read(path)
        missing = [k for k in _REQUIRED if k not in d]
        if missing and isinstance(d.get("result"), Mapping) and "t_min" in d:
            raise DdpPinError(
                f"{path}: a minimum-duration search (ddp-pin min-duration --out), not one "
                "solve; its solve at t_min is its 'result' entry (json) or "
                "ddp_pin.MinDurationResult.result"
            )
        if missing:
            raise DdpPinError(f"{path}: not a ddp-pin result (missing or bad {missing[0]!r})")
        fmt = d.get("format", 1)
        if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
            raise DdpPinError(
                f"{path}: result format {fmt!r} is not a format number (1 .. {FORMAT_VERSION})"
            )
        if fmt > FORMAT_VERSION:
            raise DdpPinError(
                f"{path}: result format {fmt!r} (ddp-pin {d.get('ddp_pin_version', '?')}) is "
                f"newer than this ddp-pin {VERSION} reads (format <= {FORMAT_VERSION})"
            )
        try:
            problem = problem_from_summary(d["problem"], where=str(path))
        except KeyError:
            raise DdpPinError(f"{path}: not a ddp-pin result (no 'problem')") from None
        except RobotError as exc:
            raise DdpPinError(f"{path}: cannot rebuild its robot: {exc}") from None
        try:
            res = cls(
                problem=problem,
                method=d["method"],
                t=np.asarray(d["t"], float),
                x=np.asarray(d["x"], float),
                u=np.asarray(d["u"], float),
                alpha=np.asarray(d["alpha"], float),
                beta=np.asarray(d["beta"], float),
                cost=_float(d["cost"]),
                terminal_error=_float(d["terminal_error"]),
                status=Status(d["status"]),
                message=d["message"],
                iterations=[_record(r) for r in d["iterations"]],
                solve_time=_float(d["solve_time"]),
                terminal_multiplier=np.asarray(d["terminal_multiplier"], float),
                dual_residual=_float(d.get("dual_residual", 0.0)),
                active_limits=list(d.get("active_limits", [])),
                derivatives_path=str(d.get("derivatives_path", "pinocchio")),
            )
        except ProblemError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DdpPinError(f"{path}: not a ddp-pin result (missing or bad {exc})") from None
        _check_arrays(res, path)
        return res


def _check_arrays(res: SolveResult, path: Path) -> None:
    """Refuse a loaded result whose arrays do not fit its problem (a broken file)."""
    misfit = res.misfit()
    if misfit:
        raise DdpPinError(f"{path}: broken result: {misfit}")
    # the knots' times: a regulator fitted on t (fit_gains) is singular on repeated times
    dt = res.problem.dt
    off = np.abs(res.t - dt * np.arange(res.t.size))
    bad = ~(off <= T_ATOL * dt)  # NaN is bad too
    if bad.any():
        k = int(np.argmax(bad))  # the first
        raise DdpPinError(
            f"{path}: broken result: t must be 0, dt, 2 dt, ..., N dt with dt = {dt:g} s "
            f"and N = {res.problem.N} (got t[{k}] = {res.t[k]:g} s, not {k * dt:g} s)"
        )
    if not np.all(np.isfinite(res.u)):
        raise DdpPinError(f"{path}: broken result: u has non-finite entries")
    if res.converged and not np.all(np.isfinite(res.x)):
        raise DdpPinError(f"{path}: broken result: a converged x has non-finite entries")
    _check_consistent(res, path)


#: largest one-step defect ``|f(x_k, u_k) (-) x_{k+1}|`` of a loaded path, relative to its
#: states' magnitude (a saved path is its torques' rollout: rounding, 1e-15)
DEFECT_RTOL = 1e-6


def _check_consistent(res: SolveResult, path: Path) -> None:
    """Refuse a loaded result whose numbers are not those of its own problem.

    Its cost must be the energy of its torques, each state the problem's step from the
    one before under its torque, the first state the problem's x0 and the last one as far
    from x_end as the result says: a file whose problem block was edited, or copied from
    another result, would otherwise play another robot driven by these torques. Skipped
    for a result whose states are not finite (a diverged solve, saved as it ended), and
    the states of one that says they are not its torques' path (an infinite terminal
    error: a multiple-shooting guess whose rollout diverges).
    """
    p = res.problem
    if not np.all(np.isfinite(res.x)):
        return
    energy = p.cost(res.u)
    if not abs(res.cost - energy) <= 1e-9 * max(1.0, abs(energy)):
        raise DdpPinError(
            f"{path}: broken result: its cost {res.cost!r} is not the energy of its torques "
            f"({energy:.10g}) under its problem"
        )
    if not math.isfinite(res.terminal_error):
        return
    dm, x = p.model.copy(), res.x
    nxt = np.empty(dm.nx)
    worst, at = 0.0, 0
    for k in range(p.N):
        dm.step(x[k], res.u[k], out=nxt)
        d = float(np.abs(dm.state_difference(x[k + 1], nxt)).max())
        rel = d / (1.0 + float(np.abs(x[k + 1]).max()))
        if not rel <= worst:
            worst, at = rel, k
    if not worst <= DEFECT_RTOL:
        raise DdpPinError(
            f"{path}: broken result: its states are not its problem's path under its torques "
            f"(step {at} misses the next state by {worst:.3g}, relative): a problem block "
            "from another result, or an edited file"
        )
    # the path's two ends: its problem's start, and the terminal error it reports
    start = float(np.abs(dm.state_difference(p.x0, x[0])).max())
    if not start <= DEFECT_RTOL * (1.0 + float(np.abs(p.x0).max())):
        raise DdpPinError(
            f"{path}: broken result: its path starts {start:.3g} from its problem's x0: a "
            "problem block from another result, or an edited file"
        )
    end = float(np.abs(dm.state_difference(p.x_end, x[-1])).max())
    if not abs(end - res.terminal_error) <= DEFECT_RTOL * (1.0 + float(np.abs(p.x_end).max())):
        raise DdpPinError(
            f"{path}: broken result: its path ends {end:.3g} from its problem's x_end, where "
            f"the result says {res.terminal_error:.3g}: a problem block from another result, "
            "or an edited file"
        )


def load_result(path: str | Path) -> SolveResult:
    """Read a result written by `SolveResult.save`, with the problem it solved.

    Its ``problem`` is a `TransferProblem` on the same robot: the saved URDF path first
    (not a bundled robot of the same name), the same locked joints and every mass change
    (`ddp_pin.robot.robot_from_recipe`). The rebuilt model must have the fingerprint
    saved with the result.

    Args:
        path: a ``.json`` or ``.npz`` file.

    Returns:
        The `SolveResult`.

    Raises:
        DdpPinError: a missing, unreadable or foreign file (one line).
        ProblemError: the robot's URDF has changed since the solve (its fingerprint
            differs), or the saved problem is malformed.
    """
    return SolveResult.load(path)


def check_writable(path: Path, suffixes: tuple[str, ...], option: str | None = None) -> None:
    """Refuse, before any work, a file path that cannot be written.

    Args:
        path: the file to write.
        suffixes: the suffixes it may have (``(".json", ".npz")``).
        option: the command-line option that gave ``path`` (``"--out"``), named in the
            message; None for a call from the API.

    Raises:
        DdpPinError: a suffix not in ``suffixes``, a directory, a missing folder, a
            folder that is a file, or a folder where no file can be made (permission,
            a read-only or virtual file system such as /proc).
    """
    import os

    path = Path(path)
    where = f"cannot write {str(path)!r}" if option is None else f"{option} {str(path)!r}"
    if path.is_dir():
        raise DdpPinError(f"{where}: it is a directory; give a file name")
    if path.suffix.lower() not in suffixes:
        raise DdpPinError(f"{where}: use a {_either(suffixes)} file")
    parent = path.parent
    check_folder(parent, where)
    if not parent.is_dir():
        raise DdpPinError(f"{where}: folder {str(parent)!r} does not exist")
    if path.exists() and not os.access(path, os.W_OK):
        raise DdpPinError(f"{where}: permission denied")


def check_folder(folder: str | Path, where: str) -> None:
    """Refuse, before any work, a folder that cannot be made or written into.

    The nearest existing one of ``folder`` and its parents must be a folder in which a
    folder can be made: one is made there and removed again (the only test that also
    catches a read-only or virtual file system, /proc, and root's permissions).

    Args:
        folder: the folder to write into, existing or to be made.
        where: the head of the message (``"--out 'results/sub'"``).

    Raises:
        DdpPinError: one line: ``folder`` or a parent is a file, or nothing can be made
            in the existing one.
    """
    import os
    import tempfile

    folder = Path(folder)
    for p in (folder, *folder.parents):
        if not p.exists():
            continue
        if not p.is_dir():
            raise DdpPinError(f"{where}: {str(p)!r} is a file, not a folder")
        if not os.access(p, os.W_OK):
            raise DdpPinError(f"{where}: no file can be made in {str(p)!r} (permission denied)")
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".ddp-pin-probe-", dir=p))
        except OSError as exc:
            raise DdpPinError(
                f"{where}: no file can be made in {str(p)!r} ({exc.strerror or exc})"
            ) from None
        return


def _either(suffixes: tuple[str, ...]) -> str:
    """``.json or .npz``; ``.a, .b, ... or .z`` for more than two."""
    if len(suffixes) <= 2:
        return " or ".join(suffixes)
    return f"{', '.join(suffixes[:-1])} or {suffixes[-1]}"


#: Why a JSON nested deeper than Python's recursion limit is not read (a result is 4 deep).
_TOO_DEEP = "JSON nested too deeply to read: a result's arrays are at most 4 levels deep"


def _read(path: Path) -> dict:
    """The saved dict of a result file, arrays included; one-line errors for foreign files."""
    foreign = f"{path}: not a ddp-pin result"
    if path.suffix.lower() == ".json":
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DdpPinError(f"{foreign} ({_first_line(exc)})") from None
        except RecursionError:
            raise DdpPinError(f"{foreign} ({_TOO_DEEP})") from None
        if not isinstance(d, dict):
            raise DdpPinError(f"{foreign} (a JSON {type(d).__name__}, not an object)")
        return d
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise DdpPinError(f"{foreign} (a single array, not an .npz archive)")
        with z:
            missing = [k for k in ("meta", *_ARRAYS) if k not in z.files]
            if missing:
                raise DdpPinError(f"{foreign} (the archive lacks {', '.join(missing)})")
            try:
                d = json.loads(str(z["meta"]))
            except RecursionError:
                raise DdpPinError(f"{foreign} (its meta is {_TOO_DEEP})") from None
            if not isinstance(d, dict):
                raise DdpPinError(f"{foreign} (its meta is not a JSON object)")
            for k in _ARRAYS:
                d[k] = z[k]
    except DdpPinError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, KeyError) as exc:
        raise DdpPinError(f"{foreign} ({_first_line(exc)})") from None
    return d


def _float(v) -> float:
    """A saved float: null (a NaN or inf written as strict JSON) reads as NaN."""
    return math.nan if v is None else float(v)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _record(r: Mapping) -> IterationRecord:
    """An `IterationRecord` from its saved dict (null floats back to NaN)."""
    fields: dict[str, Any] = {k: (math.nan if v is None else v) for k, v in r.items()}
    return IterationRecord(**fields)


def _strict(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _strict(obj.tolist())
    if isinstance(obj, np.floating):
        return _strict(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


strict_json_ready = _strict
