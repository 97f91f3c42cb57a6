"""Tracks: one robot moving along one trajectory, the unit every view shows.

`make_tracks` turns a nominal trajectory and perturbed ones into tracks coloured from
`PALETTE`; `closed_loop_tracks` simulates the regulated robot under the mis-estimated
loads of `ddp_pin.scenarios` and gives their tracks beside the optimum's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ViewError
from ..result import SolveResult
from ..robot import Robot
from ..scenarios import closed_loop_runs

#: colours (r, g, b in [0, 1]) given to the perturbed tracks, in order.
PALETTE = (
    (0.95, 0.45, 0.05),  # orange
    (0.10, 0.45, 0.85),  # blue
    (0.15, 0.65, 0.25),  # green
    (0.70, 0.20, 0.70),  # purple
    (0.85, 0.15, 0.15),  # red
    (0.55, 0.35, 0.15),  # brown
)
#: opacity of the perturbed (ghost) tracks.
GHOST_OPACITY = 0.45


@dataclasses.dataclass(frozen=True, eq=False)
class Track:
    """One robot moving along one trajectory.

    Attributes:
        label: name of the robot's node in the scene (``/ddp-pin/<label>``), shown in
            meshcat's scene tree; no ``/``.
        robot: the robot (perturbed-load robots share the nominal geometry).
        t: sampling instants [s], shape (K,), uniformly spaced.
        q: configurations, shape (K, nq).
        color: (r, g, b) in [0, 1] for every visual; None keeps the URDF's colours.
        opacity: 1 for the nominal, < 1 for a translucent ghost; in (0, 1].
    """

    label: str
    robot: Robot
    t: np.ndarray
    q: np.ndarray
    color: tuple[float, float, float] | None = None
    opacity: float = 1.0

    def __post_init__(self):
        if not isinstance(self.label, str) or not self.label or "/" in self.label:
            raise ViewError(f"track label {self.label!r} must be a non-empty string with no '/'")
        try:
            t = np.asarray(self.t, dtype=float).ravel()
            q = np.atleast_2d(np.asarray(self.q, dtype=float))
        except (TypeError, ValueError):
            raise ViewError(
                f"track {self.label!r}: t and q must be numbers (t [s] (K,), q (K, nq))"
            ) from None
        if q.shape != (t.size, self.robot.nq):
            raise ViewError(
                f"track {self.label!r}: q has shape {q.shape}, expected (K, nq) = "
                f"({t.size}, {self.robot.nq}) for {t.size} instants on {self.robot.name!r}"
            )
        if t.size < 1 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
            raise ViewError(f"track {self.label!r}: t and q must be finite and non-empty")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ViewError(f"track {self.label!r}: t must be increasing")
        if self.color is not None:
            try:
                c = tuple(float(x) for x in self.color)
            except (TypeError, ValueError):
                c = ()
            if len(c) != 3 or not all(0.0 <= x <= 1.0 for x in c):
                raise ViewError(
                    f"track {self.label!r}: color {self.color!r} is not (r, g, b) in [0, 1]"
                )
            object.__setattr__(self, "color", c)
        try:
            opacity = float(self.opacity)
        except (TypeError, ValueError):
            opacity = float("nan")
        if not 0.0 < opacity <= 1.0:
            raise ViewError(
                f"track {self.label!r}: opacity {self.opacity!r} is not a number in (0, 1]"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "opacity", opacity)

    @property
    def dt(self) -> float | None:
        """Sampling period [s] (None for a single sample)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else None

    def tool_path(self) -> np.ndarray:
        """World positions of the tool frame [m], shape (K, 3)."""
        return np.array([self.robot.tool_position(qk) for qk in self.q])


def _trajectory(obj: Any, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of a result (``.t`` and ``.q``, or ``.x`` whose first nq columns are q)."""
    if hasattr(obj, "t") and (hasattr(obj, "q") or hasattr(obj, "x")):
        q = obj.q if hasattr(obj, "q") else np.asarray(obj.x, float)[:, :nq]
        return np.asarray(obj.t, float), np.asarray(q, float)
    try:
        t, q = obj
    except (TypeError, ValueError):
        raise ViewError(
            f"cannot read a trajectory from {type(obj).__name__}: give an object with .t and "
            ".q or .x (a SolveResult, a ClosedLoopResult) or a (t, q) pair"
        ) from None
    return np.asarray(t, float), np.asarray(q, float)


def make_tracks(
    robot: Robot,
    nominal: Any,
    perturbed: Mapping[str, Any] | None = None,
    *,
    nominal_label: str = "nominal",
    nominal_color: tuple[float, float, float] | None = None,
) -> list[Track]:
    """Tracks for a nominal trajectory and perturbed ones, coloured from `PALETTE`.

    Args:
        robot: the nominal robot (the perturbed ones have the same geometry).
        nominal: the nominal trajectory: an object with ``.t`` [s] (K,) and ``.q`` (K, nq)
            or ``.x`` (K, nq+nv), such as a `SolveResult` or a `ClosedLoopResult`, or a
            pair (t, q).
        perturbed: label -> trajectory (same forms), e.g. ``{"load 6 kg": sim}``; shown
            translucent (`GHOST_OPACITY`) in the colours of `PALETTE`.
        nominal_label: label of the nominal track.
        nominal_color: colour of the nominal robot; default the URDF's colours.

    Returns:
        The nominal track first, then the perturbed ones in the mapping's order.
    """
    t, q = _trajectory(nominal, robot.nq)
    tracks = [Track(nominal_label, robot, t, q, color=nominal_color)]
    for i, (label, traj) in enumerate((perturbed or {}).items()):
        t, q = _trajectory(traj, robot.nq)
        color = PALETTE[i % len(PALETTE)]
        tracks.append(Track(str(label), robot, t, q, color=color, opacity=GHOST_OPACITY))
    return tracks


def closed_loop_tracks(
    result,
    loads: Sequence[float] | None = None,
    *args,
    settle_time: float = 0.5,
) -> list[Track]:
    """Tracks of the optimum and of the regulated robots under mis-estimated loads.

    The PD regulator of the solved transfer (`ddp_pin.regulator.design_regulator`, its
    defaults) drives each robot of `ddp_pin.scenarios.perturbed_robots`
    (`simulate_closed_loop`, RK4) through the transfer and ``settle_time`` of hold
    (`ddp_pin.scenarios.closed_loop_runs`); the nominal optimum then holds its goal.

    Args:
        result: the `SolveResult` (its ``problem`` gives the robot). The old call
            ``closed_loop_tracks(problem, result, loads)`` still works; that problem must
            be the result's own.
        loads: see `ddp_pin.scenarios.perturbed_robots`.
        *args: the loads, in the old call.
        settle_time: hold time after the transfer [s].
    """
    given = None
    if not isinstance(result, SolveResult) and isinstance(loads, SolveResult):
        given, result, loads = result, loads, (args[0] if args else None)
    runs = closed_loop_runs(result, loads, problem=given, settle_time=settle_time)
    return make_tracks(result.problem.robot, result, runs)
