"""The default method beside the paper's, for every transfer the experiments solved."""

from __future__ import annotations

from ..metrics import position_miss
from .config import PAPER_PENALTY
from .context import Context
from .report import Section, SectionWriter, w


def run(ctx: Context) -> Section:
    """The comparison table of every `Pair` in ``ctx.comparison``, and its checks."""
    rows = []
    for pair in ctx.comparison:
        for label, r in (("default", pair.default), (f"paper, p = {w(PAPER_PENALTY)}", pair.paper)):
            its = r.iterations_done
            rows.append(
                [
                    pair.name,
                    label,
                    r.status.value,
                    r.cost,
                    position_miss(pair.problem, r),
                    r.terminal_error,
                    r.bound_violation,
                    its,
                    r.solve_time,
                ]
            )
    s = SectionWriter("Default method beside the paper's")
    s.text(
        "Every transfer above solved by both methods, from gravity compensation. "
        "Iterations are forward passes (the paper method's first row of Table 1 is the "
        "initial guess); times are wall-clock on this machine.",
        "",
    )
    s.table(
        [
            "experiment",
            "method",
            "status",
            "L(u)",
            "max|q_N - q_end|",
            "max|x_N - x_end|",
            "bound violation",
            "iterations",
            "time [s]",
        ],
        rows,
    )
    s.text("")
    worst = max(p.default.terminal_error for p in ctx.comparison)
    viol_d = max(p.default.bound_violation for p in ctx.comparison)
    viol_p = max(p.paper.bound_violation for p in ctx.comparison)
    s.check(
        "Default method: every experiment reaches its goal (largest max|x_N - x_end|, <= 1e-8)",
        worst,
        worst <= 1e-8,
    )
    s.check(
        "Default method: no torque outside its bounds (largest violation)", viol_d, viol_d == 0.0
    )
    s.check(
        f"Paper method (p = {w(PAPER_PENALTY)}): no torque outside its bounds "
        "(largest violation; the multipliers only approach the bounds)",
        viol_p,
        viol_p == 0.0,
    )
    s.text("")
    return s.section()
