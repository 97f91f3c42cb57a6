"""The energy-duration trade-off of a transfer (issue 13 item 3).

``tradeoff`` solves one transfer at several durations, in increasing order. Each solve
starts from the solver's own quintic; ``warm_start=True`` is a continuation instead, each
solve started from the previous feasible one's torques resampled in normalised time.
Measured (`ddp-pin tradeoff ma23 --q0 0.1 0.1 0.1 --qf 0.5 0.5 0.5 --from-min 8`): the
same eight optima, 334 iterations with the continuation against 218 without, because a
torque guess rolls out in single shooting while the quintic starts a multiple-shooting
solve already at the goal. So the continuation is opt-in.
``write_tradeoff`` writes ``tradeoff.csv``, ``tradeoff.json`` and ``tradeoff.png``
(energy against duration, t_min marked).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .duration import DurationSolve, MinDurationResult, min_duration, resample
from .errors import DdpPinError, ProblemError
from .problem import make_problem
from .result import SolveResult, Status, check_folder
from .robot import Robot
from .solver import SolverOptions, solve


@dataclasses.dataclass(frozen=True)
class TradeoffRow:
    """One duration of the trade-off.

    Attributes:
        duration: transfer time [s].
        N: periods of dt.
        cost: energy L [N^2 or (N m)^2, as the torques' units; docs/problem.md].
        status: the solve's status.
        peak_torque: largest |u| over joints and knots [N or N m].
        saturated_fraction: share of torques at a bound (`SolveResult.saturated_fraction`).
        active_limits: the path limits touched, ``"<limit> <side>"`` joined by ``; ``.
        iterations: DDP iterations of the solve.
        solve_time: wall time [s].
        warm: True when started from the previous duration's torques.
    """

    duration: float
    N: int
    cost: float
    status: str
    peak_torque: float
    saturated_fraction: float
    active_limits: str
    iterations: int
    solve_time: float
    warm: bool


@dataclasses.dataclass
class TradeoffResult:
    """The rows (by increasing duration), t_min when it was searched, and the results."""

    rows: list[TradeoffRow]
    t_min: float | None
    min_duration: MinDurationResult | None
    results: list[SolveResult]
    elapsed: float

    def to_dict(self) -> dict:
        """JSON-ready: the rows, t_min and its certificate, the total time."""
        return {
            "t_min": self.t_min,
            "t_min_message": None if self.min_duration is None else self.min_duration.message,
            "elapsed": self.elapsed,
            "rows": [dataclasses.asdict(r) for r in self.rows],
        }


def durations_from_min(t_min: float, k: int, dt: float) -> list[float]:
    """The k durations from t_min to 4 t_min, geometric, whole numbers of dt, distinct [s]."""
    if k < 1:
        raise ProblemError(f"--from-min {k}: need at least 1 duration")
    n_min = round(t_min / dt)
    ns = np.unique(np.round(n_min * np.geomspace(1.0, 4.0, k)).astype(int))
    return [round(int(n) * dt, 12) for n in ns]


def _row(res: SolveResult, duration: float, N: int, warm: bool) -> TradeoffRow:
    limits = "; ".join(f"{a['limit']} {a['bound']}" for a in res.active_limits)
    return TradeoffRow(
        duration,
        N,
        float(res.cost),
        res.status.value,
        float(np.abs(res.u).max()),
        res.saturated_fraction,
        limits,
        res.iterations_done,
        float(res.solve_time),
        warm,
    )


def tradeoff(
    robot: Robot,
    q0,
    q_end,
    durations: Sequence[float] | None = None,
    *,
    from_min: int | None = None,
    dt: float = 0.01,
    options: SolverOptions | None = None,
    warm_start: bool = False,
    progress: Callable[[TradeoffRow], None] | None = None,
    search_progress: Callable[[DurationSolve], None] | None = None,
    **problem_kwargs,
) -> TradeoffResult:
    """Energy against duration for one transfer.

    Args:
        robot: the robot.
        q0: start configuration, one value per joint (an angle for a continuous joint),
            shape (nv,), or Pinocchio's form, shape (nq,).
        q_end: goal configuration, as ``q0``.
        durations: the durations [s], whole numbers of dt; or None with ``from_min``.
        from_min: instead of durations, K durations from t_min (found by `min_duration`)
            to 4 t_min.
        dt: sampling period [s].
        options: solver options of every solve.
        warm_start: start each solve from the previous feasible one's torques (default
            False: the solver's own start, cheaper as measured in the module docstring).
        progress: called with each row as it is solved.
        search_progress: called with each solve of the ``from_min`` search
            (`min_duration`'s ``progress``) as it ends.
        **problem_kwargs: the other `TransferProblem` arguments (bounds, integrator,
            limits).

    Returns:
        The `TradeoffResult`, rows by increasing duration.
    """
    if (durations is None) == (from_min is None):
        raise ProblemError("give either durations or from_min (K durations from t_min)")
    if from_min is not None:
        durations_from_min(1.0, from_min, 1.0)  # a bad K is refused before the search
    t0 = time.perf_counter()
    found = None
    if from_min is not None:
        found = min_duration(
            robot, q0, q_end, dt, options=options, progress=search_progress, **problem_kwargs
        )
        if not math.isfinite(found.t_min):
            raise ProblemError(f"no feasible duration to start from: {found.message}")
        durations = durations_from_min(found.t_min, from_min, dt)
    assert durations is not None  # given, or made from from_min (one of them: checked above)
    durations = sorted(float(d) for d in durations)
    if not durations or not all(math.isfinite(d) and d > 0 for d in durations):
        raise ProblemError(f"durations = {durations}: need positive numbers of seconds")
    # every duration checked before the first solve (one off the dt grid fails at once,
    # not after the solves before it)
    problems = [make_problem(robot, q0, q_end, d, dt=dt, **problem_kwargs) for d in durations]
    ns = [p.N for p in problems]
    twice = sorted({n for n in ns if ns.count(n) > 1})
    if twice:
        same = [d for d, n in zip(durations, ns) if n == twice[0]]
        raise ProblemError(
            f"durations = {durations}: {' and '.join(str(d) for d in same)} s are the same "
            f"N = {twice[0]} periods of dt = {dt:g} s; give each duration once"
        )
    rows, results = [], []
    previous = None
    for d, problem in zip(durations, problems, strict=True):
        guess = None
        if warm_start and previous is not None:
            guess = np.clip(resample(previous.u, problem.N), problem.u_min, problem.u_max)
        res = solve(problem, options, initial_guess=guess)
        row = _row(res, d, problem.N, guess is not None)
        rows.append(row)
        results.append(res)
        if res.status is Status.CONVERGED:
            previous = res
        if progress is not None:
            progress(row)
    return TradeoffResult(
        rows, None if found is None else found.t_min, found, results, time.perf_counter() - t0
    )


def tradeoff_figure(result: TradeoffResult, title: str | None = None):
    """Energy against duration (log axes), t_min drawn, a duration not converged dotted.

    A duration without an optimum is a dotted vertical line: it has no energy to show.
    """
    from .plots import _axes

    fig, ax = _axes(None)
    ok = [r for r in result.rows if r.status == "converged"]
    bad = [r for r in result.rows if r.status != "converged"]
    ax.plot([r.duration for r in ok], [r.cost for r in ok], "o-", label="converged")
    # a duration without an optimum has no energy to draw: a vertical line marks it (an
    # audit read the 'x' drawn at the largest converged energy as that row's energy)
    for k, r in enumerate(bad):
        label = "not converged, no energy (" + ", ".join(sorted({b.status for b in bad})) + ")"
        ax.axvline(r.duration, color="C3", ls=":", lw=1.5, label=None if k else label)
    if result.t_min is not None:
        ax.axvline(result.t_min, color="k", ls="--", lw=1, label=f"t_min = {result.t_min:g} s")
    costs = [r.cost for r in ok]
    if costs and min(costs) > 0 and max(costs) / min(costs) > 10:
        ax.set_yscale("log")
    durations = [r.duration for r in result.rows]
    if max(durations) / min(durations) > 3:
        ax.set_xscale("log")
    ax.set_xlabel("duration [s]")
    ax.set_ylabel("energy L = 1/2 sum u'Ru")
    ax.set_title(title or "energy against duration")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def write_tradeoff(
    result: TradeoffResult, out_dir: str | Path, title: str | None = None
) -> list[Path]:
    """``tradeoff.csv``, ``tradeoff.json`` and ``tradeoff.png`` in out_dir; their paths.

    Raises:
        DdpPinError: out_dir cannot be made or written (a file, under a file, no
            permission), one line.
    """
    from .plots import save_figure

    out = Path(out_dir)
    check_folder(out, f"out_dir {str(out)!r}")
    fields = [f.name for f in dataclasses.fields(TradeoffRow)]
    csv_path = out / "tradeoff.csv"
    json_path = out / "tradeoff.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with csv_path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            for r in result.rows:
                writer.writerow(dataclasses.asdict(r))
        json_path.write_text(json.dumps(result.to_dict(), indent=1))
        png = save_figure(tradeoff_figure(result, title), out / "tradeoff.png")
    except OSError as exc:
        raise DdpPinError(f"cannot write in {str(out)!r}: {exc.strerror or exc}") from None
    return [csv_path, json_path, png]
