"""Table 1: the paper's method on test 1, and the choice of its penalty p."""

from __future__ import annotations

import csv

import numpy as np

from ..metrics import monotone_decreasing, position_miss
from ..solver import solve
from .config import PAPER_PENALTY, REFERENCE_COSTS, Z
from .context import Context, Pair
from .report import Section, SectionWriter, ms, w


def write_csv(path, recs) -> None:
    """``table1.csv``: one row per iteration record of the paper-method solve."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(
            ["iteration", "L", "rho", "difference", "J", "terminal_error", "bound_violation"]
        )
        for r in recs:
            out.writerow(
                [
                    r.iteration,
                    f"{r.cost:.6f}",
                    f"{r.rho:g}",
                    "" if not np.isfinite(r.decrease) else f"{r.decrease:.6g}",
                    f"{r.merit:.6f}",
                    f"{r.terminal_error:.6g}",
                    f"{r.bound_violation:.6g}",
                ]
            )


def run(ctx: Context, pair: Pair) -> Section:
    """Table 1 from the paper-method solve of test 1, and the paper-method penalty table."""
    res, problem = pair.paper, pair.problem
    recs = res.iterations
    write_csv(ctx.out / "table1.csv", recs)
    rows = [
        [r.iteration, r.cost, r.rho, r.decrease, r.merit, r.terminal_error, r.bound_violation]
        for r in recs
    ]
    s = SectionWriter("Table 1: the paper's method on test 1")
    s.text(
        "> For stability, the function should always be decreasing (see Table 1). [...] "
        "Most times, ρ = 1.",
        "",
        f"Paper method (eqns 14-33: multipliers on the bounds, penalty "
        f"p |x_N - x_end|^2 with p = {w(PAPER_PENALTY)}, frozen E, rho halved until "
        f"J(u(rho)) - J(u^-) < c rho), test 1 at T = {ms(problem.dt)}, from gravity "
        "compensation. L = 1/2 sum u'u (eqn 10); J the function of eqn 14 after the step "
        "(energy + multiplier terms + penalty; the multipliers are updated after each "
        "step, so J is not comparable from row to row); difference = decrease of J in "
        "the step (the paper's L(u(rho)) - L(u)). Also in `table1.csv`.",
        "",
    )
    s.table(
        ["iteration", "L(u)", "rho", "difference", "J", "max|x_N - x_end|", "bound violation [N]"],
        rows,
        digits=10,
    )
    s.text("")
    diffs = [r.decrease for r in recs[1:]]
    L = [r.cost for r in recs[1:]]
    s.check(
        "Table 1: every step decreases the function it minimises (smallest difference)",
        min(diffs) if diffs else float("nan"),
        bool(diffs) and min(diffs) > 0,
    )
    s.check(
        "Table 1: L(u) decreases from row to row after the first (number of rises)",
        sum(b > a for a, b in zip(L, L[1:])),
        monotone_decreasing(L),
    )
    ones = float(np.mean([r.rho == 1.0 for r in recs[1:]])) if len(recs) > 1 else 0.0
    s.check("Table 1: rho = 1 most times (fraction of steps)", ones, ones >= 0.5)
    s.text(
        "",
        "The paper's own numbers (L x 10 from 29879.89 down to 2517.28 in 17 rows) cannot "
        "be compared: the paper gives no model data beyond the 4 kg third axis, and on a "
        "linear model DDP with a penalty needs one step when no bound is active; the rows "
        "after the second are the multiplier updates that bring the torque of axis x back "
        "to the 100 N bound.",
        "",
    )
    # the penalty table
    s.text(
        "### The penalty p",
        "",
        "> The penalty parameter p can be chosen arbitrarily (e.g. 10, 100, 1000), "
        "depending on the desired precision.",
        "",
    )
    penalty_rows: list[list[object]] = []
    miss = {}
    for p in ctx.cfg.penalties:
        r = solve(problem, method="paper", penalty=p)
        miss[p] = position_miss(problem, r)
        Ls = [x.cost for x in r.iterations[1:]]
        penalty_rows.append(
            [
                f"paper, p = {w(p)}",
                r.status.value,
                r.cost,
                miss[p],
                r.terminal_error,
                r.bound_violation,
                len(r.iterations) - 1,
                monotone_decreasing(Ls),
                float(r.q[:, Z].min()),
            ]
        )
    d = pair.default
    penalty_rows.append(
        [
            "default (exact terminal state)",
            d.status.value,
            d.cost,
            position_miss(problem, d),
            d.terminal_error,
            d.bound_violation,
            len(d.iterations),
            "-",
            float(d.q[:, Z].min()),
        ]
    )
    s.table(
        [
            "method",
            "status",
            "L(u)",
            "max|q_N - q_end| [m]",
            "max|x_N - x_end|",
            "bound violation [N]",
            "iterations",
            "L decreasing after row 1",
            "lowest q_z [m]",
        ],
        penalty_rows,
    )
    s.text(
        "",
        f"p = {w(PAPER_PENALTY)} is used for Table 1 and for the comparison of methods: it "
        "is where the penalised problem starts to resemble the true one (a miss of "
        "centimetres), and its Table 1 has the paper's shape. Smaller p are cheaper "
        "in energy because they give up the goal: with p <= 1000 the arm barely "
        "pushes and the z axis falls under gravity (lowest q_z < 0, below its joint "
        "limit: the solver calls such a path stalled, as the paper's method does not hold "
        "the position limits). Larger p (1e8) gets to millimetres, but L then rises "
        "from row to row as the multipliers trade energy for the bound. The default "
        "method reaches the goal to 1e-8 with the bounds exact.",
        "",
    )
    suggested = [p for p in ctx.cfg.penalties if p <= 1e3]
    if suggested:
        best = min(miss[p] for p in suggested)
        s.check(
            "Section 2: the suggested penalties p = 10 .. 1000 reach the "
            "goal within 1 cm (smallest position miss, m)",
            best,
            best <= 0.01,
        )
    if 1e4 in miss:
        s.check(
            "docs/findings.md: p = 1e4 misses the goal by about 0.4 m "
            "(largest position miss, m; 0.3 .. 0.6 accepted)",
            miss[1e4],
            0.3 <= miss[1e4] <= 0.6,
        )
    s.check(
        f"Paper method, p = {w(PAPER_PENALTY)}: terminal error left at "
        f"T = {ms(problem.dt)} (largest position miss, m; under 5 cm)",
        position_miss(problem, res),
        position_miss(problem, res) < 0.05,
    )
    s.check(
        "Default method: goal reached to the solver's tolerance (max|x_N - x_end|, <= 1e-8)",
        d.terminal_error,
        d.terminal_error <= 1e-8,
    )
    s.check(
        "Default method: L(u*) of test 1 equals docs/findings.md's 205618.526 "
        "(two independent solvers; |difference|, <= 5e-4)",
        abs(d.cost - REFERENCE_COSTS["small"]),
        abs(d.cost - REFERENCE_COSTS["small"]) <= 5e-4,
    )
    s.text("")
    return s.section()
