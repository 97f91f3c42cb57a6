"""The regulator design question: gains, tracking error and torque against the weight W."""

from __future__ import annotations

import numpy as np

from .. import plots
from ..metrics import diag_r2, feedback_peak
from ..regulator import DEFAULT_TERMINAL_WEIGHT, design_regulator
from ..scenarios import LOADS, loaded_robots, regulated_runs
from ..simulate import predicted_static_error
from .config import Z
from .context import Context, Pair
from .report import Section, SectionWriter, w


def run(ctx: Context, pair: Pair) -> Section:
    """Design the regulator of test 1 with each weight of the set; run it on 2 and 6 kg."""
    res = pair.default
    light, heavy = LOADS
    real = loaded_robots(ctx.cart, LOADS)
    regs, rows = {}, []
    series: dict[str, list[float]] = {
        k: [] for k in ("kp", "kv", "e2", "e6", "end2", "end6", "fb", "static6")
    }
    for weight in ctx.cfg.weights:
        reg = design_regulator(res, terminal_weight=weight)
        regs[f"W = {w(weight)} I"] = reg
        runs = regulated_runs(reg, real, settle_time=0.0)
        run2, run6 = runs[light], runs[heavy]
        summary = reg.summary()
        r2p, r2v = diag_r2(reg)
        static6 = predicted_static_error(reg, real[heavy])[Z]
        vals = {
            "kp": summary["peak_kp"][Z],
            "kv": summary["peak_kv"][Z],
            "e2": run2.max_tracking_error,
            "e6": run6.max_tracking_error,
            "end2": np.linalg.norm(run2.transfer_end_error),
            "end6": np.linalg.norm(run6.transfer_end_error),
            "fb": max(feedback_peak(run2, reg), feedback_peak(run6, reg)),
            "static6": abs(static6),
        }
        for k, v in vals.items():
            series[k].append(v)
        rows.append(
            [
                w(weight),
                vals["kp"],
                vals["kv"],
                r2p[Z],
                r2v[Z],
                vals["e2"],
                vals["e6"],
                vals["end2"],
                vals["end6"],
                vals["fb"],
                max(run2.max_torque.max(), run6.max_torque.max()),
                summary["kp_hold"][Z],
                vals["static6"],
            ]
        )
    W = list(ctx.cfg.weights)
    fig = plots.plot_sweep(
        W,
        [
            ("peak gain of z", {"Kp [N/m]": series["kp"], "Kv [N s/m]": series["kv"]}),
            (
                "largest |q - q*| in the transfer [m]",
                {f"real {light:g} kg": series["e2"], f"real {heavy:g} kg": series["e6"]},
            ),
            (
                "largest requested |u - u*| in the transfer, before saturation [N]",
                {f"{light:g} and {heavy:g} kg": series["fb"]},
            ),
        ],
        xlabel="terminal weight W [-] (W = 2p)",
        title="Regulator design: the terminal weight of the Riccati pass",
    )
    fig16 = plots.plot_gains(
        regs,
        "kp",
        joints=[Z],
        units=ctx.units_cart,
        fit=False,
        logy=True,
        title="Kp of z against time for each W",
    )
    s = SectionWriter("Regulator design: the terminal weight")
    s.text(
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
    )
    s.table(
        [
            "W",
            "peak Kp_z [N/m]",
            "peak Kv_z [N s/m]",
            "R² Kp_z",
            "R² Kv_z",
            "max err 2 kg [m]",
            "max err 6 kg [m]",
            "err at t_sim 2 kg [m]",
            "err at t_sim 6 kg [m]",
            "peak requested |u - u*| [N]",
            "peak |u| [N]",
            "hold Kp_z [N/m]",
            "static err 6 kg [m]",
        ],
        rows,
    )
    s.text("")
    s.place(ctx.figure("fig15", fig), ctx.figure("fig16", fig16))
    s.text("")
    if len(W) > 1:
        kp = series["kp"]
        s.check(
            "Design sweep: the peak gain grows with W (peak Kp_z at the "
            "largest over the smallest W)",
            kp[-1] / kp[0],
            all(b > a for a, b in zip(kp, kp[1:])),
        )
        i_def = W.index(DEFAULT_TERMINAL_WEIGHT) if DEFAULT_TERMINAL_WEIGHT in W else -1
        e = [max(a, b) for a, b in zip(series["e2"], series["e6"])]
        s.check(
            f"Design sweep: W = {w(W[i_def])} tracks a +-50 % load at least twice as well "
            f"as W = {w(W[0])} (ratio of the largest errors)",
            e[i_def] / e[0],
            e[i_def] / e[0] <= 0.5,
        )
        if W[-1] > W[i_def]:
            s.check(
                f"Design sweep: beyond W = {w(W[i_def])} the tracking error gains little "
                f"(largest error at W = {w(W[-1])} over that at {w(W[i_def])}; >= 0.8) "
                "while the peak gain grows",
                e[-1] / e[i_def],
                e[-1] / e[i_def] >= 0.8,
            )
    s.text(
        "",
        "Small W gives the paper's near-linear gains but gains so low that a +-50 % load "
        "error costs decimetres; each decade of W up to about 2e7 cuts the tracking error, "
        "beyond it the error stays near its limit while the gains (and the torque the "
        "regulator adds to measurement noise) keep growing. The default design takes "
        f"W = {w(DEFAULT_TERMINAL_WEIGHT)} I; `design_regulator(terminal_weight=2 * p)` "
        "gives the paper-like gains.",
        "",
    )
    return s.section()
