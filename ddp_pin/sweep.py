"""Batch sweeps of transfers on Dask (issue 15): a TOML spec, one Parquet row per transfer.

The spec
--------
Top-level keys are defaults for every row; each ``[[transfer]]`` block names a robot and
lists whose Cartesian product gives its rows (payload, then duration, then q0, then q_end,
the goal varying fastest)::

    dt = 0.01                   # sampling period [s]
    integrator = "euler"        # euler, semi-implicit or rk4
    u_min = -80.0               # torque bounds [N or N m]: a number or one per joint
    u_max = 80.0                #   (default: the URDF effort limits)
    position_limits = true      # URDF position limits held at every knot
    velocity_limits = "urdf"    # "urdf" or one value per joint [m/s or rad/s]; default none
    damping = "urdf"            # joint damping in the dynamics: "urdf" or one value per
                                #   joint [N m s/rad or N s/m]; default none (the paper's)
    method = "default"          # solver: method, max_iter, terminal_tol
    max_duration = 5.0          # [s], upper end of the search of duration = "min" rows
    warm_start = false          # start a solve from a near one of the same N (see below)

    [[transfer]]
    robot = "cartesian"         # bundled name, example-robot-data name or URDF path
    joints = ["x", "y", "z"]    # optional: the controlled joints
    name = "xy grid"            # optional label, copied to every row
    q0 = [0.1, 0.1, 0.1]                            # one configuration [m or rad], or
    q_end = [[0.5, 0.5, 0.5], [0.6, 0.2, 0.4]]      #   a list of configurations, or
    # q_end = { grid = [5, 5, 1], low = [0.2, 0.2, 0.5], high = [1.0, 1.0, 0.5] }
    # q_end = { random = 20, seed = 1, low = [...], high = [...] }
    duration = [0.4, 0.6, "min"]                    # [s], or "min": the shortest one
    payload = [0.0, 1.5]                            # [kg] at the tool (Robot.with_payload)
    u_max = 60.0                # any top-level key but warm_start may be set per block

A configuration has one value per joint [m or rad], as for ``ddp-pin solve`` and
`make_problem`: an angle for a continuous joint (any real; 3.1 and 3.1 - 2 pi are the
same configuration). Pinocchio's form, a (cos, sin) pair per continuous joint, is
accepted too when each pair is a unit vector to 1e-9 (`Robot.q_from_angles`); it is
turned into angles, so that rows, ids and the ``q0``/``q_end`` columns always hold one
value per joint.

A grid takes ``n_i`` evenly spaced values from ``low_i`` to ``high_i`` on each joint
(``n_i = 1``: the midpoint), the last joint varying fastest; ``random = n`` draws n
configurations uniformly in the box from ``numpy.random.default_rng(seed)`` (seed default
0). Both work in the same space, one value per joint, so a continuous joint is sampled
in angle. ``low``/``high`` default to the URDF position limits, and to [-pi, pi] for a
continuous joint (a grid's two ends are then the same configuration: ``high = pi - 2 pi
/ n`` gives n distinct ones). They must lie within the limits; a joint without limits (a
continuous joint, or one whose URDF gives ``lower = upper``, as `TransferProblem` reads
it) takes any finite values, and the latter kind has no default: give ``low`` and
``high``. A URDF path is relative to the spec file's folder.

Torque bounds: ``u_min``/``u_max`` default to the URDF effort limits; a robot whose URDF
gives none (``effort = 0``, as example-robot-data's double pendulums) needs both, in
the block or at the top level.

Every key is checked before anything runs; a bad one raises `SpecError`, one line naming
the block, the key and the value.

The output
----------
``out`` is a Parquet dataset: a folder (``RESULTS.parquet/``) of part files, one per
finished batch, each written to a hidden temporary name and renamed, so a killed run
loses only the batches in flight. ``pyarrow.parquet.read_table(out)`` (or `read_results`)
reads it whole. The columns are those of `schema`. ``resume=True`` skips the rows whose ``id`` (a
hash of the row's inputs) is already there. ``trajectories=DIR`` writes each result as
``DIR/<id>.npz`` (`SolveResult.save`: x, u, alpha, beta, the log).

The engine
----------
Rows go to Dask in batches, one task and one Parquet part each: ``batch_size`` rows, or
by default batches that shrink as the rows run out, from up to `MAX_BATCH` rows down to
single rows at the end (`batch_sizes`), so that few tasks carry most rows and no worker
waits long for the last one. Workers receive plain dicts, load robots themselves and keep
them (and the numba kernels) for the next rows; a worker lost mid-sweep has its batches
re-run by the scheduler (a batch's rows are written only once it has finished, so none is
written twice). ``workers=0`` runs every row in this process, without Dask.

Warm starts: with ``warm_start = true`` a row starts from the torques of the converged
solve of the same problem class (robot, payload, N, bounds) nearest in ``(q0, q_end)``
among the last 16 its worker solved, when within `WARM_RADIUS`. Measured by
``benchmarks/sweep.py`` on 36 neighbouring MA23 goals: 32 % fewer iterations, but some
rows end in another local optimum (costs up to 0.2 % apart). Starting from the whole
previous result (multiplier and penalty too) was worse (9 iteration limits and 3 stalls
in 36), and torques resampled from another duration saved nothing (`min_duration`
measured the same). It is off by default: a warm-started row depends on what its worker
solved before, so the table would depend on the batching and the number of workers.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import sys
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .duration import min_duration
from .dynamics import announce_compile
from .errors import DdpPinError, MissingDependencyError, ProblemError, RobotError, SpecError
from .problem import MAX_STEPS, TransferProblem, make_problem
from .result import SolveResult, Status
from .robot import Robot, known_robot_names, load_robot
from .solver import SolverOptions, solve

if TYPE_CHECKING:
    from matplotlib.collections import Collection

#: keys allowed at the top level of a spec.
TOP_KEYS = (
    "dt",
    "integrator",
    "u_min",
    "u_max",
    "position_limits",
    "velocity_limits",
    "damping",
    "method",
    "max_iter",
    "terminal_tol",
    "max_duration",
    "warm_start",
)
#: keys allowed in a ``[[transfer]]`` block.
BLOCK_KEYS = (
    "robot",
    "joints",
    "name",
    "q0",
    "q_end",
    "duration",
    "payload",
    *[k for k in TOP_KEYS if k != "warm_start"],
)
#: keys of a grid or random sample of configurations.
SAMPLE_KEYS = ("grid", "random", "seed", "low", "high")
#: largest number of rows a spec may expand to.
MAX_ROWS = 1_000_000
#: a warm start is taken from a solve whose (q0, q_end) is within this max-norm [m or rad].
WARM_RADIUS = 0.3

_INSTALL_HINT = "install it with: pip install 'ddp-pin[sweep]'"


# ---------------------------------------------------------------------------- the spec


def _fmt(value: Any) -> str:
    """A spec value as TOML would show it (strings in double quotes)."""
    try:
        return json.dumps(value)
    except TypeError:
        return repr(value)


def _fail(where: str, key: str, value: Any, why: str) -> SpecError:
    return SpecError(f"{where}: {key} = {_fmt(value)}: {why}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(where: str, key: str, v: Any, *, positive: bool = False) -> float:
    if not _is_number(v) or not math.isfinite(v):
        raise _fail(where, key, v, "need a finite number")
    if positive and not v > 0:
        raise _fail(where, key, v, "need a number > 0")
    return float(v)


def _bounds_value(where: str, key: str, v: Any) -> float | list[float]:
    if _is_number(v):
        return _number(where, key, v)
    if isinstance(v, list) and v and all(_is_number(x) and math.isfinite(x) for x in v):
        return [float(x) for x in v]
    raise _fail(where, key, v, "need a number or a list of numbers, one per joint [N or N m]")


#: what ``"urdf"``-or-values keys take, for their messages
_URDF_OR_VALUES = {
    "velocity_limits": "one value per joint [m/s or rad/s] (inf for none)",
    "damping": "one value >= 0 per joint [N m s/rad or N s/m]",
}


def _urdf_or_values(where: str, key: str, v: Any) -> str | list[float]:
    if v == "urdf":
        return v
    if isinstance(v, list) and v and all(_is_number(x) for x in v):
        return [float(x) for x in v]
    raise _fail(where, key, v, f'need "urdf" or {_URDF_OR_VALUES[key]}')


def _settings(where: str, table: Mapping[str, Any], base: Mapping[str, Any]) -> dict:
    """The row defaults of a table (top level or block) over ``base``, each key checked."""
    out = dict(base)
    for key, v in table.items():
        if key == "dt":
            out[key] = _number(where, key, v, positive=True)
        elif key in ("u_min", "u_max"):
            out[key] = _bounds_value(where, key, v)
        elif key == "integrator":
            from .dynamics import INTEGRATORS

            if v not in INTEGRATORS:
                raise _fail(where, key, v, f"valid: {', '.join(INTEGRATORS)}")
            out[key] = v
        elif key in ("position_limits", "warm_start"):
            if not isinstance(v, bool):
                raise _fail(where, key, v, "need true or false")
            out[key] = v
        elif key in _URDF_OR_VALUES:
            out[key] = _urdf_or_values(where, key, v)
        elif key == "max_duration":
            out[key] = _number(where, key, v, positive=True)
        elif key in ("method", "max_iter", "terminal_tol"):
            try:
                SolverOptions(**{key: v})
            except (ProblemError, TypeError) as exc:
                raise _fail(where, key, v, str(exc)) from None
            out[key] = v
    return out


_DEFAULTS = {
    "dt": 0.01,
    "integrator": "euler",
    "u_min": None,
    "u_max": None,
    "position_limits": True,
    "velocity_limits": None,
    "damping": None,
    "method": "default",
    "max_iter": 500,
    "terminal_tol": 1e-8,
    "max_duration": None,
    "warm_start": False,
}


def _unknown_keys(where: str, table: Mapping[str, Any], valid: tuple[str, ...]) -> None:
    for key, v in table.items():
        if key not in valid:
            raise _fail(where, key, v, f"unknown key; valid: {', '.join(valid)}")


class _RobotCache:
    """Robots loaded by (spec, joints), and their payload variants, in one process."""

    def __init__(self, size: int = 64):
        self.size = size
        self.robots: dict[tuple, Robot] = {}

    def get(
        self, spec: str, joints: list[str] | None, payload: float = 0.0, model: str | None = None
    ) -> Robot:
        """The robot of (spec, joints) with the payload, loaded once per process.

        ``model``: the fingerprint (`Robot.fingerprint`) its unloaded model must have. A
        cached robot whose file has changed since is loaded again; a file that differs from
        ``model`` then is refused.
        """
        key = (spec, None if joints is None else tuple(joints), float(payload))
        if model is not None:
            base = self.get(spec, joints)
            if base.fingerprint() != model:
                for k in [k for k in self.robots if k[:2] == key[:2]]:
                    del self.robots[k]
                if self.get(spec, joints).fingerprint() != model:
                    raise RobotError(
                        f"{spec}: the robot changed since the sweep spec was read (its model "
                        "fingerprint differs); run the sweep again"
                    )
        robot = self.robots.get(key)
        if robot is None:
            if payload != 0.0:
                robot = self.get(spec, joints).with_payload(payload)
            else:
                robot = load_robot(spec, joints=joints)
            if len(self.robots) >= self.size:
                self.robots.pop(next(iter(self.robots)))
            self.robots[key] = robot
        return robot


def _robot_spec(where: str, v: Any, base_dir: Path | None) -> str:
    if not isinstance(v, str) or not v:
        raise _fail(
            where,
            "robot",
            v,
            "need a robot name or a URDF path (a string); names: " + ", ".join(known_robot_names()),
        )
    path = Path(v).expanduser()
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or "/" in v
    if v in known_robot_names() or base_dir is None or not looks_like_path:
        return v
    return str(path if path.is_absolute() else (base_dir / path).resolve())


def _load_block_robot(where: str, block: Mapping, spec: str, cache: _RobotCache) -> Robot:
    joints = block.get("joints")
    if joints is not None and not (
        isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints)
    ):
        raise _fail(where, "joints", joints, "need a list of joint names")
    try:
        return cache.get(spec, joints)
    except RobotError as exc:
        if joints is None:
            raise _fail(where, "robot", block["robot"], str(exc)) from None
        try:
            cache.get(spec, None)
        except RobotError:
            raise _fail(where, "robot", block["robot"], str(exc)) from None
        raise _fail(where, "joints", joints, str(exc)) from None


def _joint_limits(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position limits and default sampling box per joint, in angle space, each (nv,).

    Returns ``(lower, upper, low, high)`` [m or rad]: the limits (-inf, inf for a joint
    with none: a continuous joint, or ``lower >= upper`` as `TransferProblem` reads
    them), and the default ``low``/``high`` of a grid or random sample: the limits, or
    [-pi, pi] for a continuous joint (nan where there is no default).
    """
    m = robot.model
    qlo, qhi = robot.lower_limit, robot.upper_limit
    nv = robot.nv
    lower, upper = np.full(nv, -np.inf), np.full(nv, np.inf)
    low, high = np.full(nv, np.nan), np.full(nv, np.nan)
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.nq == 2 and j.nv == 1:  # continuous: an angle, any real
            low[j.idx_v], high[j.idx_v] = -math.pi, math.pi
        elif j.nq == 1 and j.nv == 1:
            a, b = qlo[j.idx_q], qhi[j.idx_q]
            if a < b:
                lower[j.idx_v], upper[j.idx_v] = a, b
                low[j.idx_v], high[j.idx_v] = a, b
    return lower, upper, low, high


def _sample(where: str, key: str, v: dict, robot: Robot) -> list[list[float]]:
    """The configurations of a ``{grid = ...}`` or ``{random = ...}`` table, shape (n, nv).

    One value per joint, an angle for a continuous joint (see the module docstring).
    """
    _unknown_keys(f"{where}: {key}", v, SAMPLE_KEYS)
    if ("grid" in v) == ("random" in v):
        raise _fail(where, key, v, "give exactly one of grid = [n, ...] or random = n")
    nv = robot.nv
    joints = ", ".join(robot.joint_names)
    lower, upper, default_low, default_high = _joint_limits(robot)
    box = {}
    for side, default in (("low", default_low), ("high", default_high)):
        b = v.get(side, [None if math.isnan(x) else float(x) for x in default])
        if side not in v and any(x is None for x in b):
            free = [robot.joint_names[i] for i in range(nv) if b[i] is None]
            raise _fail(
                where,
                key,
                v,
                f"joints {free} have no position limits in the URDF: give {side} (and "
                f"{'high' if side == 'low' else 'low'}), {nv} numbers, one per joint of {joints}",
            )
        if not (isinstance(b, list) and len(b) == nv and all(_is_number(x) for x in b)):
            raise _fail(where, f"{key}.{side}", b, f"need {nv} numbers, one per joint of {joints}")
        b = np.asarray(b, float)
        if not np.all(np.isfinite(b)):
            raise _fail(
                where,
                f"{key}.{side}",
                b.tolist(),
                "joint limits are not finite: give "
                f"finite {side} values, one per joint of {joints}",
            )
        box[side] = b
    lo, hi = box["low"], box["high"]
    for side, b in box.items():
        for i in range(nv):
            below = b[i] < lower[i] - 1e-12
            if below or b[i] > upper[i] + 1e-12:
                limit = lower[i] if below else upper[i]
                raise _fail(
                    where,
                    f"{key}.{side}",
                    v.get(side),
                    f"{side}[{i}] = {b[i]:g} is "
                    f"{'below' if below else 'above'} the joint limit {limit:g} of "
                    f"joint {robot.joint_names[i]!r}",
                )
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        raise _fail(
            where,
            f"{key}.low",
            lo.tolist(),
            f"low[{bad[0]}] = {lo[bad[0]]:g} > high[{bad[0]}] = {hi[bad[0]]:g}",
        )
    if "grid" in v:
        n = v["grid"]
        counts = [n] * nv if isinstance(n, int) and not isinstance(n, bool) else n
        if not (
            isinstance(counts, list)
            and len(counts) == nv
            and all(isinstance(c, int) and not isinstance(c, bool) and c >= 1 for c in counts)
        ):
            raise _fail(
                where,
                f"{key}.grid",
                n,
                f"need an integer >= 1 or {nv} of them, one per joint of {joints}",
            )
        if math.prod(counts) > MAX_ROWS:
            raise _fail(where, f"{key}.grid", n, f"{math.prod(counts)} points; at most {MAX_ROWS}")
        axes = [
            np.linspace(a, b, c) if c > 1 else np.array([(a + b) / 2])
            for a, b, c in zip(lo, hi, counts)
        ]
        return [list(map(float, p)) for p in itertools.product(*axes)]
    n, seed = v["random"], v.get("seed", 0)
    if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_ROWS):
        raise _fail(where, f"{key}.random", n, f"need an integer in [1, {MAX_ROWS}]")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise _fail(where, f"{key}.seed", seed, "need an integer >= 0")
    rng = np.random.default_rng(seed)
    return rng.uniform(lo, hi, size=(n, nv)).tolist()


def _configurations(where: str, key: str, v: Any, robot: Robot) -> list[list[float]]:
    """The configurations of ``q0`` or ``q_end``: one, a list of them, or a sample.

    Each has one value per joint, shape (nv,): an angle [rad] for a continuous joint, as
    given, or from Pinocchio's form (nq,) (`Robot.angles_from_q`, in (-pi, pi]).
    """
    if isinstance(v, dict):
        return _sample(where, key, v, robot)
    if isinstance(v, list) and v and all(_is_number(x) for x in v):
        configs = [v]
    elif isinstance(v, list) and v and all(isinstance(c, list) for c in v):
        configs = v
    else:
        raise _fail(
            where,
            key,
            v,
            "need a configuration [m or rad], a list of them, or a "
            "table { grid = [...] } / { random = n }",
        )
    cont = robot.continuous_joints()
    need = (
        f"need {robot.nv} numbers, one per joint of {robot.name!r} ({', '.join(robot.joint_names)})"
    )
    if cont:
        need += (
            f", an angle [rad] for continuous joints {list(cont)} (or {robot.nq} in "
            "Pinocchio's form, a unit (cos, sin) pair for each)"
        )
    out = []
    for i, c in enumerate(configs):
        label = key if len(configs) == 1 else f"{key}[{i}]"
        if not (all(_is_number(x) for x in c) and len(c) in (robot.nv, robot.nq)):
            raise _fail(where, label, c, need)
        if len(c) != robot.nv:  # Pinocchio's form: to one angle per continuous joint
            try:
                c = robot.angles_from_q(robot.q_from_angles(c, label)).tolist()
            except RobotError as exc:
                raise _fail(where, label, c, str(exc)) from None
        out.append([float(x) for x in c])
    return out


def _as_list(v: Any) -> list:
    return v if isinstance(v, list) else [v]


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A checked spec: its rows, in order, as plain dicts (what workers receive).

    Attributes:
        rows: one dict per transfer (``id``, inputs, resolved bounds), in spec order.
        warm_start: the spec's ``warm_start``.
        source: where the spec came from (a path, or ``<dict>``).
        duplicates: rows dropped because an earlier row has the same inputs (same id).
    """

    rows: tuple[dict, ...]
    warm_start: bool = False
    source: str = "<dict>"
    duplicates: int = 0


def row_id(row: Mapping[str, Any]) -> str:
    """The id of a row: 16 hex digits of a SHA-1 of its inputs (not its label).

    The inputs include the robot's model fingerprint (`Robot.fingerprint`), so that a
    resumed sweep solves again the rows of a URDF changed since.
    """
    keys = (
        "robot",
        "joints_spec",
        "q0",
        "q_end",
        "duration_spec",
        "payload",
        "dt",
        "integrator",
        "u_min",
        "u_max",
        "position_limits",
        "velocity_limits_spec",
        "method",
        "max_iter",
        "terminal_tol",
        "max_duration",
        # the model itself: a URDF edited since an earlier run gives other rows (resume)
        "model",
    )
    values = [row[k] for k in keys]
    if row.get("damping_spec") is not None:  # (the ids of rows without stay as they were)
        values.append(["damping", row["damping_spec"]])
    text = json.dumps(values)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _durations(
    where: str, block: Mapping, robot: Robot, q0, s: Mapping[str, Any], bounds: Mapping[str, Any]
) -> list:
    """The block's durations [s] and "min"s, each checked on the block's robot and dt.

    ``bounds``: the block's resolved ``u_min``/``u_max`` [N or N m], each shape (nv,).
    """
    value = block["duration"]
    md_where = _origin(where, block, "max_duration")
    durations = _as_list(value)
    if not durations:
        raise _fail(where, "duration", value, 'need at least one duration or "min"')
    periods: dict[int, float] = {}  # N -> the duration [s] that gave it
    for d in durations:
        if d == "min":
            md = s["max_duration"]
            if md is not None and md < s["dt"]:
                raise _fail(
                    md_where, "max_duration", md, f"need at least one period dt = {s['dt']:g} s"
                )
            if md is not None and not md / s["dt"] <= MAX_STEPS:
                raise _fail(
                    md_where,
                    "max_duration",
                    md,
                    f"{md / s['dt']:.3g} periods of dt = {s['dt']:g} s, more than "
                    f"{MAX_STEPS:.0e}: give a shorter max_duration or a larger dt",
                )
            continue
        if not _is_number(d):
            raise _fail(where, "duration", d, 'need a number of seconds > 0 or "min"')
        try:
            n = make_problem(robot, q0, q0, float(d), dt=s["dt"], **bounds).N
        except ProblemError as exc:
            # the problem's message names the duration too: once is enough
            why, prefix = str(exc), f"duration = {float(d)} s: "
            raise _fail(where, "duration", d, why.removeprefix(prefix)) from None
        if n in periods and float(d) != periods[n]:
            # two rows of one transfer under two labels (a spec's rounding, 0.4 and
            # 0.40000000001); the same value twice is a duplicate row, dropped as such
            raise _fail(
                where,
                "duration",
                value,
                f"{periods[n]:g} s and {float(d)!r} s are both N = {n} periods of dt = "
                f"{s['dt']:g} s: the same transfer twice; give each duration once",
            )
        periods[n] = float(d)
    return durations


def load_spec(spec: str | Path | Mapping[str, Any]) -> SweepSpec:
    """Read and check a sweep spec: a TOML file path, TOML text, or the parsed mapping.

    Every key of every block is checked (robot loaded, configurations against the joint
    count and limits, durations against dt, bounds, payloads) before any row runs.

    Raises:
        SpecError: one line naming the block (``top level`` or ``[[transfer]] i``, from
            1), the key and the value, and what would be valid.
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # Python 3.10: the same parser as the tomli package (a dependency there)
        import tomli as tomllib

    base_dir: Path | None = None
    source = "<dict>"
    if isinstance(spec, Mapping):
        data = dict(spec)
    else:
        text = str(spec)
        path = Path(text)
        if "\n" not in text and path.is_file():
            base_dir, source, text = path.parent.resolve(), str(path), path.read_text()
        elif isinstance(spec, str) and ("\n" in text or "=" in text):
            source = "<text>"
        elif path.is_dir():
            raise SpecError(f"sweep spec {text!r} is a folder (give a .toml file)")
        else:
            raise SpecError(f"sweep spec {text!r} does not exist (give a .toml file)")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{source}: not valid TOML: {exc}") from None
    top = {k: v for k, v in data.items() if k != "transfer"}
    _unknown_keys("top level", top, (*TOP_KEYS, "transfer"))
    defaults = _settings("top level", top, _DEFAULTS)
    blocks = data.get("transfer")
    if not (isinstance(blocks, list) and blocks and all(isinstance(b, dict) for b in blocks)):
        raise _fail("top level", "transfer", blocks, "need one or more [[transfer]] blocks")
    cache = _RobotCache()
    rows: list[dict] = []
    seen: set[str] = set()
    duplicates = 0
    for b, block in enumerate(blocks):
        where = f"[[transfer]] {b + 1}"
        _unknown_keys(where, block, BLOCK_KEYS)
        for key in ("robot", "q0", "q_end", "duration"):
            if key not in block:
                raise SpecError(f"{where}: {key} is missing (need robot, q0, q_end, duration)")
        s = _settings(where, {k: v for k, v in block.items() if k in TOP_KEYS}, defaults)
        spec_str = _robot_spec(where, block["robot"], base_dir)
        robot = _load_block_robot(where, block, spec_str, cache)
        name = block.get("name", "")
        if not isinstance(name, str):
            raise _fail(where, "name", name, "need a string")
        probe = _probe(where, robot, s, block)
        bounds = {"u_min": probe.u_min, "u_max": probe.u_max}  # resolved (the URDF may have none)
        q0s = _configurations(where, "q0", block["q0"], robot)
        q_ends = _configurations(where, "q_end", block["q_end"], robot)
        for key, configs in (("q0", q0s), ("q_end", q_ends)):
            for i, q in enumerate(configs):
                start, goal = (q, probe.q0) if key == "q0" else (probe.q0, q)
                try:
                    make_problem(robot, start, goal, s["dt"], dt=s["dt"], **bounds)
                except ProblemError as exc:
                    label = key if len(configs) == 1 else f"{key}[{i}]"
                    raise _fail(where, label, q, str(exc)) from None
        durations = _durations(where, block, robot, q0s[0], s, bounds)
        payloads = _as_list(block.get("payload", 0.0))
        if not payloads:
            raise _fail(where, "payload", payloads, "need at least one mass in kg (0.0: none)")
        for p in payloads:
            if not _is_number(p) or not math.isfinite(p):
                raise _fail(where, "payload", p, "need a mass in kg (a finite number)")
            try:
                cache.get(spec_str, block.get("joints"), float(p))
            except RobotError as exc:
                raise _fail(where, "payload", p, str(exc)) from None
        n = len(payloads) * len(durations) * len(q0s) * len(q_ends)
        if len(rows) + n > MAX_ROWS:
            raise _fail(
                where, "q_end", block["q_end"], f"the spec expands to more than {MAX_ROWS} rows"
            )
        vl = probe.velocity_limits
        common = {
            "block": b,
            "name": name,
            "robot": spec_str,
            "model": robot.fingerprint(),
            "joints_spec": block.get("joints"),
            "joints": list(robot.joint_names),
            "dt": s["dt"],
            "integrator": s["integrator"],
            "u_min": probe.u_min.tolist(),
            "u_max": probe.u_max.tolist(),
            "position_limits": s["position_limits"],
            "velocity_limits_spec": s["velocity_limits"],
            "velocity_limits": None if vl is None else [float(x) for x in vl],
            "damping_spec": s["damping"],
            "damping": None if probe.damping is None else probe.damping.tolist(),
            "method": s["method"],
            "max_iter": s["max_iter"],
            "terminal_tol": s["terminal_tol"],
        }
        for p, d, q0, qe in itertools.product(payloads, durations, q0s, q_ends):
            row = dict(
                common,
                payload=float(p),
                q0=q0,
                q_end=qe,
                duration_spec=d if d == "min" else float(d),
                max_duration=s["max_duration"] if d == "min" else None,
            )
            row["id"] = row_id(row)
            if row["id"] in seen:
                duplicates += 1
                continue
            seen.add(row["id"])
            row["index"] = len(rows)
            rows.append(row)
    return SweepSpec(tuple(rows), bool(defaults["warm_start"]), source, duplicates)


def _origin(where: str, block: Mapping, key: str) -> str:
    """Where a bad setting was written: the block, or the top level that it inherits from."""
    return where if key in block else f"top level (for {where}, {block['robot']!r})"


def _probe(where: str, robot: Robot, s: Mapping[str, Any], block: Mapping) -> TransferProblem:
    """Check dt, integrator, bounds and limits on a one-period problem; return it."""
    lo, hi = robot.lower_limit, robot.upper_limit
    q = robot.neutral()
    ok = np.isfinite(lo) & np.isfinite(hi) & (lo <= hi)
    q[ok] = np.clip(q[ok], lo[ok], hi[ok])
    # until the bounds' own step, bounds that cannot fail: the URDF may give none
    nv = robot.nv
    kwargs: dict[str, Any] = {"u_min": -np.ones(nv), "u_max": np.ones(nv)}
    steps = (
        ("dt", ("dt",)),
        ("integrator", ("integrator",)),
        ("u_min", ("u_min", "u_max")),
        ("position_limits", ("position_limits",)),
        ("velocity_limits", ("velocity_limits",)),
        ("damping", ("damping", "integrator")),
    )
    probe: TransferProblem | None = None
    for key, names in steps:
        if key == "u_min":
            del kwargs["u_min"], kwargs["u_max"]
            _check_effort(where, robot, s)
        for name in names:
            if s[name] is not None:
                kwargs[name] = np.asarray(s[name], float) if name in ("u_min", "u_max") else s[name]
        try:
            probe = make_problem(robot, q, q, s["dt"], **kwargs)
        except ProblemError as exc:
            label = "u_max" if key == "u_min" and str(exc).startswith("u_max") else key
            why = str(exc)
            if key in _URDF_OR_VALUES and why.startswith(f"{key} = "):
                why = why.split(": ", 1)[-1]  # the value once, as the spec wrote it
            raise _fail(_origin(where, block, label), label, s[label], why) from None
    assert probe is not None  # made at every step
    return probe


def _check_effort(where: str, robot: Robot, s: Mapping[str, Any]) -> None:
    """Refuse a block without u_min or u_max whose URDF gives no finite effort limit."""
    missing = [k for k in ("u_min", "u_max") if s[k] is None]
    free = [f"{name} ({why})" for name, why in robot.unlimited_effort()]
    if missing and free:
        raise SpecError(
            f"{where}: {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} not "
            f"given and the URDF gives no finite effort limit for joints {free}: give "
            "u_min and u_max [N or N m] (a number or one per joint) in the [[transfer]] "
            "block or at the top level"
        )


# ---------------------------------------------------------------------------- workers

_CACHE = _RobotCache()
_WARM: dict[tuple, list[tuple[np.ndarray, SolveResult]]] = {}


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _warm_key(row: Mapping, N: int) -> tuple:
    return (
        row["robot"],
        json.dumps(row["joints_spec"]),
        row["payload"],
        row["dt"],
        N,
        row["integrator"],
        tuple(row["u_min"]),
        tuple(row["u_max"]),
        row["position_limits"],
        json.dumps(row["velocity_limits_spec"]),
        json.dumps(row.get("damping_spec")),
        row["method"],
        row["max_iter"],
        row["terminal_tol"],
    )


def solve_row(
    row: Mapping[str, Any], *, warm_start: bool = False
) -> tuple[dict, SolveResult | None]:
    """Solve one row of a spec (a dict of `SweepSpec.rows`) in this process.

    The robot is loaded (or taken from this process's cache) from the row's spec; a
    ``duration = "min"`` row runs `min_duration` and reports its solve at ``t_min``, with
    ``iterations`` and ``solve_time`` summed over the search (none feasible up to its
    ``max_duration``: the status of the longest solve tried). A Python exception becomes
    a row of status ``error`` with the exception's text.

    Returns:
        ``(record, result)``: the record has the columns of `schema`; result is the
        `SolveResult` (None when there is none).
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        k: row[k]
        for k in (
            "id",
            "block",
            "index",
            "name",
            "robot",
            "joints",
            "q0",
            "q_end",
            "payload",
            "dt",
            "integrator",
            "u_min",
            "u_max",
            "position_limits",
            "velocity_limits",
            "damping",
        )
    }
    rec.update(
        min_duration=row["duration_spec"] == "min",
        duration=None,
        status=None,
        cost=None,
        terminal_error=None,
        iterations=None,
        solve_time=None,
        peak_torque=None,
        saturated_fraction=None,
        discretization_error=None,
        t_min=None,
        t_min_certified=None,
        worker=_worker_name(),
        warm_start=False,
        error=None,
    )
    result = None
    try:
        robot = _CACHE.get(row["robot"], row["joints_spec"], row["payload"], row.get("model"))
        kw = dict(
            dt=row["dt"],
            u_min=np.asarray(row["u_min"]),
            u_max=np.asarray(row["u_max"]),
            integrator=row["integrator"],
            position_limits=row["position_limits"],
            velocity_limits=row["velocity_limits_spec"],
            damping=row.get("damping_spec"),
        )
        options = SolverOptions(
            method=row["method"], max_iter=row["max_iter"], terminal_tol=row["terminal_tol"]
        )
        if row["duration_spec"] == "min":
            m = min_duration(
                robot,
                row["q0"],
                row["q_end"],
                max_duration=row["max_duration"],
                options=options,
                **kw,
            )
            result = m.result
            rec.update(
                t_min=m.t_min,
                t_min_certified=m.certified,
                duration=m.t_min,
                iterations=sum(s.iterations for s in m.solves),
                solve_time=m.elapsed,
            )
            if result is None:
                # no duration up to max_duration reached the goal: infeasible only if the
                # longest one tried says so (a stall there proves nothing)
                longest = max(m.solves, key=lambda s: s.N, default=None)
                rec.update(
                    status=Status.INFEASIBLE.value if longest is None else longest.status,
                    cost=math.nan,
                    terminal_error=min((s.terminal_error for s in m.solves), default=math.nan),
                )
        else:
            problem = make_problem(robot, row["q0"], row["q_end"], row["duration_spec"], **kw)
            guess, key = None, None
            z = np.concatenate([row["q0"], row["q_end"]])
            if warm_start:
                key = _warm_key(row, problem.N)
                near = [(float(np.abs(z - z1).max()), r) for z1, r in _WARM.get(key, [])]
                near = [c for c in near if c[0] <= WARM_RADIUS]
                if near:
                    guess = min(near, key=lambda c: c[0])[1].u  # torques only (see above)
            result = solve(problem, options, initial_guess=guess)
            rec.update(
                duration=problem.duration,
                iterations=result.iterations_done,
                solve_time=result.solve_time,
                warm_start=guess is not None,
            )
            if key is not None and result.status is Status.CONVERGED:
                _WARM.setdefault(key, []).append((z, result))
                del _WARM[key][:-16]
        if result is not None:
            rec.update(
                status=result.status.value,
                cost=result.cost,
                terminal_error=result.terminal_error,
                peak_torque=float(np.abs(result.u).max()) if result.u.size else 0.0,
                saturated_fraction=result.saturated_fraction,
                discretization_error=result.discretization_error,
            )
    except Exception as exc:  # noqa: BLE001 - a row's failure is data, not the sweep's end
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}")
        result = None
    rec["wall_time"] = time.perf_counter() - t0
    return rec, result


def run_batch(
    rows: list[dict], keep_results: bool = False, warm_start: bool = False
) -> list[tuple[dict, SolveResult | None]]:
    """Solve rows one after the other (the task a worker runs); results only if kept."""
    out = []
    for row in rows:
        rec, res = solve_row(row, warm_start=warm_start)
        out.append((rec, res if keep_results else None))
    return out


# ---------------------------------------------------------------------------- output


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise MissingDependencyError(
            f"sweeps write Parquet with pyarrow ({exc}); {_INSTALL_HINT}"
        ) from None
    return pa, pq


def schema():
    """The Arrow schema of a sweep's rows (pyarrow is imported on first use).

    Inputs: ``id`` (str), ``block`` (spec block, from 0), ``index`` (row in spec order),
    ``name``, ``robot`` (spec: name or URDF path), ``joints`` (controlled joints), ``q0``,
    ``q_end`` [m or rad] (one value per joint, an angle for a continuous joint),
    ``duration`` [s] (``t_min`` for a ``min`` row, nan if none),
    ``min_duration`` (bool), ``payload`` [kg], ``dt`` [s], ``integrator``, ``u_min``,
    ``u_max`` [N or N m] (resolved, one per joint), ``position_limits``,
    ``velocity_limits`` [m/s or rad/s] (resolved, or null).
    Results: ``status`` (a `Status` value or ``error``), ``cost`` L = 1/2 sum u'Ru,
    ``terminal_error`` max|x_N - x_end|, ``iterations``, ``solve_time`` [s],
    ``peak_torque`` max |u| [N or N m], ``saturated_fraction`` (torque entries at a
    bound), ``discretization_error`` (`SolveResult.discretization_error`: above 0.5 the
    time step does not resolve the path), ``t_min`` [s] and ``t_min_certified`` (``min``
    rows), ``worker``,
    ``warm_start``, ``wall_time`` [s] (row on its worker, robot build included),
    ``error`` (text of an exception).
    """
    pa, _ = _pa()
    f64, lf = pa.float64(), pa.list_(pa.float64())
    return pa.schema(
        [
            ("id", pa.string()),
            ("block", pa.int32()),
            ("index", pa.int64()),
            ("name", pa.string()),
            ("robot", pa.string()),
            ("joints", pa.list_(pa.string())),
            ("q0", lf),
            ("q_end", lf),
            ("duration", f64),
            ("min_duration", pa.bool_()),
            ("payload", f64),
            ("dt", f64),
            ("integrator", pa.string()),
            ("u_min", lf),
            ("u_max", lf),
            ("position_limits", pa.bool_()),
            ("velocity_limits", lf),
            ("damping", lf),
            ("status", pa.string()),
            ("cost", f64),
            ("terminal_error", f64),
            ("iterations", pa.int64()),
            ("solve_time", f64),
            ("peak_torque", f64),
            ("saturated_fraction", f64),
            ("discretization_error", f64),
            ("t_min", f64),
            ("t_min_certified", pa.bool_()),
            ("worker", pa.string()),
            ("warm_start", pa.bool_()),
            ("wall_time", f64),
            ("error", pa.string()),
        ]
    )


def _parts(out: Path) -> list[Path]:
    return sorted(out.glob("part-*.parquet")) if out.is_dir() else []


def read_results(out: str | Path):
    """Every row of a sweep's output folder as one ``pyarrow.Table``, in spec order."""
    pa, pq = _pa()
    out = Path(out)
    if not out.exists():
        raise DdpPinError(f"sweep output {str(out)!r} does not exist")
    if out.is_file():
        try:
            return pq.read_table(out)
        except (pa.ArrowException, OSError) as exc:
            raise DdpPinError(
                f"sweep output {str(out)!r} is not a Parquet table ({type(exc).__name__}: "
                f"{exc}); give the folder that `ddp-pin sweep --out` wrote, or one of its parts"
            ) from None
    tables = []
    for p in _parts(out):
        try:
            tables.append(pq.read_table(p, schema=schema()))
        except (pa.ArrowException, OSError) as exc:
            raise DdpPinError(
                f"sweep output part {str(p)!r} cannot be read as a part of a sweep "
                f"({type(exc).__name__}: {exc}); move it out of {str(out)!r}"
            ) from None
    if not tables:
        return schema().empty_table()
    table = pa.concat_tables(tables)
    return table.sort_by([("block", "ascending"), ("index", "ascending")])


def _renumbered(out: Path, before, rows: Sequence[dict]):
    """The rows found in ``out``, with this spec's ``block`` and ``index`` (a resume).

    A row of an edited spec keeps its ``id`` (its inputs) but may move (a duration added
    before it): its stored place is then rewritten, as one new part in place of the old
    ones, so that the folder reads back in this spec's order. Rows of no row of this spec
    (stale) keep theirs. Returns the rows as they now are in ``out``.
    """
    place = {r["id"]: (r["block"], r["index"]) for r in rows}
    ids = before.column("id").to_pylist()
    blocks, indices = before.column("block").to_pylist(), before.column("index").to_pylist()
    new = [place.get(i, (b, k)) for i, b, k in zip(ids, blocks, indices)]
    if all(n == (b, k) for n, b, k in zip(new, blocks, indices)):
        return before
    pa, _ = _pa()
    fixed = before.set_column(
        before.schema.get_field_index("block"), "block", pa.array([b for b, _ in new], pa.int32())
    )
    fixed = fixed.set_column(
        fixed.schema.get_field_index("index"), "index", pa.array([k for _, k in new], pa.int64())
    )
    old_parts = _parts(out)
    _write_part(out, fixed.to_pylist(), "renumbered-" + uuid.uuid4().hex[:8], 0)
    for part in old_parts:  # after the new part is in place: nothing is lost on a crash
        part.unlink()
    return fixed.sort_by([("block", "ascending"), ("index", "ascending")])


def _write_part(out: Path, records: list[dict], token: str, n: int):
    """Write records as ``out/part-<token>-<n>.parquet`` (atomically); return the table."""
    pa, pq = _pa()
    table = pa.Table.from_pylist(records, schema=schema())
    final = out / f"part-{token}-{n:05d}.parquet"
    tmp = out / f".{final.name}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, final)
    return table


# ---------------------------------------------------------------------------- progress


class _Progress:
    """A one-line bar on a terminal (rows done, not converged, rate, ETA); else lines at 10 %."""

    def __init__(self, total: int, file=None, enabled: bool = True):
        self.total, self.done, self.failed = total, 0, 0
        self.file = sys.stderr if file is None else file
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.file, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_draw = 0.0
        self.next_line = 0.1

    def update(self, records: list[dict]) -> None:
        self.done += len(records)
        self.failed += sum(r["status"] != Status.CONVERGED.value for r in records)
        if not self.enabled:
            return
        now = time.perf_counter()
        frac = self.done / self.total
        if self.tty and (now - self.last_draw > 0.1 or self.done == self.total):
            self.last_draw = now
            print(
                "\r" + self.line(),
                end="\n" if self.done == self.total else "",
                file=self.file,
                flush=True,
            )
        elif not self.tty and (frac >= self.next_line or self.done == self.total):
            self.next_line = math.floor(frac * 10 + 1e-9) / 10 + 0.1
            print(self.line(), file=self.file, flush=True)

    def line(self) -> str:
        """``[####------]  12/24 rows  1 not converged  3.1 rows/s  ETA 0:04``."""
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        fill = int(width * self.done / self.total)
        eta_s = "?" if not math.isfinite(eta) else f"{int(eta) // 60}:{int(eta) % 60:02d}"
        return (
            f"[{'#' * fill}{'-' * (width - fill)}] {self.done:>{len(str(self.total))}}"
            f"/{self.total} rows  {self.failed} not converged  {rate:.1f} rows/s  ETA {eta_s}"
        )


# ---------------------------------------------------------------------------- the engine


@dataclasses.dataclass
class SweepResult:
    """What `sweep` did.

    Attributes:
        out: the output folder.
        table: every row in ``out`` (``pyarrow.Table``, spec order): those found there
            at the start and those this call wrote, as written (not read back).
        counts: rows per status, over the whole table.
        new: rows solved by this call.
        skipped: rows already in ``out`` (``resume``).
        lost: rows whose batch the engine gave up on (a worker lost too often); absent
            from ``out``, a ``resume`` runs them.
        elapsed: wall time of this call [s], engine start included.
        workers: names of the workers that ran this call's rows.
        stale: rows in ``out`` that are not rows of this spec (a resume with another spec,
            or after a robot's URDF changed: `row_id`); kept in ``table`` and counted.
    """

    out: Path
    table: Any
    counts: dict[str, int]
    new: int
    skipped: int
    lost: int
    elapsed: float
    workers: list[str]
    stale: int = 0

    def summary(self) -> str:
        """A few lines: rows, counts per status, total and per-row time."""
        solve_times = [t for t in self.table.column("solve_time").to_pylist() if t is not None]
        med = f"{float(np.median(solve_times)):.4f} s" if solve_times else "none"
        per_row = f"{self.elapsed / self.new:.4f} s per row" if self.new else "no row solved now"
        lines = [
            f"sweep: {self.table.num_rows} rows in {self.out} ({self.new} solved now, "
            f"{self.skipped} already there, {self.lost} lost); {len(self.workers)} "
            f"worker{'s' if len(self.workers) != 1 else ''}",
            "  " + ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())),
            f"  {self.elapsed:.2f} s in all, {per_row}, median solve {med}",
        ]
        if self.stale:
            lines.insert(
                1,
                f"  note: {self.stale} of these rows are not rows of this spec (written by "
                "another spec, or before a robot's URDF changed); select the spec's rows by "
                "id (load_spec(...).rows)",
            )
        return "\n".join(lines)


def _check_scheduler(address: str, timeout: float) -> None:
    """Refuse an address that does not answer Dask's handshake within ``timeout`` [s].

    ``distributed.Client`` waits for the handshake without a deadline (a server that
    accepts and stays silent hangs it for ever) and fails with whatever a foreign server's
    reply decodes to (an HTTP server's: a 3 EiB allocation); this probe, on a loop of its
    own in a thread (a notebook's loop may be running), gives one line instead.
    """
    import asyncio
    import threading

    from distributed.comm import connect

    async def probe() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=timeout), 2 * timeout)
        await comm.close()

    box: list[BaseException] = []

    def run() -> None:
        try:
            asyncio.run(probe())
        except BaseException as exc:  # noqa: BLE001 - reported below, in this thread
            box.append(exc)

    thread = threading.Thread(target=run, name="ddp-pin-scheduler-probe", daemon=True)
    thread.start()
    thread.join(3 * timeout + 1.0)
    exc = box[0] if box else None
    if thread.is_alive() or isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        raise DdpPinError(
            f"the Dask scheduler {address!r} did not answer: it accepted the connection "
            f"but sent no Dask handshake within {2 * timeout:g} s (is it a Dask scheduler? "
            "give the address `dask scheduler` prints, e.g. tcp://host:8786)"
        )
    if isinstance(exc, (OSError, ValueError)):
        raise DdpPinError(f"cannot reach the Dask scheduler {address!r}: {exc}") from None
    if exc is not None:
        raise DdpPinError(
            f"{address!r} does not answer as a Dask scheduler (its reply is not Dask's "
            f"protocol: {type(exc).__name__}: {exc}); give the address `dask scheduler` "
            "prints, e.g. tcp://host:8786"
        ) from None


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # macOS, Windows
        return os.cpu_count() or 1


def check_workers(workers: object, label: str, remote: str) -> None:
    """Refuse a local worker count that is not an integer in ``0 .. usable_cores()``.

    ``label`` names the value as the caller got it, ``remote`` the way to a cluster.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise DdpPinError(f"{label}: need an integer >= 0 (0: in this process)")
    if workers > usable_cores():
        raise DdpPinError(
            f"{label}: this process may use {usable_cores()} cores, so a local cluster "
            f"takes 0 to {usable_cores()} workers (each is a process with its own copy of "
            "the robot models: more only share the cores and fill the memory); for workers "
            f"on other machines give {remote}"
        )


def _client(workers: int | None, scheduler: Any, timeout: float = 10.0):
    """``(client, cluster_or_None, close_client)`` for the engine asked for."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise MissingDependencyError(
            f"the sweep engine needs dask.distributed ({exc}); "
            f"{_INSTALL_HINT}; or run serially with workers=0"
        ) from None
    if scheduler is not None and not isinstance(scheduler, str):
        return scheduler, None, False  # a Client made by the caller
    if scheduler is not None:
        _check_scheduler(scheduler, timeout)
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise DdpPinError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=6 * timeout)
        except TimeoutError:
            client.close()
            raise DdpPinError(
                f"no Dask worker joined the scheduler {scheduler!r} within "
                f"{6 * timeout:g} s; "
                f"start some with: dask worker {scheduler}"
            ) from None
        return client, None, True
    import logging

    n = workers or usable_cores()
    try:
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
    except Exception as exc:  # noqa: BLE001 - Dask's "Nanny failed to start" and the like
        raise DdpPinError(
            f"cannot start a local Dask cluster of {n} worker{'s' if n != 1 else ''} "
            f"({type(exc).__name__}: {exc}); "
            "its workers are new processes that import the calling script: in a script, "
            "call sweep under `if __name__ == '__main__':`, or run with workers=0"
        ) from None
    return Client(cluster), cluster, True


#: largest number of rows in one default Dask task (what a lost worker makes re-run).
MAX_BATCH = 32
#: default chunking: each task takes 1/(CHUNKS_PER_WORKER * workers) of the rows left.
CHUNKS_PER_WORKER = 2


def batch_sizes(n_rows: int, n_workers: int, batch_size: int | None = None) -> list[int]:
    """Rows per Dask task, in submission order; they sum to ``n_rows``.

    With ``batch_size`` every task has that many rows (the last one fewer). By default
    the sizes shrink as the rows run out (guided self-scheduling): each task takes
    ``ceil(left / (CHUNKS_PER_WORKER * n_workers))`` of the ``left`` rows not yet in a
    task, between 1 and `MAX_BATCH`. Large first tasks pay the per-task cost (a few ms of
    scheduling, transfer and a Parquet part) on many rows; the last tasks are single rows,
    so no worker idles at the end for longer than about one row while another one
    finishes a large batch.

    Example: 36 rows on 2 workers give ``[9, 7, 5, 4, 3, 2, 2, 1, 1, 1, 1]``.
    """
    if batch_size is not None:
        return [min(batch_size, n_rows - i) for i in range(0, n_rows, batch_size)]
    sizes, left, share = [], n_rows, CHUNKS_PER_WORKER * max(1, n_workers)
    while left > 0:
        sizes.append(min(MAX_BATCH, max(1, math.ceil(left / share))))
        left -= sizes[-1]
    return sizes


def _batches(rows: list[dict], sizes: list[int]) -> list[list[dict]]:
    starts = itertools.accumulate(sizes, initial=0)
    return [rows[i : i + n] for i, n in zip(starts, sizes)]


def check_output(out: str | Path, resume: bool = False, trajectories: str | Path | None = None):
    """Refuse, before any row runs, an output folder a sweep cannot own; its rows.

    ``out`` must be a folder (or not exist) holding only part files of a sweep (names
    beginning with ``.`` or ``_`` aside, which pyarrow skips): ``pyarrow.parquet.read_table``
    reads every other file in it as Parquet. ``trajectories`` may not lie inside it.

    Returns:
        The rows already in ``out`` (``pyarrow.Table``), or None when it has none.

    Raises:
        DdpPinError: one line naming the folder and what would do.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DdpPinError(
            f"--out {str(out)!r} is a file; it names a folder of Parquet part "
            "files (e.g. results.parquet/)"
        )
    if trajectories is not None:
        traj = Path(trajectories)
        if traj.exists() and not traj.is_dir():
            raise DdpPinError(
                f"trajectories {str(traj)!r} is a file: give a folder for the <id>.npz results"
            )
        if traj.resolve() == out.resolve() or out.resolve() in traj.resolve().parents:
            raise DdpPinError(
                f"--trajectories {str(traj)!r} is inside --out {str(out)!r}, whose every "
                "file pyarrow reads as Parquet: give a folder outside it"
            )
    if not out.is_dir():
        return None
    parts = set(_parts(out))
    foreign = sorted(
        p.name for p in out.iterdir() if p not in parts and not p.name.startswith((".", "_"))
    )
    if foreign:
        shown = ", ".join(foreign[:3]) + (
            f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        )
        raise DdpPinError(
            f"--out {str(out)!r} holds files that are not a sweep's part-*.parquet ({shown}), "
            "which pyarrow.parquet.read_table would read as Parquet: give a new or empty folder"
        )
    if not parts:
        return None
    before = read_results(out)
    if not resume:
        raise DdpPinError(
            f"--out {str(out)!r} already holds {before.num_rows} rows: give "
            "--resume to continue that sweep, or another --out"
        )
    return before


def sweep(
    spec: str | Path | Mapping[str, Any] | SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    trajectories: str | Path | None = None,
    batch_size: int | None = None,
    warm_start: bool | None = None,
    progress: bool = True,
    progress_file=None,
    timeout: float = 10.0,
) -> SweepResult:
    """Run every row of a sweep spec on Dask and write one Parquet row per transfer.

    Args:
        spec: a TOML file, TOML text, its parsed mapping, or a `SweepSpec` (see the module
            docstring for the form).
        out: output folder of Parquet part files (e.g. ``results.parquet``).
        workers: process workers of the default `LocalCluster`, at most `usable_cores`
            (default one per core); 0 runs the rows in this process, without Dask.
        scheduler: address of a running Dask scheduler (``tcp://host:8786``) or a
            ``distributed.Client``; instead of ``workers``.
        resume: skip the rows already in ``out`` (by id); without it a non-empty ``out`` is
            refused.
        trajectories: folder where each result goes as ``<id>.npz``.
        batch_size: rows per Dask task (default: shrinking batches, see `batch_sizes`;
            each task costs a few ms of scheduling, transfer and a Parquet part, and the
            last task of a worker leaves the others idle).
        warm_start: override the spec's ``warm_start``.
        progress: draw the progress bar (on ``progress_file``, default stderr).
        progress_file: where the bar goes.
        timeout: how long to wait for the scheduler [s] (and six times that for a first
            worker).

    Returns:
        A `SweepResult` (the whole table, counts per status, times).

    Raises:
        SpecError: a bad spec (before anything runs).
        DdpPinError: ``out`` not usable, the scheduler unreachable.
    """
    t0 = time.perf_counter()
    sw = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    warm = sw.warm_start if warm_start is None else bool(warm_start)
    if workers is not None and scheduler is not None:
        raise DdpPinError("give workers (a local cluster) or scheduler (a running one), not both")
    if workers is not None:
        check_workers(workers, f"workers = {workers!r}", "scheduler='tcp://host:8786'")
    if batch_size is not None and (not isinstance(batch_size, int) or batch_size < 1):
        raise DdpPinError(f"batch_size = {batch_size!r}: need an integer >= 1")
    out = Path(out)
    pa, _ = _pa()
    before = check_output(out, resume, trajectories)  # the rows already in out (resume)
    if before is not None:
        before = _renumbered(out, before, sw.rows)
    done_ids = set() if before is None else set(before.column("id").to_pylist())
    traj_dir = None if trajectories is None else Path(trajectories)
    out.mkdir(parents=True, exist_ok=True)
    if traj_dir is not None:
        traj_dir.mkdir(parents=True, exist_ok=True)
    todo = [r for r in sw.rows if r["id"] not in done_ids]
    skipped = len(sw.rows) - len(todo)
    bar = _Progress(len(todo), progress_file, progress)
    token = uuid.uuid4().hex[:8]
    lost = 0
    workers_seen: set[str] = set()
    written: list[Any] = []  # pyarrow Tables, one a part

    def finish(results: list[tuple[dict, SolveResult | None]]) -> None:
        records = [rec for rec, _ in results]
        if traj_dir is not None:
            for rec, res in results:
                if res is not None:
                    res.save(traj_dir / f"{rec['id']}.npz")
        written.append(_write_part(out, records, token, len(written)))
        workers_seen.update(r["worker"] for r in records)
        bar.update(records)

    keep = traj_dir is not None
    if todo and workers == 0:
        for batch in _batches(todo, batch_sizes(len(todo), 1, batch_size or 8)):
            finish(run_batch(batch, keep, warm))
    elif todo:
        client, cluster, close = _client(workers, scheduler, timeout)
        futures = []
        bar.t0 = time.perf_counter()  # the rate and ETA count from the engine's start
        try:
            n_workers = max(1, len(client.scheduler_info(n_workers=-1)["workers"]))
            batches = _batches(todo, batch_sizes(len(todo), n_workers, batch_size))
            from dask.distributed import as_completed

            # one message to the scheduler; zero-padded keys run in submission order
            futures = client.map(
                run_batch,
                batches,
                keep_results=keep,
                warm_start=warm,
                pure=False,
                key=[f"ddp-pin-sweep-{token}-{i:05d}" for i in range(len(batches))],
            )
            sizes = {f.key: len(b) for f, b in zip(futures, batches)}
            for fut in as_completed(futures):
                try:
                    results = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like
                    lost += sizes[fut.key]
                    print(
                        f"ddp-pin sweep: a batch of {sizes[fut.key]} rows was lost "
                        f"({type(exc).__name__}: {exc}); --resume runs it again",
                        file=progress_file or sys.stderr,
                    )
                    continue
                finish(results)
                fut.release()
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            if close:
                client.close()
            if cluster is not None:
                cluster.close()
    # the rows found at the start and the parts written since, as written (not read back)
    tables = ([] if before is None else [before]) + written
    table = (
        pa.concat_tables(tables).sort_by([("block", "ascending"), ("index", "ascending")])
        if tables
        else schema().empty_table()
    )
    counts: dict[str, int] = {}
    for s in table.column("status").to_pylist():
        counts[s] = counts.get(s, 0) + 1
    return SweepResult(
        out,
        table,
        counts,
        len(todo) - lost,
        skipped,
        lost,
        time.perf_counter() - t0,
        sorted(workers_seen),
        len(done_ids - {r["id"] for r in sw.rows}),
    )


# ---------------------------------------------------------------------------- figures


def _columns(table) -> dict[str, list]:
    if isinstance(table, (str, Path)):
        table = read_results(table)
    if hasattr(table, "to_pydict"):
        return table.to_pydict()
    if isinstance(table, Mapping):
        return {k: list(v) for k, v in table.items()}
    raise DdpPinError(
        f"sweep_plots takes a pyarrow Table, a column mapping or a sweep "
        f"folder, not {type(table).__name__}"
    )


def _coordinate(cols: dict[str, list], name: str) -> np.ndarray:
    """``q_end[1]``-style coordinate (or a plain column) as floats."""
    if "[" in name:
        key, i = name[:-1].split("[")
        return np.array([v[int(i)] for v in cols[key]], float)
    return np.array([math.nan if v is None else v for v in cols[name]], float)


def _numeric_columns(cols: dict[str, list]) -> list[str]:
    """The plain columns of numbers (None for a missing one), as `sweep_plots` can draw."""
    return [
        k
        for k, v in cols.items()
        if any(x is not None for x in v)
        and all(x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in v)
    ]


def _check_coordinate(cols: dict[str, list], name, what: str) -> None:
    """Refuse a heat-map coordinate or value that names no column of numbers of the table."""
    nq = min((len(v) for v in cols.get("q0", [])), default=0)
    plain = _numeric_columns(cols)
    valid = f"q0[i] or q_end[i] with 0 <= i < {nq}, or one of {', '.join(plain)}"
    if not isinstance(name, str):
        raise ProblemError(f"{what} = {name!r}: give a column name ({valid})")
    if "[" in name:
        key, _, rest = name.partition("[")
        index = rest[:-1] if rest.endswith("]") else ""
        if key in ("q0", "q_end") and index.isdigit() and int(index) < nq:
            return
    elif name in plain:
        return
    raise ProblemError(f"{what} = {name!r} names no coordinate of the table; valid: {valid}")


def _one_robot(cols: dict[str, list], robot: str | None) -> tuple[dict[str, list], str]:
    """The rows of one robot (``robot``, or the only one) and its name."""
    names = sorted(set(cols["robot"]))
    if robot is None:
        if len(names) > 1:
            raise ProblemError(
                f"the table holds {len(names)} robots ({', '.join(names)}): give robot=NAME, "
                "one figure per robot (their units and energies differ; one curve or heat map "
                "of several would show medians of no transfer)"
            )
        return cols, (names[0] if names else "")
    if robot not in names:
        raise ProblemError(f"robot = {robot!r} is not in the table; its robots: {', '.join(names)}")
    keep = [i for i, r in enumerate(cols["robot"]) if r == robot]
    return {k: [v[i] for i in keep] for k, v in cols.items()}, robot


def _auto_axes(cols: dict[str, list]) -> tuple[str, str] | None:
    """The first two coordinates of q_end (then q0) that take several values."""
    names = []
    for key in ("q_end", "q0"):
        n = min((len(v) for v in cols[key]), default=0)
        for i in range(n):
            if len({v[i] for v in cols[key]}) > 1:
                names.append(f"{key}[{i}]")
    return (names[0], names[1]) if len(names) >= 2 else None


def sweep_plots(
    table,
    *,
    robot: str | None = None,
    heat: tuple[str, str] | None = None,
    value: str | None = None,
):
    """Three panels of a sweep: energy against duration per payload, a heat map, failures.

    Args:
        table: a sweep's rows: a ``pyarrow.Table`` (`read_results`), a mapping of
            columns, or the output folder.
        robot: the robot whose rows are drawn; needed when the table holds several
            (one figure per robot: their units and energies differ).
        heat: the two coordinates of the heat map, e.g. ``("q_end[0]", "q_end[1]")``
            (default: the first two swept coordinates of q_end, then of q0).
        value: the heat map's value, ``cost`` or ``t_min`` (default t_min when the sweep
            has ``min`` rows, else cost), at the smallest payload (and, for cost, the
            longest duration). Cells with several rows show their median over converged
            rows; a cell with none is left blank.

    Returns:
        The matplotlib ``Figure``: (1) energy L [(N or N m)^2] of converged rows against
        duration [s], log scale, per payload [kg] a line of medians over the transfers
        that converged at every duration; (2) the heat map; (3) the fraction of rows not
        converged per duration, per payload.
    """
    from .plots import panels

    cols, name = _one_robot(_columns(table), robot)
    if not cols.get("status"):
        raise ProblemError("the sweep table has no rows: nothing to plot")
    if heat is not None:
        if isinstance(heat, str) or len(heat) != 2:
            raise ProblemError(
                f"heat = {heat!r}: give two coordinates, e.g. ('q_end[0]', 'q_end[1]')"
            )
        for h in heat:
            _check_coordinate(cols, h, "heat")
    if value is not None:
        _check_coordinate(cols, value, "value")
    status = np.array(cols["status"], dtype=object)
    ok = status == Status.CONVERGED.value
    duration = _coordinate(cols, "duration")
    cost = _coordinate(cols, "cost")
    payload = _coordinate(cols, "payload")
    fixed = ~np.array(cols["min_duration"], bool)
    fig, (ax1, ax2, ax3) = panels(3, width=4.6, height=3.8)
    # a transfer: the same block, start and goal; its median line only counts transfers
    # that converged at every duration, so that the curve does not mix different sets
    transfer = np.array(
        [f"{b}|{a}|{e}" for b, a, e in zip(cols["block"], cols["q0"], cols["q_end"])], dtype=object
    )
    for p in np.unique(payload):
        sel = ok & fixed & (payload == p)
        if not sel.any():
            continue
        pts = ax1.scatter(duration[sel], cost[sel], s=10, alpha=0.35)
        ds = np.unique(duration[fixed & (payload == p)])
        full = [t for t in np.unique(transfer[sel]) if (sel & (transfer == t)).sum() == ds.size]
        common = sel & np.isin(transfer, full)
        label = f"{p:g} kg ({len(full)} transfers)"
        if common.any():
            med = [np.median(cost[common & (duration == d)]) for d in ds]
            ax1.plot(ds, med, "-o", ms=3, color=np.asarray(pts.get_facecolor())[0, :3], label=label)
        else:
            pts.set_label(f"{p:g} kg (none at every duration)")
    ax1.set_xlabel("duration [s]")
    ax1.set_ylabel("energy L = 1/2 sum u'u")
    if (cost[ok & fixed] > 0).any():
        ax1.set_yscale("log")
    ax1.set_title("energy against duration")
    if ax1.get_legend_handles_labels()[0]:
        ax1.legend(title="payload", fontsize=8)
    if not (ok & fixed).any():
        ax1.text(
            0.5, 0.5, "no converged row of a fixed duration", ha="center", va="center",
            transform=ax1.transAxes,
        )  # fmt: skip
    # heat map
    value = value or (
        "t_min" if any(v is not None and not math.isnan(v) for v in cols["t_min"]) else "cost"
    )
    axes = heat or _auto_axes(cols)
    if axes is None:
        ax2.text(
            0.5, 0.5, "no two swept coordinates", ha="center", va="center", transform=ax2.transAxes
        )
        ax2.set_axis_off()
    else:
        xs, ys = _coordinate(cols, axes[0]), _coordinate(cols, axes[1])
        vals = _coordinate(cols, value)
        light = payload == payload.min()  # the smallest payload only
        if value == "t_min":
            light &= ~fixed
        elif fixed.any():
            light &= fixed & (duration == np.max(duration[fixed]))  # the longest duration
        ux, uy = np.unique(xs), np.unique(ys)
        grid = np.full((uy.size, ux.size), np.nan)
        for j, y in enumerate(uy):
            for i, x in enumerate(ux):
                sel = ok & light & (xs == x) & (ys == y) & np.isfinite(vals)
                if sel.any():
                    grid[j, i] = np.median(vals[sel])
        im: Collection  # a QuadMesh or a PathCollection
        if ux.size > 1 and uy.size > 1 and ux.size * uy.size <= 4 * len(xs):
            im = ax2.pcolormesh(_edges(ux), _edges(uy), np.ma.masked_invalid(grid), shading="flat")
        else:  # scattered (random samples): one marker per row
            im = ax2.scatter(xs[ok & light], ys[ok & light], c=vals[ok & light], s=18)
        fig.colorbar(im, ax=ax2, label=value + (" [s]" if value == "t_min" else ""))
        ax2.set_xlabel(axes[0])
        ax2.set_ylabel(axes[1])
        # the longest fixed duration, when there is one (a sweep of "min" rows has none)
        what = "" if value == "t_min" or not fixed.any() else f", {np.max(duration[fixed]):g} s"
        ax2.set_title(f"{value} at {payload.min():g} kg{what} (blank: not converged)", fontsize=9)
    # infeasible fraction
    keys = sorted(
        {(d if f else math.nan) for d, f in zip(duration, fixed)}, key=lambda d: (math.isnan(d), d)
    )
    labels = ["min" if math.isnan(d) else f"{d:g}" for d in keys]
    ps = np.unique(payload)
    w = 0.8 / max(1, ps.size)
    for k, p in enumerate(ps):
        fr = []
        for d in keys:
            sel = (payload == p) & ((~fixed) if math.isnan(d) else (fixed & (duration == d)))
            fr.append(float((~ok[sel]).mean()) if sel.any() else 0.0)
        ax3.bar(np.arange(len(keys)) + (k - (ps.size - 1) / 2) * w, fr, w, label=f"{p:g} kg")
    ax3.set_xticks(np.arange(len(keys)), labels)
    ax3.set_xlabel("duration [s]")
    ax3.set_ylabel("fraction not converged")
    ax3.set_ylim(0, 1)
    ax3.set_title("infeasible (or failed) transfers")
    ax3.legend(title="payload", fontsize=8)
    if name:
        fig.suptitle(name)
    return fig


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres c (n,), shape (n + 1,)."""
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


# ---------------------------------------------------------------------------- CLI


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``ddp-pin sweep`` to the CLI's subparsers; return its parser."""
    p = subparsers.add_parser("sweep", help="a batch of transfers from a TOML spec, on Dask")
    p.add_argument("spec", type=Path, help="the sweep spec (TOML; see ddp_pin.sweep)")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="RESULTS.parquet",
        help="output folder of Parquet part files, one row per transfer",
    )
    engine = p.add_mutually_exclusive_group()
    engine.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="process workers of a local Dask cluster (default one per "
        "core; 0: serially in this process)",
    )
    engine.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--resume", action="store_true", help="skip the rows already in --out")
    p.add_argument(
        "--trajectories",
        type=Path,
        metavar="DIR",
        help="also write each result (x, u, gains) to DIR/<row id>.npz",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        metavar="N",
        help="rows per Dask task (default: batches shrinking to single rows)",
    )
    p.add_argument(
        "--warm-start",
        action="store_true",
        help="start solves from a near solve of the same N (see ddp_pin.sweep)",
    )
    p.add_argument(
        "--plot",
        nargs="?",
        type=Path,
        const=True,
        metavar="FILE",
        help="draw the study's figures (default FILE: --out with suffix .png)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run_cli(args: argparse.Namespace, out: Callable[..., None] = print) -> int:
    """Run ``ddp-pin sweep``: 0 when every row ran, 1 when rows were lost or raised."""
    sw = load_spec(args.spec)  # a bad spec stops here, before any engine starts
    if args.workers is not None:
        # before the header line, which would name the bad count as the engine
        check_workers(args.workers, f"--workers {args.workers}", "--scheduler ADDRESS")
    check_output(args.out, args.resume, args.trajectories)  # before the header line too
    engine = (
        f"scheduler {args.scheduler}"
        if args.scheduler
        else "this process"
        if args.workers == 0
        else f"a local cluster of {args.workers or usable_cores()} workers"
    )
    dup = f" ({sw.duplicates} duplicates dropped)" if sw.duplicates else ""
    out(f"{sw.source}: {len(sw.rows)} rows{dup}, on {engine}", flush=True)
    for integrator in sorted({row["integrator"] for row in sw.rows}):
        announce_compile(integrator)  # the workers compile as they start
    res = sweep(
        sw,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        trajectories=args.trajectories,
        batch_size=args.batch_size,
        warm_start=True if args.warm_start else None,
        progress=not args.no_progress,
    )
    out(res.summary())
    if args.plot is not None:
        from .plots import save_figure

        path = args.out.with_suffix(".png") if args.plot is True else args.plot
        robots = sorted(set(res.table.column("robot").to_pylist()))
        for robot in robots:  # one figure per robot: FILE_<robot>.png when several
            tag = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(robot).stem or robot)
            where = path if len(robots) == 1 else path.with_name(f"{path.stem}_{tag}{path.suffix}")
            out(f"wrote {save_figure(sweep_plots(res.table, robot=robot), where)}")
    return 0 if res.lost == 0 and res.counts.get("error", 0) == 0 else 1
