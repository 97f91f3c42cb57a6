"""Time per iteration of the position-space interior point, and of its parts (issue 14).

On transfers of `benchmarks/arms.py` (N = 100, semi-implicit Euler), from the quintic:

- ``iteration``: a solve of ``--iterations`` interior-point iterations
  (`ddp_pin.position_space.solve_position_space`), its wall time over its iterations,
  best of ``--repeat``;
- its parts, each best of ``--repeat`` calls at the quintic: the torques, their Jacobians
  and the Lagrangian-weighted Hessians (`ddp_pin._inverse_dynamics`), and the Newton band
  (`ddp_pin._newton_band.newton_band`).

One line per transfer, then the last line::

    position_space_iteration: <arm> ms_per_iteration=I hessian_ms=H (one pair per arm)

Run::

    python benchmarks/position_space_iteration.py
    python benchmarks/position_space_iteration.py --arms ur10 xarm7 --repeat 20
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import arms  # noqa: E402

from ddp_pin import position_space  # noqa: E402
from ddp_pin._newton_band import newton_band  # noqa: E402

#: (arm, index in `arms.erd_cases(arm, 3, ...)`): transfer 0 in 1 s (N = 100)
CASES = {"ur10": 1, "panda": 1, "xarm7": 1}


def best_ms(f: Callable[[], object], repeat: int) -> float:
    """The fastest of ``repeat`` calls of f, after one untimed call [ms]."""
    f()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def parts(problem, repeat: int) -> dict[str, float]:
    """The kernels' times at the quintic [ms]: torques, Jacobians, Hessians, the band."""
    tr = position_space._Transcription(problem)
    bd = position_space._Bounds(problem, tr)
    idyn = tr.inverse_dynamics
    if idyn is None:
        raise SystemExit("the compiled kernels do not cover this model: nothing to time")
    y = np.zeros((tr.free.size, tr.nv))
    _, qs, vs, acc, us = position_space._evaluate(tr, y)
    vk = vs[: tr.N]
    w = np.random.default_rng(0).normal(size=us.shape)
    _, Gq, Gv, Ga = idyn.jacobians(qs, vk, acc)
    Hz = idyn.weighted_hessians(qs, vk, acc, w)
    nv, nf = tr.nv, tr.free.size
    W = np.broadcast_to(np.eye(nv), (tr.N, nv, nv)).copy()
    extra = np.zeros((tr.N, 3 * nv))
    ab, diag = np.empty((3 * nv, nf * nv)), np.empty(nf * nv)
    start, C = bd.windows
    return {
        "torques_ms": best_ms(lambda: idyn.torques(qs, vk, acc), repeat),
        "jacobians_ms": best_ms(lambda: idyn.jacobians(qs, vk, acc), repeat),
        "hessian_ms": best_ms(lambda: idyn.weighted_hessians(qs, vk, acc, w), repeat),
        "band_ms": best_ms(
            lambda: newton_band(Hz, Gq, Gv, Ga, W, extra, start, C, nf, ab, diag), repeat
        ),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", nargs="+", default=list(CASES), choices=sorted(CASES))
    ap.add_argument("--iterations", type=int, default=30, help="per timed solve (>= 1)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs, the best kept (>= 1)")
    args = ap.parse_args(argv)
    if args.iterations < 1 or args.repeat < 1:
        ap.error(f"--iterations {args.iterations} and --repeat {args.repeat} must be >= 1")
    summary = []
    for arm in args.arms:
        case = arms.erd_cases(arm, 3, "semi-implicit")[CASES[arm]]
        p = case.problem
        position_space.solve_position_space(p, 2)  # compile / load the kernels
        taken = []

        def run(p=p, taken=taken) -> None:
            taken.append(position_space.solve_position_space(p, args.iterations).iterations)

        per_it = best_ms(run, args.repeat) / max(min(taken), 1)
        t = parts(p, max(args.repeat, 20))
        print(
            f"{arm:6s} {case.name} N={p.N} nv={p.model.nv}: {per_it:.2f} ms an iteration; "
            + ", ".join(f"{k[:-3]} {v:.3f} ms" for k, v in t.items()),
            flush=True,
        )
        summary.append(f"{arm} ms_per_iteration={per_it:.2f} hessian_ms={t['hessian_ms']:.2f}")
    print("position_space_iteration: " + " ".join(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
