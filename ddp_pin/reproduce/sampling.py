"""Figs. 3-5: the small transfer at several sampling periods (smoothness of the control)."""

from __future__ import annotations

import numpy as np

from .. import plots
from ..metrics import smoothness, torque_step
from ..regulator import design_regulator
from ..simulate import simulate_closed_loop
from .config import SMOOTH_TOL, Z
from .context import Context, Pair
from .report import Section, SectionWriter, ms


def run(ctx: Context) -> tuple[Section, dict[float, Pair]]:
    """Solve the small transfer at each period of the set, by both methods.

    Returns:
        The section, and period [s] -> `Pair` (the comparison keeps them too).
    """
    pairs = {}
    for dt in ctx.cfg.periods:
        problem = ctx.small(ctx.cart, dt)
        pairs[dt] = ctx.solve_pair(f"small amplitude, T = {ms(dt)}", problem)
    finest = min(pairs)
    labels = {dt: f"T = {ms(dt)} ({1 / dt:.0f} Hz)" for dt in pairs}
    results = {labels[dt]: pairs[dt].default for dt in pairs}
    s = SectionWriter("Sampling period (Figs. 3-5)")
    s.text(
        "Small amplitude: q 0.1 -> 0.5 m on the three axes in 0.4 s, |u| <= 100 N, third "
        'axis plus load 4 kg. The paper\'s text names the periods "2.5, 10, 20 and 50 ms" '
        "and then describes curves for 25 ms: 2.5, 10, 25 and 50 ms are used here. The "
        "curves are the exact optimum (default method).",
        "",
        "> For δt = 2.5 and 10 ms see curve 1, for δt = 25 ms see curve 2 and for "
        "δt = 50 ms, see curve 3. [...] the choice of the sampling rate should be no less "
        "than 60 Hz (T ≤ 11 ms) to achieve a sufficiently smooth control for most motions.",
        "",
    )
    name = "z (third joint)"
    for key, quantity in (("fig03", "position"), ("fig04", "velocity"), ("fig05", "torque")):
        fig = plots.plot_joint(
            results,
            Z,
            quantity,
            units=ctx.units_cart,
            joint_name=name,
            title=f"Third joint {quantity}, sampling periods",
        )
        s.place(ctx.figure(key, fig))
    s.text("")
    # exact-model closed loop at each period: the discretisation error of the plan
    exact_err = {}
    for dt, pair in pairs.items():
        reg = design_regulator(pair.default)
        exact_err[dt] = simulate_closed_loop(reg, ctx.cart, settle_time=0.0).max_tracking_error
    s_q = {dt: smoothness(pairs[finest].default, pairs[dt].default, Z, 0.4) for dt in pairs}
    s_u = {dt: torque_step(pairs[dt].default, Z) for dt in pairs}
    rows = [
        [
            ms(dt),
            pairs[dt].problem.N,
            pairs[dt].default.cost,
            100 * s_q[dt],
            100 * s_u[dt],
            1e3 * exact_err[dt],
            np.abs(pairs[dt].default.u).max(),
        ]
        for dt in pairs
    ]
    s.text(
        f"Smoothness S(T) = max over t of |q_z^T(t) - q_z^{ms(finest)}(t)| / 0.4 m "
        "(piecewise-linear signals of eqn 6); the torque staircase is the largest jump "
        "between periods relative to the torque range; the exact-model error is the "
        "largest |q - q*| when the plan is run, under the regulator, on the continuous "
        "robot with the nominal 4 kg (RK4, torque held over each period).",
        "",
    )
    s.table(
        [
            "T",
            "N",
            "L(u*)",
            "S(T) [%]",
            "torque staircase [%]",
            "exact-model error [mm]",
            "peak |u*| [N]",
        ],
        rows,
    )
    s.text("")
    smooth = [dt for dt in pairs if dt <= 1 / 60]
    rough = [dt for dt in pairs if dt > 1 / 60]
    if len(pairs) > 1:
        worst_smooth = max(s_q[dt] for dt in smooth) if smooth else 0.0
        s.check(
            f"Figs. 3-5: at T <= 11 ms (>= 60 Hz) the third joint follows the "
            f"{ms(finest)} curve within {100 * SMOOTH_TOL:g} % of the move (largest S)",
            worst_smooth,
            worst_smooth <= SMOOTH_TOL,
        )
        if rough:
            best_rough = min(s_q[dt] for dt in rough)
            s.check(
                f"Figs. 3-5: at T = {', '.join(ms(d) for d in rough)} the curves depart "
                f"from it by more than {100 * SMOOTH_TOL:g} % (smallest S)",
                best_rough,
                best_rough > SMOOTH_TOL,
            )
        ordered = [s_q[dt] for dt in sorted(pairs)]
        s.check(
            "Figs. 3-5: S(T) grows with T (Euler is first order)",
            " < ".join(f"{100 * x:.2f} %" for x in ordered),
            all(b > a for a, b in zip(ordered, ordered[1:])),
        )
    errs = [exact_err[dt] for dt in sorted(pairs)]
    s.check(
        "Closed loop on the exact model tracks the plan within the discretisation error, "
        "which grows with T (largest |q - q*| in mm, by increasing T)",
        " < ".join(f"{1e3 * e:.2f}" for e in errs),
        all(b > a for a, b in zip(errs, errs[1:])),
    )
    peak = max(np.abs(p.default.u).max() for p in pairs.values())
    viol = max(p.default.bound_violation for p in pairs.values())
    s.check(
        "Fig. 5: the optimal torques never exceed |u| <= 100 N (largest |u*| over every T)",
        peak,
        viol == 0.0 and peak <= 100.0,
    )
    s.text(
        "",
        "S(T) grows about linearly with T (the error of Euler's scheme): the 60 Hz rule is "
        "a tolerance, not a threshold of the method. With a 2 % tolerance it selects "
        "T <= 10 ms as the paper says.",
        "",
    )
    return s.section(), pairs
