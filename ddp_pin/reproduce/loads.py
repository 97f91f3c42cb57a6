"""Fig. 9: the regulator designed on 4 kg, run on the real robot with 4, 2 and 6 kg.

`static_rows`, `static_checks` and `run_table` judge closed-loop runs under the loads of
`ddp_pin.scenarios`; the large-amplitude and MA23 experiments use them too.
"""

from __future__ import annotations

import numpy as np

from .. import plots
from ..regulator import DEFAULT_TERMINAL_WEIGHT, Regulator
from ..robot import Robot
from ..scenarios import NOMINAL_LOAD, PAPER_TESTS, load_joint
from ..simulate import predicted_static_error
from .config import PAPER_LIKE_WEIGHT, STATIC_RTOL, Z
from .context import Context
from .report import Check, Section, SectionWriter, Table, w


def range_excess(robot: Robot, run) -> float:
    """How far a closed-loop run goes outside the joint range [m or rad], 0 inside.

    The simulation has no end stops: a run that leaves the range shows what the regulator
    would ask of an arm that could, not what the real arm does.
    """
    q = run.x[:, : robot.nq]
    return float(max((robot.lower_limit - q).max(), (q - robot.upper_limit).max(), 0.0))


def static_rows(reg: Regulator, robot: Robot, runs: dict) -> list:
    """Per load: the run's errors, its static error and the predicted one (report rows).

    The static error shown is that of the joint with the largest predicted error; the last
    column is `range_excess`.
    """
    rows = []
    for m, run in runs.items():
        pred = predicted_static_error(reg, robot.with_body_mass(load_joint(robot), m))
        sim = run.static_error
        j = int(np.argmax(np.abs(pred))) if np.abs(pred).max() > 0 else Z
        rows.append(
            [
                f"{m:g} kg",
                run.max_tracking_error,
                np.linalg.norm(run.transfer_end_error),
                sim[j],
                pred[j],
                np.abs(run.final_velocity_error).max(),
                run.max_torque.max(),
                run.saturated_fraction.max(),
                run.bounds_respected,
                range_excess(robot, run),
            ]
        )
    return rows


def static_checks(s: SectionWriter, where: str, runs: dict, rows: list, unit: str) -> list[Check]:
    """Checks of the closed-loop runs: static error as predicted, bounds, settling.

    They are recorded in ``s`` but not placed: the caller places them (`SectionWriter.place`).
    """
    checks = []
    for (m, run), row in zip(runs.items(), rows):
        sim, pred = row[3], row[4]
        if m == NOMINAL_LOAD:
            worst = np.abs(run.static_error).max()
            checks.append(
                s.check(
                    f"{where}, exact load {m:g} kg: no static error "
                    f"(largest |q - q_end| at the end, {unit}; < 1e-4)",
                    worst,
                    worst < 1e-4,
                    place=False,
                )
            )
            continue
        rel = abs(sim - pred) / abs(pred)
        checks.append(
            s.check(
                f"{where}, real load {m:g} kg: a static error is present and of the "
                f"predicted size (simulated {sim:.4g} {unit} vs predicted {pred:.4g}; "
                f"relative difference <= {STATIC_RTOL:g})",
                rel,
                abs(sim) > 1e-3 and rel <= STATIC_RTOL,
                place=False,
            )
        )
    ok = all(r.bounds_respected for r in runs.values())
    checks.append(
        s.check(
            f"{where}: applied torques within the bounds in every run (largest |u|)",
            max(r.max_torque.max() for r in runs.values()),
            ok,
            place=False,
        )
    )
    still = max(np.abs(r.final_velocity_error).max() for r in runs.values())
    checks.append(
        s.check(
            f"{where}: every run settles (largest final |q'|, {unit}/s; < 1e-2)",
            still,
            still < 1e-2,
            place=False,
        )
    )
    return checks


def run_table(rows: list, unit: str) -> Table:
    """The table of `static_rows`."""
    return Table(
        (
            "real load",
            f"max |q - q*| transfer [{unit}]",
            f"|q - q*| at t_sim [{unit}]",
            f"static error sim [{unit}]",
            f"predicted [{unit}]",
            f"final |q'| [{unit}/s]",
            "peak |u|",
            "saturated fraction",
            "within bounds",
            f"outside the joint range [{unit}]",
        ),
        tuple(tuple(r) for r in rows),
    )


def range_note(runs: dict, rows: list, unit: str) -> str:
    """A line naming the runs that leave the joint range (`range_excess`), or ``""``."""
    out = [f"{m:g} kg by {row[-1]:.3g} {unit}" for m, row in zip(runs, rows) if row[-1] > 0]
    if not out:
        return ""
    return (
        f"Outside the joint range (by): {', '.join(out)}; the simulated arm has no end "
        "stops, the real one would stop there."
    )


def _test_label(i: int, m: float) -> str:
    exact = " (exact)" if m == NOMINAL_LOAD else ""
    return f"test {i}: {m:g} kg{exact}"


def run(ctx: Context, reg: Regulator, paper_like: Regulator) -> tuple[Section, dict]:
    """Fig. 9: the paper's three loads under the default design (and the paper-like one).

    Returns:
        The section, and mass [kg] -> closed-loop run of the default design.
    """
    runs = ctx.load_runs(reg, ctx.cart)
    runs_pl = ctx.load_runs(paper_like, ctx.cart)
    label = {m: _test_label(i, m) for i, m in enumerate(PAPER_TESTS, start=1)}
    fig, axes = plots.panels(2)
    for ax, rs, weight in (
        (axes[0], runs, DEFAULT_TERMINAL_WEIGHT),
        (axes[1], runs_pl, PAPER_LIKE_WEIGHT),
    ):
        plots.plot_error_norm(
            {label[m]: r for m, r in rs.items()},
            ax=ax,
            title=f"Position error, nominal {NOMINAL_LOAD:g} kg, W = {w(weight)} I",
        )
    s = SectionWriter("Loads (Fig. 9)")
    s.text(
        "> Fig. 9 gives the norm of the error between the optimisation problem solution x* "
        "and real position x [...] of tests 1 to 3. [...] The robustness of this new "
        "control strategy is well illustrated by these figures. There is a static error: a "
        "classical result for a proportional derivative regulator.",
        "",
        "Regulator designed on 4 kg; the real robot has 4, 2 or 6 kg on the third axis "
        '(`Robot.with_body_mass("z", m)`), integrated by RK4 (20 steps a period), torque '
        f"held over each period, then {ctx.cfg.settle:g} s of hold at the goal (the "
        "hold time scales with t_sim in every experiment). Left: "
        "default gains; right: paper-like gains.",
        "",
    )
    s.place(ctx.figure("fig09", fig))
    s.text("")
    rows = static_rows(reg, ctx.cart, runs)
    rows_pl = static_rows(paper_like, ctx.cart, runs_pl)
    checks = static_checks(s, "Fig. 9", runs, rows, "m")
    s.text(f"Default design (W = {w(DEFAULT_TERMINAL_WEIGHT)} I):", "")
    s.place(run_table(rows, "m"))
    s.text("", f"Paper-like design (W = {w(PAPER_LIKE_WEIGHT)} I):", "")
    s.place(run_table(rows_pl, "m"))
    s.text("", range_note(runs, rows, "m"), range_note(runs_pl, rows_pl, "m"), "")
    s.place(*checks)
    s.text(
        "",
        "The static error is the gravity mismatch (m - 4 kg) 9.81 m/s^2 divided by the "
        "hold's proportional gain (`predicted_static_error`); torques stay within the "
        "bounds because the law saturates them; where the requested torque is clipped the "
        "saturated fraction says how often. The simulated arm has no end stops: a run "
        "whose last column is not 0 goes that far outside the joint range, where the real "
        "arm would stop.",
        "",
    )
    return s.section(), runs
