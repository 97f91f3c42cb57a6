"""Benchmark ddp-pin against Crocoddyl (and SciPy's SLSQP) on identical transfers.

Issue 7. Run ``python benchmarks/compare_crocoddyl.py [--quick]`` in an environment with
the ``bench`` extra (Crocoddyl 3.2.1 with pin 4.0.0: a mismatched pair computes wrong
dynamics without any error, docs/findings.md#crocoddyl-and-pinocchio). What it prints and
how to read it: docs/benchmarks.md#compare_crocoddylpy.

What is compared, and how the two problems are made the same:

- The same Pinocchio model: both sides use ``ddp_pin.load_robot(...).model`` (same URDF,
  same locked joints), and ddp-pin's ``semi-implicit`` integrator, which is Crocoddyl's
  ``IntegratedActionModelEuler`` (``v+ = v + T a``, ``q+ = q (+) T v+``). Before timing
  anything the script checks, on random states and torques of every robot, that
  Crocoddyl's ``xnext`` equals ``DiscreteModel.step`` to 1e-10, and refuses to run
  otherwise.
- The same cost. Crocoddyl multiplies running costs by T, so its control residual gets the
  weight ``1/T``: ``T * (1/T) * 1/2 |u|^2 = 1/2 |u|^2``, ddp-pin's ``L(u)`` (R = I). The
  terminal penalty is the paper's ``p |x_N - x_end|^2``: Crocoddyl's state residual with
  weight ``2p`` on the (unscaled) terminal node, and in ddp-pin the default solver (box
  DDP, not the paper's method) with ``SolverOptions(terminal="penalty", penalty=p)``; for a
  ddp-pin without that option, ``mu0 = mu_max = 2p, terminal_tol = inf`` gives the same
  merit ``L + mu/2 |e|^2`` with the multiplier left at 0. The script also checks that
  Crocoddyl's total cost equals ``L + p |e|^2`` on the initial trajectory.
- The same torque box (``u_lb``, ``u_ub`` of the running models), the same initial guess
  for the penalty solves (gravity compensation at q0 and its rollout, passed to ddp-pin as
  ``initial_guess``: its default start, the quintic, converges the Cartesian cases in 2-4
  iterations, where a solve's setup weighs on the time per iteration), one thread for
  Crocoddyl (``ShootingProblem.nthreads = 1``, ``OMP_NUM_THREADS=1``) and for numpy's
  BLAS. ddp-pin's exact-terminal solve (Y) is its default solve, from its default start;
  the table beside Y also times BoxFDDP from that same start (the quintic), and prints
  the exact solve's ratio against it (not part of Y).

Timings are medians of repeated solves in this one process, the solvers of a case taken in
turn (and the scaling series as one group) so that they share whatever else loads the
machine; ddp-pin's first solve, which compiles or loads its numba kernels, is not timed.
Time per iteration is the solve time over the iterations the solver reports (each with its
backward pass and all its line-search rollouts, for both; ``ls/it`` counts the rollouts).
ddp-pin's paper method is a different algorithm (frozen ``E``, multipliers on the
bounds) and is not timed here. SLSQP is given the exact terminal state as an equality
constraint with exact sensitivities, the bounds, and at most as many iterations.

The last line printed is ``ratios: per_iteration=X per_iteration_rk4=V hard_vs_penalty=Y
scaling_1000_100=Z threads_2=W``:

- X: median over the named cases (Cartesian small and large, MA23, UR5, Panda; with
  ``--held-out``, one transfer on each of UR3, UR10, Kinova, Z1 and xArm7 instead) of
  ddp-pin's time per iteration over the faster of Crocoddyl's BoxDDP and BoxFDDP, both
  Gauss-Newton (ddp-pin with ``second_order=False``);
- V: the same with RK4 on both sides (ddp-pin's ``rk4``, Crocoddyl's
  ``IntegratedActionModelRK`` with ``RKType.four``, checked equal to 1e-10 on random
  states like Euler);
- Y: ddp-pin's default solve (exact terminal state, Newton steps) over the faster
  Crocoddyl solve of the penalty problem with p = 1e8, the worst over all the cases
  (UR5 and Panda included; the median is printed above it);
- Z: ddp-pin's time per iteration at N = 1000 over N = 100, on the scaling series: the
  Cartesian small transfer in a fixed 0.4 s with T = 0.4 s / N shrinking (the same
  physical problem sampled finer, so the bound stays active and the work per knot stays
  the same; a growing duration at fixed T would make the problem easier as N grows).
  Every N runs the same number of iterations, the fewest any of them needs to converge
  (N = 1000 converges in 2, N = 100 in 5): the solve's setup and result, divided by its
  iterations, would otherwise weigh 2.5 times more on N = 1000's time per iteration;
- W: two independent ddp-pin solves (UR5 N = 100, penalty) in two Python threads over the
  same two in sequence (0.5: perfect use of two cores; the kernels release the GIL), in
  a fresh process (this one's heap of results would make the garbage collector's
  pauses, GIL held, part of the figure).

Before it, a memory line: peak RSS per knot of ddp-pin's and Crocoddyl's solves (fresh
processes at two horizons, the difference over the difference of N).
"""

from __future__ import annotations

import os

# One thread everywhere, before numpy or Crocoddyl start their pools.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import ddp_pin  # noqa: E402
from ddp_pin.dynamics import DiscreteModel  # noqa: E402
from ddp_pin.problem import TransferProblem, make_problem  # noqa: E402
from ddp_pin.solver import SolverOptions, solve  # noqa: E402
from ddp_pin.start import initial_torques, initial_trajectory  # noqa: E402

#: The pair that computes right (docs/findings.md#crocoddyl-and-pinocchio); anything else
#: is refused unless --force.
CROCODDYL_VERSION = "3.2.1"
PIN_VERSION = "4.0.0"
INSTALL_HINT = (
    "install the matching pair: pip install 'crocoddyl==3.2.1' 'pin==4.0.0' "
    "(or ddp-pin's `bench` extra)"
)
XNEXT_TOL = 1e-10
PENALTY = 1e8
MAX_ITER = 500
PANDA_ARM = tuple(f"panda_joint{i}" for i in range(1, 8))


class BenchmarkError(RuntimeError):
    """The benchmark cannot run fairly (missing or mismatched Crocoddyl, differing dynamics)."""


# --------------------------------------------------------------------------- cases
@dataclasses.dataclass(frozen=True)
class Case:
    """A named transfer of the benchmark."""

    name: str
    problem: TransferProblem
    named: bool = True  # counts in X (the scaling series does not)


_ROBOTS: dict[str, ddp_pin.Robot] = {}


def robot(name: str) -> ddp_pin.Robot:
    if name not in _ROBOTS:
        joints = PANDA_ARM if name == "panda" else None
        _ROBOTS[name] = ddp_pin.load_robot(name, joints=joints)
    return _ROBOTS[name]


def cartesian_small(N: int = 40, integrator: str = "semi-implicit") -> TransferProblem:
    """0.1 -> 0.5 m on every axis in 0.4 s, |u| <= 100 N; T = 0.4 s / N (10 ms at N = 40)."""
    return make_problem(
        robot("cartesian"),
        [0.1] * 3,
        [0.5] * 3,
        0.4,
        dt=0.4 / N,
        u_min=-100.0,
        u_max=100.0,
        integrator=integrator,
    )


def named_cases(integrator: str = "semi-implicit") -> list[Case]:
    """The named cases, with ``semi-implicit`` Euler (Crocoddyl's Euler) or ``rk4``."""
    si = {"integrator": integrator}
    ur5 = robot("ur5")
    q_ur5 = ur5.neutral()
    panda = robot("panda")
    # A comfortable Panda pose inside its limits (its neutral q = 0 violates joint 4's).
    q_panda = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    return [
        Case("cartesian small", cartesian_small(40, integrator)),
        Case(
            "cartesian large",
            make_problem(
                robot("cartesian"),
                [0.1] * 3,
                [1.0] * 3,
                0.8,
                dt=0.01,
                u_min=-75.0,
                u_max=75.0,
                **si,
            ),
        ),
        Case("ma23", make_problem(robot("ma23"), [0.1] * 3, [0.5] * 3, 0.4, dt=0.01, **si)),
        Case("ur5 N=100", make_problem(ur5, q_ur5 + 0.1, q_ur5 + 0.5, 1.0, dt=0.01, **si)),
        Case("panda N=100", make_problem(panda, q_panda, q_panda + 0.4, 1.0, dt=0.01, **si)),
    ]


#: ``--held-out``: arms the named cases do not contain, one transfer each, so that the
#: ratios, easy to tune to five cases, are checked on others (issue 14)
HELD_OUT_ARMS = ("ur3", "ur10", "kinova", "z1", "xarm7")
HELD_OUT_MOVE = 0.3  # [rad] per joint


def held_out_cases(integrator: str = "semi-implicit") -> list[Case]:
    """One transfer per arm of HELD_OUT_ARMS, chosen without looking at any solve.

    Every joint starts in the middle of its range (a joint of a full turn or more, or a
    continuous one, at 0) and moves by HELD_OUT_MOVE in 1 s, dt = 10 ms, within its URDF
    effort limits.
    """
    cases = []
    for name in HELD_OUT_ARMS:
        r = robot(name)
        model = r.model
        q0 = pin.neutral(model)
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            lo, hi = r.lower_limit[j.idx_q], r.upper_limit[j.idx_q]
            if j.nq == 1 and np.isfinite(lo) and np.isfinite(hi) and hi - lo < 2 * np.pi:
                q0[j.idx_q] = 0.5 * (lo + hi)
        q_end = pin.integrate(model, q0, np.full(model.nv, HELD_OUT_MOVE))
        problem = make_problem(r, q0, q_end, 1.0, dt=0.01, integrator=integrator)
        cases.append(Case(f"{name} N=100", problem))
    return cases


def scaling_cases(Ns: Sequence[int]) -> list[Case]:
    return [Case(f"cartesian small N={N}", cartesian_small(N), named=False) for N in Ns]


# --------------------------------------------------------------------------- Crocoddyl
def import_crocoddyl(force: bool = False):
    """Import Crocoddyl and Pinocchio and check that they are the pair that computes right."""
    try:
        import crocoddyl
    except ImportError as exc:
        raise BenchmarkError(f"Crocoddyl is not installed ({exc}); {INSTALL_HINT}") from None
    import pinocchio as pin

    versions = (crocoddyl.__version__, pin.__version__)
    if versions != (CROCODDYL_VERSION, PIN_VERSION) and not force:
        raise BenchmarkError(
            f"crocoddyl {versions[0]} with pin {versions[1]}: only crocoddyl "
            f"{CROCODDYL_VERSION} with pin {PIN_VERSION} is known to compute the same "
            f"dynamics as Pinocchio (REFERENCE.md 2); {INSTALL_HINT}, or pass --force to "
            "rely on the xnext check alone"
        )
    return crocoddyl


def crocoddyl_problem(crocoddyl, problem: TransferProblem, penalty: float):
    """Crocoddyl's shooting problem for ``min 1/2 sum |u|^2 + p |x_N - x_end|^2``, box on u."""
    model, dt, nv = problem.robot.model, problem.dt, problem.robot.nv
    if not np.allclose(problem.R, np.eye(nv)):
        raise BenchmarkError("the benchmark's Crocoddyl problem assumes R = I")
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    running_costs = crocoddyl.CostModelSum(state, nv)
    control = crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelControl(state, nv))
    # Crocoddyl integrates the running cost: dt * (1/dt) * 1/2 |u|^2 = ddp-pin's 1/2 |u|^2.
    running_costs.addCost("energy", control, 1.0 / dt)
    terminal_costs = crocoddyl.CostModelSum(state, nv)
    goal = crocoddyl.CostModelResidual(
        state, crocoddyl.ResidualModelState(state, problem.x_end, nv)
    )
    # weight w gives w/2 |e|^2: w = 2p is the paper's p |e|^2 (not scaled by dt).
    terminal_costs.addCost("goal", goal, 2.0 * penalty)
    limits = path_bounds_cost(crocoddyl, state, problem)
    if limits is not None:
        # ddp-pin holds the path bounds exactly; Crocoddyl gets them as the same penalty
        # p |excess|^2 at every knot (running costs are integrated: weight 2p / dt)
        running_costs.addCost("limits", limits, 2.0 * penalty / dt)
        terminal_costs.addCost("limits", limits, 2.0 * penalty)
    running_dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, running_costs)
    running_dam.u_lb = problem.u_min.copy()
    running_dam.u_ub = problem.u_max.copy()
    terminal_dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
        state, actuation, terminal_costs
    )
    running = integrated_model(crocoddyl, running_dam, dt, problem.integrator)
    terminal = crocoddyl.IntegratedActionModelEuler(terminal_dam, 0.0)  # no dynamics
    shooting = crocoddyl.ShootingProblem(problem.x0, [running] * problem.N, terminal)
    shooting.nthreads = 1
    return shooting


def integrated_model(crocoddyl, dam, dt: float, integrator: str):
    """Crocoddyl's model of ddp-pin's integrator: ``semi-implicit`` is its Euler, ``rk4`` its
    ``IntegratedActionModelRK`` with ``RKType.four`` (stages ``q (+) c T v``, ``v + c T a``,
    the torque held, the running cost integrated with weights summing to 1)."""
    if integrator == "semi-implicit":
        return crocoddyl.IntegratedActionModelEuler(dam, dt)
    if integrator == "rk4":
        return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, dt)
    raise BenchmarkError(f"Crocoddyl has no model of ddp-pin's {integrator!r} integrator")


def path_bounds_cost(crocoddyl, state, problem: TransferProblem):
    """The problem's path bounds (position limits, velocity limits) as a quadratic barrier
    on ``x (-) x_ref``, x_ref = (neutral q, 0); None when the problem has none."""
    b = problem.path_bounds
    if b.it.size == 0:
        return None
    model = problem.robot.model
    x_ref = np.concatenate([pin.neutral(model), np.zeros(model.nv)])
    ref = x_ref[b.ix]
    lb, ub = np.full(state.ndx, -1e10), np.full(state.ndx, 1e10)
    lb[b.it], ub[b.it] = b.lower - ref, b.upper - ref
    activation = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub))
    residual = crocoddyl.ResidualModelState(state, x_ref, problem.robot.nv)
    return crocoddyl.CostModelResidual(state, activation, residual)


def check_same_dynamics(
    crocoddyl, problems: Sequence[TransferProblem], samples: int = 20, seed: int = 0
) -> float:
    """Max |xnext_crocoddyl - step_ddp_pin| over random states and torques; raise if > tol."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    seen = set()
    for p in problems:
        damping = getattr(p, "damping", None)
        key = (p.robot.name, p.robot.joint_names, p.dt, p.integrator, damping is None)
        key += () if damping is None else tuple(damping)
        if key in seen:
            continue
        seen.add(key)
        m = p.robot.model
        state = crocoddyl.StateMultibody(m)
        actuation = crocoddyl.ActuationModelFull(state)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            state, actuation, crocoddyl.CostModelSum(state, m.nv)
        )
        iam = integrated_model(crocoddyl, dam, p.dt, p.integrator)
        data = iam.createData()
        dm = p.model.copy()  # the problem's own step (its damping too, which Crocoddyl lacks)
        lo, hi = p.robot.lower_limit, p.robot.upper_limit
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        for _ in range(samples):
            x = np.concatenate([rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, m.nv)])
            u = rng.uniform(p.u_min, p.u_max)
            iam.calc(data, x, u)
            ours = dm.step(x, u)
            diff = float(np.abs(np.asarray(data.xnext) - ours).max())
            scale = 1.0 + float(np.abs(ours).max())
            worst = max(worst, diff / scale)
            if diff > XNEXT_TOL * scale:
                raise BenchmarkError(
                    f"Crocoddyl's next state differs from ddp-pin's on {p.robot.name!r} "
                    f"(dt = {p.dt:g} s) by {diff:.3g} at x = {np.round(x, 4).tolist()}, "
                    f"u = {np.round(u, 3).tolist()} (tolerance {XNEXT_TOL:g}): the two do not "
                    f"simulate the same robot, so timing them means nothing. crocoddyl "
                    f"{crocoddyl.__version__} with pin "
                    f"{__import__('pinocchio').__version__}; {INSTALL_HINT}"
                )
    return worst


def check_same_cost(
    shooting, problem: TransferProblem, xs: np.ndarray, us: np.ndarray, penalty: float
) -> None:
    """Crocoddyl's total cost of (xs, us) must be ddp-pin's ``L + p |e|^2``."""
    croc = shooting.calc(list(xs), list(us))
    e = problem.model.state_difference(problem.x_end, xs[-1])
    ours = problem.cost(us) + penalty * float(e @ e)
    if abs(croc - ours) > 1e-10 * (1.0 + abs(ours)):
        raise BenchmarkError(
            f"{problem.robot.name}: Crocoddyl's cost {croc!r} differs from ddp-pin's {ours!r}: "
            "the two problems are not the same"
        )


# --------------------------------------------------------------------------- runs
@dataclasses.dataclass
class Run:
    """One solver on one case: median time over the repeats and the last solution."""

    solver: str
    time: float  # median wall time [s]
    iterations: int
    cost: float  # L(u) = 1/2 sum |u|^2 (without the penalty)
    terminal_error: float  # max |x_N - x_end|
    note: str = ""
    times: list[float] = dataclasses.field(default_factory=list)
    trials: float = float("nan")  # line-search rollouts per iteration (mean)

    @property
    def per_iteration(self) -> float:
        return self.time / max(self.iterations, 1)


@dataclasses.dataclass(frozen=True)
class Settings:
    """How much to repeat: at most ``repeats`` solves, fewer once ``budget`` [s] is spent."""

    repeats: int
    budget: float
    max_iter: int
    penalty: float


Runner = tuple[str, Callable[[], tuple]]


def time_interleaved(runners: Sequence[Runner], settings: Settings) -> list[Run]:
    """Time solvers in turn (A, B, C, A, B, C, ...), so that they share the machine's load.

    Each runner is (label, fn) with fn returning (iterations, cost, terminal error, note
    [, trials]). A runner is repeated ``settings.repeats`` times at most, and no more once
    its own solves took ``settings.budget`` seconds.
    """
    times: list[list[float]] = [[] for _ in runners]
    outs: list = [None] * len(runners)
    for _ in range(settings.repeats):
        active = [i for i, t in enumerate(times) if sum(t) < settings.budget]
        if not active:
            break
        for i in active:
            t0 = time.perf_counter()
            outs[i] = runners[i][1]()
            times[i].append(time.perf_counter() - t0)
    runs = []
    for (label, _), out, t in zip(runners, outs, times, strict=True):
        iters, cost, err, note, *rest = out
        run = Run(label, statistics.median(t), iters, cost, err, note, t)
        if rest:
            run.trials = rest[0]
        runs.append(run)
    return runs


def ddp_pin_trials(history) -> float:
    """Mean rollouts per iteration of ddp-pin's line search (a = 1, 1/2, ... min_step).

    A failed search tries every step down to ``SolverOptions.min_step`` (2^-10: 11 trials);
    the first, gapped iterations count one (they may try two or three at a = 1).
    """
    if not history:
        return float("nan")
    n_fail = round(np.log2(1.0 / SolverOptions().min_step)) + 1  # a failed search
    counts = [1 + round(np.log2(1.0 / r.rho)) if r.rho > 0 else n_fail for r in history]
    return float(np.mean(counts))


def penalty_options(penalty: float, max_iter: int = MAX_ITER) -> SolverOptions:
    """ddp-pin's default solver on the pure penalty problem ``L + p |x_N - x_end|^2``.

    Gauss-Newton (``second_order=False``), as Crocoddyl's BoxDDP and BoxFDDP are: the time
    per iteration compares one algorithm in two implementations. The default solve
    (``hard``) keeps its Newton steps, whose cost counts in ``hard_vs_penalty``.
    """
    return SolverOptions(terminal="penalty", penalty=penalty, max_iter=max_iter, second_order=False)


def ddp_pin_revision() -> str:
    """Where ddp-pin is imported from, with its git commit when it is a checkout."""
    import subprocess
    from pathlib import Path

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


def ddp_pin_runner(
    problem: TransferProblem,
    settings: Settings,
    hard: bool,
    max_iter: int | None = None,
    initial_guess: np.ndarray | None = None,
) -> Runner:
    """ddp-pin's default solver: exact terminal state (hard), or the pure penalty.

    ``max_iter`` overrides ``settings.max_iter`` (the scaling series runs every N for the
    same number of iterations); ``initial_guess`` (torques) replaces the default start
    (the penalty solves timed against Crocoddyl start from Crocoddyl's guess).
    """
    max_iter = settings.max_iter if max_iter is None else max_iter
    if hard:
        opts, label = SolverOptions(max_iter=max_iter), "ddp-pin hard"
    else:
        opts, label = penalty_options(settings.penalty, max_iter), "ddp-pin"

    def once():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = solve(problem, opts, initial_guess=initial_guess)
        return (
            len(res.iterations),
            res.cost,
            res.terminal_error,
            res.status.value + _warned(caught),
            ddp_pin_trials(res.iterations),
        )

    return label, once


class CrocoddylRunner:
    """Crocoddyl's BoxFDDP or BoxDDP from gravity compensation at q0 and its rollout.

    ``default_start``: from ddp-pin's default start instead (`initial_trajectory`, the
    quintic and its inverse dynamics, gaps and all where its torques leave the bounds).
    """

    def __init__(
        self,
        crocoddyl,
        kind: str,
        problem: TransferProblem,
        shooting,
        settings: Settings,
        default_start: bool = False,
    ):
        self.crocoddyl, self.kind, self.problem = crocoddyl, kind, problem
        self.settings = settings
        self.solver = getattr(crocoddyl, f"Solver{kind}")(shooting)
        if default_start:
            xs0, us0 = initial_trajectory(problem)
            rolled = problem.model.rollout(problem.x0, us0)
            self.feasible = bool(np.abs(problem.model.state_differences(rolled, xs0)).max() < 1e-9)
        else:
            us0 = initial_torques(problem)
            xs0 = problem.model.rollout(problem.x0, us0)
            self.feasible = True
        self.init_xs, self.init_us = list(xs0), list(us0)

    def __call__(self):
        p, s = self.problem, self.solver
        ok = s.solve(self.init_xs, self.init_us, self.settings.max_iter, self.feasible)
        us, xs = np.array(s.us), np.array(s.xs)
        err = float(np.abs(p.model.state_difference(p.x_end, xs[-1])).max())
        return s.iter, p.cost(us), err, "converged" if ok else "not converged"

    def trials(self) -> float:
        """Line-search rollouts per iteration, from one more (untimed) solve with a callback."""
        alphas = np.asarray(self.solver.alphas)

        class StepLog(self.crocoddyl.CallbackAbstract):
            def __init__(self):
                super().__init__()
                self.steps = []

            def __call__(self, s):
                self.steps.append(s.stepLength)

        log = StepLog()
        self.solver.setCallbacks([log])
        self.solver.solve(self.init_xs, self.init_us, self.settings.max_iter, self.feasible)
        self.solver.setCallbacks([])
        if not log.steps:
            return float("nan")
        return float(np.mean([1 + int(np.argmin(np.abs(alphas - a))) for a in log.steps]))


def slsqp_solve(problem: TransferProblem, max_iter: int = 500):
    """SLSQP on the torques, x_N = x_end as an equality with exact sensitivities.

    ``d x_N / d u_k = Fx_{N-1} ... Fx_{k+1} Fu_k`` from one rollout of the DiscreteModel
    Jacobians per torque sequence (cached between the constraint and its Jacobian).
    """
    from scipy.optimize import Bounds
    from scipy.optimize import minimize as _minimize

    dm, N, nv = problem.model, problem.N, problem.robot.nv
    if not dm.euclidean:
        raise BenchmarkError("the SLSQP baseline assumes q (+) dq = q + dq")
    ndx = dm.ndx
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
    xs = np.empty((N + 1, dm.nx))
    cache: dict = {}

    def rollout(z):
        key = z.tobytes()
        if cache.get("key") != key:
            us = z.reshape(N, nv)
            xs[0] = problem.x0
            for k in range(N):
                dm.derivatives(xs[k], us[k], Fx[k], Fu[k], xnext=xs[k + 1])
            J = np.empty((ndx, N * nv))
            P = np.eye(ndx)
            for k in range(N - 1, -1, -1):
                J[:, k * nv : (k + 1) * nv] = P @ Fu[k]
                P = P @ Fx[k]
            cache.update(key=key, e=xs[-1] - problem.x_end, J=J)
        return cache

    R = problem.R
    z0 = initial_torques(problem).ravel()
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        res = _minimize(
            lambda z: problem.cost(z.reshape(N, nv)),
            z0,
            jac=lambda z: (z.reshape(N, nv) @ R.T).ravel(),
            method="SLSQP",
            bounds=Bounds(np.tile(problem.u_min, N), np.tile(problem.u_max, N)),
            constraints=[
                {"type": "eq", "fun": lambda z: rollout(z)["e"], "jac": lambda z: rollout(z)["J"]}
            ],
            options={"maxiter": max_iter, "ftol": 1e-14},
        )
    us = res.x.reshape(N, nv)
    xN = dm.rollout(problem.x0, us)[-1]
    err = float(np.abs(dm.state_difference(problem.x_end, xN)).max())
    status = "converged" if res.success else res.message
    return res.nit, problem.cost(us), err, status + _warned(caught)


def _warned(caught: list) -> str:
    """``; 3 RuntimeWarning (overflow ...)`` for the status column, or nothing."""
    if not caught:
        return ""
    first = str(caught[0].message).split(" encountered")[0]
    return f"; {len(caught)} {caught[0].category.__name__} ({first} ...)"


# --------------------------------------------------------------------------- output
def fmt_row(case: str, N: int, nv: int, run: Run, ratio: float | None) -> str:
    r = "" if ratio is None else f"{ratio:8.2f}"
    t = "" if np.isnan(run.trials) else f"{run.trials:5.1f}"
    return (
        f"{case:<22s} {N:>5d} {nv:>2d} {run.solver:<12s} {run.time * 1e3:>10.2f} "
        f"{len(run.times):>2d} {run.iterations:>5d} {t:>5s} {run.per_iteration * 1e3:>9.3f} "
        f"{run.cost:>16.6f} {run.terminal_error:>10.3e} {r:>8s}  {run.note}"
    )


HEADER = (
    f"{'case':<22s} {'N':>5s} {'nv':>2s} {'solver':<12s} {'time [ms]':>10s} {'n':>2s} "
    f"{'iters':>5s} {'ls/it':>5s} {'ms/iter':>9s} {'L(u)':>16s} {'|x_N-x_end|':>10s} "
    f"{'ratio':>8s}  status"
)
LEGEND = (
    "time: median of n solves; ls/it: line-search rollouts per iteration; "
    "L(u) = 1/2 sum|u|^2 without the penalty"
)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="ddp-pin against Crocoddyl (BoxDDP, BoxFDDP) and SciPy SLSQP",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="3 repeats, 60 iterations at most, scaling N = 40, 100, 1000 and "
        "SLSQP on the small cases only (a few minutes on 2 cores)",
    )
    ap.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="solves per timing at most (default 3 with --quick, 7 otherwise)",
    )
    ap.add_argument(
        "--budget",
        type=float,
        default=None,
        help="seconds per timing after which no more repeats start "
        "(default 10 with --quick, 60 otherwise)",
    )
    ap.add_argument(
        "--penalty",
        type=float,
        default=PENALTY,
        help="terminal penalty p of the penalty problem, J = L + p|e|^2",
    )
    ap.add_argument("--no-slsqp", action="store_true", help="skip the SciPy baseline")
    ap.add_argument(
        "--held-out",
        action="store_true",
        help=f"the named cases replaced by one transfer on each of {', '.join(HELD_OUT_ARMS)} "
        "(no SLSQP; 3 repeats unless --repeats)",
    )
    ap.add_argument(
        "--force",
        action="store_true",
        help="run with other Crocoddyl/pin versions if the xnext check passes",
    )
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    settings = Settings(
        repeats=args.repeats or (3 if args.quick or args.held_out else 7),
        budget=args.budget or (10.0 if args.quick else 60.0),
        max_iter=60 if args.quick else MAX_ITER,
        penalty=args.penalty,
    )
    Ns = (40, 100, 1000) if args.quick else (40, 100, 200, 400, 1000)
    slsqp_cases = ("cartesian small", "cartesian large", "ma23")
    if not args.quick:
        slsqp_cases += ("ur5 N=100", "panda N=100")
    cases_of = held_out_cases if args.held_out else named_cases
    if args.held_out:
        slsqp_cases = ()
    try:
        crocoddyl = import_crocoddyl(args.force)
        named = cases_of()
        named_rk4 = cases_of("rk4")
        scaling = scaling_cases(Ns)
        worst = check_same_dynamics(crocoddyl, [c.problem for c in named + scaling])
        worst_rk4 = check_same_dynamics(crocoddyl, [c.problem for c in named_rk4])
    except (BenchmarkError, ddp_pin.DdpPinError) as exc:
        print(f"compare_crocoddyl: refusing to run: {exc}", file=sys.stderr)
        return 2
    import pinocchio as pin

    # The first solve in a process compiles (or loads) ddp-pin's numba kernels: not timed.
    # A solve of 3 iterations leaves kernels out (the Newton steps': 3 s in the first MA23
    # solve), and RK4's are its own (45 s in the first RK4 solve, which the budget of
    # --quick then timed alone): full solves of a small MA23 transfer under both.
    t0 = time.perf_counter()
    for opts in (SolverOptions(max_iter=3), penalty_options(settings.penalty, 3)):
        solve(cartesian_small(4), opts)
    for integrator in ("semi-implicit", "rk4"):
        warm = make_problem(
            robot("ma23"), [0.1] * 3, [0.3] * 3, 0.2, dt=0.01, integrator=integrator
        )
        for opts in (SolverOptions(), penalty_options(settings.penalty)):
            solve(warm, opts)
    # the fallback's kernels are their own (88 s to compile on a new install)
    solve(warm.with_(integrator="semi-implicit"), SolverOptions(position_space=True))
    warm_up = time.perf_counter() - t0
    print(
        f"crocoddyl {crocoddyl.__version__}, pin {pin.__version__}, numpy {np.__version__}, "
        f"ddp-pin {ddp_pin.__version__} from {ddp_pin_revision()}"
    )
    print(
        f"one thread; at most {settings.repeats} solves or {settings.budget:g} s per timing; "
        f"at most {settings.max_iter} iterations; p = {settings.penalty:g}; "
        f"ddp-pin's first (untimed) solve took {warm_up:.2f} s"
    )
    print(
        f"xnext check passed: Crocoddyl's IntegratedActionModelEuler equals ddp-pin's "
        f"semi-implicit step, max relative difference {worst:.2e} (tolerance {XNEXT_TOL:g}); "
        f"its IntegratedActionModelRK (four) equals ddp-pin's rk4 step, {worst_rk4:.2e}"
    )
    paths = sorted(
        {
            getattr(
                DiscreteModel(c.problem.robot.model, c.problem.dt), "derivatives_path", "pinocchio"
            )
            for c in named
        }
    )
    print(f"ddp-pin's derivatives path on these cases: {', '.join(paths)}")
    print()
    print(
        "Penalty problem min 1/2 sum|u|^2 + p|x_N - x_end|^2, u boxed; "
        "ratio = ddp-pin ms/iter over the row's"
    )
    print(LEGEND)
    print(HEADER)
    per_iter_ratios: list[float] = []
    hard_rows: list[tuple[Case, list[Run]]] = []
    scaling_runs: dict[int, Run] = {}
    # Each named case is timed as one interleaved group; the scaling series as another,
    # so that N = 100 and N = 1000 (the ratio Z) see the same load on the machine.
    # The scaling series runs every N for the same number of iterations, the fewest any
    # of its penalty solves needs (untimed solves first): the time per iteration of a solve
    # of 2 iterations carries half its setup and result, one of 5 a fifth.
    scaling_iters = min(
        len(solve(c.problem, penalty_options(settings.penalty, settings.max_iter)).iterations)
        for c in scaling
    )
    for group in [[c] for c in named] + [scaling]:
        runners: list[Runner] = []
        crocs: list[CrocoddylRunner] = []
        for case in group:
            p = case.problem
            shooting = crocoddyl_problem(crocoddyl, p, settings.penalty)
            us0 = initial_torques(p)
            try:
                check_same_cost(shooting, p, p.model.rollout(p.x0, us0), us0, settings.penalty)
            except BenchmarkError as exc:
                print(f"compare_crocoddyl: refusing to run: {exc}", file=sys.stderr)
                return 2
            pair = [
                CrocoddylRunner(crocoddyl, k, p, shooting, settings) for k in ("BoxFDDP", "BoxDDP")
            ]
            crocs += pair
            # the named cases from Crocoddyl's guess; the scaling series (ddp-pin against
            # itself, Z) from ddp-pin's default start, as scaling_iters was counted
            cap, guess = (None, us0) if case.named else (scaling_iters, None)
            runners += [ddp_pin_runner(p, settings, hard=False, max_iter=cap, initial_guess=guess)]
            runners += [(c.kind, c) for c in pair]
            if case.named:
                runners.append(ddp_pin_runner(p, settings, hard=True))
                same = CrocoddylRunner(crocoddyl, "BoxFDDP", p, shooting, settings, True)
                runners.append(("BoxFDDP, ddp-pin's start", same))
                if not args.no_slsqp and case.name in slsqp_cases:
                    runners.append(("scipy SLSQP", lambda p=p: slsqp_solve(p, settings.max_iter)))
        runs = iter(time_interleaved(runners, settings))
        crocs_it = iter(crocs)
        for case in group:
            p = case.problem
            ours, fddp, ddp = next(runs), next(runs), next(runs)
            fddp.trials, ddp.trials = next(crocs_it).trials(), next(crocs_it).trials()
            ratio = ours.per_iteration / min(fddp.per_iteration, ddp.per_iteration)
            print(fmt_row(case.name, p.N, p.robot.nv, ours, ratio))
            for r in (fddp, ddp):
                print(fmt_row("", p.N, p.robot.nv, r, ours.per_iteration / r.per_iteration))
            if case.named:
                per_iter_ratios.append(ratio)
                n_more = 3 if not args.no_slsqp and case.name in slsqp_cases else 2
                hard_rows.append((case, [fddp, ddp, *(next(runs) for _ in range(n_more))]))
            else:
                scaling_runs[p.N] = ours
        sys.stdout.flush()

    print()
    print(
        "RK4: the named cases with ddp-pin's rk4 and Crocoddyl's IntegratedActionModelRK "
        "(RKType.four); penalty problem, ratio = ddp-pin ms/iter over the row's"
    )
    print(HEADER)
    per_iter_rk4: list[float] = []
    for case in named_rk4:
        p = case.problem
        shooting = crocoddyl_problem(crocoddyl, p, settings.penalty)
        us0 = initial_torques(p)
        try:
            check_same_cost(shooting, p, p.model.rollout(p.x0, us0), us0, settings.penalty)
        except BenchmarkError as exc:
            print(f"compare_crocoddyl: refusing to run: {exc}", file=sys.stderr)
            return 2
        pair = [CrocoddylRunner(crocoddyl, k, p, shooting, settings) for k in ("BoxFDDP", "BoxDDP")]
        runners = [ddp_pin_runner(p, settings, hard=False, initial_guess=us0)]
        runners += [(c.kind, c) for c in pair]
        ours, fddp, ddp = time_interleaved(runners, settings)
        fddp.trials, ddp.trials = pair[0].trials(), pair[1].trials()
        ratio = ours.per_iteration / min(fddp.per_iteration, ddp.per_iteration)
        per_iter_rk4.append(ratio)
        print(fmt_row(case.name, p.N, p.robot.nv, ours, ratio))
        for r in (fddp, ddp):
            print(fmt_row("", p.N, p.robot.nv, r, ours.per_iteration / r.per_iteration))
        sys.stdout.flush()

    print()
    print(
        f"Exact terminal state (ddp-pin default, SLSQP) against Crocoddyl's penalty "
        f"p = {settings.penalty:g}; ratio = time over the faster Crocoddyl solve"
    )
    print(HEADER)
    hard_ratios, same_start = [], []
    for case, (fddp, ddp, hard, fddp_same, *slsqp) in hard_rows:
        p = case.problem
        best = min(fddp.time, ddp.time)
        print(fmt_row(case.name, p.N, p.robot.nv, hard, hard.time / best))
        for r in (fddp, ddp, fddp_same, *slsqp):
            print(fmt_row("", p.N, p.robot.nv, r, r.time / best))
        hard_ratios.append(hard.time / best)
        same_start.append(hard.time / fddp_same.time)
        sys.stdout.flush()
    # over all the cases (issue 10): the worst one, the median beside it
    y = max(hard_ratios) if hard_ratios else float("nan")
    if hard_ratios:
        print(
            f"  exact terminal state over penalty: worst {y:.2f}, median "
            f"{statistics.median(hard_ratios):.2f} over {len(hard_ratios)} cases"
        )
        print(
            "  the same against BoxFDDP from ddp-pin's own start (the quintic): worst "
            f"{max(same_start):.2f}, median {statistics.median(same_start):.2f}"
        )

    print()
    print(
        "Scaling: Cartesian small transfer in 0.4 s, T = 0.4 s / N; ddp-pin penalty solve, "
        f"{scaling_iters} iterations at every N (the fewest any N needs)"
    )
    base = scaling_runs[100]
    for N, r in sorted(scaling_runs.items()):
        print(
            f"  N = {N:>5d}: {r.per_iteration * 1e3:9.3f} ms/iter "
            f"({r.per_iteration / N * 1e6:7.1f} us per knot and iteration, "
            f"{r.trials:4.1f} rollouts per iteration), "
            f"x{r.per_iteration / base.per_iteration:.2f} of N = 100"
        )
    z = scaling_runs[1000].per_iteration / base.per_iteration

    print()
    w, seq, par, ceiling = threads_in_fresh_process(settings)
    print(
        f"Threads: two ddp-pin penalty solves of {THREADS_CASE} in two Python threads "
        f"{par * 1e3:.1f} ms, the same two in sequence {seq * 1e3:.1f} ms (median of "
        f"{THREADS_REPEATS}): x{w:.2f} ({os.cpu_count()} cores; 0.5 is perfect scaling)"
    )
    print(
        f"  for comparison, one compiled kernel without Python (`linearize` of the same "
        f"problem, 300 times) in two threads against in sequence: x{ceiling:.2f}"
    )
    print(
        "Memory: peak RSS per knot (fresh process, cartesian small solve at "
        f"N = {MEMORY_NS[1]} minus N = {MEMORY_NS[0]}): "
        + ", ".join(
            f"{who} {peak_rss_per_knot(who) / 1e3:.1f} kB" for who in ("ddp-pin", "crocoddyl")
        )
    )
    x = statistics.median(per_iter_ratios)
    v = statistics.median(per_iter_rk4)
    print(
        f"ratios: per_iteration={x:.2f} per_iteration_rk4={v:.2f} hard_vs_penalty={y:.2f} "
        f"scaling_1000_100={z:.2f} threads_2={w:.2f}"
    )
    return 0


# --------------------------------------------------------------------------- threads, memory
THREADS_CASE = "ur5 N=100"
THREADS_REPEATS = 15
MEMORY_NS = (200, 2000)


def threads_ratio(problem: TransferProblem, settings: Settings) -> tuple[float, float, float]:
    """(two solves in two threads over the same two in sequence, sequence [s], threads [s]).

    Penalty solves (``settings``); medians over THREADS_REPEATS, the two timings taken in
    turn. The kernels release the GIL (numba ``nogil``), so the ratio falls towards 0.5 as
    more of a solve runs in them and the machine has two free cores.
    """
    opts = penalty_options(settings.penalty, settings.max_iter)
    solve(problem, opts)  # warm-up: kernels loaded
    runs = [_two_ways([lambda: solve(problem, opts)] * 2) for _ in range(THREADS_REPEATS)]
    seq, par = zip(*runs, strict=True)
    s, p = statistics.median(seq), statistics.median(par)
    return p / s, s, p


def threads_in_fresh_process(settings: Settings) -> tuple[float, float, float, float]:
    """`threads_ratio` and `kernel_threads_ratio` of THREADS_CASE in a fresh process.

    A fresh process, because this one holds every earlier result: with a large heap,
    Python's garbage collector, which runs with the GIL held, pauses both threads for a
    whole collection (measured: x0.85 with 2e6 objects alive, x0.56 after ``gc.freeze``).
    Returns (ratio, sequence [s], threads [s], the kernel-alone ratio).
    """
    import subprocess

    out = subprocess.run(
        [
            sys.executable,
            __file__,
            "--threads-child",
            str(settings.max_iter),
            repr(settings.penalty),
        ],
        capture_output=True,
        text=True,
        timeout=1200,
        check=True,
    ).stdout
    w, seq, par, ceiling = (float(v) for v in out.split()[-4:])
    return w, seq, par, ceiling


def threads_child(max_iter: int, penalty: float) -> int:
    """Print `threads_ratio` (ratio, sequence, threads) and `kernel_threads_ratio`."""
    case = next(c for c in named_cases() if c.name == THREADS_CASE)
    settings = Settings(repeats=1, budget=0.0, max_iter=max_iter, penalty=penalty)
    w, seq, par = threads_ratio(case.problem, settings)
    print(w, seq, par, kernel_threads_ratio(case.problem))
    return 0


def _two_ways(fns: Sequence[Callable[[], object]]) -> tuple[float, float]:
    """Wall time [s] of the callables run one after the other, then in one thread each."""
    t0 = time.perf_counter()
    for fn in fns:
        fn()
    seq = time.perf_counter() - t0
    threads = [threading.Thread(target=fn) for fn in fns]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return seq, time.perf_counter() - t0


def kernel_threads_ratio(problem: TransferProblem) -> float:
    """Threads over sequence for a compiled kernel alone (no Python between calls).

    Two copies of the problem's model linearise its initial rollout 300 times each (one
    numba call that holds no GIL for ~0.3 ms); medians over THREADS_REPEATS. What the
    machine gives two threads of pure kernel work at that moment: shared caches, memory
    bandwidth and a virtual machine's neighbours put it above 0.5, by varying amounts.
    """
    us = initial_torques(problem)
    xs = problem.model.rollout(problem.x0, us)
    N, ndx, nv = problem.N, problem.model.ndx, problem.model.nv

    def job():
        dm = problem.model.copy()
        Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
        return lambda: [dm.linearize(xs, us, Fx, Fu) for _ in range(300)]

    fns = [job(), job()]
    _two_ways(fns)  # warm-up
    seq, par = zip(*(_two_ways(fns) for _ in range(THREADS_REPEATS)), strict=True)
    return statistics.median(par) / statistics.median(seq)


def peak_rss_per_knot(who: str) -> float:
    """Bytes of peak resident memory per knot of ``who``'s solve (ddp-pin or crocoddyl).

    Two fresh processes (``--memory-child``) solve the Cartesian small transfer at the two
    horizons of MEMORY_NS (10 iterations at most) and report the peak RSS of the solve
    (problem built, solver data created and solved); the difference over the difference
    of N is the memory a knot costs, imports and code left out.
    """
    import subprocess

    peaks = []
    for N in MEMORY_NS:
        out = subprocess.run(
            [sys.executable, __file__, "--memory-child", who, str(N)],
            capture_output=True,
            text=True,
            timeout=600,
            check=True,
        ).stdout
        peaks.append(int(out.split()[-1]))
    return (peaks[1] - peaks[0]) * 1024.0 / (MEMORY_NS[1] - MEMORY_NS[0])


def _rss_kb(field: str) -> int:
    """VmRSS or VmHWM (peak) of this process [kB], from /proc/self/status (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise BenchmarkError(f"no {field} in /proc/self/status")


def memory_child(who: str, N: int) -> int:
    """Peak RSS [kB] of solving the Cartesian small transfer at N knots, printed.

    Imports, Crocoddyl's and ddp-pin's code and a small warm-up solve come first; then the
    peak is reset (``5 > /proc/self/clear_refs``, Linux >= 4.0) so that it measures the
    solve alone.
    """
    crocoddyl = import_crocoddyl(force=True) if who == "crocoddyl" else None

    def run(n: int, max_iter: int) -> None:
        p = cartesian_small(n)
        if crocoddyl is None:
            solve(p, penalty_options(PENALTY, max_iter))
        else:
            shooting = crocoddyl_problem(crocoddyl, p, PENALTY)
            CrocoddylRunner(
                crocoddyl,
                "BoxFDDP",
                p,
                shooting,
                Settings(repeats=1, budget=0.0, max_iter=max_iter, penalty=PENALTY),
            )()

    run(4, 2)
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    run(N, 10)
    print(_rss_kb("VmHWM"))
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--memory-child":
        sys.exit(memory_child(sys.argv[2], int(sys.argv[3])))
    if len(sys.argv) == 4 and sys.argv[1] == "--threads-child":
        sys.exit(threads_child(int(sys.argv[2]), float(sys.argv[3])))
    sys.exit(main())
