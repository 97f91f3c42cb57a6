"""Figs. 13-14: the MA23's gains, 0.1 -> 0.5 rad, |u| <= 100 N m, and its closed loop."""

from __future__ import annotations

import numpy as np

from ..regulator import design_regulator
from .config import PAPER_LIKE_WEIGHT
from .context import Context, Pair
from .gains import gain_figures, linearity_checks
from .loads import range_note, run_table, static_checks, static_rows
from .report import Section, SectionWriter


def run(ctx: Context) -> tuple[Section, tuple[Pair, dict]]:
    """Solve the MA23's small transfer by both methods; gains and the three loads.

    Returns:
        The section, and (the `Pair`, forearm mass [kg] -> closed-loop run).
    """
    problem = ctx.small(ctx.ma23)
    pair = ctx.solve_pair("MA23, T = 10 ms", problem)
    reg = design_regulator(pair.default)
    paper_like = design_regulator(pair.default, terminal_weight=PAPER_LIKE_WEIGHT)
    s = SectionWriter("MA23 (Figs. 13, 14)")
    s.text(
        "> Figs. 13 and 14 show, respectively, the evolution of the proportional and "
        "derivative gains against time, for a three rotate joints manipulator: the MA23 "
        "robot [...] The gains evolution is still linear.",
        "",
        "q 0.1 -> 0.5 rad on the three joints, |u| <= 100 N m, 0.4 s (the paper gives no "
        "duration for the MA23), T = 10 ms. The MA23 model's numbers are assumptions "
        "(robots/README.md).",
        "",
    )
    gain_figures(ctx, s, ("fig13", "fig14"), reg, paper_like, ctx.units_ma23, "MA23")
    linearity_checks(s, "Figs. 13-14 (MA23)", reg, paper_like)
    runs = ctx.load_runs(reg, ctx.ma23)
    rows = static_rows(reg, ctx.ma23, runs)
    checks = static_checks(s, "MA23 closed loop", runs, rows, "rad")
    peak = float(np.abs(pair.default.u).max())
    s.text(
        "",
        "Closed loop on the MA23 with the forearm (with gripper and load, 4 kg nominal) at "
        '4, 2 and 6 kg (`with_body_mass("elbow", m)`); the static error column is the '
        "joint with the largest predicted error.",
        "",
    )
    s.place(run_table(rows, "rad"))
    s.text("", range_note(runs, rows, "rad"), "")
    s.check(
        "MA23: the optimal torques never exceed |u| <= 100 N m (largest |u*|)",
        peak,
        peak <= 100.0 and pair.default.bound_violation == 0.0,
    )
    s.place(*checks)
    s.text("")
    return s.section(), (pair, runs)
