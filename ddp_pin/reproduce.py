"""``ddp-pin reproduce``: every experiment of Bestaoui (1991), section 4, on the bundled arms.

`reproduce` writes to its output folder:

- ``fig03_position_T.png`` .. ``fig14_kv_ma23.png``: the paper's Figs. 3-14 (`FIGURES`),
  and two figures of the regulator design question (``fig15``, ``fig16``);
- ``table1.csv``: the paper's Table 1 from the paper-method solve of test 1;
- ``report.md``: each figure beside what the paper says of it and whether it holds here,
  the default method beside the paper's, and the terminal-weight sweep;
- ``summary.json``: every check of the report, ``{"claim", "value", "holds"}``, computed;
- with ``html=True``: ``cartesian_playback.html`` and ``ma23_playback.html`` (meshcat).

Choices made here where the paper or the issue is silent (the report repeats them):

- Sampling periods 2.5, 10, 25 and 50 ms: the paper's text says "2.5, 10, 20 and 50 ms"
  once and then describes curves for 25 ms; 25 is used.
- The reference trajectories of every figure are the exact optimum (default method,
  exact terminal state); the paper method is solved beside it for Table 1 and the
  comparison table, with the penalty `PAPER_PENALTY` (p = 1e7): the paper's suggested
  p = 10 .. 1000 leave the z axis falling under gravity (the report's penalty table),
  p = 1e7 misses the goal by ~2 cm at T = 10 ms and its Table 1 has the paper's shape
  (L decreasing after the first row, rho = 1, differences shrinking); p = 1e8 misses by
  2.5 mm but its L then rises from row to row. p = 1e7 is also the regulator's default
  weight (W = 2p).
- Gains (Figs. 6, 7, 13, 14): the default Riccati design (`DEFAULT_TERMINAL_WEIGHT`,
  W = 2e7 I) beside a paper-like weight `PAPER_LIKE_WEIGHT` (W = 2e4 I, p = 1e4, equal
  on the Cartesian arm to -beta of the paper-method solve with that p).
- alpha (Fig. 8): at convergence alpha vanishes (it is the remaining Newton step), so the
  figure shows the alpha of the first backward run from the initial guess (gravity
  compensation), for two penalties, which is what "alpha depends strongly on the
  initial choice of Q and c" is about.
- MA23: the paper gives no duration; 0.4 s as for the Cartesian small amplitude. Its
  closed-loop tests (playback) change the forearm mass (4 kg nominal, with the load) to
  2 and 6 kg, as the third axis plus load of the Cartesian arm.
- Smoothness of sampling (`smoothness`): the largest distance between the third joint's
  trajectory at period T and at the finest period, relative to the amplitude of the
  move; "smooth" when at most `SMOOTH_TOL` (2 %, the width of a plotted line at this
  scale: the curves then coincide on the figure, the paper's "curve 1").
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime
import json
import os
import platform
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import plots
from .problem import TransferProblem, make_problem
from .regulator import DEFAULT_TERMINAL_WEIGHT, Regulator, design_regulator
from .result import SolveResult
from .robot import Robot, load_robot
from .simulate import ClosedLoopResult, predicted_static_error, simulate_closed_loop
from .solver import solve

#: the paper method's terminal penalty p for Table 1 and the method comparison.
PAPER_PENALTY = 1e7
#: terminal weight W of the paper-like gains (W = 2p, p = 1e4).
PAPER_LIKE_WEIGHT = 2e4
#: sampling periods of Figs. 3-5 [s].
PERIODS = (0.0025, 0.01, 0.025, 0.05)
#: the period of every other experiment [s] (the paper's choice).
PERIOD = 0.01
#: mass of the third axis plus load [kg] of the real robot in tests 1, 2 and 3.
LOADS = (4.0, 2.0, 6.0)
#: penalties of the paper-method table.
PENALTIES = (10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8)
#: terminal weights of the regulator design sweep.
WEIGHTS = (2e4, 2e5, 2e6, 2e7, 2e8, 2e10)
#: hold time after the transfer [s] in the closed-loop runs (the hold settles to 0.2 %).
SETTLE = 2.5
#: minimum costs of REFERENCE.md 2 (two independent solvers), small and large amplitude.
REFERENCE_COSTS = {"small": 205618.526, "large": 171717.686}
#: relative deviation from the finest sampling below which a trajectory counts as smooth.
SMOOTH_TOL = 0.02
#: R^2 above which a gain counts as "close to linear".
R2_LINEAR = 0.9
#: relative tolerance of the simulated static error against `predicted_static_error`
#: (what is left of the hold transient after `SETTLE` is ~0.2 %).
STATIC_RTOL = 0.02

#: figure key -> file name.
FIGURES = {
    "fig03": "fig03_position_T.png",
    "fig04": "fig04_velocity_T.png",
    "fig05": "fig05_torque_T.png",
    "fig06": "fig06_kp.png",
    "fig07": "fig07_kv.png",
    "fig08": "fig08_alpha.png",
    "fig09": "fig09_error_loads.png",
    "fig10": "fig10_position_large.png",
    "fig11": "fig11_torque_large.png",
    "fig12": "fig12_error_large.png",
    "fig13": "fig13_kp_ma23.png",
    "fig14": "fig14_kv_ma23.png",
    "fig15": "fig15_weight_sweep.png",
    "fig16": "fig16_kp_by_weight.png",
}
PLAYBACKS = ("cartesian_playback.html", "ma23_playback.html")

Q0, Q_SMALL, Q_LARGE = (0.1, 0.1, 0.1), (0.5, 0.5, 0.5), (1.0, 1.0, 1.0)
Z = 2  # the third joint


@dataclasses.dataclass(frozen=True)
class Config:
    """What a run covers: the full reproduction or the quick set (for tests)."""

    periods: tuple[float, ...] = PERIODS
    settle: float = SETTLE
    penalties: tuple[float, ...] = PENALTIES
    weights: tuple[float, ...] = WEIGHTS
    dpi: int = 110
    quick: bool = False


#: the quick set: PNGs at low resolution too (rendering is most of its time). It keeps the
#: full hold (`SETTLE`, ~1 s of its time): with less, the static-error and settling checks
#: judge a transient, and ``reproduce --quick --strict`` could not tell a bug from it.
QUICK = Config(periods=(0.01, 0.05), penalties=(1e3, 1e7), weights=(2e4, 2e7),
               dpi=40, quick=True)

#: the paper's claims that this reproduction finds do not hold (beginnings of their check's
#: claim; the report says why): a penalty of 10 .. 1000 leaves the arm far from its goal, the
#: gains of a finite terminal weight are not close to linear (except the paper-like Kp of the
#: Cartesian arm), and the multipliers only approach the bounds. Every other check is one
#: that holds; `unexpected` lists the checks whose verdict differs from this.
FINDINGS = (
    "Section 2: the suggested penalties p = 10 .. 1000 reach the goal",
    "Figs. 6-7 (Cartesian): Kp close to linear in tau, default W",
    "Figs. 6-7 (Cartesian): Kv close to linear in tau, default W",
    "Figs. 6-7 (Cartesian): Kv close to linear in tau, paper-like W",
    "Figs. 13-14 (MA23): Kp close to linear in tau, default W",
    "Figs. 13-14 (MA23): Kv close to linear in tau, default W",
    "Figs. 13-14 (MA23): Kp close to linear in tau, paper-like W",
    "Figs. 13-14 (MA23): Kv close to linear in tau, paper-like W",
    "Paper method (p = ",  # the one check of the paper method's bounds
)


@dataclasses.dataclass
class Pair:
    """One experiment solved by both methods."""

    name: str
    problem: TransferProblem
    default: SolveResult
    paper: SolveResult


def unexpected(checks: Sequence[dict]) -> list[dict]:
    """The checks whose verdict is not the documented one (what ``--strict`` fails on).

    Args:
        checks: the list `reproduce` returns.

    Returns:
        Each check that does not hold although it is not one of `FINDINGS`, and each
        finding that holds (the report's account of it would then be wrong), in order.
    """
    return [c for c in checks if c["holds"] == c["claim"].startswith(FINDINGS)]


# --------------------------------------------------------------------------- measures
def position_miss(problem: TransferProblem, res: SolveResult) -> float:
    """Largest |q_N - q_end| [m or rad] (the terminal error of the positions only)."""
    return float(np.abs(res.q[-1] - problem.q_end).max())


def smoothness(fine: SolveResult, coarse: SolveResult, joint: int, amplitude: float) -> float:
    """Largest |q_j(t) - q_j,fine(t)| over the transfer, relative to ``amplitude``.

    Both trajectories are read as the piecewise-linear signals the discrete model
    describes (eqn 6), on a grid 10x finer than the finest period.
    """
    t = np.linspace(0.0, float(fine.t[-1]), 10 * len(fine.t) + 1)
    a = np.interp(t, fine.t, fine.q[:, joint])
    b = np.interp(t, coarse.t, coarse.q[:, joint])
    return float(np.abs(a - b).max() / abs(amplitude))


def torque_step(res: SolveResult, joint: int) -> float:
    """Largest jump of the torque between periods, relative to its range (staircase)."""
    u = res.u[:, joint]
    span = float(u.max() - u.min())
    return float(np.abs(np.diff(u)).max() / span) if len(u) > 1 and span > 0 else 0.0


def monotone_decreasing(values: Sequence[float]) -> bool:
    """True when every value is at most the one before."""
    return all(b <= a for a, b in zip(values, values[1:]))


def diag_r2(reg: Regulator) -> tuple[np.ndarray, np.ndarray]:
    """R^2 of the linear fit of each diagonal Kp_ii and Kv_ii, shape (nv,) each."""
    s = reg.fit.summary()
    return np.asarray(s["r2_kp"]), np.asarray(s["r2_kv"])


def feedback_peak(run: ClosedLoopResult, reg: Regulator) -> float:
    """Largest |u - u*| during the transfer [N or N m] (the regulator's correction)."""
    n = run.n_transfer
    return float(np.abs(run.u_requested[:n] - reg.u_ref).max())


# --------------------------------------------------------------------------- formatting
def _fmt(x: Any, digits: int = 4) -> str:
    if isinstance(x, str):
        return x
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not np.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e6:
        return f"{x:.{digits}g}"
    return f"{x:.{max(digits - 2, 1)}e}"


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]], digits: int = 4) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(_fmt(c, digits) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _w(x: float) -> str:
    """A weight or penalty as ``2e7``, ``1e4``, ``100``."""
    if 1 <= abs(x) < 1e4:
        return f"{x:g}"
    m, e = f"{x:.1e}".split("e")
    return f"{float(m):g}e{int(e)}"


def _ms(dt: float) -> str:
    return f"{dt * 1e3:g} ms"


def _json_value(v: Any) -> float | str:
    if isinstance(v, str):
        return v
    v = float(v)
    return v if np.isfinite(v) else str(v)


# --------------------------------------------------------------------------- the run
class _Reproduction:
    """State of one run: output folder, progress, checks and report sections."""

    def __init__(self, out_dir: Path, config: Config, html: bool, progress: Callable):
        self.out = out_dir
        self.cfg = config
        self.html = html
        self.progress = progress or (lambda *_: None)
        self.t0 = time.perf_counter()
        self.checks: list[dict] = []
        self.md: list[str] = []
        self.comparison: list[Pair] = []
        self.cart = load_robot("cartesian")
        self.ma23 = load_robot("ma23")
        self.units_cart = self.cart.units()
        self.units_ma23 = self.ma23.units()

    # ------------------------------------------------------------------ helpers
    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        yield
        now = time.perf_counter()
        self.progress(f"[{now - self.t0:7.1f} s] {name} ({now - start:.1f} s)")

    def check(self, claim: str, value: Any, holds: bool) -> str:
        """Record a check; return its line for the report."""
        self.checks.append({"claim": claim, "value": _json_value(value), "holds": bool(holds)})
        return f"- **{'holds' if holds else 'does not hold'}**: {claim}: {_fmt(value)}"

    def figure(self, key: str, fig) -> str:
        plots.save_figure(fig, self.out / FIGURES[key], dpi=self.cfg.dpi)
        return f"![{key}]({FIGURES[key]})"

    def solve_pair(self, name: str, problem: TransferProblem) -> Pair:
        pair = Pair(name, problem, solve(problem),
                    solve(problem, method="paper", penalty=PAPER_PENALTY))
        self.comparison.append(pair)
        return pair

    def simulate(self, reg: Regulator, real: Robot, settle: float | None = None):
        """Closed loop on ``real``; the hold lasts ``settle`` or the configured time.

        The configured time is for a 0.4 s transfer; it scales with t_sim, because the
        hold gains come from a Riccati horizon of t_sim (`design_regulator`), so the time
        constants of the hold do too.
        """
        if settle is None:
            settle = self.cfg.settle * reg.t_sim / 0.4
        return simulate_closed_loop(reg, real, settle_time=settle)

    def small(self, robot: Robot, dt: float = PERIOD) -> TransferProblem:
        return make_problem(robot, Q0, Q_SMALL, 0.4, dt=dt)

    # ------------------------------------------------------------------ experiments
    def sampling(self) -> dict[float, Pair]:
        """Figs. 3-5: the small transfer at several sampling periods."""
        pairs = {}
        for dt in self.cfg.periods:
            problem = self.small(self.cart, dt)
            pairs[dt] = self.solve_pair(f"small amplitude, T = {_ms(dt)}", problem)
        finest = min(pairs)
        labels = {dt: f"T = {_ms(dt)} ({1 / dt:.0f} Hz)" for dt in pairs}
        results = {labels[dt]: pairs[dt].default for dt in pairs}
        md = [
            "## Sampling period (Figs. 3-5)",
            "",
            "Small amplitude: q 0.1 -> 0.5 m on the three axes in 0.4 s, |u| <= 100 N, third "
            "axis plus load 4 kg. The paper's text names the periods \"2.5, 10, 20 and 50 ms\" "
            "and then describes curves for 25 ms: 2.5, 10, 25 and 50 ms are used here. The "
            "curves are the exact optimum (default method).",
            "",
            "> For δt = 2.5 and 10 ms see curve 1, for δt = 25 ms see curve 2 and for "
            "δt = 50 ms, see curve 3. [...] the choice of the sampling rate should be no less "
            "than 60 Hz (T ≤ 11 ms) to achieve a sufficiently smooth control for most motions.",
            "",
        ]
        name = "z (third joint)"
        for key, quantity in (("fig03", "position"), ("fig04", "velocity"), ("fig05", "torque")):
            fig = plots.plot_joint(results, Z, quantity, units=self.units_cart, joint_name=name,
                                   title=f"Third joint {quantity}, sampling periods")
            md.append(self.figure(key, fig))
        md.append("")
        # exact-model closed loop at each period: the discretisation error of the plan
        exact_err = {}
        for dt, pair in pairs.items():
            reg = design_regulator(pair.problem, pair.default)
            exact_err[dt] = self.simulate(reg, self.cart, settle=0.0).max_tracking_error
        s_q = {dt: smoothness(pairs[finest].default, pairs[dt].default, Z, 0.4) for dt in pairs}
        s_u = {dt: torque_step(pairs[dt].default, Z) for dt in pairs}
        rows = [
            [_ms(dt), pairs[dt].problem.N, pairs[dt].default.cost, 100 * s_q[dt], 100 * s_u[dt],
             1e3 * exact_err[dt], np.abs(pairs[dt].default.u).max()]
            for dt in pairs
        ]
        md += [
            f"Smoothness S(T) = max over t of |q_z^T(t) - q_z^{_ms(finest)}(t)| / 0.4 m "
            "(piecewise-linear signals of eqn 6); the torque staircase is the largest jump "
            "between periods relative to the torque range; the exact-model error is the "
            "largest |q - q*| when the plan is run, under the regulator, on the continuous "
            "robot with the nominal 4 kg (RK4, torque held over each period).",
            "",
            _table(["T", "N", "L(u*)", "S(T) [%]", "torque staircase [%]",
                    "exact-model error [mm]", "peak |u*| [N]"], rows),
            "",
        ]
        smooth = [dt for dt in pairs if dt <= 1 / 60]
        rough = [dt for dt in pairs if dt > 1 / 60]
        if len(pairs) > 1:
            worst_smooth = max(s_q[dt] for dt in smooth) if smooth else 0.0
            md.append(self.check(
                f"Figs. 3-5: at T <= 11 ms (>= 60 Hz) the third joint follows the "
                f"{_ms(finest)} curve within {100 * SMOOTH_TOL:g} % of the move (largest S)",
                worst_smooth, worst_smooth <= SMOOTH_TOL))
            if rough:
                best_rough = min(s_q[dt] for dt in rough)
                md.append(self.check(
                    f"Figs. 3-5: at T = {', '.join(_ms(d) for d in rough)} the curves depart "
                    f"from it by more than {100 * SMOOTH_TOL:g} % (smallest S)",
                    best_rough, best_rough > SMOOTH_TOL))
            ordered = [s_q[dt] for dt in sorted(pairs)]
            md.append(self.check("Figs. 3-5: S(T) grows with T (Euler is first order)",
                                 " < ".join(f"{100 * s:.2f} %" for s in ordered),
                                 all(b > a for a, b in zip(ordered, ordered[1:]))))
        errs = [exact_err[dt] for dt in sorted(pairs)]
        md.append(self.check(
            "Closed loop on the exact model tracks the plan within the discretisation error, "
            "which shrinks with T (largest |q - q*| in mm, by increasing T)",
            " < ".join(f"{1e3 * e:.2f}" for e in errs),
            all(b > a for a, b in zip(errs, errs[1:]))))
        peak = max(np.abs(p.default.u).max() for p in pairs.values())
        viol = max(p.default.bound_violation for p in pairs.values())
        md.append(self.check("Fig. 5: the optimal torques never exceed |u| <= 100 N "
                             "(largest |u*| over every T)", peak, viol == 0.0 and peak <= 100.0))
        md += [
            "",
            "S(T) grows about linearly with T (the error of Euler's scheme): the 60 Hz rule is "
            "a tolerance, not a threshold of the method. With a 2 % tolerance it selects "
            "T <= 10 ms as the paper says.",
            "",
        ]
        self.md += md
        return pairs

    def table1(self, pair: Pair) -> None:
        """Table 1 and the choice of the paper's penalty p."""
        res, problem = pair.paper, pair.problem
        recs = res.iterations
        with open(self.out / "table1.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["iteration", "L", "rho", "difference", "J", "terminal_error",
                        "bound_violation"])
            for r in recs:
                w.writerow([r.iteration, f"{r.cost:.6f}", f"{r.rho:g}",
                            "" if not np.isfinite(r.decrease) else f"{r.decrease:.6g}",
                            f"{r.merit:.6f}", f"{r.terminal_error:.6g}",
                            f"{r.bound_violation:.6g}"])
        rows = [[r.iteration, r.cost, r.rho, r.decrease, r.merit, r.terminal_error,
                 r.bound_violation] for r in recs]
        md = [
            "## Table 1: the paper's method on test 1",
            "",
            "> For stability, the function should always be decreasing (see Table 1). [...] "
            "Most times, ρ = 1.",
            "",
            f"Paper method (eqns 14-33: multipliers on the bounds, penalty "
            f"p |x_N - x_end|^2 with p = {_w(PAPER_PENALTY)}, frozen E, rho halved until "
            f"J(u(rho)) - J(u^-) < c rho), test 1 at T = {_ms(problem.dt)}, from gravity "
            "compensation. L = 1/2 sum u'u (eqn 10); J the function of eqn 14 after the step "
            "(energy + multiplier terms + penalty; the multipliers are updated after each "
            "step, so J is not comparable from row to row); difference = decrease of J in "
            "the step (the paper's L(u(rho)) - L(u)). Also in `table1.csv`.",
            "",
            _table(["iteration", "L(u)", "rho", "difference", "J", "max|x_N - x_end|",
                    "bound violation [N]"], rows, digits=10),
            "",
        ]
        diffs = [r.decrease for r in recs[1:]]
        L = [r.cost for r in recs[1:]]
        md.append(self.check("Table 1: every step decreases the function it minimises "
                             "(smallest difference)", min(diffs) if diffs else float("nan"),
                             bool(diffs) and min(diffs) > 0))
        md.append(self.check("Table 1: L(u) decreases from row to row after the first "
                             "(number of rises)", sum(b > a for a, b in zip(L, L[1:])),
                             monotone_decreasing(L)))
        ones = float(np.mean([r.rho == 1.0 for r in recs[1:]])) if len(recs) > 1 else 0.0
        md.append(self.check("Table 1: rho = 1 most times (fraction of steps)", ones,
                             ones >= 0.5))
        md += [
            "",
            "The paper's own numbers (L x 10 from 29879.89 down to 2517.28 in 17 rows) cannot "
            "be compared: the paper gives no model data beyond the 4 kg third axis, and on a "
            "linear model DDP with a penalty needs one step when no bound is active; the rows "
            "after the second are the multiplier updates that bring the torque of axis x back "
            "to the 100 N bound.",
            "",
        ]
        # the penalty table
        md += [
            "### The penalty p",
            "",
            "> The penalty parameter p can be chosen arbitrarily (e.g. 10, 100, 1000), "
            "depending on the desired precision.",
            "",
        ]
        rows, miss = [], {}
        for p in self.cfg.penalties:
            r = solve(problem, method="paper", penalty=p)
            miss[p] = position_miss(problem, r)
            Ls = [x.cost for x in r.iterations[1:]]
            rows.append([f"paper, p = {_w(p)}", r.cost, miss[p], r.terminal_error,
                         r.bound_violation, len(r.iterations) - 1, monotone_decreasing(Ls),
                         float(r.q[:, Z].min())])
        d = pair.default
        rows.append(["default (exact terminal state)", d.cost, position_miss(problem, d),
                     d.terminal_error, d.bound_violation, len(d.iterations), "-",
                     float(d.q[:, Z].min())])
        md += [
            _table(["method", "L(u)", "max|q_N - q_end| [m]", "max|x_N - x_end|",
                    "bound violation [N]", "iterations", "L decreasing after row 1",
                    "lowest q_z [m]"], rows),
            "",
            f"p = {_w(PAPER_PENALTY)} is used for Table 1 and for the comparison of methods: it "
            "is where the penalised problem starts to resemble the true one (a miss of "
            "centimetres), and its Table 1 has the paper's shape. Smaller p are cheaper "
            "in energy because they give up the goal: with p <= 1000 the arm barely "
            "pushes and the z axis falls under gravity (lowest q_z < 0, below its joint "
            "limit). Larger p (1e8) gets to millimetres, but L then rises from row to row "
            "as the multipliers trade energy for the bound. The default method reaches the "
            "goal to 1e-8 with the bounds exact.",
            "",
        ]
        suggested = [p for p in self.cfg.penalties if p <= 1e3]
        if suggested:
            best = min(miss[p] for p in suggested)
            md.append(self.check("Section 2: the suggested penalties p = 10 .. 1000 reach the "
                                 "goal within 1 cm (smallest position miss, m)", best,
                                 best <= 0.01))
        if 1e4 in miss:
            md.append(self.check("REFERENCE.md 2: p = 1e4 misses the goal by about 0.4 m "
                                 "(largest position miss, m; 0.3 .. 0.6 accepted)",
                                 miss[1e4], 0.3 <= miss[1e4] <= 0.6))
        md.append(self.check(f"Paper method, p = {_w(PAPER_PENALTY)}: terminal error left at "
                             f"T = {_ms(problem.dt)} (largest position miss, m; under 5 cm)",
                             position_miss(problem, res), position_miss(problem, res) < 0.05))
        md.append(self.check("Default method: goal reached to the solver's tolerance "
                             "(max|x_N - x_end|, <= 1e-8)", d.terminal_error,
                             d.terminal_error <= 1e-8))
        md.append(self.check("Default method: L(u*) of test 1 equals REFERENCE.md's 205618.526 "
                             "(two independent solvers; |difference|, <= 5e-4)",
                             abs(d.cost - REFERENCE_COSTS["small"]),
                             abs(d.cost - REFERENCE_COSTS["small"]) <= 5e-4))
        md.append("")
        self.md += md

    def gains_and_alpha(self, pair: Pair) -> tuple[Regulator, Regulator]:
        """Figs. 6-8: gains of the default and of a paper-like design, alpha."""
        problem, res = pair.problem, pair.default
        reg = design_regulator(problem, res)
        paper_like = design_regulator(problem, res, terminal_weight=PAPER_LIKE_WEIGHT)
        md = [
            "## Regulator gains (Figs. 6, 7) and alpha (Fig. 8)",
            "",
            "> Figs. 6 and 7 give the evolution of the regulator gains against the time for "
            "the three joints. It can be seen that the evolution is linear.",
            "",
            "The reference is the exact optimum; the gains come from a Riccati pass along it "
            "with a finite terminal weight W (`ddp_pin.regulator`: with the exact terminal "
            "state the DDP gains grow without bound towards t_sim). Left: the default "
            f"W = {_w(DEFAULT_TERMINAL_WEIGHT)} I (the paper's "
            f"p = {_w(DEFAULT_TERMINAL_WEIGHT / 2)}); right: a paper-like "
            f"W = {_w(PAPER_LIKE_WEIGHT)} I (p = {_w(PAPER_LIKE_WEIGHT / 2)}; on "
            "this linear arm these are exactly -beta of the paper-method solve with that p). "
            "Dashed: the least-squares line in tau = t / t_sim (eqns 37-38), R^2 in the legend.",
            "",
        ]
        md += self._gain_figures(("fig06", "fig07"), reg, paper_like, self.units_cart,
                                 "Cartesian arm")
        md += self._linearity_checks("Figs. 6-7 (Cartesian)", reg, paper_like)
        # alpha
        firsts = {}
        for p in (1e4, PAPER_PENALTY):
            firsts[f"p = {_w(p)}"] = solve(problem, method="paper", penalty=p, max_iter=1)
        fig = plots.plot_alpha(firsts, joint_names=self.cart.joint_names, units=self.units_cart,
                               title="alpha of the first backward run (from gravity compensation)")
        a_small, a_big = (float(np.abs(r.alpha).max()) for r in firsts.values())
        md += [
            "",
            "> Fig. 8 shows the evolution of the α term, for the three joints. [...] The term "
            "α depends strongly on the initial choice of Q and c.",
            "",
            "At convergence alpha is the remaining Newton step and vanishes (largest |alpha| "
            f"{_fmt(np.abs(pair.paper.alpha).max())} N for the paper method, "
            f"{_fmt(np.abs(res.alpha).max())} N for the default method), so the figure shows "
            "the alpha of the first backward run, from gravity compensation, for two "
            "penalties (Q^{N+1} = 2p I, c^{N+1} = 2p (x_N - x_end)).",
            "",
            self.figure("fig08", fig),
            "",
            self.check("Fig. 8: alpha depends strongly on Q^{N+1}, c^{N+1} (ratio of the "
                       f"largest |alpha| for p = {_w(PAPER_PENALTY)} and p = 1e4; > 2)",
                       a_big / a_small, a_big / a_small > 2.0),
            "",
        ]
        self.md += md
        return reg, paper_like

    def _gain_figures(self, keys: tuple[str, str], reg: Regulator, paper_like: Regulator,
                      units, robot_name: str) -> list[str]:
        md = []
        for key, kind in zip(keys, ("kp", "kv")):
            fig, axes = plots.panels(2)
            word = "Proportional" if kind == "kp" else "Derivative"
            for ax, r, w in ((axes[0], reg, DEFAULT_TERMINAL_WEIGHT),
                             (axes[1], paper_like, PAPER_LIKE_WEIGHT)):
                plots.plot_gains(r, kind, units=units, ax=ax,
                                 title=f"{word} gains, {robot_name}, W = {_w(w)} I")
            md.append(self.figure(key, fig))
        return md + [""]

    def _linearity_checks(self, where: str, reg: Regulator, paper_like: Regulator) -> list[str]:
        md = []
        for r, label in ((reg, f"default W = {_w(DEFAULT_TERMINAL_WEIGHT)}"),
                         (paper_like, f"paper-like W = {_w(PAPER_LIKE_WEIGHT)}")):
            r2p, r2v = diag_r2(r)
            md.append(self.check(f"{where}: Kp close to linear in tau, {label} (smallest R^2 "
                                 f"of the diagonal Kp; >= {R2_LINEAR})", r2p.min(),
                                 r2p.min() >= R2_LINEAR))
            md.append(self.check(f"{where}: Kv close to linear in tau, {label} (smallest R^2 "
                                 f"of the diagonal Kv; >= {R2_LINEAR})", r2v.min(),
                                 r2v.min() >= R2_LINEAR))
        return md

    def _load_runs(self, reg: Regulator, robot: Robot, joint: str, loads=LOADS) -> dict:
        return {m: self.simulate(reg, robot.with_body_mass(joint, m)) for m in loads}

    def _static_rows(self, reg: Regulator, robot: Robot, joint: str, runs: dict) -> list:
        """Per load: the run's errors, its static error and the predicted one (report rows).

        The static error shown is that of the joint with the largest predicted error.
        """
        rows = []
        for m, run in runs.items():
            pred = predicted_static_error(reg, robot.with_body_mass(joint, m))
            sim = run.static_error
            j = int(np.argmax(np.abs(pred))) if np.abs(pred).max() > 0 else Z
            rows.append([f"{m:g} kg", run.max_tracking_error,
                         np.linalg.norm(run.transfer_end_error), sim[j], pred[j],
                         np.abs(run.final_velocity_error).max(), run.max_torque.max(),
                         run.saturated_fraction.max(), run.bounds_respected])
        return rows

    def _static_checks(self, where: str, runs: dict, rows: list, nominal: float,
                       unit: str) -> list[str]:
        """Checks of the closed-loop runs: static error as predicted, bounds, settling."""
        md = []
        for (m, run), row in zip(runs.items(), rows):
            sim, pred = row[3], row[4]
            if m == nominal:
                worst = np.abs(run.static_error).max()
                md.append(self.check(f"{where}, exact load {m:g} kg: no static error "
                                     f"(largest |q - q_end| at the end, {unit}; < 1e-4)",
                                     worst, worst < 1e-4))
                continue
            rel = abs(sim - pred) / abs(pred)
            md.append(self.check(
                f"{where}, real load {m:g} kg: a static error is present and of the "
                f"predicted size (simulated {sim:.4g} {unit} vs predicted {pred:.4g}; "
                f"relative difference <= {STATIC_RTOL:g})",
                rel, abs(sim) > 1e-3 and rel <= STATIC_RTOL))
        ok = all(r.bounds_respected for r in runs.values())
        md.append(self.check(f"{where}: applied torques within the bounds in every run "
                             "(largest |u|)", max(r.max_torque.max() for r in runs.values()), ok))
        still = max(np.abs(r.final_velocity_error).max() for r in runs.values())
        md.append(self.check(f"{where}: every run settles (largest final |q'|, {unit}/s; "
                             "< 1e-2)", still, still < 1e-2))
        return md

    @staticmethod
    def _run_table(rows: list, unit: str) -> str:
        return _table(["real load", f"max |q - q*| transfer [{unit}]",
                       f"|q - q*| at t_sim [{unit}]", f"static error sim [{unit}]",
                       f"predicted [{unit}]", f"final |q'| [{unit}/s]", "peak |u|",
                       "saturated fraction", "within bounds"], rows)

    def loads(self, reg: Regulator, paper_like: Regulator) -> dict:
        """Fig. 9: the three loads under the default design (and the paper-like one)."""
        runs = self._load_runs(reg, self.cart, "z")
        runs_pl = self._load_runs(paper_like, self.cart, "z")
        label = {4.0: "test 1: 4 kg (exact)", 2.0: "test 2: 2 kg", 6.0: "test 3: 6 kg"}
        fig, axes = plots.panels(2)
        for ax, rs, w in ((axes[0], runs, DEFAULT_TERMINAL_WEIGHT),
                          (axes[1], runs_pl, PAPER_LIKE_WEIGHT)):
            plots.plot_error_norm({label[m]: r for m, r in rs.items()}, ax=ax,
                                  title=f"Position error, nominal 4 kg, W = {_w(w)} I")
        md = [
            "## Loads (Fig. 9)",
            "",
            "> Fig. 9 gives the norm of the error between the optimisation problem solution x* "
            "and real position x [...] of tests 1 to 3. [...] The robustness of this new "
            "control strategy is well illustrated by these figures. There is a static error: a "
            "classical result for a proportional derivative regulator.",
            "",
            "Regulator designed on 4 kg; the real robot has 4, 2 or 6 kg on the third axis "
            "(`Robot.with_body_mass(\"z\", m)`), integrated by RK4 (20 steps a period), torque "
            f"held over each period, then {self.cfg.settle:g} s of hold at the goal (the "
            "hold time scales with t_sim in every experiment). Left: "
            "default gains; right: paper-like gains.",
            "",
            self.figure("fig09", fig),
            "",
        ]
        rows = self._static_rows(reg, self.cart, "z", runs)
        rows_pl = self._static_rows(paper_like, self.cart, "z", runs_pl)
        checks = self._static_checks("Fig. 9", runs, rows, 4.0, "m")
        md += [
            f"Default design (W = {_w(DEFAULT_TERMINAL_WEIGHT)} I):",
            "",
            self._run_table(rows, "m"),
            "",
            f"Paper-like design (W = {_w(PAPER_LIKE_WEIGHT)} I):",
            "",
            self._run_table(rows_pl, "m"),
            "",
            *checks,
            "",
            "The static error is the gravity mismatch (m - 4 kg) 9.81 m/s^2 divided by the "
            "hold's proportional gain (`predicted_static_error`); torques stay within the "
            "bounds because the law saturates them; where the requested torque is clipped the "
            "saturated fraction says how often.",
            "",
        ]
        self.md += md
        return runs

    def large(self) -> tuple[Pair, dict]:
        """Figs. 10-12: the large transfer, 0.1 -> 1 m in 0.8 s, |u| <= 75 N."""
        problem = make_problem(self.cart, Q0, Q_LARGE, 0.8, u_min=-75.0, u_max=75.0)
        pair = self.solve_pair("large amplitude, T = 10 ms", problem)
        reg = design_regulator(problem, pair.default)
        runs = self._load_runs(reg, self.cart, "z")
        t_max = problem.duration + 0.5
        curves = {"optimum (reference)": pair.default}
        curves.update({f"closed loop, real {m:g} kg": r for m, r in runs.items()})
        name = "z (third joint)"
        md = [
            "## Large amplitude (Figs. 10-12)",
            "",
            "> Figs. 10, 11 and 12 give, respectively, the evolution of the third joint "
            "position, torque and position error norm. Figs. 5 and 11 show that the motor "
            "torques limits are never exceeded.",
            "",
            "q 0.1 -> 1 m in 0.8 s, |u| <= 75 N, T = 10 ms; the optimum and the closed-loop "
            "runs of tests 1-3 (regulator designed on 4 kg, default gains), shown until "
            f"{t_max:g} s; the error norm over the whole hold.",
            "",
            self.figure("fig10", plots.plot_joint(curves, Z, "position", units=self.units_cart,
                                                  joint_name=name, t_max=t_max,
                                                  title="Third joint position, large amplitude")),
            self.figure("fig11", plots.plot_joint(curves, Z, "torque", units=self.units_cart,
                                                  joint_name=name, t_max=t_max,
                                                  title="Third joint torque, large amplitude")),
            self.figure("fig12", plots.plot_error_norm(
                {f"real {m:g} kg": r for m, r in runs.items()},
                title="Position error, large amplitude")),
            "",
        ]
        rows = self._static_rows(reg, self.cart, "z", runs)
        checks = self._static_checks("Fig. 12", runs, rows, 4.0, "m")
        d = pair.default
        peak = float(np.abs(d.u).max())
        md += [
            self._run_table(rows, "m"),
            "",
            self.check("Fig. 11: the optimal torques never exceed |u| <= 75 N (largest |u*|)",
                       peak, peak <= 75.0 and d.bound_violation == 0.0),
            self.check("Large amplitude: L(u*) equals REFERENCE.md's 171717.686 (|difference|, "
                       "<= 5e-4)", abs(d.cost - REFERENCE_COSTS["large"]),
                       abs(d.cost - REFERENCE_COSTS["large"]) <= 5e-4),
            *checks,
            "",
        ]
        self.md += md
        return pair, runs

    def ma23_experiment(self) -> tuple[Pair, dict]:
        """Figs. 13-14: MA23 gains, 0.1 -> 0.5 rad, |u| <= 100 N m."""
        problem = self.small(self.ma23)
        pair = self.solve_pair("MA23, T = 10 ms", problem)
        reg = design_regulator(problem, pair.default)
        paper_like = design_regulator(problem, pair.default, terminal_weight=PAPER_LIKE_WEIGHT)
        md = [
            "## MA23 (Figs. 13, 14)",
            "",
            "> Figs. 13 and 14 show, respectively, the evolution of the proportional and "
            "derivative gains against time, for a three rotate joints manipulator: the MA23 "
            "robot [...] The gains evolution is still linear.",
            "",
            "q 0.1 -> 0.5 rad on the three joints, |u| <= 100 N m, 0.4 s (the paper gives no "
            "duration for the MA23), T = 10 ms. The MA23 model's numbers are assumptions "
            "(robots/README.md).",
            "",
        ]
        md += self._gain_figures(("fig13", "fig14"), reg, paper_like, self.units_ma23, "MA23")
        md += self._linearity_checks("Figs. 13-14 (MA23)", reg, paper_like)
        runs = self._load_runs(reg, self.ma23, "elbow")
        rows = self._static_rows(reg, self.ma23, "elbow", runs)
        checks = self._static_checks("MA23 closed loop", runs, rows, 4.0, "rad")
        peak = float(np.abs(pair.default.u).max())
        md += [
            "",
            "Closed loop on the MA23 with the forearm (with gripper and load, 4 kg nominal) at "
            "4, 2 and 6 kg (`with_body_mass(\"elbow\", m)`); the static error column is the "
            "joint with the largest predicted error.",
            "",
            self._run_table(rows, "rad"),
            "",
            self.check("MA23: the optimal torques never exceed |u| <= 100 N m (largest |u*|)",
                       peak, peak <= 100.0 and pair.default.bound_violation == 0.0),
            *checks,
            "",
        ]
        self.md += md
        return pair, runs

    def weight_sweep(self, pair: Pair) -> None:
        """The regulator design question: gains, tracking error and torque against W."""
        problem, res = pair.problem, pair.default
        regs, rows = {}, []
        series = {k: [] for k in ("kp", "kv", "e2", "e6", "end2", "end6", "fb", "static6")}
        for W in self.cfg.weights:
            reg = design_regulator(problem, res, terminal_weight=W)
            regs[f"W = {_w(W)} I"] = reg
            run2, run6 = (self.simulate(reg, self.cart.with_body_mass("z", m), settle=0.0)
                          for m in (2.0, 6.0))
            s = reg.summary()
            r2p, r2v = diag_r2(reg)
            static6 = predicted_static_error(reg, self.cart.with_body_mass("z", 6.0))[Z]
            vals = {
                "kp": s["peak_kp"][Z], "kv": s["peak_kv"][Z],
                "e2": run2.max_tracking_error, "e6": run6.max_tracking_error,
                "end2": np.linalg.norm(run2.transfer_end_error),
                "end6": np.linalg.norm(run6.transfer_end_error),
                "fb": max(feedback_peak(run2, reg), feedback_peak(run6, reg)),
                "static6": abs(static6),
            }
            for k, v in vals.items():
                series[k].append(v)
            rows.append([_w(W), vals["kp"], vals["kv"], r2p[Z], r2v[Z], vals["e2"],
                         vals["e6"], vals["end2"], vals["end6"], vals["fb"],
                         max(run2.max_torque.max(), run6.max_torque.max()),
                         s["kp_hold"][Z], vals["static6"]])
        W = list(self.cfg.weights)
        fig = plots.plot_sweep(W, [
            ("peak gain of z", {"Kp [N/m]": series["kp"], "Kv [N s/m]": series["kv"]}),
            ("largest |q - q*| in the transfer [m]", {"real 2 kg": series["e2"],
                                                      "real 6 kg": series["e6"]}),
            ("largest |u - u*| in the transfer [N]", {"2 and 6 kg": series["fb"]}),
        ], xlabel="terminal weight W [-] (W = 2p)",
            title="Regulator design: the terminal weight of the Riccati pass")
        fig16 = plots.plot_gains(regs, "kp", joints=[Z], units=self.units_cart, fit=False,
                                 logy=True, title="Kp of z against time for each W")
        md = [
            "## Regulator design: the terminal weight",
            "",
            "> Other simulation results have also shown that a suitable selection of the "
            "initial conditions (choice of Q^{N+1} and c^{N+1}) in computing the feedback "
            "gains also plays an important role in reducing position and velocity errors in "
            "tracking the desired path x*.",
            "",
            "Gains of a Riccati pass along the exact optimum (test 1, T = 10 ms) with terminal "
            "weight W (Q^{N+1} = W, c^{N+1} = 0); closed loop on the real 2 and 6 kg robots "
            "during the transfer; the static error of the hold with 6 kg is predicted "
            "(`predicted_static_error`).",
            "",
            _table(["W", "peak Kp_z [N/m]", "peak Kv_z [N s/m]", "R² Kp_z", "R² Kv_z",
                    "max err 2 kg [m]", "max err 6 kg [m]", "err at t_sim 2 kg [m]",
                    "err at t_sim 6 kg [m]", "peak |u - u*| [N]", "peak |u| [N]",
                    "hold Kp_z [N/m]", "static err 6 kg [m]"], rows),
            "",
            self.figure("fig15", fig),
            self.figure("fig16", fig16),
            "",
        ]
        if len(W) > 1:
            kp = series["kp"]
            md.append(self.check("Design sweep: the peak gain grows with W (peak Kp_z at the "
                                 "largest over the smallest W)", kp[-1] / kp[0],
                                 all(b > a for a, b in zip(kp, kp[1:]))))
            i_def = W.index(DEFAULT_TERMINAL_WEIGHT) if DEFAULT_TERMINAL_WEIGHT in W else -1
            e = [max(a, b) for a, b in zip(series["e2"], series["e6"])]
            md.append(self.check(
                f"Design sweep: W = {_w(W[i_def])} tracks a +-50 % load at least twice as well "
                f"as W = {_w(W[0])} (ratio of the largest errors)", e[i_def] / e[0],
                e[i_def] / e[0] <= 0.5))
            if W[-1] > W[i_def]:
                md.append(self.check(
                    f"Design sweep: beyond W = {_w(W[i_def])} the tracking error gains little "
                    f"(largest error at W = {_w(W[-1])} over that at {_w(W[i_def])}; >= 0.8) while "
                    "the peak gain grows", e[-1] / e[i_def], e[-1] / e[i_def] >= 0.8))
        md += [
            "",
            "Small W gives the paper's near-linear gains but gains so low that a +-50 % load "
            "error costs decimetres; each decade of W up to about 2e7 cuts the tracking error, "
            "beyond it the error stays near its limit while the gains (and the torque the "
            "regulator adds to measurement noise) keep growing. The default design takes "
            f"W = {_w(DEFAULT_TERMINAL_WEIGHT)} I; `design_regulator(terminal_weight=2 * p)` "
            "gives the paper-like gains.",
            "",
        ]
        self.md += md

    def methods(self) -> None:
        """The default method beside the paper's, for every experiment."""
        rows = []
        for pair in self.comparison:
            for label, r in (("default", pair.default), (f"paper, p = {_w(PAPER_PENALTY)}",
                                                         pair.paper)):
                its = len(r.iterations) - (1 if r.method == "paper" else 0)
                rows.append([pair.name, label, r.status.value, r.cost,
                             position_miss(pair.problem, r), r.terminal_error,
                             r.bound_violation, its, r.solve_time])
        md = [
            "## Default method beside the paper's",
            "",
            "Every transfer above solved by both methods, from gravity compensation. "
            "Iterations are forward passes (the paper method's first row of Table 1 is the "
            "initial guess); times are wall-clock on this machine.",
            "",
            _table(["experiment", "method", "status", "L(u)", "max|q_N - q_end|",
                    "max|x_N - x_end|", "bound violation", "iterations", "time [s]"], rows),
            "",
        ]
        worst = max(p.default.terminal_error for p in self.comparison)
        viol_d = max(p.default.bound_violation for p in self.comparison)
        viol_p = max(p.paper.bound_violation for p in self.comparison)
        md += [
            self.check("Default method: every experiment reaches its goal (largest "
                       "max|x_N - x_end|, <= 1e-8)", worst, worst <= 1e-8),
            self.check("Default method: no torque outside its bounds (largest violation)",
                       viol_d, viol_d == 0.0),
            self.check(f"Paper method (p = {_w(PAPER_PENALTY)}): no torque outside its bounds "
                       "(largest violation; the multipliers only approach the bounds)",
                       viol_p, viol_p == 0.0),
            "",
        ]
        self.md += md

    def playbacks(self, cart: tuple, ma23: tuple) -> None:
        written = _write_playbacks(self.out, [
            (PLAYBACKS[0], self.cart, cart[0].default, cart[1]),
            (PLAYBACKS[1], self.ma23, ma23[0].default, ma23[1]),
        ], self.progress)
        md = ["## Playback", ""]
        if written:
            md += [f"- [{p.name}]({p.name}): the optimum (solid) and the closed-loop runs "
                   "with 2 and 6 kg (translucent), self-contained meshcat pages." for p in written]
        else:
            md.append("Not written (html=False or ddp_pin.view unavailable).")
        md.append("")
        self.md += md

    # ------------------------------------------------------------------ report
    def write_report(self, elapsed: float) -> None:
        import pinocchio

        held = sum(c["holds"] for c in self.checks)
        load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
        head = [
            "# Reproduction of Bestaoui (1991), section 4",
            "",
            f"Written by `ddp-pin reproduce`{' --quick' if self.cfg.quick else ''} on "
            f"{datetime.datetime.now().isoformat(timespec='seconds')} in {elapsed:.1f} s "
            f"({os.cpu_count()} cores, load average {load[0]:.2f}; Python "
            f"{platform.python_version()}, Pinocchio {pinocchio.__version__}).",
            "",
        ]
        if self.cfg.quick:
            head += ["**Quick run**: a reduced set (periods "
                     f"{', '.join(_ms(d) for d in self.cfg.periods)}, {self.cfg.settle:g} s of "
                     "hold, a short sweep); its values are not the reproduction.", ""]
        head += [
            "Every transfer is solved with the URDF position limits held at every knot (the "
            "default of `make_problem`; the paper's problem has none). The Cartesian and MA23 "
            "moves of the paper stay inside them, so the figures are those of the paper's "
            "problem as stated (`--ignore-position-limits` gives the same).",
            "",
            f"**{held} of {len(self.checks)} checks hold** (list at the end, and in "
            "`summary.json`). Figures 15 and 16 are not in the paper.",
            "",
        ]
        tail = ["## Checks", "", _table(["claim", "value", "holds"],
                                        [[c["claim"], c["value"], c["holds"]]
                                         for c in self.checks]), ""]
        (self.out / "report.md").write_text("\n".join(head + self.md + tail), encoding="utf-8")
        (self.out / "summary.json").write_text(json.dumps(self.checks, indent=1), encoding="utf-8")


def _write_playbacks(out_dir: Path, entries: Sequence[tuple], progress: Callable | None = None
                     ) -> list[Path]:
    """Write one meshcat page per entry ``(file name, robot, nominal, {load: run})``.

    ``ddp_pin.view`` is imported here, so that a missing meshcat (or view module) skips
    the pages with a printed note instead of failing the reproduction.
    """
    say = progress or print
    try:
        from . import view
    except ImportError as exc:
        say(f"playback pages skipped: ddp_pin.view unavailable ({exc})")
        return []
    written = []
    for name, robot, nominal, runs in entries:
        perturbed = {f"load {m:g} kg": r for m, r in runs.items() if m != 4.0}
        try:
            tracks = view.make_tracks(robot, nominal, perturbed)
            written.append(view.export_html(tracks, Path(out_dir) / name))
        except Exception as exc:  # a missing optional dependency, or a view bug
            say(f"playback page {name} skipped: {type(exc).__name__}: {exc}")
    return written


def reproduce(
    out_dir: str | Path,
    quick: bool = False,
    html: bool = True,
    progress: Callable[[str], Any] | None = print,
) -> list[dict]:
    """Run every experiment of the paper's section 4 and write figures, table and report.

    Args:
        out_dir: output folder (created).
        quick: a reduced, fast set (two sampling periods, two penalties, a two-point
            sweep, small PNGs) that still writes every file, and whose checks have the
            full run's verdicts (`unexpected`).
        html: also write the meshcat playback pages (skipped with a note when
            ``ddp_pin.view`` or meshcat is unavailable).
        progress: called with one line per experiment (elapsed time); None for silence.

    Returns:
        The checks of the report, each ``{"claim": str, "value": float | str,
        "holds": bool}`` (also written to ``summary.json``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = _Reproduction(out, QUICK if quick else Config(), html, progress)
    with run.stage(f"sampling periods {', '.join(_ms(d) for d in run.cfg.periods)} "
                   "(Figs. 3-5), both methods"):
        pairs = run.sampling()
    test1 = pairs[PERIOD] if PERIOD in pairs else run.solve_pair("small amplitude, T = 10 ms",
                                                                 run.small(run.cart))
    with run.stage("Table 1 and the paper's penalty"):
        run.table1(test1)
    with run.stage("gains and alpha (Figs. 6-8)"):
        reg, paper_like = run.gains_and_alpha(test1)
    with run.stage("closed loop, loads 4, 2, 6 kg (Fig. 9)"):
        small_runs = run.loads(reg, paper_like)
    with run.stage("large amplitude (Figs. 10-12)"):
        run.large()
    with run.stage("MA23 (Figs. 13-14)"):
        ma23 = run.ma23_experiment()
    with run.stage(f"terminal-weight sweep, {len(run.cfg.weights)} weights"):
        run.weight_sweep(test1)
    with run.stage("method comparison"):
        run.methods()
    if html:
        with run.stage("playback pages"):
            run.playbacks((test1, small_runs), ma23)
    else:
        run.md += ["## Playback", "", "Not written (`--no-html`).", ""]
    elapsed = time.perf_counter() - run.t0
    run.write_report(elapsed)
    if run.progress:
        held = sum(c["holds"] for c in run.checks)
        run.progress(f"[{elapsed:7.1f} s] wrote {out}/report.md: {held} of {len(run.checks)} "
                     "checks hold")
    return run.checks
