"""What the reproduction covers: its constants, the full and quick sets, and its findings."""

from __future__ import annotations

import dataclasses

#: the paper method's terminal penalty p for Table 1 and the method comparison.
PAPER_PENALTY = 1e7
#: terminal weight W of the paper-like gains (W = 2p, p = 1e4).
PAPER_LIKE_WEIGHT = 2e4
#: sampling periods of Figs. 3-5 [s].
PERIODS = (0.0025, 0.01, 0.025, 0.05)
#: the period of every other experiment [s] (the paper's choice).
PERIOD = 0.01
#: penalties of the paper-method table.
PENALTIES = (10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8)
#: terminal weights of the regulator design sweep.
WEIGHTS = (2e4, 2e5, 2e6, 2e7, 2e8, 2e10)
#: hold time after the transfer [s] in the closed-loop runs (the hold settles to 0.2 %).
SETTLE = 2.5
#: minimum costs of two independent solvers, small and large amplitude
#: (docs/findings.md#reference-costs).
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
QUICK = Config(periods=(0.01, 0.05), penalties=(1e3, 1e7), weights=(2e4, 2e7), dpi=40, quick=True)

#: the paper's claims that this reproduction finds do not hold (beginnings of their check's
#: claim; the report says why, and docs/findings.md#claims-of-the-paper-that-do-not-hold):
#: a penalty of 10 .. 1000 leaves the arm far from its goal, the gains of a finite
#: terminal weight are not close to linear (except the paper-like Kp of the Cartesian
#: arm), and the multipliers only approach the bounds. Every other check is one that
#: holds; `unexpected` lists the checks whose verdict differs from this.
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
