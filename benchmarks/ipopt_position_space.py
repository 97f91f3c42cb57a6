"""An independent solver on the suite's transfers: IPOPT on the position-space transcription.

    python benchmarks/ipopt_position_space.py [--arms ur3 ur10 ...] [--transfers 3]
        [--compare]

The same discrete problem as ddp-pin's (semi-implicit Euler at 10 ms, the URDF effort
limits as torque bounds, the joint position limits, rest to rest), written with the
knots' positions as unknowns (`ddp_pin.position_space`'s transcription): ``q'_k = (q_k -
q_{k-1}) / T``, ``u_k = rnea(q_k, q'_k, (q'_{k+1} - q'_k) / T)``, the two end knots of each
side fixed by the boundary states. IPOPT (through CasADi, exact Hessian by automatic
differentiation, tolerance 1e-8) solves it from the rest-to-rest quintic.

The inverse dynamics are a CasADi expression built here from the Pinocchio model's
placements and inertias (Pinocchio's own CasADi bindings are not in its PyPI wheel): a
recursive Newton-Euler pass for revolute joints, checked against `pin.rnea` at random
states before anything is solved (the script refuses a model it cannot write, e.g.
continuous joints). Needs ``pip install casadi``.

Per transfer it prints IPOPT's status, iterations, time and L = 1/2 sum u'u; with
``--compare`` also ddp-pin's default solve and its ``position_space=True`` solve on the
same problem. Last line: ``ipopt: solved=S/C median_it=M``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arms  # noqa: E402

import ddp_pin  # noqa: E402

_AXES = {"RX": 0, "RY": 1, "RZ": 2}


def _axis(joint) -> np.ndarray:
    kind = joint.shortname().replace("JointModel", "")
    if kind in _AXES:
        return np.eye(3)[_AXES[kind]]
    if kind.startswith("RevoluteUnaligned"):
        return np.asarray(joint.axis, float).ravel()
    raise SystemExit(f"ipopt_position_space: joint type {kind} is not written here")


def symbolic_rnea(ca, model: pin.Model):
    """A CasADi function tau(q, v, a) of the fixed-base revolute model (armature included)."""
    nv = model.nv
    q, v, a = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv)

    def skew(w):
        return ca.vertcat(
            ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0)
        )

    nj = model.njoints
    vel = [(ca.DM.zeros(3), ca.DM.zeros(3))] + [None] * (nj - 1)
    acc = [(ca.DM(-np.asarray(model.gravity.linear)), ca.DM.zeros(3))] + [None] * (nj - 1)
    force, pose = [None] * nj, [None] * nj
    for i in range(1, nj):
        j, par = model.joints[i], model.parents[i]
        s = _axis(j)
        K = ca.DM(skew(s))
        th = q[j.idx_v]
        rot = ca.DM(model.jointPlacements[i].rotation) @ (
            ca.DM.eye(3) + ca.sin(th) * K + (1 - ca.cos(th)) * (K @ K)
        )
        p = ca.DM(model.jointPlacements[i].translation)
        pose[i] = (rot, p)

        def to_child(m, rot=rot, p=p):
            return rot.T @ (m[0] - ca.cross(p, m[1])), rot.T @ m[1]

        S = ca.DM(s)
        vl, vw = to_child(vel[par])
        vw = vw + S * v[j.idx_v]
        al, aw = to_child(acc[par])
        al = al + ca.cross(vl, S * v[j.idx_v])
        aw = aw + S * a[j.idx_v] + ca.cross(vw, S * v[j.idx_v])
        vel[i], acc[i] = (vl, vw), (al, aw)
        inertia = model.inertias[i]
        m, c, Ic = inertia.mass, ca.DM(inertia.lever), ca.DM(inertia.inertia)

        def times_inertia(lin, ang, m=m, c=c, Ic=Ic):
            f = m * (lin - ca.cross(c, ang))
            return f, Ic @ ang + ca.cross(c, f)

        f, n = times_inertia(al, aw)
        hf, hn = times_inertia(vl, vw)
        force[i] = [f + ca.cross(vw, hf), n + ca.cross(vw, hn) + ca.cross(vl, hf)]
    tau = [None] * nv
    for i in range(nj - 1, 0, -1):
        j, par = model.joints[i], model.parents[i]
        f, n = force[i]
        iv = j.idx_v
        tau[iv] = ca.dot(ca.DM(_axis(j)), n) + float(model.armature[iv]) * a[iv]
        if par > 0:
            rot, p = pose[i]
            fp = rot @ f
            force[par][0] = force[par][0] + fp
            force[par][1] = force[par][1] + rot @ n + ca.cross(p, fp)
    fn = ca.Function("rnea", [q, v, a], [ca.vertcat(*tau)])
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        qq, vv, aa = rng.uniform(-2, 2, size=(3, nv))
        err = np.abs(np.asarray(fn(qq, vv, aa)).ravel() - pin.rnea(model, data, qq, vv, aa))
        if err.max() > 1e-9 * (1 + np.abs(pin.rnea(model, data, qq, vv, aa)).max()):
            raise SystemExit(f"ipopt_position_space: the CasADi RNEA is off by {err.max():.3g}")
    return fn


def solve_ipopt(ca, problem: ddp_pin.TransferProblem, rnea) -> tuple[str, int, float, float]:
    """IPOPT on the transcription: (status, iterations, seconds, L)."""
    model = problem.robot.model
    nv, N, T = model.nv, problem.N, problem.dt
    q0, qe = problem.q0, problem.q_end
    Q = ca.MX.sym("Q", nv, N - 2)  # q_1 .. q_{N-2}; q_{N-1} = q_N at rest
    qs = [ca.DM(q0)] + [Q[:, k] for k in range(N - 2)] + [ca.DM(qe), ca.DM(qe)]
    vs = [ca.DM.zeros(nv)] + [(qs[k] - qs[k - 1]) / T for k in range(1, N + 1)]
    U = ca.horzcat(*[rnea(qs[k], vs[k], (vs[k + 1] - vs[k]) / T) for k in range(N)])
    lo, hi = problem.robot.lower_limit, problem.robot.upper_limit
    lbx = np.repeat(np.where(np.isfinite(lo), lo, -1e19)[None], N - 2, axis=0).ravel()
    ubx = np.repeat(np.where(np.isfinite(hi), hi, 1e19)[None], N - 2, axis=0).ravel()
    lbg = np.repeat(problem.u_min[None], N, axis=0).ravel()
    ubg = np.repeat(problem.u_max[None], N, axis=0).ravel()
    x0 = np.concatenate([x[:nv] for x in ddp_pin.start.quintic_states(problem)[1 : N - 1]])
    nlp = {"x": ca.vec(Q), "f": 0.5 * ca.sumsqr(U), "g": ca.vec(U)}
    opts = {
        "ipopt.print_level": 0,
        "print_time": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-8,
        "ipopt.constr_viol_tol": 1e-8,
        "ipopt.max_iter": 3000,
    }
    solver = ca.nlpsol("ipopt", "ipopt", nlp, opts)
    t0 = time.perf_counter()
    out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - t0
    stats = solver.stats()
    return stats["return_status"], int(stats["iter_count"]), elapsed, float(out["f"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["ur3", "ur5", "ur10", "panda", "z1", "xarm7"])
    ap.add_argument("--transfers", type=int, default=3, help="transfers per arm (default 3)")
    ap.add_argument("--compare", action="store_true", help="also ddp-pin's two solves")
    args = ap.parse_args(argv)
    try:
        import casadi as ca
    except ImportError:
        print("ipopt_position_space: needs casadi (pip install casadi)", file=sys.stderr)
        return 2
    solved, its = 0, []
    count = 0
    for name in args.arms:
        rnea = symbolic_rnea(ca, arms.robot(name).model)
        for case in arms.erd_cases(name, args.transfers, "semi-implicit"):
            count += 1
            status, it, sec, L = solve_ipopt(ca, case.problem, rnea)
            ok = status == "Solve_Succeeded"
            solved += ok
            its.append(it)
            line = (
                f"{name:7s} {case.name:20s} ipopt {status:18s} it={it:4d} t={sec:6.2f}s L={L:.8g}"
            )
            if args.compare:
                for label, kw in (("ddp", {}), ("ps", {"position_space": True})):
                    r = ddp_pin.solve(case.problem, **kw)
                    line += (
                        f" | {label} {r.status.value} it={len(r.iterations)} "
                        f"t={r.solve_time:.2f}s L={r.cost:.8g}"
                    )
            print(line, flush=True)
    print(f"ipopt: solved={solved}/{count} median_it={statistics.median(its):g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
