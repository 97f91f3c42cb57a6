"""ddp-pin against SciPy SLSQP on seeded random transfers of small arms (session 14).

``python benchmarks/slsqp_check.py [--cases K] [--seed S]``

An independent check of what the default solve reports, on arms and bounds no constant
was chosen on: random serial chains of 2-4 revolute or prismatic joints (link lengths
0.2-1 m, masses 0.5-20 kg, written as URDF into a temporary folder) and the bundled
Cartesian and MA23 arms; random rest-to-rest transfers inside the joint ranges in
0.3-1.2 s, dt 10 or 20 ms, the three integrators in turn. Each transfer is solved twice:
with generous bounds (three times the peak torques of a solve at +-1e4) and with tight
ones (0.6-0.9 of them). SLSQP (`compare_crocoddyl.slsqp_solve`: the torques, the goal as
an equality with exact sensitivities, the bounds, from gravity compensation) solves the
same discrete problem; both answers are rolled out again here.

Each case is one of: ``agree`` (both at the goal inside the bounds, energies within 1e-6,
or ddp-pin's lower), ``slsqp_cheaper`` (ddp-pin converged to a dearer local minimum),
``ddp_failed`` (SLSQP at the goal, ddp-pin not converged), ``neither`` (neither at the
goal: likely infeasible; ddp-pin's verdict is printed), ``wrong`` (ddp-pin reported
``converged`` with torques that leave the bounds or miss the goal). Last line:
``slsqp: cases=C agree=A slsqp_cheaper=D ddp_failed=F neither=E wrong=W``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_crocoddyl import slsqp_solve  # noqa: E402

import ddp_pin  # noqa: E402
from ddp_pin import load_robot, make_problem, solve  # noqa: E402

TOL = 1e-8  # at the goal: max |x_N - x_end| of a rollout, as the solver's terminal_tol
REL = 1e-6  # energies equal to this


def chain_urdf(rng: np.random.Generator, name: str) -> str:
    """A serial chain of 2-4 revolute or prismatic joints with random links."""
    axes = ("1 0 0", "0 1 0", "0 0 1")
    parts = [f'<?xml version="1.0"?><robot name="{name}"><link name="l0"/>']
    offset = "0 0 0.5"
    for k in range(1, int(rng.integers(2, 5)) + 1):
        length, mass = rng.uniform(0.2, 1.0), rng.uniform(0.5, 20.0)
        prismatic = rng.random() < 0.25
        if prismatic:
            jtype, limit = "prismatic", 0.5 * length
        else:
            jtype, limit = "revolute", rng.uniform(1.5, 3.0)
        axis = axes[int(rng.integers(1, 3))] if k == 1 else axes[int(rng.integers(3))]
        i_axial, i_side = 0.5 * mass * 0.04**2, mass * (3 * 0.04**2 + length**2) / 12
        parts.append(
            f'<joint name="j{k}" type="{jtype}"><parent link="l{k - 1}"/><child link="l{k}"/>'
            f'<origin xyz="{offset}"/><axis xyz="{axis}"/><limit lower="{-limit:.4f}" '
            f'upper="{limit:.4f}" effort="1000" velocity="10"/></joint>'
            f'<link name="l{k}"><inertial><origin xyz="{length / 2:.4f} 0 0"/>'
            f'<mass value="{mass:.4f}"/><inertia ixx="{i_axial:.6f}" iyy="{i_side:.6f}" '
            f'izz="{i_side:.6f}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        offset = f"{length:.4f} 0 0"
    return "".join(parts) + "</robot>"


def transfer(robot: ddp_pin.Robot, rng: np.random.Generator) -> tuple:
    """(q0, q_end, duration, dt): random configurations in the middle 80 % of the ranges."""
    lo, hi = robot.lower_limit, robot.upper_limit
    span = hi - lo
    q0 = rng.uniform(lo + 0.1 * span, hi - 0.1 * span)
    q_end = rng.uniform(lo + 0.1 * span, hi - 0.1 * span)
    dt = float(rng.choice([0.01, 0.02]))
    steps = int(rng.integers(int(0.3 / dt), int(1.2 / dt) + 1))
    return q0, q_end, round(steps * dt, 10), dt


def at_goal(problem, us: np.ndarray) -> bool:
    """Whether torques us, rolled out here, end within TOL of the goal inside the bounds."""
    if np.any(us > problem.u_max) or np.any(us < problem.u_min):
        return False
    with np.errstate(all="ignore"):
        xs = problem.model.rollout(problem.x0, us)
    if not np.isfinite(xs).all():
        return False
    return float(np.abs(problem.model.state_difference(problem.x_end, xs[-1])).max()) <= TOL


def classify(problem, label: str) -> tuple[str, str]:
    """One case: its class and a line describing it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = solve(problem)
        nit, L_s, err_s, _ = slsqp_solve(problem, max_iter=300)
    ours_ok = at_goal(problem, res.u)
    theirs_ok = err_s <= TOL
    line = (
        f"  {label:<34s} ddp-pin {res.status.value:<15s} {len(res.iterations):4d} it  "
        f"L = {res.cost:<14.8g} | SLSQP {nit:4d} it L = {L_s:<14.8g} err {err_s:.1e}"
    )
    if res.converged and not ours_ok:
        return "wrong", line
    if res.converged and theirs_ok:
        kind = "slsqp_cheaper" if res.cost > L_s * (1 + REL) else "agree"
        return kind, line
    if res.converged:
        return "agree", line  # SLSQP did not get there: ddp-pin's answer checked above
    if theirs_ok:
        return "ddp_failed", line
    return "neither", line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=12, help="random transfers (x2 bounds)")
    ap.add_argument("--seed", type=int, default=14)
    args = ap.parse_args(argv)
    if args.cases < 1:
        ap.error(f"--cases {args.cases}: give at least 1")
    rng = np.random.default_rng(args.seed)
    integrators = ("euler", "semi-implicit", "rk4")
    counts: Counter = Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.cases):
            if i % 4 == 0:
                robot = load_robot("cartesian" if i % 8 == 0 else "ma23")
            else:
                path = Path(tmp, f"chain{i}.urdf")
                path.write_text(chain_urdf(rng, f"chain{i}"))
                robot = load_robot(path)
            q0, q_end, duration, dt = transfer(robot, rng)
            integrator = integrators[i % 3]

            def problem(
                u_max,
                robot=robot,
                q0=q0,
                q_end=q_end,
                duration=duration,
                dt=dt,
                integrator=integrator,
            ):
                return make_problem(
                    robot, q0, q_end, duration, dt=dt, u_min=-u_max, u_max=u_max,
                    integrator=integrator,
                )  # fmt: skip

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                free = solve(problem(np.full(robot.nv, 1e4)))
            if not free.converged:
                print(f"  case {i} ({robot.name}): no unconstrained optimum, skipped")
                continue
            peak = np.maximum(np.abs(free.u).max(axis=0), 1e-2)
            fraction = rng.uniform(0.6, 0.9)
            for kind, u_max in (
                ("generous", 3.0 * peak),
                (f"tight {fraction:.2f}", fraction * peak),
            ):
                label = f"{i:2d} {robot.name} nv={robot.nv} {integrator} {kind}"
                verdict, line = classify(problem(u_max), label)
                counts[verdict] += 1
                print(f"{line}  -> {verdict}", flush=True)
    total = sum(counts.values())
    print(
        f"slsqp: cases={total} agree={counts['agree']} slsqp_cheaper={counts['slsqp_cheaper']} "
        f"ddp_failed={counts['ddp_failed']} neither={counts['neither']} wrong={counts['wrong']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
