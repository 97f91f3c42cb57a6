"""Convergence benchmark of ddp-pin's solver on many arms, side by side with Crocoddyl (issue 10).

What it measures: for every transfer of the suite, whether ``ddp_pin.solve`` converges
(``result.status`` is ``converged``), in how many iterations (``len(result.iterations)``)
and in how much wall time; and, when Crocoddyl is importable, what Crocoddyl's BoxFDDP does
on the same transfer (the same Pinocchio model, bounds and start: ddp-pin's default
start, `default_start`, its gaps closed by FDDP where it has any; the terminal state by
the penalty ``p |x_N - x_end|^2`` with p = 1e8, 500 iterations at most, one thread):
whether it gets within 1e-3 of the goal, its iterations, its time. (Until session 16
Crocoddyl started from gravity compensation at q0; from ddp-pin's start it took 6 % less
time on the quick suite, far less on the easy cases.) Only ddp-pin's public API is used
(``load_robot``, ``make_problem``, ``solve``; the start where the version has it), so the
script runs unchanged against any version of the solver.

The suite (deterministic: fixed seeds, the cases are built by the ``*_cases`` functions):

1. the seven example-robot-data arms ur3, ur5, ur10, panda (its 7 arm joints, fingers
   locked), kinova, z1, xarm7: 3 random rest-to-rest transfers each (q0 inside the joint
   limits, 0.3 rad from each finite limit, in [-1.5, 1.5] rad for continuous joints or
   ranges of a full turn or more; q_end = q0 + a move of 0.1 to 0.6 rad of random sign on
   every joint, inside the limits), in 0.6 s and in 1.0 s, dt = 10 ms, the URDF effort
   limits as bounds: 42 cases;
2. the bundled arms: cartesian (0.1 -> 0.5 m in 0.4 s at 100 N; 0.1 -> 1.0 m in 0.8 s at
   75 N) and ma23 (0.1 -> 0.5 rad in 0.4 s at its 100 N m; the same at 45 N m);
3. long horizons: ma23 0.1 -> 0.5 rad in 3 s and 5 s, and a ur5 transfer in 3 s;
4. a planar 2R arm in a vertical plane, in other units: mass times s_m and lengths times
   s_l (so torques times s_m s_l and times times sqrt(s_l)) is the same problem, and its
   normalised cost L / (s_m s_l)^2 must be the same at every scale (printed per scale).

Run it in the benchmark environment (the ``bench`` extra: crocoddyl 3.2.1 with pin 4.0.0;
without Crocoddyl only ddp-pin runs)::

    python benchmarks/arms.py            # the whole suite
    python benchmarks/arms.py --quick -v # one transfer per arm and duration, fewer scales
    python benchmarks/arms.py --arms ur10 panda planar2r --max-iter 200
    python benchmarks/arms.py --held-out   # transfers 3-5 of the seven arms (42 cases)
    python benchmarks/arms.py --velocity-limits --no-crocoddyl  # URDF velocity limits held
    python benchmarks/arms.py --damping --no-crocoddyl  # the URDFs' joint damping modelled

``--arms`` takes the group names ur3 ur5 ur10 panda kinova z1 xarm7 cartesian ma23 long
planar2r. Crocoddyl integrates by semi-implicit Euler, so the default ``--integrator`` is
``semi-implicit``; with any other integrator Crocoddyl is not run. Before timing, the script
checks that Crocoddyl's next state equals ddp-pin's step on every robot of the suite
(``compare_crocoddyl.check_same_dynamics``) and refuses to run otherwise. ddp-pin's first
solves in the process (numba compilation) are small untimed warm-ups: one of 3 iterations
and a full solve of a small MA23 transfer (without it the first timed solve compiled the
rest: 2-5 s on a UR3 transfer of 0.22 s).

How to read the output (also docs/benchmarks.md#armspy): one line per arm group (cases,
ddp-pin converged, how many of those the time step does not resolve (``unres``:
``SolveResult.discretization_error`` above its threshold, a least-energy path that
exploits the integrator), median and max iterations, total time; Crocoddyl within 1e-3 of the
goal, iterations, time), the normalised costs of the 2R arm per scale, the costs of the
bundled cases against the references, the list of cases ddp-pin did not solve, and last::

    arms: converged=A/B median_it=M max_it=X time_vs_crocoddyl=R

A = ddp-pin's converged cases out of B, M and X the median and maximum of its iterations
over all B cases, R = ddp-pin's total solve time over Crocoddyl's on the same cases (nan
without Crocoddyl). Targets: A = B, M <= 50, X <= 300, R <= 1.0.
"""

from __future__ import annotations

import os

# One thread everywhere, before numpy or Crocoddyl start their pools.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import inspect  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import ddp_pin  # noqa: E402
from ddp_pin import SolverOptions, load_robot, make_problem, solve  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent

#: example-robot-data arms of group 1.
ERD_ARMS = ("ur3", "ur5", "ur10", "panda", "kinova", "z1", "xarm7")
#: every group, in the order run and printed.
GROUPS = (*ERD_ARMS, "cartesian", "ma23", "long", "planar2r")
#: the Panda without its two prismatic fingers (0 .. 0.04 m: no room for 0.3 rad margins).
PANDA_ARM = tuple(f"panda_joint{i}" for i in range(1, 8))

SEED = 10  # issue 10; arm i draws from default_rng((SEED, i))
TRANSFERS = 3
DURATIONS = (0.6, 1.0)
DT = 0.01
MARGIN = 0.3  # [rad] q0 this far from every finite joint limit
WIDE = 1.5  # [rad] q0 in [-WIDE, WIDE] for continuous joints and ranges of a full turn
FULL_TURN = 2.0 * math.pi
MOVE = (0.1, 0.6)  # [rad] size of the move of each joint
LONG_DURATIONS = (3.0, 5.0)

PENALTY = 1e8  # Crocoddyl's terminal penalty p |x_N - x_end|^2
CROCODDYL_MAX_ITER = 500
GOAL_TOL = 1e-3  # Crocoddyl "reaches the goal" when max |x_N - x_end| <= this

#: (s_m, s_l) of the 2R arm copies.
SCALES = ((1.0, 1.0), (1e-3, 1e-2), (1e3, 10.0), (30.0, 1.0), (1e-1, 1e-2), (1e3, 1.0))
QUICK_SCALES = ((1.0, 1.0), (1e-3, 1e-2), (1e3, 10.0))

#: reference minimum costs per integrator: docs/findings.md#reference-costs (explicit Euler)
#: for the Cartesian robot, SLSQP for the MA23 at 45 N m. For a rest-to-rest transfer of the
#: Cartesian robot (a double integrator) both Euler schemes give the same constraint on u
#: (v_0 = v_N = 0, docs/closed_forms.md#both-euler-schemes-rest-to-rest), so the same
#: optimum; for the MA23 they do not: SLSQP (compare_crocoddyl.slsqp_solve, 200
#: iterations, |x_N - x_end| < 1e-12) gives 52954.521 with Euler, 43812.113 semi-implicit.
REFERENCES = {
    "euler": {
        ("cartesian", "0.1->0.5 m 0.4 s 100 N"): 205618.526,
        ("cartesian", "0.1->1.0 m 0.8 s 75 N"): 171717.686,
        ("ma23", "0.1->0.5 rad 0.4 s 45 N m"): 52954.52,
    },
    "semi-implicit": {
        ("cartesian", "0.1->0.5 m 0.4 s 100 N"): 205618.526,
        ("cartesian", "0.1->1.0 m 0.8 s 75 N"): 171717.686,
        ("ma23", "0.1->0.5 rad 0.4 s 45 N m"): 43812.113,
    },
}


class BenchmarkError(RuntimeError):
    """The benchmark cannot run as asked."""


@dataclasses.dataclass(frozen=True)
class Case:
    """One transfer of the suite."""

    group: str
    name: str
    problem: ddp_pin.TransferProblem
    scale: tuple[float, float] | None = None  # (s_m, s_l) of a 2R copy


@dataclasses.dataclass
class Outcome:
    """What one solver did on one case."""

    status: str
    iterations: int
    time: float  # wall time of the solve call [s]
    cost: float  # L(u) = 1/2 sum u' R u
    terminal_error: float  # max |x_N - x_end|
    message: str = ""
    # the time step does not resolve the path (`SolveResult.discretization_error` above
    # its threshold: the integrator's errors add up to half a joint's displacement)
    unresolved: bool = False

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def reached(self) -> bool:
        return bool(self.terminal_error <= GOAL_TOL)


# --------------------------------------------------------------------------- robots
_ROBOTS: dict[str, ddp_pin.Robot] = {}


def robot(name: str) -> ddp_pin.Robot:
    """The arm ``name``, loaded once (the Panda without its fingers)."""
    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name, joints=PANDA_ARM if name == "panda" else None)
    return _ROBOTS[name]


def effort_bounds(r: ddp_pin.Robot) -> dict:
    """The bounds to pass to make_problem: nothing (the URDF effort limits) when all are > 0.

    None of the seven arms has a zero effort limit on a controlled joint (example-robot-data
    6.0.0; the Panda's fingers, 100 N, are locked anyway), so they run with their URDF
    limits. Should a URDF give 0 on some joint, that joint gets the largest limit of the
    arm as an explicit bound (make_problem refuses a zero default), and the case says so.
    """
    effort = r.effort_limit
    if np.all(effort > 0):
        return {}
    filled = np.where(effort > 0, effort, effort.max())
    return {"u_min": -filled, "u_max": filled}


# --------------------------------------------------------------------------- cases
def random_transfer(r: ddp_pin.Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random (q0, q_end) of the arm: q0 inside the limits, a move of 0.1..0.6 rad per joint.

    Joint by joint: a one-coordinate joint with finite limits less than a full turn apart
    draws q0 in [lo + 0.3, hi - 0.3]; an unbounded one or one of a full turn or more (the
    UR and xArm joints, +-2 pi) in [-1.5, 1.5] (within the margins); a continuous joint
    (cos, sin) draws its angle in [-1.5, 1.5]. The move has a random sign and a size
    uniform in [0.1, 0.6]; when it would leave the limits it goes the other way (every
    range of the suite is wider than 2 x 0.6, so one of the two fits).
    """
    model = r.model
    lo, hi = r.lower_limit, r.upper_limit
    q0, q_end = np.empty(r.nq), np.empty(r.nq)
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        iq = j.idx_q
        move = rng.choice((-1.0, 1.0)) * rng.uniform(*MOVE)
        if j.nq == 1:
            a, b = lo[iq], hi[iq]
            bounded = np.isfinite(a) and np.isfinite(b) and b - a < FULL_TURN - 1e-9
            if bounded:
                start = rng.uniform(a + MARGIN, b - MARGIN)
            else:
                start = rng.uniform(max(-WIDE, a + MARGIN), min(WIDE, b - MARGIN))
            if not a <= start + move <= b:
                move = -move
            if not a <= start + move <= b:
                raise BenchmarkError(f"{r.name}: joint {model.names[jid]} too short a range")
            q0[iq], q_end[iq] = start, start + move
        elif j.nq == 2 and j.nv == 1:  # continuous revolute: (cos, sin)
            start = rng.uniform(-WIDE, WIDE)
            q0[iq : iq + 2] = np.cos(start), np.sin(start)
            q_end[iq : iq + 2] = np.cos(start + move), np.sin(start + move)
        else:
            raise BenchmarkError(f"{r.name}: joint {model.names[jid]} is not a 1-dof joint")
    return q0, q_end


def erd_transfers(name: str, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The first n random transfers of example-robot-data arm ``name`` (its own seed)."""
    rng = np.random.default_rng((SEED, ERD_ARMS.index(name)))
    return [random_transfer(robot(name), rng) for _ in range(n)]


def erd_cases(name: str, n: int, integrator: str, first: int = 0) -> list[Case]:
    """Group 1: random transfers ``first .. n-1`` of one arm, each in every duration."""
    r = robot(name)
    cases = []
    for i, (q0, q_end) in enumerate(erd_transfers(name, n)):
        if i < first:
            continue
        for duration in DURATIONS:
            p = make_problem(
                r, q0, q_end, duration, dt=DT, integrator=integrator, **effort_bounds(r)
            )
            cases.append(Case(name, f"transfer {i} in {duration:g} s", p))
    return cases


def cartesian_cases(integrator: str) -> list[Case]:
    """Group 2: the Cartesian robot's small (bound active) and large amplitude transfers."""
    r = robot("cartesian")
    return [
        Case(
            "cartesian",
            "0.1->0.5 m 0.4 s 100 N",
            make_problem(
                r,
                [0.1] * 3,
                [0.5] * 3,
                0.4,
                dt=DT,
                u_min=-100.0,
                u_max=100.0,
                integrator=integrator,
            ),
        ),
        Case(
            "cartesian",
            "0.1->1.0 m 0.8 s 75 N",
            make_problem(
                r, [0.1] * 3, [1.0] * 3, 0.8, dt=DT, u_min=-75.0, u_max=75.0, integrator=integrator
            ),
        ),
    ]


def ma23_cases(integrator: str) -> list[Case]:
    """Group 2: the MA23 at its URDF bounds (100 N m) and at 45 N m (feasible, tight)."""
    r = robot("ma23")
    return [
        Case(
            "ma23",
            "0.1->0.5 rad 0.4 s",
            make_problem(r, [0.1] * 3, [0.5] * 3, 0.4, dt=DT, integrator=integrator),
        ),
        Case(
            "ma23",
            "0.1->0.5 rad 0.4 s 45 N m",
            make_problem(
                r, [0.1] * 3, [0.5] * 3, 0.4, dt=DT, u_min=-45.0, u_max=45.0, integrator=integrator
            ),
        ),
    ]


def long_cases(integrator: str, quick: bool) -> list[Case]:
    """Group 3: long horizons (N = 300, 500): the MA23 transfer, and ur5's first in 3 s."""
    ma23 = robot("ma23")
    durations = LONG_DURATIONS[:1] if quick else LONG_DURATIONS
    cases = [
        Case(
            "long",
            f"ma23 0.1->0.5 rad {d:g} s",
            make_problem(ma23, [0.1] * 3, [0.5] * 3, d, dt=DT, integrator=integrator),
        )
        for d in durations
    ]
    if not quick:
        ur5 = robot("ur5")
        q0, q_end = erd_transfers("ur5", 1)[0]
        cases.append(
            Case(
                "long",
                "ur5 transfer 0 in 3 s",
                make_problem(
                    ur5, q0, q_end, 3.0, dt=DT, integrator=integrator, **effort_bounds(ur5)
                ),
            )
        )
    return cases


def planar2r_urdf(s_m: float, s_l: float) -> str:
    """The 2R arm (links 0.5 and 0.4 m along z, 2 and 1.5 kg) with mass x s_m, length x s_l.

    Joints about y (a vertical plane, gravity -z), limits +-3 rad, efforts 30 and 10 N m;
    the links are homogeneous solid cylinders of radius 0.025 m along z, centre of mass at
    mid-link. Scaled: masses x s_m, lengths and offsets x s_l, inertias x s_m s_l^2,
    efforts x s_m s_l.
    """

    def link(name: str, mass: float, length: float) -> str:
        m, l, rad = mass * s_m, length * s_l, 0.025 * s_l
        ixx = m * (3.0 * rad**2 + l**2) / 12.0
        izz = m * rad**2 / 2.0
        return (
            f'  <link name="{name}"><inertial><origin xyz="0 0 {l / 2:.17g}"/>'
            f'<mass value="{m:.17g}"/><inertia ixx="{ixx:.17g}" ixy="0" ixz="0" '
            f'iyy="{ixx:.17g}" iyz="0" izz="{izz:.17g}"/></inertial></link>\n'
        )

    def joint(name: str, parent: str, child: str, z: float, effort: float) -> str:
        return (
            f'  <joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z * s_l:.17g}"/><axis xyz="0 1 0"/>'
            f'<limit lower="-3.0" upper="3.0" effort="{effort * s_m * s_l:.17g}" '
            f'velocity="{10.0 / math.sqrt(s_l):.17g}"/></joint>\n'
        )

    return (
        '<?xml version="1.0"?>\n<robot name="planar2r">\n  <link name="base"/>\n'
        + joint("shoulder", "base", "upper_arm", 0.0, 30.0)
        + link("upper_arm", 2.0, 0.5)
        + joint("elbow", "upper_arm", "forearm", 0.5, 10.0)
        + link("forearm", 1.5, 0.4)
        + f'  <joint name="tool_joint" type="fixed"><parent link="forearm"/><child link="tool"/>'
        f'<origin xyz="0 0 {0.4 * s_l:.17g}"/></joint>\n  <link name="tool"/>\n</robot>\n'
    )


def planar2r_cases(
    folder: Path, scales: Sequence[tuple[float, float]], integrator: str
) -> list[Case]:
    """Group 4: (0.3, 0.4) -> (0.8, -0.2) rad in 0.6 s, dt 10 ms, at each (s_m, s_l).

    Time scales by sqrt(s_l) (duration and dt; N = 60 always), torques and bounds by
    s_m s_l, so L scales by (s_m s_l)^2. The URDF bounds are the problem's bounds.
    """
    cases = []
    for s_m, s_l in scales:
        path = folder / f"planar2r_m{s_m:g}_l{s_l:g}.urdf"
        path.write_text(planar2r_urdf(s_m, s_l))
        r = load_robot(path)
        k = math.sqrt(s_l)
        p = make_problem(r, [0.3, 0.4], [0.8, -0.2], 0.6 * k, dt=DT * k, integrator=integrator)
        cases.append(Case("planar2r", f"s_m={s_m:g} s_l={s_l:g}", p, scale=(s_m, s_l)))
    return cases


def build_cases(
    groups: Sequence[str], quick: bool, integrator: str, folder: Path, held_out: bool = False
) -> list[Case]:
    """Every case of the selected groups, in GROUPS order.

    ``held_out``: only the example-robot-data arms, with their next TRANSFERS transfers
    (3-5 of the same seeds): cases the solver's constants were not chosen on.
    """
    n = 1 if quick else TRANSFERS
    cases: list[Case] = []
    for g in GROUPS:
        if g not in groups:
            continue
        if held_out:
            if g in ERD_ARMS:
                cases += erd_cases(g, 2 * TRANSFERS, integrator, first=TRANSFERS)
            continue
        if g in ERD_ARMS:
            cases += erd_cases(g, n, integrator)
        elif g == "cartesian":
            cases += cartesian_cases(integrator)
        elif g == "ma23":
            cases += ma23_cases(integrator)
        elif g == "long":
            cases += long_cases(integrator, quick)
        elif g == "planar2r":
            cases += planar2r_cases(folder, QUICK_SCALES if quick else SCALES, integrator)
    return cases


def with_velocity_limits(case: Case) -> Case:
    """The case with its robot's URDF velocity limits held at every knot."""
    return dataclasses.replace(case, problem=case.problem.with_(velocity_limits="urdf"))


def speed_bound(problem: ddp_pin.TransferProblem) -> tuple[int, float] | None:
    """The joint a velocity limit makes too slow for the transfer, and the least time it needs.

    Moving a joint by ``d`` at speeds ``<= v`` takes at least ``d / v``: when that exceeds the
    duration the transfer is infeasible whatever the torques. None when every joint can
    make it (or no velocity limit is held).
    """
    vmax = problem.velocity_limits
    if vmax is None:
        return None
    need = np.abs(problem.model.difference_q(problem.q0, problem.q_end)) / vmax
    i = int(np.argmax(need))
    return (i, float(need[i])) if need[i] > problem.duration else None


def print_too_slow(runs: Sequence[tuple[Case, Outcome]]) -> None:
    """The cases the velocity limits alone make infeasible (`speed_bound`); ddp-pin's verdict."""
    too_slow = [(c, o, b) for c, o in runs if (b := speed_bound(c.problem)) is not None]
    if not too_slow:
        return
    print()
    print(
        f"Infeasible by the velocity limits alone ({len(too_slow)}: a joint's move at its "
        "limit takes longer than the duration); ddp-pin's status:"
    )
    for case, ours, (i, t_min) in too_slow:
        joint = case.problem.robot.joint_names[i]
        print(f"  {case.group} {case.name}: joint {joint!r} needs >= {t_min:.3g} s; {ours.status}")
    told = sum(o.status == "infeasible" for _, o, _ in too_slow)
    print(f"  reported infeasible: {told}/{len(too_slow)}")


# --------------------------------------------------------------------------- solvers
def _accepts_max_iter() -> bool:
    params = inspect.signature(solve).parameters.values()
    return any(p.name == "max_iter" or p.kind is p.VAR_KEYWORD for p in params)


#: ``solve`` options of every ddp-pin solve of the run (``--position-space``)
SOLVE_OPTIONS: dict = {}
#: the iterations of a position-space phase that did not converge, in the solve's message
#: iterations a message reports that the result's log does not hold: a position-space
#: phase that did not converge, the fallback's tries that did not (`ddp_pin.solver`)
_PHASE_ITERATIONS = re.compile(
    r"position-space phase did not converge after (\d+) iterations"
    r"|and (\d+) position-space iterations from"
    r"|position-space solver did not converge either \((\d+) iterations"
)


def run_ddp_pin(problem: ddp_pin.TransferProblem, max_iter: int | None) -> Outcome:
    """ddp-pin's default solve (exact terminal state); any exception is an ``error`` outcome.

    Its iterations count a position-space phase's too (``--position-space``) and the
    position-space fallback's tries after an iteration limit, converged or not: those
    that converged are in the log, the others in the message.
    """
    kwargs = {"max_iter": max_iter} if max_iter is not None and _accepts_max_iter() else {}
    kwargs.update(SOLVE_OPTIONS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        try:
            res = solve(problem, **kwargs)
        except Exception as exc:  # a benchmark reports, it does not stop
            elapsed = time.perf_counter() - t0
            where = traceback.extract_tb(exc.__traceback__)[-1]
            text = (str(exc).splitlines() or [""])[0][:160]
            return Outcome(
                f"error ({type(exc).__name__})",
                0,
                elapsed,
                math.nan,
                math.nan,
                f"{text} (at {Path(where.filename).name}:{where.lineno})",
            )
        elapsed = time.perf_counter() - t0
    message = res.message
    if caught:
        message += f" [{len(caught)} {caught[0].category.__name__}: {caught[0].message}]"
    limit = getattr(ddp_pin.result, "DISCRETIZATION_ERROR_MAX", math.inf)
    unlogged = sum(int(n) for m in _PHASE_ITERATIONS.finditer(message) for n in m.groups() if n)
    return Outcome(
        res.status.value,
        len(res.iterations) + unlogged,
        elapsed,
        float(res.cost),
        float(res.terminal_error),
        message,
        bool(getattr(res, "discretization_error", 0.0) > limit),
    )


def gravity_guess(problem: ddp_pin.TransferProblem) -> np.ndarray:
    """Gravity compensation at q0, clipped to the bounds, at every step: shape (N, nv)."""
    model = problem.robot.model
    g = pin.computeGeneralizedGravity(model, model.createData(), problem.q0)
    return np.tile(np.clip(g, problem.u_min, problem.u_max), (problem.N, 1))


def default_start(problem: ddp_pin.TransferProblem) -> tuple[np.ndarray, np.ndarray, bool]:
    """ddp-pin's own default start (states, torques, gap-free?), for Crocoddyl to start from.

    `ddp_pin.start.initial_trajectory` (the quintic and its inverse dynamics; its states
    with clipped torques, gaps and all, where those leave the bounds); gravity
    compensation and its rollout on a ddp-pin without it.
    """
    start = getattr(getattr(ddp_pin, "start", None), "initial_trajectory", None)
    if start is None:
        us0 = gravity_guess(problem)
        return problem.model.rollout(problem.x0, us0), us0, True
    xs0, us0 = start(problem)
    rolled = problem.model.rollout(problem.x0, us0)
    gaps = np.abs(problem.model.state_differences(rolled, xs0)).max()
    return xs0, us0, bool(gaps <= 1e-9 * max(1.0, np.abs(xs0).max()))


class Crocoddyl:
    """Crocoddyl's BoxFDDP on a case, through compare_crocoddyl's identical problem."""

    def __init__(self, crocoddyl, compare, max_iter: int):
        self.crocoddyl, self.compare, self.max_iter = crocoddyl, compare, max_iter

    def run(self, problem: ddp_pin.TransferProblem) -> Outcome:
        shooting = self.compare.crocoddyl_problem(self.crocoddyl, problem, PENALTY)
        solver = self.crocoddyl.SolverBoxFDDP(shooting)
        xs0, us0, feasible = default_start(problem)
        init_xs, init_us = list(xs0), list(us0)
        t0 = time.perf_counter()
        ok = solver.solve(init_xs, init_us, self.max_iter, feasible)
        elapsed = time.perf_counter() - t0
        xs, us = np.array(solver.xs), np.array(solver.us)
        err = float(np.abs(problem.model.state_difference(problem.x_end, xs[-1])).max())
        return Outcome(
            "converged" if ok else "not converged", int(solver.iter), elapsed, problem.cost(us), err
        )


def load_crocoddyl(max_iter: int) -> tuple[Crocoddyl | None, str]:
    """(Crocoddyl runner, description) or (None, why not)."""
    sys.path.insert(0, str(BENCH_DIR))
    try:
        import compare_crocoddyl as compare
    except ImportError as exc:  # e.g. a ddp-pin without what compare_crocoddyl imports
        return None, f"benchmarks/compare_crocoddyl.py does not import ({exc})"
    try:
        crocoddyl = compare.import_crocoddyl()
    except compare.BenchmarkError as exc:
        return None, str(exc)
    return (
        Crocoddyl(crocoddyl, compare, max_iter),
        f"crocoddyl {crocoddyl.__version__} BoxFDDP, p = {PENALTY:g}, at most "
        f"{max_iter} iterations, one thread",
    )


# --------------------------------------------------------------------------- output
def _g(x: float) -> str:
    return "nan" if x is None or math.isnan(x) else f"{x:g}"


def case_line(case: Case, ours: Outcome, theirs: Outcome | None) -> str:
    line = (
        f"  {case.group:<9s} {case.name:<26s} {ours.status:<16s} it={ours.iterations:>4d} "
        f"t={ours.time:7.3f}s L={ours.cost:<14.8g} err={ours.terminal_error:8.2e}"
    )
    if theirs is not None:
        line += (
            f" | croc: it={theirs.iterations:>4d} t={theirs.time:7.3f}s "
            f"L={theirs.cost:<14.8g} err={theirs.terminal_error:8.2e}"
        )
    return line


def table(
    rows: list[tuple[str, list[tuple[Case, Outcome, Outcome | None]]]], with_croc: bool
) -> list[str]:
    head = f"{'group':<10s} {'cases':>5s} {'conv':>5s} {'unres':>5s} {'med_it':>6s} {'max_it':>6s}"
    head += f" {'time':>8s}"
    if with_croc:
        head += f" | {'croc<1e-3':>9s} {'med_it':>6s} {'max_it':>6s} {'time':>8s} {'ratio':>6s}"
    out = [head]
    for name, runs in rows:
        ours = [o for _, o, _ in runs]
        its = [o.iterations for o in ours]
        t = sum(o.time for o in ours)
        line = (
            f"{name:<10s} {len(runs):>5d} {sum(o.converged for o in ours):>5d} "
            f"{sum(o.converged and o.unresolved for o in ours):>5d} "
            f"{_g(statistics.median(its)):>6s} {max(its):>6d} {t:7.2f}s"
        )
        if with_croc:
            theirs = [c for _, _, c in runs if c is not None]
            cits = [c.iterations for c in theirs]
            ct = sum(c.time for c in theirs)
            line += (
                f" | {sum(c.reached for c in theirs):>9d} {_g(statistics.median(cits)):>6s} "
                f"{max(cits):>6d} {ct:7.2f}s {t / ct:6.2f}"
            )
        out.append(line)
    return out


def ddp_pin_revision() -> str:
    import subprocess

    where = Path(ddp_pin.__file__).resolve().parent.parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(where), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = "not a git checkout"
    return f"{where} ({rev})"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="ddp-pin's convergence on many arms, beside Crocoddyl's BoxFDDP",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="one random transfer per arm and duration, 3 scales of the 2R arm, one long horizon",
    )
    ap.add_argument(
        "--arms",
        nargs="+",
        choices=GROUPS,
        default=list(GROUPS),
        metavar="GROUP",
        help=f"groups to run (default all): {' '.join(GROUPS)}",
    )
    ap.add_argument(
        "--max-iter",
        type=int,
        default=None,
        help="passed to solve(problem, max_iter=...) (default: the solver's own) "
        f"and to Crocoddyl (default {CROCODDYL_MAX_ITER})",
    )
    ap.add_argument(
        "--integrator",
        default="semi-implicit",
        choices=ddp_pin.INTEGRATORS,
        help="ddp-pin's integrator; Crocoddyl runs only with semi-implicit",
    )
    ap.add_argument(
        "--held-out",
        action="store_true",
        help="the example-robot-data arms' transfers 3-5 instead of the suite (cases the "
        "solver's constants were not chosen on; docs/findings.md)",
    )
    ap.add_argument(
        "--velocity-limits",
        action="store_true",
        help="hold every robot's URDF velocity limits too (velocity_limits='urdf'); "
        "Crocoddyl, which has no state bounds, is then not run",
    )
    ap.add_argument(
        "--damping",
        action="store_true",
        help="the URDFs' joint damping in the dynamics (damping='urdf': Panda, Z1 and xArm7 "
        "have some); Crocoddyl, which leaves it out, is then not run",
    )
    ap.add_argument(
        "--position-space",
        action="store_true",
        help="solve with position_space=True (the experimental position-space phase first; "
        "its iterations are counted with the box DDP's)",
    )
    ap.add_argument("--no-crocoddyl", action="store_true", help="run ddp-pin only")
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per case")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    croc, croc_note = None, "not run (--no-crocoddyl)"
    if args.position_space:
        SOLVE_OPTIONS["position_space"] = True
    if not args.no_crocoddyl:
        if args.integrator != "semi-implicit":
            croc_note = (
                f"not run: Crocoddyl integrates by semi-implicit Euler, ddp-pin by "
                f"{args.integrator}"
            )
        elif args.velocity_limits:
            croc_note = "not run: its BoxFDDP has no state bounds (--velocity-limits)"
        elif args.damping:
            croc_note = "not run: its dynamics leave joint damping out (--damping)"
        else:
            croc, croc_note = load_crocoddyl(args.max_iter or CROCODDYL_MAX_ITER)
    with tempfile.TemporaryDirectory(prefix="ddp_pin_arms_") as tmp:
        try:
            cases = build_cases(args.arms, args.quick, args.integrator, Path(tmp), args.held_out)
            if args.velocity_limits:
                cases = [with_velocity_limits(c) for c in cases]
            if args.damping:
                cases = [
                    dataclasses.replace(c, problem=c.problem.with_(damping="urdf")) for c in cases
                ]
            worst = None
            if croc is not None:
                worst = croc.compare.check_same_dynamics(croc.crocoddyl, [c.problem for c in cases])
        except (BenchmarkError, ddp_pin.DdpPinError) as exc:
            print(f"arms: refusing to run: {exc}", file=sys.stderr)
            return 2
        except Exception as exc:
            if croc is not None and isinstance(exc, croc.compare.BenchmarkError):
                print(f"arms: refusing to run: {exc}", file=sys.stderr)
                return 2
            raise
        return run_suite(args, cases, croc, croc_note, worst)


def run_suite(
    args: argparse.Namespace,
    cases: list[Case],
    croc: Crocoddyl | None,
    croc_note: str,
    worst: float | None,
) -> int:
    # The first solve in a process compiles (or loads) ddp-pin's numba kernels: not timed.
    t0 = time.perf_counter()
    warm = make_problem(
        robot("cartesian"), [0.1] * 3, [0.2] * 3, 0.04, dt=DT, integrator=args.integrator
    )
    warm_out = run_ddp_pin(warm, 3)
    # that one ends in one iteration (infeasible): a converging solve compiles the rest
    full = make_problem(robot("ma23"), [0.1] * 3, [0.3] * 3, 0.2, dt=DT, integrator=args.integrator)
    for p in (full, full.with_(velocity_limits="urdf")) if args.velocity_limits else (full,):
        run_ddp_pin(p, None)
    # the position-space solver's kernels are their own (the fallback's: 88 s to compile
    # on a new install, which session 19's figures did not time only by a warm cache)
    solve(full, SolverOptions(position_space=True))
    warm_up = time.perf_counter() - t0
    print(
        f"ddp-pin {ddp_pin.__version__} from {ddp_pin_revision()}; pin {pin.__version__}, "
        f"numpy {np.__version__}; integrator {args.integrator}; max_iter "
        f"{args.max_iter if args.max_iter is not None else 'solver default'}; "
        f"velocity limits {'held (URDF)' if args.velocity_limits else 'not held'}; "
        f"joint damping {'the URDF' if args.damping else 'none'}; "
        f"position-space phase {'on' if args.position_space else 'off'}; "
        f"untimed warm-up {warm_up:.2f} s"
    )
    if warm_out.status.startswith("error"):
        print(f"ddp-pin's warm-up solve failed: {warm_out.status}: {warm_out.message}")
    print(f"Crocoddyl: {croc_note}")
    if worst is not None:
        print(
            f"xnext check passed on every robot of the suite: Crocoddyl's step equals "
            f"ddp-pin's, max relative difference {worst:.2e}"
        )
    print(
        f"{len(cases)} cases; time = wall time of the solve call; "
        f"Crocoddyl reaches the goal when max|x_N - x_end| <= {GOAL_TOL:g}"
    )
    sys.stdout.flush()

    results: dict[str, list[tuple[Case, Outcome, Outcome | None]]] = {}
    for group in GROUPS:
        todo = [c for c in cases if c.group == group]
        if not todo:
            continue
        runs = results.setdefault(group, [])
        t_group = time.perf_counter()
        for case in todo:
            ours = run_ddp_pin(case.problem, args.max_iter)
            theirs = croc.run(case.problem) if croc is not None else None
            runs.append((case, ours, theirs))
            if args.verbose:
                print(case_line(case, ours, theirs), flush=True)
        if not args.verbose:
            ok = sum(o.converged for _, o, _ in runs)
            print(
                f"  {group}: {ok}/{len(runs)} converged ({time.perf_counter() - t_group:.1f} s)",
                flush=True,
            )

    print()
    print(
        "Per group: ddp-pin converged cases, iterations, total solve time"
        + (
            "; Crocoddyl BoxFDDP within 1e-3 of the goal, iterations, time, "
            "ratio = ddp-pin time / Crocoddyl time"
            if croc is not None
            else ""
        )
    )
    for line in table(list(results.items()), croc is not None):
        print(line)

    scaled = results.get("planar2r", [])
    if scaled:
        print()
        print(
            "Planar 2R arm in other units: normalised cost L / (s_m s_l)^2 "
            "(the same problem at every scale)"
        )
        norms, croc_norms = [], []
        for case, ours, theirs in scaled:
            s_m, s_l = case.scale
            n = ours.cost / (s_m * s_l) ** 2
            norms.append(n)
            line = (
                f"  s_m={s_m:<6g} s_l={s_l:<5g}: {n:14.8g}  ({ours.status}, "
                f"{ours.iterations} it, err {ours.terminal_error:.2e})"
            )
            if theirs is not None:
                cn = theirs.cost / (s_m * s_l) ** 2
                croc_norms.append(cn)
                line += f"  crocoddyl {cn:14.8g} (err {theirs.terminal_error:.2e})"
            print(line)
        for label, vals in (("ddp-pin", norms), ("crocoddyl", croc_norms)):
            vals = [v for v in vals if np.isfinite(v)]
            if len(vals) > 1:
                print(f"  {label}: max/min - 1 = {max(vals) / min(vals) - 1:.2e}")

    references = REFERENCES.get(args.integrator, {})
    refs = [
        (c, o, t)
        for runs in results.values()
        for c, o, t in runs
        if (c.group, c.name) in references
    ]
    if refs:
        print()
        print(f"Bundled arms: L against the reference minimum (integrator {args.integrator})")
        for case, ours, theirs in refs:
            ref = references[case.group, case.name]
            line = (
                f"  {case.group:<9s} {case.name:<26s} L = {ours.cost:14.8g} "
                f"(reference {ref:.9g}, {ours.cost / ref - 1:+.2e}; {ours.status})"
            )
            if theirs is not None:
                line += f"  crocoddyl L = {theirs.cost:.8g}, err {theirs.terminal_error:.1e}"
            print(line)

    everything = [r for runs in results.values() for r in runs]
    failed = [(c, o) for c, o, _ in everything if not o.converged]
    if failed:
        print()
        print(f"Not converged ({len(failed)}):")
        for case, ours in failed:
            print(
                f"  {case.group} {case.name}: {ours.status}, {ours.iterations} it, "
                f"err {ours.terminal_error:.2e}, L {ours.cost:.6g}: {ours.message}"
            )
    if croc is not None:
        missed = [(c, t) for c, _, t in everything if not t.reached]
        if missed:
            print()
            print(f"Crocoddyl not within {GOAL_TOL:g} of the goal ({len(missed)}):")
            for case, theirs in missed:
                print(
                    f"  {case.group} {case.name}: {theirs.status}, {theirs.iterations} it, "
                    f"err {theirs.terminal_error:.2e}, L {theirs.cost:.6g}"
                )

    print_too_slow([(c, o) for c, o, _ in everything])
    its = [o.iterations for _, o, _ in everything]
    conv = sum(o.converged for _, o, _ in everything)
    ratio = math.nan
    if croc is not None:
        ratio = sum(o.time for _, o, _ in everything) / sum(t.time for _, _, t in everything)
    erd = [o for c, o, _ in everything if c.group in ERD_ARMS]
    print()
    if erd:
        print(
            f"example-robot-data random transfers: ddp-pin converged "
            f"{sum(o.converged for o in erd)}/{len(erd)}"
        )
    print(
        f"arms: converged={conv}/{len(everything)} median_it={_g(statistics.median(its))} "
        f"max_it={max(its)} time_vs_crocoddyl={ratio:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
