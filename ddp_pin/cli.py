"""The ``ddp-pin`` command line: ``robots``, ``info``, ``solve``, ``reproduce``, ``play``.

Every subcommand returns an exit code from `main` (0 on success), so tests call
``main([...])``. Errors of ddp-pin print one line ``ddp-pin: error: ...`` and exit 2.

Warnings (a mesh not found, a joint's limits taken as none) print as one line
``ddp-pin: warning: ...`` on stderr; the Python API keeps standard warnings.

Exit codes: 0 converged (or done), 1 ran but did not converge (stalled, iteration limit,
infeasible, bounds violated), 2 bad input (arguments, URDF, result file, an ``--out``,
``--trajectories``, ``--plot`` or ``--html`` that cannot be written: checked before
solving), 130 interrupted, 141 the reader of stdout went away. Continuous joints take
one angle [rad] on the command line.
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .dynamics import INTEGRATORS
from .errors import DdpPinError, ProblemError, RobotError
from .solver import METHODS
from .sweep import add_parser as _add_sweep_parser
from .sweep import run_cli as _run_sweep

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2


def _add_q_end(p: argparse.ArgumentParser, required: bool, text: str) -> None:
    """``--q-end`` (alias ``--qf``): the goal configuration, one value per joint."""
    p.add_argument(
        "--q-end", "--qf", dest="qf", nargs="+", type=float, required=required, metavar="Q",
        help=text,
    )  # fmt: skip


def _add_transfer_options(
    p: argparse.ArgumentParser, required: bool = True, duration: bool | None = None
) -> None:
    """Options that define a transfer (shared by ``solve``, ``min-duration``, ``tradeoff``).

    ``required``: --q0 and --q-end must be given; ``duration``: --duration must be given
    (default: as ``required``).
    """
    p.add_argument(
        "robot",
        help="bundled name (cartesian, ma23), example-robot-data name "
        "(ur5, panda, ...) or path to a URDF file",
    )
    p.add_argument(
        "--joints",
        nargs="+",
        metavar="NAME",
        help="joints to control (the others are locked at neutral)",
    )
    p.add_argument(
        "--q0",
        nargs="+",
        type=float,
        required=required,
        metavar="Q",
        help="start configuration [m or rad], one value per joint (one angle "
        "for a continuous joint)",
    )
    _add_q_end(p, required, "goal configuration [m or rad], one value per joint")
    p.add_argument(
        "--duration",
        type=float,
        required=required if duration is None else duration,
        metavar="S",
        help="transfer time [s], a whole number of periods",
    )
    p.add_argument(
        "--dt", type=float, default=0.01, metavar="S", help="sampling period [s] (default 0.01)"
    )
    p.add_argument(
        "--umin",
        nargs="+",
        type=float,
        metavar="U",
        help="lower torque bounds [N or N m]: one value for all joints or one "
        "per joint (default: -URDF effort limit); finite (-inf is refused: "
        "give a large value)",
    )
    p.add_argument(
        "--umax",
        nargs="+",
        type=float,
        metavar="U",
        help="upper torque bounds (default: URDF effort limit)",
    )
    p.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default="euler",
        help="discretisation (default euler, the paper's)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default="default",
        help="default: exact terminal state and bounds; paper: Bestaoui 1991",
    )
    p.add_argument(
        "--penalty",
        type=float,
        default=1e8,
        help="terminal penalty p of the paper method (default 1e8)",
    )
    p.add_argument(
        "--terminal-tol",
        type=float,
        default=1e-8,
        help="max |x_N - x_end| of the default method (default 1e-8)",
    )
    p.add_argument("--max-iter", type=int, default=500, help="iterations at most (default 500)")
    p.add_argument(
        "--gauss-newton",
        action="store_true",
        help="the default method without its Newton pass (second_order=False): cheaper "
        "iterations, often more of them",
    )
    p.add_argument(
        "--position-space",
        action="store_true",
        help="first solve with the knots' positions as unknowns (position_space=True; "
        "Euler steps only), the box DDP if that does not converge",
    )
    p.add_argument(
        "--no-position-space-fallback",
        action="store_true",
        help="a box DDP cut short is not solved again with the positions as unknowns "
        "(position_space_fallback=False)",
    )
    _add_limit_options(p)


def _add_limit_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ignore-position-limits",
        action="store_true",
        help="let the path leave the URDF joint limits (the paper's problem as "
        "stated; default: held at every knot)",
    )
    p.add_argument(
        "--velocity-limits",
        nargs="+",
        metavar="V",
        help="bound |q'| at every knot: 'urdf' (the URDF's limits) or one value "
        "per joint [m/s or rad/s] (default: none, as in the paper)",
    )
    p.add_argument(
        "--damping",
        nargs="+",
        metavar="D",
        help="viscous joint damping in the dynamics: 'urdf' (the URDF's <dynamics "
        "damping>) or one value per joint [N m s/rad or N s/m] (default: none, as in "
        "the paper and Pinocchio's aba)",
    )


def _urdf_or_values(values: list[str] | None, flag: str, what: str):
    """A ``flag`` of 'urdf' or numbers as `TransferProblem` takes it: None, 'urdf' or floats."""
    if values is None:
        return None
    if values == ["urdf"]:
        return "urdf"
    try:
        return [float(v) for v in values]
    except ValueError:
        raise DdpPinError(f"{flag} {' '.join(values)}: give 'urdf' or {what}") from None


def _damping(values: list[str] | None):
    """``--damping`` as `TransferProblem` takes it: None, 'urdf' or floats."""
    return _urdf_or_values(values, "--damping", "one number >= 0 per joint")


def _velocity_limits(values: list[str] | None):
    """``--velocity-limits`` as `TransferProblem` takes it: None, 'urdf' or floats."""
    return _urdf_or_values(values, "--velocity-limits", "one number per joint")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ddp-pin",
        description="Minimum-energy point-to-point motion of robot arms by DDP (Bestaoui 1991).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"ddp-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("robots", help="list the robots known by name")

    p = sub.add_parser("info", help="load robots and print their models")
    p.add_argument(
        "robots",
        nargs="*",
        default=["cartesian", "ma23"],
        help="robots to describe (default: the bundled ones)",
    )
    p.add_argument("--joints", nargs="+", metavar="NAME", help="joints to control")

    p = sub.add_parser("solve", help="solve a minimum-energy transfer")
    _add_transfer_options(p)
    p.add_argument(
        "--check-resolution",
        action="store_true",
        help="solve again at half the period (same start) and compare energies and "
        "paths: does the answer depend on the time step?",
    )
    p.add_argument("--out", type=Path, metavar="FILE", help="write the result (.json or .npz)")
    p.add_argument(
        "--initial-guess",
        type=Path,
        metavar="RESULT",
        help="start from a result written by --out (.json or .npz) with the same robot, "
        "duration and dt: its torques and, for the default method, its terminal multiplier "
        "and penalty (to go on after an iteration limit; a result of another goal or "
        "bounds is a warm start)",
    )
    p.add_argument("--quiet", action="store_true", help="no iteration table")

    p = sub.add_parser("min-duration", help="the shortest feasible duration of a transfer")
    _add_transfer_options(p, duration=False)
    for action in p._actions:
        if "--duration" in action.option_strings:
            # what min-duration finds: kept only to refuse it with a clear message
            action.help = argparse.SUPPRESS
    p.add_argument(
        "--max-duration",
        type=float,
        metavar="S",
        help="give up above this (default: 100 x a lower estimate, >= 10 s)",
    )
    p.add_argument("--out", type=Path, metavar="FILE", help="write the search (.json)")

    _add_sweep_parser(sub)

    p = sub.add_parser("tradeoff", help="energy against duration for one transfer")
    _add_transfer_options(p, duration=False)
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--durations",
        nargs="+",
        type=float,
        metavar="S",
        help="the durations [s], whole numbers of --dt",
    )
    group.add_argument(
        "--from-min",
        type=int,
        metavar="K",
        help="K durations from the minimum duration to 4 times it",
    )
    p.add_argument(
        "--warm-start",
        action="store_true",
        help="start each solve from the previous duration's torques (default: "
        "the solver's own start, which measured cheaper)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("tradeoff"),
        metavar="DIR",
        help="folder for tradeoff.csv, .json, .png (default ./tradeoff)",
    )

    p = sub.add_parser("reproduce", help="run every experiment of the paper")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("reproduction"),
        metavar="DIR",
        help="output folder (default ./reproduction)",
    )
    p.add_argument(
        "--quick", action="store_true", help="a reduced, fast set of experiments (for tests)"
    )
    p.add_argument("--no-html", action="store_true", help="skip the meshcat playback pages")
    p.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 when a check's verdict is not the documented one (a check "
        "that does not hold, other than the paper's claims it refutes)",
    )

    p = sub.add_parser("play", help="meshcat playback of a transfer and its perturbed loads")
    p.add_argument("robot", help="robot name or URDF, or a RESULT.json written by solve")
    solved = " (a robot to solve first; not with a RESULT.json)"
    p.add_argument("--joints", nargs="+", metavar="NAME", help="joints to control" + solved)
    p.add_argument(
        "--q0", nargs="+", type=float, metavar="Q", help="start configuration [m or rad]" + solved
    )
    _add_q_end(p, False, "goal configuration [m or rad]" + solved)
    p.add_argument("--duration", type=float, metavar="S", help="transfer time [s]" + solved)
    # no defaults here: given with a RESULT.json they are refused, not silently ignored
    p.add_argument(
        "--dt", type=float, metavar="S", help="sampling period [s] (default 0.01)" + solved
    )
    p.add_argument(
        "--umin", nargs="+", type=float, metavar="U", help="lower torque bounds" + solved
    )
    p.add_argument(
        "--umax", nargs="+", type=float, metavar="U", help="upper torque bounds" + solved
    )
    p.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        help="discrete model (default euler)" + solved,
    )
    p.add_argument("--method", choices=METHODS, help="solver (default default)" + solved)
    _add_limit_options(p)
    p.add_argument(
        "--with-min-duration",
        action="store_true",
        help="also show the same transfer at its minimum duration (translucent "
        "orange), beside the one asked for",
    )
    p.add_argument(
        "--loads",
        nargs="+",
        type=float,
        metavar="KG",
        help="masses of the perturbed robots: on the bundled arms (cartesian, ma23) "
        "the last body with its load (default 2 6; the regulator assumes the nominal "
        "robot's, 4 in the URDF, or that of a RESULT solved with another); elsewhere a "
        "payload added at the tool (default 1 2 kg); each mass once",
    )
    p.add_argument(
        "--html",
        type=Path,
        metavar="FILE",
        help="write a self-contained page and exit (default: serve until Ctrl-C)",
    )
    p.add_argument(
        "--port",
        type=int,
        default=None,
        help="port of the live server, 1..65535 (default: the first free from 7000)",
    )
    _numbers_are_values(parser)
    return parser


#: What argparse should take as a (negative) number, not an option: -60, -.5, -1e5, -inf.
#: argparse's own test (``^-\d+$|^-\d*\.\d+$`` up to Python 3.12) refuses -1e5 and -inf as
#: "expected one argument"; no option of ours starts with a digit, a dot or "inf"/"nan".
_NEGATIVE_NUMBER = re.compile(r"^-(\d|\.\d|inf(inity)?$|nan$)", re.IGNORECASE)


def _numbers_are_values(parser: argparse.ArgumentParser) -> None:
    """Let every (sub)parser read -1e5 and -inf as values (argparse's private matcher)."""
    parser._negative_number_matcher = _NEGATIVE_NUMBER
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _numbers_are_values(sub)


def _bounds(values: list[float] | None) -> np.ndarray | float | None:
    if values is None:
        return None
    return values[0] if len(values) == 1 else np.asarray(values, float)


def build_problem(args: argparse.Namespace):
    """The `TransferProblem` described by the transfer options."""
    from .problem import make_problem
    from .robot import load_robot

    robot = load_robot(args.robot, joints=args.joints)
    missing = [f"--{n}" for n in ("q0", "qf", "duration") if getattr(args, n) is None]
    if missing:
        raise DdpPinError(f"{' '.join(missing)} needed to define the transfer of {args.robot!r}")
    _check_torque_bounds(robot, args)
    return make_problem(
        robot,
        args.q0,
        args.qf,
        args.duration,
        dt=args.dt,
        u_min=_bounds(args.umin),
        u_max=_bounds(args.umax),
        integrator=args.integrator,
        position_limits=not getattr(args, "ignore_position_limits", False),
        velocity_limits=_velocity_limits(getattr(args, "velocity_limits", None)),
        damping=_damping(getattr(args, "damping", None)),
    )


def _check_torque_bounds(robot, args: argparse.Namespace) -> None:
    """Refuse a robot with joints of no URDF effort limit unless --umin and --umax are given.

    A URDF's ``effort="0"`` means no limit, and a continuous joint may have no ``<limit>``
    (effort inf): the solver needs finite bounds, which then come from the command line.
    """
    if args.umin is not None and args.umax is not None:
        return
    unlimited = robot.unlimited_effort()
    zero = [name for name, why in unlimited if why == "effort 0"]
    unset = [name for name, why in unlimited if why != "effort 0"]
    if not zero and not unset:
        return
    what = []
    if zero:
        what.append(f"effort 0 (no limit in URDF terms) for {', '.join(map(repr, zero))}")
    if unset:
        what.append(f"no <limit> (no effort limit) for {', '.join(map(repr, unset))}")
    need = " and ".join(
        opt for opt, value in (("--umin", args.umin), ("--umax", args.umax)) if value is None
    )
    raise DdpPinError(
        f"{robot.name}: the URDF gives {'; '.join(what)}; the solver needs finite torque "
        f"bounds: give {need} [N or N m], one value for all joints or one per joint of "
        f"{', '.join(robot.joint_names)} (e.g. --umin -100 --umax 100)"
    )


def _cmd_robots(args) -> int:
    from .robot import BUNDLED_ROBOTS, EXAMPLE_ROBOTS

    print("bundled:", ", ".join(BUNDLED_ROBOTS))
    print("example-robot-data:", ", ".join(sorted(EXAMPLE_ROBOTS)))
    print("or a path to a URDF file")
    return EXIT_OK


def _cmd_info(args) -> int:
    from .robot import load_robot

    for name in args.robots:
        print(load_robot(name, joints=args.joints).describe())
    return EXIT_OK


def _cmd_solve(args) -> int:
    from .result import check_writable
    from .solver import SolverOptions, checked_options, print_log_header, print_log_row, solve

    if args.out is not None:
        check_writable(args.out, (".json", ".npz"), "--out")  # before a minutes-long solve
    if args.check_resolution and args.method != "default":
        raise DdpPinError(
            f"--check-resolution compares solves of the default method, not --method {args.method}"
        )
    problem = build_problem(args)
    guess = None
    if args.initial_guess is not None:
        from .result import load_result

        guess = load_result(args.initial_guess)  # one line for a missing or foreign file
        expected = (problem.N, problem.robot.nv)
        if guess.u.shape != expected:
            raise DdpPinError(
                f"--initial-guess {args.initial_guess}: its torques have shape "
                f"{guess.u.shape}; this transfer needs (N, nv) = {expected} (a result of the "
                "same robot, duration and dt)"
            )
    options = SolverOptions(
        method=args.method,
        penalty=args.penalty,
        terminal_tol=args.terminal_tol,
        max_iter=args.max_iter,
        second_order=not args.gauss_newton,
        position_space=args.position_space,
        position_space_fallback=not args.no_position_space_fallback,
    )
    checked_options(problem, options)  # a misfit is refused before the first line
    print(
        f"{problem.robot.name}: {problem.N} steps of {problem.dt * 1e3:g} ms, "
        f"{args.integrator}, method {args.method}"
    )
    for note in problem.robot.notes:
        print(f"note: {note}")
    if not args.quiet:
        print_log_header()
    res = solve(problem, options, initial_guess=guess, log=None if args.quiet else print_log_row)
    print_summary(problem, res)
    if args.check_resolution:
        from .resolution import check_resolution

        print(check_resolution(res, max_iter=args.max_iter).summary())
    if args.out is not None:
        res.save(args.out)
        print(f"wrote {args.out}")
    return EXIT_OK if res.converged else EXIT_NOT_CONVERGED


def print_summary(problem, res, file=None) -> None:
    """A few lines: status, cost, terminal error, peak torque against the bounds."""
    print(res.message, file=file)
    print(
        f"cost L = {res.cost:.6f}, max|x_N - x_end| = {res.terminal_error:.3g}, "
        f"{res.iterations_done} iterations, {res.solve_time:.3f} s",
        file=file,
    )
    if res.position_limit_violation > 0 and not problem.position_limits:
        print(
            f"warning: the path leaves the URDF position limits by up to "
            f"{res.position_limit_violation:.3g} (--ignore-position-limits: the paper's "
            "problem bounds the torques, not the positions)",
            file=file,
        )
    for a in res.active_limits:
        knots = a["knots"]
        print(
            f"  limit {a['limit']} {a['bound']} = {a['value']:g} active at {len(knots)} "
            f"knots ({knots[0]} .. {knots[-1]}), multiplier up to {a['multiplier']:.3g}",
            file=file,
        )
    for i, name in enumerate(problem.robot.joint_names):
        print(
            f"  {name:<22s} torque in [{res.u[:, i].min():9.3f}, {res.u[:, i].max():9.3f}]"
            f"  bounds [{problem.u_min[i]:g}, {problem.u_max[i]:g}]",
            file=file,
        )


def _robot_and_options(args):
    """The robot and solver options of a command that sweeps durations (q0, q_end given)."""
    from .robot import load_robot
    from .solver import SolverOptions

    options = SolverOptions(
        method=args.method,
        penalty=args.penalty,  # was left out: tradeoff --method paper --penalty 1e4 ran 1e8
        terminal_tol=args.terminal_tol,
        max_iter=args.max_iter,
        second_order=not args.gauss_newton,
        position_space=args.position_space,
        position_space_fallback=not args.no_position_space_fallback,
    )
    robot = load_robot(args.robot, joints=args.joints)
    _check_torque_bounds(robot, args)
    return robot, options


def _show_duration_solve(s) -> None:
    """One line per solve of a minimum-duration search (`DurationSolve`), as it ends."""
    print(
        f"  N = {s.N:5d} ({s.duration:g} s): {s.status:<16s} max|x_N - x_end| = "
        f"{s.terminal_error:.3g}, {s.iterations} iterations, {s.solve_time:.2f} s"
        f"{' (warm start)' if s.warm else ''}",
        flush=True,
    )


def _cmd_min_duration(args) -> int:
    from .duration import min_duration

    robot, options = _robot_and_options(args)
    if args.duration is not None:
        raise DdpPinError("--duration is what min-duration finds: leave it out")
    if args.out is not None:
        from .result import check_writable

        check_writable(args.out, (".json",), "--out")

    if not args.dt > 0:
        # before the header line, which would print the bad period
        raise DdpPinError(f"--dt {args.dt} s: the sampling period must be > 0")
    if args.max_duration is not None:
        from .duration import _check_max_duration

        _check_max_duration(args.max_duration, args.dt)  # before the header line too
    from .duration import require_exact

    require_exact(options)
    print(f"{robot.name}: shortest duration in periods of {args.dt * 1e3:g} ms, {args.integrator}")
    out = min_duration(
        robot,
        args.q0,
        args.qf,
        args.dt,
        max_duration=args.max_duration,
        options=options,
        progress=_show_duration_solve,
        u_min=_bounds(args.umin),
        u_max=_bounds(args.umax),
        integrator=args.integrator,
        position_limits=not args.ignore_position_limits,
        velocity_limits=_velocity_limits(args.velocity_limits),
        damping=_damping(args.damping),
    )
    if args.out is not None:
        import json

        from .result import strict_json_ready

        text = json.dumps(strict_json_ready(out.to_dict()), indent=1, allow_nan=False)
        try:
            args.out.write_text(text)
        except OSError as exc:
            raise DdpPinError(f"cannot write {str(args.out)!r}: {exc.strerror or exc}") from None
        print(f"wrote {args.out}")
    print(out.message)
    return EXIT_OK if out.certified else EXIT_NOT_CONVERGED


def _cmd_tradeoff(args) -> int:
    from .tradeoff import durations_from_min, tradeoff, write_tradeoff

    robot, options = _robot_and_options(args)
    if args.duration is not None:
        raise DdpPinError("tradeoff takes --durations D1 D2 ... or --from-min K, not --duration")
    if args.durations is None and args.from_min is None:
        raise DdpPinError("give --durations D1 D2 ... or --from-min K")
    _check_out_folder(args.out)  # before the solves, not after them

    def show(r) -> None:
        print(
            f"  {r.duration:8.4g} s: {r.status:<16s} L = {r.cost:.8g}, peak |u| = "
            f"{r.peak_torque:.4g}, {100 * r.saturated_fraction:.0f} % at a bound, "
            f"{r.iterations} iterations{' (warm)' if r.warm else ''}",
            flush=True,
        )

    if args.from_min is not None:
        if not args.dt > 0:  # before the header line, which would print the bad period
            raise DdpPinError(f"--dt {args.dt} s: the sampling period must be > 0")
        durations_from_min(1.0, args.from_min, 1.0)  # a bad K, likewise
        from .duration import require_exact

        require_exact(options)  # the search needs the goal reached exactly
        print(f"{robot.name}: the shortest duration first, in periods of {args.dt:g} s", flush=True)
    out = tradeoff(
        robot,
        args.q0,
        args.qf,
        args.durations,
        from_min=args.from_min,
        dt=args.dt,
        options=options,
        warm_start=args.warm_start,
        progress=show,
        search_progress=_show_duration_solve,
        u_min=_bounds(args.umin),
        u_max=_bounds(args.umax),
        integrator=args.integrator,
        position_limits=not args.ignore_position_limits,
        velocity_limits=_velocity_limits(args.velocity_limits),
        damping=_damping(args.damping),
    )
    if out.min_duration is not None:
        print(out.min_duration.message)
    for path in write_tradeoff(out, args.out, title=f"{robot.name}: energy against duration"):
        print(f"wrote {path}")
    n_iter = sum(r.iterations for r in out.rows)
    print(f"{len(out.rows)} durations, {n_iter} iterations in {out.elapsed:.2f} s")
    return EXIT_OK if all(r.status == "converged" for r in out.rows) else EXIT_NOT_CONVERGED


def _cmd_reproduce(args) -> int:
    from .reproduce import reproduce, unexpected

    _check_out_folder(args.out)
    summary = reproduce(args.out, quick=args.quick, html=not args.no_html)
    failed = [c for c in summary if not c["holds"]]
    print(f"{len(summary) - len(failed)} of {len(summary)} checks hold; see {args.out}/report.md")
    for c in failed:
        print(f"  does not hold: {c['claim']}: {c['value']}")
    wrong = unexpected(summary)
    for c in wrong:
        verdict = "holds, but is documented not to" if c["holds"] else "does not hold"
        print(f"  unexpected: {verdict}: {c['claim']}")
    if args.strict and wrong:
        print(
            f"ddp-pin: --strict: {len(wrong)} checks not as documented (see "
            "ddp_pin.reproduce.FINDINGS)",
            file=sys.stderr,
        )
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def _check_out_folder(out: Path, option: str = "--out") -> None:
    """An output folder that exists or can be made: not a file, under no file, writable.

    The check of every command's output folder (``tradeoff``, ``sweep``, ``reproduce``),
    made before the work; output files go through `ddp_pin.result.check_writable`.
    """
    from .result import check_folder

    check_folder(out, f"{option} {str(out)!r}")


def _check_plot(path: Path) -> None:
    """A figure file matplotlib can write (by its suffix) in a folder that can be made."""
    from matplotlib.figure import Figure

    from .result import check_folder

    formats = sorted(Figure().canvas.get_supported_filetypes())
    where = f"--plot {str(path)!r}"
    if path.is_dir():
        raise DdpPinError(f"{where}: it is a directory; give a file name")
    if path.suffix.lower().lstrip(".") not in formats:
        what = f"a {path.suffix} file" if path.suffix else "a file without a suffix"
        raise DdpPinError(
            f"{where}: matplotlib cannot write {what}; use a "
            f"{', '.join('.' + f for f in formats[:-1])} or .{formats[-1]} file"
        )
    check_folder(path.parent, where)


def _cmd_sweep(args) -> int:
    """``ddp-pin sweep``: its output paths checked here, before the spec's rows run."""
    _check_out_folder(args.out)
    if args.trajectories is not None:
        _check_out_folder(args.trajectories, "--trajectories")
    if args.plot is not None:
        _check_plot(args.out.with_suffix(".png") if args.plot is True else args.plot)
    return _run_sweep(args)


#: ``play`` options that define a transfer: with a result file they could only disagree.
_TRANSFER_OPTIONS = (
    "joints",
    "q0",
    "qf",
    "duration",
    "dt",
    "umin",
    "umax",
    "integrator",
    "method",
    "velocity_limits",
    "damping",
)
#: play's defaults for a robot to solve first (None in the parser: see `_TRANSFER_OPTIONS`)
_PLAY_DEFAULTS = {"dt": 0.01, "integrator": "euler", "method": "default"}


def _check_loads(robot, loads) -> None:
    """Refuse ``--loads`` the robot cannot take, naming the option (before any output)."""
    if loads is None:
        return
    from .scenarios import perturbed_robots

    try:
        perturbed_robots(robot, loads)
    except (RobotError, ProblemError) as exc:
        raise DdpPinError(f"--loads {' '.join(f'{m:g}' for m in loads)}: {exc}") from None


def _cmd_play(args) -> int:
    from .result import check_writable, load_result
    from .solver import SolverOptions, solve
    from .view import closed_loop_tracks, play

    if args.port is not None and not 1 <= args.port <= 65535:
        raise DdpPinError(f"--port {args.port}: a TCP port is 1..65535")
    if args.html is not None:
        check_writable(args.html, (".html", ".htm"), "--html")
    if Path(args.robot).suffix.lower() in (".json", ".npz"):
        given = [
            f"--{n.replace('_', '-')}" for n in _TRANSFER_OPTIONS if getattr(args, n) is not None
        ]
        given += ["--ignore-position-limits"] * args.ignore_position_limits
        if given:
            raise DdpPinError(
                f"{args.robot} is a result: it carries its transfer; leave out {' '.join(given)}"
            )
        result = load_result(args.robot)  # one line for a missing, foreign or stale file
        _check_loads(result.problem.robot, args.loads)
    else:
        for name, value in _PLAY_DEFAULTS.items():
            if getattr(args, name) is None:
                setattr(args, name, value)
        problem = build_problem(args)
        _check_loads(problem.robot, args.loads)  # a bad load refused before the solve
        result = solve(problem, SolverOptions(method=args.method))
    print(result.message)
    tracks = closed_loop_tracks(result, args.loads)
    if args.with_min_duration:
        tracks.append(_min_duration_track(result))
    out = play(tracks, html=args.html, port=args.port)
    if out is not None:
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def _min_duration_track(result):
    """A translucent track of the same transfer at its certified minimum duration."""
    from .duration import min_duration
    from .view import GHOST_OPACITY, Track

    p = result.problem
    found = min_duration(
        p.robot,
        p.q0,
        p.q_end,
        p.dt,
        u_min=p.u_min,
        u_max=p.u_max,
        integrator=p.integrator,
        position_limits=p.position_limits,
        velocity_limits=p.velocity_limits,
        damping=p.damping,
    )
    print(found.message)
    if found.result is None:
        raise DdpPinError(f"no minimum-duration transfer to show: {found.message}")
    return Track(
        f"t_min {found.t_min:g} s",
        p.robot,
        found.result.t,
        found.result.q,
        color=(0.95, 0.55, 0.1),
        opacity=GHOST_OPACITY,
    )


COMMANDS = {
    "robots": _cmd_robots,
    "info": _cmd_info,
    "solve": _cmd_solve,
    "min-duration": _cmd_min_duration,
    "tradeoff": _cmd_tradeoff,
    "reproduce": _cmd_reproduce,
    "play": _cmd_play,
    "sweep": _cmd_sweep,
}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line ``ddp-pin: warning: ...`` on stderr, without a source line."""
    text = " ".join(str(message).split())
    print(f"ddp-pin: warning: {text}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit code."""
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():  # restores the Python API's warnings on return
        warnings.showwarning = _show_warning
        return _run(args)


#: the commands that solve, and so may first compile the numba kernels
SOLVING = ("solve", "min-duration", "tradeoff", "reproduce", "play", "sweep")


def _compile_notice(args: argparse.Namespace) -> None:
    """On a new install, say on stderr why the first solve takes minutes.

    Said once the command's inputs are checked, before the first kernel runs
    (`ddp_pin.dynamics.announce_compile`, called by `solve` and by the sweep's engine).
    """
    from .dynamics import notify_before_compile

    def notice(kernels: str) -> None:
        takes = (
            "about 40 s"
            if kernels == "position-space"
            else "about 1.5-2 minutes for the first integrator, about 40 s for another"
        )
        print(
            f"ddp-pin: first run of this install: compiling the {kernels} numba kernels for "
            f"this machine ({takes} on 2 cores, once; cached in ddp_pin/__pycache__)",
            file=sys.stderr,
            flush=True,
        )

    notify_before_compile(notice if args.command in SOLVING else None)


def _run(args: argparse.Namespace) -> int:
    """Run one parsed command; errors of ddp-pin as one line and exit code 2."""
    try:
        _compile_notice(args)
        return COMMANDS[args.command](args)
    except DdpPinError as exc:
        print(f"ddp-pin: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("ddp-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``ddp-pin solve ... | head``): stop quietly, as cat does
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
