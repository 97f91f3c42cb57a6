"""Check the converged solves of `benchmarks/arms.py` with an independent KKT test.

For every case of the suite (or of ``--held-out``), ``ddp_pin.solve`` runs with its
defaults, and each ``converged`` result is checked by ``tests/reference.py``'s
``kkt_residual``: the part of the energy's gradient ``R u`` that least-squares
multipliers on the goal, on the position limits touched and on the clamped torques do
not explain, over ``|R u|``. That test uses none of the solver's multipliers or
stationarity tests. In double precision it means something only where the result's
``open_loop_gain`` is below about 1e8 (``OPEN_LOOP_GAIN_MAX``): above, the sensitivities
span too many orders of magnitude for the least squares, and the result's message
already calls the torques hypersensitive.

One line per case (status, iterations, the solver's own dual residual, the independent
residual, the open-loop gain); the last line::

    kkt: converged=C checked=K passed=P worst_checked=W

with ``checked`` the converged results whose gain is below 1e8 and ``passed`` those of
them with a residual of at most 1e-6. ``--position-space`` adds a second, independent
check that the hypersensitivity does not defeat: the position-space solver
(`ddp_pin.position_space`, the positions as unknowns, so no open-loop propagation)
started at each converged result's states; a result is confirmed when that solve
converges to its energy within ``CONFIRM_TOL`` (relative). Its line comes just before the
last::

    position_space: converged=C confirmed=F worst_dL=D

Run::

    python benchmarks/kkt_check.py              # the 55 cases of arms.py
    python benchmarks/kkt_check.py --held-out   # its 42 held-out transfers
    python benchmarks/kkt_check.py --arms ur5 panda
    python benchmarks/kkt_check.py --position-space   # and the second check
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

import arms  # noqa: E402
from reference import kkt_residual  # noqa: E402

from ddp_pin import position_space, solve  # noqa: E402
from ddp_pin.result import OPEN_LOOP_GAIN_MAX  # noqa: E402

#: a converged result passes when at most this share of ``|R u|`` is unexplained
KKT_TOL = 1e-6
#: confirmed when the position-space solve from it converges within this relative energy
CONFIRM_TOL = 1e-8
#: a torque counts as clamped within this share of its bounds' width: a box-DDP result,
#: a position-space (interior-point) result
CLAMP_TOL = {False: 1e-9, True: 1e-7}
#: a position limit counts as touched within this distance [rad or m]: a box-DDP result
#: (`reference.kkt_residual`'s default), a position-space one (the barrier leaves UR10's
#: wrists up to 4e-7 rad inside the limits they touch: docs/findings.md)
ACTIVE_TOL = {False: 1e-7, True: 1e-5}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=list(arms.GROUPS), choices=arms.GROUPS)
    ap.add_argument("--held-out", action="store_true", help="transfers 3-5 of the seven arms")
    ap.add_argument(
        "--position-space",
        action="store_true",
        help="also confirm each converged result by the position-space solver started there",
    )
    args = ap.parse_args(argv)
    converged = checked = passed = confirmed = 0
    worst = worst_dL = 0.0
    with tempfile.TemporaryDirectory() as folder:
        cases = arms.build_cases(args.arms, False, "semi-implicit", Path(folder), args.held_out)
        for case in cases:
            res = solve(case.problem)
            line = (
                f"  {case.group:9s} {case.name:30s} {res.status.value:16s} "
                f"it={len(res.iterations):4d} dual={res.dual_residual:9.2e} "
                f"gain={res.open_loop_gain:8.1e}"
            )
            if res.converged:
                converged += 1
                # an interior point leaves its clamped torques within 1e-7 of their
                # bounds' widths (complementarity 1e-9), a box QP exactly on them; and
                # its touched limits a little inside them
                interior = "position-space iterations" in res.message
                r = kkt_residual(
                    case.problem,
                    res.x,
                    res.u,
                    active_tol=ACTIVE_TOL[interior],
                    clamp_tol=CLAMP_TOL[interior],
                )
                line += f" kkt={r:9.2e}" + (" (position space)" if interior else "")
                if res.open_loop_gain < OPEN_LOOP_GAIN_MAX:
                    checked += 1
                    passed += r <= KKT_TOL
                    worst = max(worst, r)
                else:
                    line += " (hypersensitive: not checked)"
                if args.position_space and position_space.applies(case.problem):
                    ps = position_space.solve_position_space(case.problem, start=res.x)
                    change = (ps.cost - res.cost) / max(abs(res.cost), 1e-300)
                    dL = abs(change)
                    ok = ps.converged and dL <= CONFIRM_TOL
                    confirmed += ok
                    worst_dL = max(worst_dL, dL) if ps.converged else worst_dL
                    line += (
                        f" | position space {'confirmed' if ok else 'not confirmed'}: "
                        f"{'converged' if ps.converged else ps.message}, {ps.iterations} it, "
                        f"L {change:+.1e}"
                    )
            print(line, flush=True)
    if args.position_space:
        print(
            f"position_space: converged={converged} confirmed={confirmed} worst_dL={worst_dL:.2g}"
        )
    print(f"kkt: converged={converged} checked={checked} passed={passed} worst_checked={worst:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
