"""Figs. 6-8: the regulator gains of the default and of a paper-like design, and alpha."""

from __future__ import annotations

import numpy as np

from .. import plots
from ..metrics import diag_r2
from ..regulator import DEFAULT_TERMINAL_WEIGHT, Regulator, design_regulator
from ..solver import solve
from .config import PAPER_LIKE_WEIGHT, PAPER_PENALTY, R2_LINEAR
from .context import Context, Pair
from .report import SectionWriter, fmt, w


def gain_figures(
    ctx: Context,
    s: SectionWriter,
    keys: tuple[str, str],
    reg: Regulator,
    paper_like: Regulator,
    units,
    robot_name: str,
) -> None:
    """The Kp and Kv figures (``keys``), default design left, paper-like right."""
    for key, kind in zip(keys, ("kp", "kv")):
        fig, axes = plots.panels(2)
        word = "Proportional" if kind == "kp" else "Derivative"
        for ax, r, weight in (
            (axes[0], reg, DEFAULT_TERMINAL_WEIGHT),
            (axes[1], paper_like, PAPER_LIKE_WEIGHT),
        ):
            plots.plot_gains(
                r, kind, units=units, ax=ax, title=f"{word} gains, {robot_name}, W = {w(weight)} I"
            )
        s.place(ctx.figure(key, fig))
    s.text("")


def linearity_checks(s: SectionWriter, where: str, reg: Regulator, paper_like: Regulator) -> None:
    """Checks of the paper's "the evolution is linear": R^2 of the gain fits (eqn 37)."""
    for r, label in (
        (reg, f"default W = {w(DEFAULT_TERMINAL_WEIGHT)}"),
        (paper_like, f"paper-like W = {w(PAPER_LIKE_WEIGHT)}"),
    ):
        r2p, r2v = diag_r2(r)
        s.check(
            f"{where}: Kp close to linear in tau, {label} (smallest R^2 "
            f"of the diagonal Kp; >= {R2_LINEAR})",
            r2p.min(),
            r2p.min() >= R2_LINEAR,
        )
        s.check(
            f"{where}: Kv close to linear in tau, {label} (smallest R^2 "
            f"of the diagonal Kv; >= {R2_LINEAR})",
            r2v.min(),
            r2v.min() >= R2_LINEAR,
        )


def run(ctx: Context, pair: Pair):
    """Figs. 6-8 on test 1.

    Returns:
        The section, the default regulator and the paper-like one.
    """
    problem, res = pair.problem, pair.default
    reg = design_regulator(res)
    paper_like = design_regulator(res, terminal_weight=PAPER_LIKE_WEIGHT)
    s = SectionWriter("Regulator gains (Figs. 6, 7) and alpha (Fig. 8)")
    s.text(
        "> Figs. 6 and 7 give the evolution of the regulator gains against the time for "
        "the three joints. It can be seen that the evolution is linear.",
        "",
        "The reference is the exact optimum; the gains come from a Riccati pass along it "
        "with a finite terminal weight W (`ddp_pin.regulator`: with the exact terminal "
        "state the DDP gains grow without bound towards t_sim). Left: the default "
        f"W = {w(DEFAULT_TERMINAL_WEIGHT)} I (the paper's "
        f"p = {w(DEFAULT_TERMINAL_WEIGHT / 2)}); right: a paper-like "
        f"W = {w(PAPER_LIKE_WEIGHT)} I (p = {w(PAPER_LIKE_WEIGHT / 2)}; on "
        "this linear arm these are exactly -beta of the paper-method solve with that p). "
        "Dashed: the least-squares line in tau = t / t_sim (eqns 37-38), R^2 in the legend.",
        "",
    )
    gain_figures(ctx, s, ("fig06", "fig07"), reg, paper_like, ctx.units_cart, "Cartesian arm")
    linearity_checks(s, "Figs. 6-7 (Cartesian)", reg, paper_like)
    # alpha
    firsts = {}
    for p in (1e4, PAPER_PENALTY):
        firsts[f"p = {w(p)}"] = solve(problem, method="paper", penalty=p, max_iter=1)
    fig = plots.plot_alpha(
        firsts,
        joint_names=ctx.cart.joint_names,
        units=ctx.units_cart,
        title="alpha of the first backward run (from gravity compensation)",
    )
    a_small, a_big = (float(np.abs(r.alpha).max()) for r in firsts.values())
    s.text(
        "",
        "> Fig. 8 shows the evolution of the α term, for the three joints. [...] The term "
        "α depends strongly on the initial choice of Q and c.",
        "",
        "At convergence alpha is the remaining Newton step and vanishes (largest |alpha| "
        f"{fmt(np.abs(pair.paper.alpha).max())} N for the paper method, "
        f"{fmt(np.abs(res.alpha).max())} N for the default method), so the figure shows "
        "the alpha of the first backward run, from gravity compensation, for two "
        "penalties (Q^{N+1} = 2p I, c^{N+1} = 2p (x_N - x_end)).",
        "",
    )
    s.place(ctx.figure("fig08", fig))
    s.text("")
    s.check(
        "Fig. 8: alpha depends strongly on Q^{N+1}, c^{N+1} (ratio of the "
        f"largest |alpha| for p = {w(PAPER_PENALTY)} and p = 1e4; > 2)",
        a_big / a_small,
        a_big / a_small > 2.0,
    )
    s.text("")
    return s.section(), reg, paper_like
