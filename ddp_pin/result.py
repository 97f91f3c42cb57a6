"""What a solve returns: trajectory, gains, status and the iteration log; saved as JSON or NPZ."""

from __future__ import annotations

import dataclasses
import enum
import json
from pathlib import Path

import numpy as np

from .errors import DdpPinError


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
        iteration: DDP iteration number, from 1.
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


@dataclasses.dataclass
class SolveResult:
    """A solved (or failed) transfer.

    Attributes:
        problem: `TransferProblem.summary()` of the problem solved.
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
    """

    problem: dict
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

    @property
    def converged(self) -> bool:
        """True when the solve met its tolerances."""
        return self.status is Status.CONVERGED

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
    def bound_violation(self) -> float:
        """Largest excess of a torque over its bounds (0 when inside)."""
        lo, hi = np.asarray(self.problem["u_min"]), np.asarray(self.problem["u_max"])
        return float(max(0.0, (self.u - hi).max(), (lo - self.u).max()))

    @property
    def position_limit_violation(self) -> float:
        """Largest excursion of q beyond the URDF position limits along the path (0 if none).

        The paper's problem bounds the torques only; the joint ranges are checked at q0 and
        q_end, not along the way: this says whether the optimum leaves them.
        """
        lo = np.asarray(self.problem.get("q_lower", []), float)
        hi = np.asarray(self.problem.get("q_upper", []), float)
        if lo.size != self.q.shape[1]:
            return 0.0
        with np.errstate(invalid="ignore"):
            over = np.where(np.isfinite(hi), self.q - hi, 0.0).max()
            under = np.where(np.isfinite(lo), lo - self.q, 0.0).max()
        return float(max(0.0, over, under))

    def to_dict(self) -> dict:
        """JSON-ready dictionary (arrays as nested lists)."""
        return {
            "problem": self.problem,
            "method": self.method,
            "status": self.status.value,
            "message": self.message,
            "cost": self.cost,
            "terminal_error": self.terminal_error,
            "dual_residual": self.dual_residual,
            "bound_violation": self.bound_violation,
            "position_limit_violation": self.position_limit_violation,
            "solve_time": self.solve_time,
            "t": self.t.tolist(),
            "x": self.x.tolist(),
            "u": self.u.tolist(),
            "alpha": self.alpha.tolist(),
            "beta": self.beta.tolist(),
            "terminal_multiplier": self.terminal_multiplier.tolist(),
            "active_limits": self.active_limits,
            "iterations": [dataclasses.asdict(r) for r in self.iterations],
        }

    def save(self, path: str | Path) -> Path:
        """Write to ``.json`` or ``.npz`` (by the suffix); return the path."""
        path = Path(path)
        if path.suffix == ".json":
            path.write_text(json.dumps(self.to_dict(), indent=1))
        elif path.suffix == ".npz":
            d = self.to_dict()
            arrays = {k: np.asarray(d.pop(k)) for k in ("t", "x", "u", "alpha", "beta",
                                                      "terminal_multiplier")}
            np.savez_compressed(path, meta=np.asarray(json.dumps(d)), **arrays)
        else:
            raise DdpPinError(f"cannot save to {str(path)!r}: use a .json or .npz file")
        return path

    @classmethod
    def load(cls, path: str | Path) -> SolveResult:
        """Read a result written by `save`."""
        path = Path(path)
        if not path.is_file():
            raise DdpPinError(f"result file {str(path)!r} does not exist")
        if path.suffix == ".json":
            try:
                d = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise DdpPinError(f"{path}: not a ddp-pin result ({exc})") from None
        elif path.suffix == ".npz":
            with np.load(path) as z:
                d = json.loads(str(z["meta"]))
                for k in ("t", "x", "u", "alpha", "beta", "terminal_multiplier"):
                    d[k] = z[k]
        else:
            raise DdpPinError(f"cannot load {str(path)!r}: use a .json or .npz file")
        try:
            return cls(
                problem=d["problem"],
                method=d["method"],
                t=np.asarray(d["t"], float),
                x=np.asarray(d["x"], float),
                u=np.asarray(d["u"], float),
                alpha=np.asarray(d["alpha"], float),
                beta=np.asarray(d["beta"], float),
                cost=float(d["cost"]),
                terminal_error=float(d["terminal_error"]),
                status=Status(d["status"]),
                message=d["message"],
                iterations=[IterationRecord(**r) for r in d["iterations"]],
                solve_time=float(d["solve_time"]),
                terminal_multiplier=np.asarray(d["terminal_multiplier"], float),
                dual_residual=float(d.get("dual_residual", 0.0)),
                active_limits=list(d.get("active_limits", [])),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DdpPinError(f"{path}: not a ddp-pin result (missing or bad {exc})") from None
