"""Where ddp-pin's solve spends its time, per iteration and per knot (issues 7, 14).

``python benchmarks/profile_solver.py [--case NAME ...] [--integrator rk4] [--penalty]
[--gauss-newton] [--cprofile ROWS]``

Two measurements, so that timing does not distort what it times:

- wall-clock wrappers, for one solve, around the functions called a few times per
  iteration or per knot, each timed exclusive of the wrapped functions it calls: the
  solver's ``rollout`` and the compiled line search ``_trial.backtrack`` (every
  line-search trial; a backtrack counts the steps it tried), the derivatives (``DiscreteModel.
  linearize``, the batch after an accepted compiled trial, and ``DiscreteModel.
  derivatives``, per knot in the Python rollouts; the Newton pass's second-derivative
  sweeps are ``linearize`` calls too), the backward pass (compiled, Gauss-Newton or Newton,
  or the numpy reference) and the numpy ``box_qp``; the rest is the per-iteration Python of the
  solve (merit, cost, records, multiplier updates). Best of three solves. The split line
  ``split: rollout=.. derivatives=.. backward=.. rest=.. ms/iter`` sums to the total.
- ``timeit`` of the per-knot pieces of a rollout at a knot of the solution: Pinocchio's
  ``computeABADerivatives`` (binding included), ddp-pin's per-knot step method, the
  compiled feedback law; a rollout knot minus those is the loop's own Python.

The names wrapped are ddp-pin internals (``ddp_pin.solver._SolverBase.rollout``,
``ddp_pin._core.backward_pass``, ...); whatever a ddp-pin version lacks is skipped. The
cases are those of ``compare_crocoddyl.py`` (semi-implicit Euler).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import cProfile  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import timeit  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import ddp_pin.dynamics as dynamics  # noqa: E402
import ddp_pin.solver as solver  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_crocoddyl import (  # noqa: E402
    PENALTY,
    named_cases,
    penalty_options,
    scaling_cases,
)


class Timers:
    """Patch attributes with timing wrappers; ``totals[name] = [calls, seconds]``.

    Times are exclusive: a wrapped call made inside another counts for itself only.
    """

    def __init__(self):
        self.totals: dict[str, list] = {}
        self.missing: list[str] = []
        self._undo: list = []
        self._stack: list[list[float]] = []  # time of the wrapped children of open calls

    def wrap(self, owner, attr: str, name: str, count=None) -> None:
        """Time ``owner.attr`` under ``name``; ``count(result)`` calls it counts (1)."""
        fn = getattr(owner, attr, None)
        if fn is None:
            self.missing.append(name)
            return
        slot = self.totals.setdefault(name, [0, 0.0])
        clock = time.perf_counter
        stack = self._stack

        def timed(*a, **k):
            stack.append([0.0])
            t0 = clock()
            out = None
            try:
                out = fn(*a, **k)
                return out
            finally:
                elapsed = clock() - t0
                children = stack.pop()[0]
                if stack:
                    stack[-1][0] += elapsed
                slot[0] += 1 if count is None or out is None else count(out)
                slot[1] += elapsed - children

        setattr(owner, attr, timed)
        self._undo.append((owner, attr, fn))

    def restore(self) -> None:
        for owner, attr, fn in reversed(self._undo):
            setattr(owner, attr, fn)
        self._undo.clear()

    def get(self, name: str) -> tuple[int, float]:
        calls, secs = self.totals.get(name, (0, 0.0))
        return calls, secs


_core = getattr(solver, "_core", None)
_trial = getattr(solver, "_trial", None)


def backtrack_trials(out) -> int:
    """Rollouts made by one `ddp_pin._trial.backtrack`: the steps 1, 1/2, ... it tried."""
    accepted, a = out[0], out[1]
    return round(np.log2(1.0 / a)) + (1 if accepted else 0)


#: Coarse timers (few calls per iteration, so the wrappers cost nothing visible):
#: (owner, attribute, key). What a ddp-pin version lacks is skipped.
COARSE = [
    (solver._SolverBase, "rollout", "rollout"),
    (dynamics.DiscreteModel, "jacobians_from_raw", "derivatives"),
    (dynamics.DiscreteModel, "linearize", "derivatives"),
    (dynamics.DiscreteModel, "derivatives", "derivatives"),
    (_core, "backward_pass", "backward"),
    (_core, "newton_backward_pass", "backward"),
    # the pass that stores the value at every knot, and resumes after a limit guess
    (_core, "stored_backward_pass", "backward"),
    (solver, "_backward_pass_numpy", "backward"),
    (solver, "box_qp", "box_qp"),
]


@contextlib.contextmanager
def instrumented():
    t = Timers()
    for owner, attr, key in COARSE:
        if owner is not None:
            t.wrap(owner, attr, key)
    if _trial is not None:
        # the compiled line search: every trial rollout of an iteration in one call
        t.wrap(_trial, "backtrack", "rollout", count=backtrack_trials)
    try:
        yield t
    finally:
        t.restore()


def per_knot_micro(problem, x: np.ndarray, u: np.ndarray) -> dict[str, float]:
    """Seconds per call of the per-knot pieces of a rollout, at state x and torque u."""
    dm = problem.model
    m, d = dm.model, dm.data
    nq, nv, N = dm.nq, dm.nv, problem.N
    q, v = x[:nq], x[nq:]
    xn = np.empty_like(x)
    out: dict[str, float] = {}

    def best(fn, n=2000):
        return min(timeit.repeat(fn, number=n, repeat=5)) / n

    out["pinocchio computeABADerivatives"] = best(lambda: pin.computeABADerivatives(m, d, q, v, u))
    path = getattr(dm, "derivatives_path", "pinocchio")
    if path == "compiled":
        from ddp_pin import _aba_derivatives as ad

        cm = dm.compiled_model
        dw = ad.make_derivatives_work(cm.njoints, nv, nq)
        a, dq_, dv_, mi = np.zeros(nv), np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, nv))
        out["compiled aba_derivatives (from Python)"] = best(
            lambda: ad.aba_derivatives(*cm.dargs, q, v, u, a, dq_, dv_, mi, *dw)
        )
        xs1, us1 = np.tile(x, (N + 1, 1)), np.tile(u, (N, 1))
        Fx1, Fu1 = np.zeros((N, 2 * nv, 2 * nv)), np.zeros((N, 2 * nv, nv))
        out[f"DiscreteModel.linearize per knot ({dm.integrator}, batch of N)"] = (
            best(lambda: dm.linearize(xs1, us1, Fx1, Fu1), n=20) / N
        )
    if hasattr(dm, "derivatives_raw"):
        raw = np.zeros((N, 3, nv, nv))
        out["DiscreteModel.derivatives_raw (all of it)"] = best(
            lambda: dm.derivatives_raw(0, q, v, u, x, xn, raw)
        )
    else:
        Fx, Fu = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, nv))
        out[f"DiscreteModel.derivatives ({path}, all of it)"] = best(
            lambda: dm.derivatives(x, u, Fx, Fu, xnext=xn), n=500
        )
    if _core is not None and hasattr(_core, "affine_control"):
        us = np.tile(u, (N, 1))
        kff, K = np.zeros((N, nv)), np.zeros((N, nv, 2 * nv))
        xs = np.tile(x, (N + 1, 1))
        res = np.empty((N, nv))
        out["affine_control (compiled)"] = best(
            lambda: _core.affine_control(
                0, us, kff, K, x, xs, 0.5, problem.u_min, problem.u_max, res
            )
        )
    out["pin.aba (for comparison: no derivatives)"] = best(lambda: pin.aba(m, d, q, v, u))
    return out


def wrapper_overhead() -> float:
    """Seconds a timing wrapper adds to one call (measured on a no-op)."""

    class Box:
        @staticmethod
        def f():
            return None

    t = Timers()
    t.wrap(Box, "f", "noop")
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        Box.f()
    wrapped = time.perf_counter() - t0
    t.restore()
    t0 = time.perf_counter()
    for _ in range(n):
        Box.f()
    return max(0.0, (wrapped - (time.perf_counter() - t0)) / n)


def options(penalty: float | None, gauss_newton: bool = False) -> solver.SolverOptions:
    """The default solve (Newton pass unless ``gauss_newton``), or the penalty problem's
    (Gauss-Newton, as `compare_crocoddyl.penalty_options`)."""
    if penalty is None:
        return solver.SolverOptions(second_order=not gauss_newton)
    return penalty_options(penalty)


def breakdown(
    name: str, problem, penalty: float | None, repeats: int = 3, gauss_newton: bool = False
) -> str:
    """Per-iteration and per-knot time split of one solve (minimum over ``repeats``)."""
    opts = options(penalty, gauss_newton)
    res = solver.solve(problem, opts)  # warm-up (numba compilation or cache load)
    plain = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        solver.solve(problem, opts)
        plain.append(time.perf_counter() - t0)
    # the instrumented solve with the smallest total, all parts from that same solve
    best_total, parts, counts = np.inf, {}, {}
    for _ in range(repeats):
        with instrumented() as t:
            t0 = time.perf_counter()
            solver.solve(problem, opts)
            total = time.perf_counter() - t0
        if total < best_total:
            best_total = total
            parts = {key: secs for key, (calls, secs) in t.totals.items()}
            counts = {key: calls for key, (calls, secs) in t.totals.items()}
    total = best_total
    N, iters = problem.N, max(len(res.iterations), 1)
    n_roll, n_bwd = counts.get("rollout", 0), counts.get("backward", 0)
    path = getattr(problem.model, "derivatives_path", "pinocchio")
    kind = "exact terminal state" if penalty is None else f"penalty p = {penalty:g}"
    k = N // 2
    micro = per_knot_micro(problem, res.x[k].copy(), res.u[k].copy())
    per_knot_roll = parts.get("rollout", 0.0) / max(n_roll * N, 1)

    def row(label, secs, calls=None):
        tail = "" if calls is None else f" {calls:>7d} {secs / max(calls, 1) * 1e6:9.2f}"
        return (
            f"  {label:<46s} {secs / total * 100:5.1f}% {secs / iters * 1e3:8.3f} "
            f"{secs / iters / N * 1e6:13.2f}{tail}"
        )

    lines = [
        f"{name}, {kind}: N = {N}, nv = {problem.robot.nv}; {iters} iterations, {n_roll} "
        f"rollouts ({n_roll / iters:.2f} per iteration), {n_bwd} backward passes; "
        f"{total * 1e3:.1f} ms instrumented, {min(plain) * 1e3:.1f} ms plain (best of "
        f"{repeats}), status {res.status.value}; {problem.integrator}, derivatives {path}",
        f"  {'':<46s} {'share':>6s} {'ms/iter':>8s} {'us/knot/iter':>13s} {'calls':>7s} "
        f"{'us/call':>9s}",
    ]
    accounted = 0.0
    for key, label in (
        ("rollout", "rollouts (all trials, derivatives excluded)"),
        ("derivatives", "derivatives (linearize, derivatives)"),
        ("backward", "backward passes"),
        ("box_qp", "box QPs (numpy)"),
    ):
        if key in parts:
            lines.append(row(label, parts[key], counts[key]))
            accounted += parts[key]
    rest = total - accounted
    lines.append(row("rest: merit, cost, records, multiplier updates", rest))
    lines.append(row("total", total))
    split = {
        k: (parts.get(k, 0.0) + (parts.get("box_qp", 0.0) if k == "backward" else 0.0))
        / iters
        * 1e3
        for k in ("rollout", "derivatives", "backward")
    }
    lines.append(
        "  split: "
        + " ".join(f"{k}={v:.3f}" for k, v in split.items())
        + f" rest={rest / iters * 1e3:.3f} total={total / iters * 1e3:.3f} ms/iter"
    )
    lines.append(
        f"  one rollout knot (derivatives excluded): {per_knot_roll * 1e6:.2f} us; "
        "per-knot pieces (timeit, same knot):"
    )
    for label, secs in micro.items():
        lines.append(f"    {label:<48s} {secs * 1e6:7.2f} us")
    return "\n".join(lines)


def all_cases(integrator: str = "semi-implicit") -> dict:
    try:
        named = named_cases(integrator)
    except TypeError:  # a benchmark without the integrator argument: semi-implicit only
        named = named_cases()
    cases = {c.name: c.problem for c in named}
    if integrator == "semi-implicit":
        cases.update({c.name: c.problem for c in scaling_cases((100, 1000))})
    return cases


def main(argv: Sequence[str] | None = None) -> int:
    cases = all_cases()
    ap = argparse.ArgumentParser(description="time breakdown of ddp-pin's default solver")
    ap.add_argument(
        "--case",
        action="append",
        choices=sorted(cases),
        help="case to profile (repeatable); default cartesian small and ur5 N=100",
    )
    ap.add_argument(
        "--integrator",
        choices=("semi-implicit", "rk4"),
        default="semi-implicit",
        help="integrator of the cases (default semi-implicit, Crocoddyl's Euler)",
    )
    ap.add_argument(
        "--penalty",
        action="store_true",
        help=f"also the pure penalty problem (p = {PENALTY:g}) of the benchmark",
    )
    ap.add_argument(
        "--gauss-newton",
        action="store_true",
        help="the default solve without its Newton pass (second_order=False)",
    )
    ap.add_argument(
        "--cprofile",
        type=int,
        default=0,
        metavar="ROWS",
        help="also print cProfile's ROWS most expensive functions",
    )
    args = ap.parse_args(argv)
    cases = all_cases(args.integrator)
    print(
        f"timing wrapper overhead: {wrapper_overhead() * 1e6:.2f} us per wrapped call "
        "(only per-rollout and per-pass functions are wrapped)"
    )
    for name in args.case or ["cartesian small", "ur5 N=100"]:
        p = cases[name]
        for pen in [None] + ([PENALTY] if args.penalty else []):
            print(breakdown(name, p, pen, gauss_newton=args.gauss_newton))
            if args.cprofile:
                prof = cProfile.Profile()
                prof.enable()
                solver.solve(p, options(pen, args.gauss_newton))
                prof.disable()
                pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(
                    args.cprofile
                )
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
