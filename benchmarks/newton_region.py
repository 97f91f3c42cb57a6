"""How close to a solution must an exact Newton step start to hold? (issue 10)

The hard arms crawl: steps of 1/8 to 1/128 for hundreds of iterations while the energy
creeps down. This measures whether a better local model would end the crawl. For one
transfer of ``benchmarks/arms.py``, ddp-pin's default solve runs to its end, and the
position limits its path touches are taken as known (the most favourable case for
Newton: the optimal active set, given). From the solver's own iterates at the
iterations ``--from`` (``solve(..., max_iter=k)``, each returned projected onto the goal),
full steps of exact-Hessian SQP are taken on

    min 1/2 sum u' R u   s.t.   x_N = x_end,  the touched limits held as equalities,

single shooting, with the Lagrangian's Hessian by central differences of its adjoint
gradient and the KKT system solved densely (``N nv`` unknowns: short horizons only;
about 2 s per step at N = 100, nv = 6). Per start: the reduced Hessian's extreme
eigenvalues (on the null space of the constraints' Jacobian), then per step the energy,
the constraint error after the step (its linear prediction is zero) and the KKT
residual ``|R u + A' nu| / |R u|``. A start converges when that residual falls below
1e-9 with the constraints met to 1e-10 within ``--steps`` steps; it diverges when a
rollout overflows.

Two variants: the Hessian weighted by the multipliers of the last KKT solve (``kkt``,
textbook SQP), or by least-squares multipliers fitted at each iterate (``fitted``).
Last line: ``newton_region: case=... kkt: converged_from=[...] diverged_from=[...]
fitted: converged_from=[...] diverged_from=[...] ddp_iterations=N``. Run::

    python benchmarks/newton_region.py ur3 0 1 --from 60 80 100
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arms  # noqa: E402

from ddp_pin import solve  # noqa: E402

#: touched: a bounded entry within this of its bound [rad or m] on the converged path
TOUCH_TOL = 1e-7
#: central-difference step of the Hessian, relative to the largest torque
FD_STEP = float(__import__("os").environ.get("FD_STEP", "1e-6"))


class ShootingKkt:
    """Single-shooting pieces of one transfer: rollouts, Jacobians, adjoints."""

    def __init__(self, problem, active: list[tuple[int, int, float]]):
        self.p, self.dm = problem, problem.model
        self.N, self.nv, self.ndx = problem.N, self.dm.nv, self.dm.ndx
        self.active = active  # (knot, bounded entry j, bound value)
        self.R = problem.R

    def energy(self, us: np.ndarray) -> float:
        return 0.5 * float(np.einsum("ki,ij,kj->", us, self.R, us))

    def linearize(self, us: np.ndarray):
        xs = self.dm.rollout(self.p.x0, us)
        Fx = np.zeros((self.N, self.ndx, self.ndx))
        Fu = np.zeros((self.N, self.ndx, self.nv))
        self.dm.linearize(xs, us, Fx, Fu)
        return xs, Fx, Fu

    def constraints(self, xs: np.ndarray) -> np.ndarray:
        """``x_N (-) x_end`` (ndx,) then each touched limit's ``x_k,j - bound``."""
        b = self.p.path_bounds
        e = self.dm.state_difference(self.p.x_end, xs[-1])
        return np.concatenate([e, [xs[k, b.ix[j]] - v for k, j, v in self.active]])

    def jacobian(self, Fx: np.ndarray, Fu: np.ndarray) -> np.ndarray:
        """The constraints' Jacobian in the torques, (ndx + n_active, N nv)."""
        b, N, nv = self.p.path_bounds, self.N, self.nv
        D = np.zeros((self.ndx, N * nv))  # dx_k / du, k = 1 .. N in turn
        rows = {}
        for k in range(N):
            D = Fx[k] @ D
            D[:, k * nv : (k + 1) * nv] += Fu[k]
            for kk, j, _ in self.active:
                if kk == k + 1:
                    rows[(kk, j)] = D[b.it[j]].copy()
        return np.vstack([D] + [rows[(kk, j)] for kk, j, _ in self.active])

    def adjoint(self, Fx: np.ndarray, Fu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """``A' nu`` (N nv,) by one backward sweep: the constraints' weighted gradient."""
        b = self.p.path_bounds
        push = {}
        for (k, j, _), m in zip(self.active, nu[self.ndx :]):
            push.setdefault(k, np.zeros(self.ndx))[b.it[j]] += m
        g = np.zeros((self.N, self.nv))
        lam = nu[: self.ndx] + push.get(self.N, 0.0)
        for k in range(self.N - 1, -1, -1):
            g[k] = Fu[k].T @ lam
            lam = Fx[k].T @ lam + push.get(k, 0.0)
        return g.ravel()

    def hessian(self, us: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """The Lagrangian's Hessian ``R + sum nu_i d2c_i/du2`` by central differences."""
        n = us.size
        H = np.zeros((n, n))
        u0 = us.ravel()
        h = FD_STEP * max(float(np.abs(u0).max()), 1e-300)
        for j in range(n):
            up, um = u0.copy(), u0.copy()
            up[j] += h
            um[j] -= h
            gp = self.adjoint(*self.linearize(up.reshape(us.shape))[1:], nu)
            gm = self.adjoint(*self.linearize(um.reshape(us.shape))[1:], nu)
            H[:, j] = (gp - gm) / (2.0 * h)
        return 0.5 * (H + H.T) + np.kron(np.eye(self.N), self.R)


def touched(problem, xs: np.ndarray) -> list[tuple[int, int, float]]:
    """The position limits a path touches: (knot, bounded entry, bound value)."""
    b = problem.path_bounds
    out = []
    for k in range(1, problem.N + 1):
        z = xs[k, b.ix]
        for j in np.flatnonzero((z >= b.upper - TOUCH_TOL) | (z <= b.lower + TOUCH_TOL)):
            out.append(
                (k, int(j), float(b.upper[j] if z[j] >= b.upper[j] - TOUCH_TOL else b.lower[j]))
            )
    return out


def newton_from(kkt: ShootingKkt, us: np.ndarray, steps: int, fitted: bool) -> str:
    """Full exact-Hessian SQP steps from torques us; 'converged', 'diverged' or 'open'.

    ``fitted``: the Hessian at each step weighs the constraints' curvature with
    least-squares multipliers fitted at that iterate (``R u + A' nu ~ 0``), not with
    the multipliers of the last KKT solve.
    """
    xs, Fx, Fu = kkt.linearize(us)
    c = kkt.constraints(xs)
    A = kkt.jacobian(Fx, Fu)
    g = (us @ kkt.R).ravel()
    nu = np.linalg.lstsq(A.T, -g, rcond=None)[0]
    Q, _ = np.linalg.qr(A.T, mode="complete")
    Z = Q[:, A.shape[0] :]
    ev = np.linalg.eigvalsh(Z.T @ kkt.hessian(us, nu) @ Z)
    print(
        f"    start: L = {kkt.energy(us):.9g}, |c| = {np.abs(c).max():.2e}, "
        f"reduced Hessian eigenvalues {ev.min():.3g} .. {ev.max():.3g} "
        f"({int((ev < 0).sum())} negative)"
    )
    n, m = us.size, A.shape[0]
    for step in range(1, steps + 1):
        H = kkt.hessian(us, nu)
        sol = np.linalg.solve(np.block([[H, A.T], [A, np.zeros((m, m))]]), -np.concatenate([g, c]))
        us = us + sol[:n].reshape(us.shape)
        nu = sol[n:]
        with np.errstate(over="ignore", invalid="ignore"):
            xs, Fx, Fu = kkt.linearize(us)
        if not np.all(np.isfinite(xs)):
            print(f"    step {step}: the rollout diverged")
            return "diverged"
        c_new = kkt.constraints(xs)
        A = kkt.jacobian(Fx, Fu)
        g = (us @ kkt.R).ravel()
        res = float(np.linalg.norm(g + A.T @ nu) / np.linalg.norm(g))
        print(
            f"    step {step}: L = {kkt.energy(us):.9g}, |c| = {np.abs(c_new).max():.2e} "
            f"(predicted 0), KKT residual {res:.2e}, max|du| = {np.abs(sol[:n]).max():.3g}"
        )
        c = c_new
        if fitted:
            nu = np.linalg.lstsq(A.T, -g, rcond=None)[0]
        if res < 1e-9 and np.abs(c).max() < 1e-10:
            return "converged"
    return "open"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arm", choices=arms.ERD_ARMS)
    ap.add_argument("transfer", type=int, help="the arm's random transfer (0 ..)")
    ap.add_argument("duration", type=float, choices=arms.DURATIONS)
    ap.add_argument("--from", dest="starts", type=int, nargs="+", default=[60, 80, 100])
    ap.add_argument("--steps", type=int, default=10, help="Newton steps from each start")
    args = ap.parse_args(argv)
    if args.transfer < 0:
        ap.error(f"transfer {args.transfer} is negative; valid: 0, 1, ...")
    label = f"transfer {args.transfer} in {args.duration:g} s"
    case = next(
        c for c in arms.erd_cases(args.arm, args.transfer + 1, "semi-implicit") if c.name == label
    )
    p = case.problem
    final = solve(p)
    n_ddp = len(final.iterations)
    print(
        f"{args.arm} {label}: ddp-pin {final.status.value} in {n_ddp} iterations, "
        f"L = {final.cost:.9g}; N = {p.N}, nv = {p.model.nv}"
    )
    active = touched(p, final.x)
    print(f"  limits touched by its path (held as equalities): {[(k, j) for k, j, _ in active]}")
    kkt = ShootingKkt(p, active)
    outcomes: dict[str, dict[str, list[int]]] = {}
    for fitted, name in ((False, "kkt"), (True, "fitted")):
        found = outcomes[name] = {"converged": [], "diverged": [], "open": []}
        for k in args.starts:
            start = solve(p, max_iter=k)
            print(
                f"  {name} multipliers, from ddp-pin's iterate {k} "
                f"({n_ddp - k} iterations before its end):"
            )
            outcome = newton_from(kkt, start.u.copy(), args.steps, fitted)
            print(f"    -> {outcome}")
            found[outcome].append(k)
    print(
        f"newton_region: case={args.arm}:{args.transfer}:{args.duration:g} "
        + " ".join(
            f"{name}: converged_from={o['converged']} diverged_from={o['diverged']}"
            for name, o in outcomes.items()
        )
        + f" ddp_iterations={n_ddp}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
