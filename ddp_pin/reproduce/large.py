"""Figs. 10-12: the large transfer, 0.1 -> 1 m in 0.8 s, |u| <= 75 N, and its closed loop."""

from __future__ import annotations

import numpy as np

from .. import plots
from ..problem import make_problem
from ..regulator import design_regulator
from ..result import SolveResult
from ..simulate import ClosedLoopResult
from .config import Q0, Q_LARGE, REFERENCE_COSTS, Z
from .context import Context, Pair
from .loads import range_note, run_table, static_checks, static_rows
from .report import Section, SectionWriter


def run(ctx: Context) -> tuple[Section, tuple[Pair, dict]]:
    """Solve the large transfer by both methods; the closed loop under the three loads.

    Returns:
        The section, and (the `Pair`, mass [kg] -> closed-loop run).
    """
    problem = make_problem(ctx.cart, Q0, Q_LARGE, 0.8, u_min=-75.0, u_max=75.0)
    pair = ctx.solve_pair("large amplitude, T = 10 ms", problem)
    reg = design_regulator(pair.default)
    runs = ctx.load_runs(reg, ctx.cart)
    t_max = problem.duration + 0.5
    curves: dict[str, SolveResult | ClosedLoopResult] = {"optimum (reference)": pair.default}
    curves.update({f"closed loop, real {m:g} kg": r for m, r in runs.items()})
    name = "z (third joint)"
    s = SectionWriter("Large amplitude (Figs. 10-12)")
    s.text(
        "> Figs. 10, 11 and 12 give, respectively, the evolution of the third joint "
        "position, torque and position error norm. Figs. 5 and 11 show that the motor "
        "torques limits are never exceeded.",
        "",
        "q 0.1 -> 1 m in 0.8 s, |u| <= 75 N, T = 10 ms; the optimum and the closed-loop "
        "runs of tests 1-3 (regulator designed on 4 kg, default gains), shown until "
        f"{t_max:g} s; the error norm over the whole hold.",
        "",
    )
    s.place(
        ctx.figure(
            "fig10",
            plots.plot_joint(
                curves,
                Z,
                "position",
                units=ctx.units_cart,
                joint_name=name,
                t_max=t_max,
                title="Third joint position, large amplitude",
            ),
        ),
        ctx.figure(
            "fig11",
            plots.plot_joint(
                curves,
                Z,
                "torque",
                units=ctx.units_cart,
                joint_name=name,
                t_max=t_max,
                title="Third joint torque, large amplitude",
            ),
        ),
        ctx.figure(
            "fig12",
            plots.plot_error_norm(
                {f"real {m:g} kg": r for m, r in runs.items()},
                title="Position error, large amplitude",
            ),
        ),
    )
    s.text("")
    rows = static_rows(reg, ctx.cart, runs)
    checks = static_checks(s, "Fig. 12", runs, rows, "m")
    d = pair.default
    peak = float(np.abs(d.u).max())
    s.place(run_table(rows, "m"))
    s.text("", range_note(runs, rows, "m"), "")
    s.check(
        "Fig. 11: the optimal torques never exceed |u| <= 75 N (largest |u*|)",
        peak,
        peak <= 75.0 and d.bound_violation == 0.0,
    )
    s.check(
        "Large amplitude: L(u*) equals docs/findings.md's 171717.686 (|difference|, <= 5e-4)",
        abs(d.cost - REFERENCE_COSTS["large"]),
        abs(d.cost - REFERENCE_COSTS["large"]) <= 5e-4,
    )
    s.place(*checks)
    s.text("")
    return s.section(), (pair, runs)
