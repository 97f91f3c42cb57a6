"""Compiled inverse dynamics (numba): RNEA, its first derivatives and weighted Hessians.

For the models `ddp_pin._aba.compile_model` accepts, batched over the knots of a path (one
kernel call each), what the position-space transcription (`ddp_pin.position_space`) needs
at every step k = 0..N-1 of ``z_k = (q_k, v_k, a_k)``:

- `torques_batch`: ``u_k = rnea(q_k, v_k, a_k) + d v_k`` (Featherstone's recursive
  Newton-Euler algorithm in the joints' frames, the armature ``dof_terms[0]`` times the
  acceleration included as ``pin.rnea`` includes ``model.armature``, and the viscous
  damping ``d = dof_terms[1]``);
- `jacobians_batch`: ``u_k`` and its Jacobians ``du/dq``, ``du/dv``, ``du/da = M`` (the
  armature on its diagonal, d on the diagonal of ``du/dv``), as
  ``pin.computeRNEADerivatives``: the world-frame recursion of
  `ddp_pin._aba_derivatives` (Carpentier and Mansard 2018) at the given acceleration,
  without its Cholesky factor;
- `weighted_hessians_batch`: the Hessian of ``w_k' u_k`` over ``z_k`` (3nv, 3nv), by
  differences of the gradient ``(du/dq' w, du/dv' w, M w)``, which one O(nv) backward
  pass gives (the columns of the Jacobians summed with their weights as the recursion
  goes: ``P_j = sum_(i in subtree j) w_i Yc_i s_i`` and the ancestors' ``sum w_i s_i``),
  no Jacobian. Along q: forward differences from the gradient at ``z_k``, step
  ``eps^(1/2)``, nv + 1 passes (central ones, 2 nv passes, made the Hessian 1.5 times
  dearer for an error of 1e-11 instead of 1e-7 of its scale, which Newton's steps do not
  need: docs/findings.md#the-interior-points-hessian-by-forward-differences). Along v_i:
  one forward difference of the v-rows, step ``max(1, max_k |v_k,i|)``, nv passes:
  ``du/dv`` is linear in v (u is quadratic in v), so that difference is exact but for
  rounding; the q-rows of those columns come from the q-columns, the a-rows are zero (M
  does not depend on v). Then the a-columns by symmetry (u is affine in a) and
  ``(H + H') / 2``. A perturbation of joint j moves only its subtree, the joints from j
  on: the forward passes (placements, motion) start at j. ``position_space._Transcription``
  does the same differences on Pinocchio.

Conventions are `ddp_pin._aba`'s and `ddp_pin._aba_derivatives`' (kernels inlined into one
kernel per knot, at most 30 arguments a call, nothing raises, numpy's error model, nogil):
threads run independent models in parallel, each with its own work arrays.

Usage::

    idyn = compiled_inverse_dynamics(dm.compiled_model, dm.dynamics_model, dm.damping)
    us = idyn.torques(qs, vs, acc)               # None above: Pinocchio
    us, Gq, Gv, Ga = idyn.jacobians(qs, vs, acc)
    H = idyn.weighted_hessians(qs, vs, acc, w)
    work = make_work(cm.njoints, cm.nv, cm.nq)   # from numba code, no allocation
    torques_batch(*cm.args, qs, vs, acc, us, *work)
"""

from __future__ import annotations

import numba
import numpy as np
import pinocchio as pin

from ._core import drop_stale_cache

# the kernels here inline those of _aba.py and _aba_derivatives.py
drop_stale_cache(__file__, ("_aba.py", "_aba_derivatives.py", "_core.py"))

from ._aba import (  # noqa: E402
    CompiledModel,
    _axis_rotation,
    _force_act_add,
    _inline,
    _motion_inv,
    _turn_q,
    compile_model,
)
from ._aba_derivatives import (  # noqa: E402
    _dot6,
    _fcross_add,
    _matvec_add,
    _mcross,
    _world_inertia,
)

#: the kernels, as `ddp_pin._aba_derivatives.njit` (numpy's error model: nothing raises)
njit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
#: the passes the kernels call several times (the Hessian's 3 x 3 of them): compiled once
#: and called, not inlined at every call site, which took the position-space kernels'
#: first compilation from 114 s to 40 s (a fresh cache, MA23) at the same time per
#: iteration (`benchmarks/position_space_iteration.py`, within its noise)
_called = njit

# rows of the (NVEC, nj, 6) work array ``vecs``: world axes S, V = v_par x S, the A term,
# momenta H, forces F, velocities DV, accelerations DA, RY = Yc S, RB = Bc' S, the Q and W
# columns, scratch C, weighted subtree sums P, PB, the ancestors' weighted axes WA, and the
# bodies' own H and F at the Hessians' unperturbed state (H0, F0). The
# joint-frame RNEA (`torques_batch`) uses rows 0-3: velocities, accelerations, forces,
# momenta.
_S, _V, _A, _H, _F, _DV, _DA, _RY, _RB, _Q, _W, _C, _P, _PB, _WA, _H0, _F0 = range(17)
NVEC = 17
#: the Hessians' step along q: the square root of the machine epsilon (forward
#: differences: truncation and rounding both about 1e-8 of the scale), as the Pinocchio
#: path's
EPS = float(np.finfo(float).eps ** (1 / 2))


def make_work(njoints: int, nv: int, nq: int) -> tuple[np.ndarray, ...]:
    """Work arrays of the kernels here, in order: pose, mats, vecs, tmp, xv.

    pose (nj, 4, 3) placements (rotation rows 0-2, translation row 3); mats (4, nj, 6, 6)
    subtree inertias, their variations, the bodies' world inertias and their own
    variations at the Hessians' unperturbed state; vecs (NVEC, nj, 6);
    tmp (6, 3, 3) scratch; xv (6, max(nq, 3nv)) the Hessians' perturbed states, gradients
    and steps.
    """
    return (
        np.zeros((njoints, 4, 3)),
        np.zeros((4, njoints, 6, 6)),
        np.zeros((NVEC, njoints, 6)),
        np.zeros((6, 3, 3)),
        np.zeros((6, max(nq, 3 * nv))),
    )


# --------------------------------------------------------------------------- recursions
@_inline
def _placement(jtype, axis, rot, trans, idx_q, q, i, pose, tmp):
    """pose[i] = liMi of joint i at q, as in `ddp_pin._aba.aba` (tmp[0] scratch)."""
    qi = q[idx_q[i]]
    ex, ey, ez = axis[i, 0], axis[i, 1], axis[i, 2]
    if jtype[i] != 1:
        # R = Rp Rj (Rodrigues), p = pp; a continuous joint holds (cos, sin) itself
        if jtype[i] == 2:
            c, s = qi, q[idx_q[i] + 1]
        else:
            s, c = np.sin(qi), np.cos(qi)
        _axis_rotation(c, s, ex, ey, ez, tmp[0])
        for a in range(3):
            for b in range(3):
                pose[i, a, b] = (
                    rot[i, a, 0] * tmp[0, 0, b]
                    + rot[i, a, 1] * tmp[0, 1, b]
                    + rot[i, a, 2] * tmp[0, 2, b]
                )
            pose[i, 3, a] = trans[i, a]
    else:
        # R = Rp, p = pp + Rp e q
        for a in range(3):
            for b in range(3):
                pose[i, a, b] = rot[i, a, b]
            pose[i, 3, a] = trans[i, a] + qi * (
                rot[i, a, 0] * ex + rot[i, a, 1] * ey + rot[i, a, 2] * ez
            )


@_inline
def _rnea(
    parents,
    jtype,
    axis,
    rot,
    trans,
    inertia6,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    q,
    v,
    a,
    tau,
    pose,
    vecs,
    tmp,
):
    """The torques ``tau = rnea(q, v, a) + d v``, in the joints' frames (vecs rows 0-3 work)."""
    nj = parents.shape[0]
    vel, acc, f, h = vecs[0], vecs[1], vecs[2], vecs[3]
    for k in range(6):
        vel[0, k] = 0.0
        acc[0, k] = -gravity[k]
    for i in range(1, nj):
        _placement(jtype, axis, rot, trans, idx_q, q, i, pose, tmp)
        par = parents[i]
        iv = idx_v[i]
        qd, qdd = v[iv], a[iv]
        # v_i = X v_par + S qd ; a_i = X a_par + S qdd + v_i x S qd
        _motion_inv(pose, i, vel, par, vel, i)
        _motion_inv(pose, i, acc, par, acc, i)
        ex, ey, ez = axis[i, 0], axis[i, 1], axis[i, 2]
        if jtype[i] != 1:
            sx, sy, sz, tx, ty, tz = 0.0, 0.0, 0.0, ex, ey, ez
        else:
            sx, sy, sz, tx, ty, tz = ex, ey, ez, 0.0, 0.0, 0.0
        vel[i, 0] += sx * qd
        vel[i, 1] += sy * qd
        vel[i, 2] += sz * qd
        vel[i, 3] += tx * qd
        vel[i, 4] += ty * qd
        vel[i, 5] += tz * qd
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        wx, wy, wz = vel[i, 3], vel[i, 4], vel[i, 5]
        # motion cross (v, w) x (s, t) qd = (w x s + v x t, w x t) qd
        acc[i, 0] += sx * qdd + (wy * sz - wz * sy + vy * tz - vz * ty) * qd
        acc[i, 1] += sy * qdd + (wz * sx - wx * sz + vz * tx - vx * tz) * qd
        acc[i, 2] += sz * qdd + (wx * sy - wy * sx + vx * ty - vy * tx) * qd
        acc[i, 3] += tx * qdd + (wy * tz - wz * ty) * qd
        acc[i, 4] += ty * qdd + (wz * tx - wx * tz) * qd
        acc[i, 5] += tz * qdd + (wx * ty - wy * tx) * qd
        # h = I v ; f = I a + v x* h
        for r in range(6):
            sh = 0.0
            sf = 0.0
            for c in range(6):
                sh += inertia6[i, r, c] * vel[i, c]
                sf += inertia6[i, r, c] * acc[i, c]
            h[i, r] = sh
            f[i, r] = sf
        _fcross_add(vel, i, h, i, f, i, 1.0)
    for i in range(nj - 1, 0, -1):
        iv = idx_v[i]
        if jtype[i] != 1:
            s_ = axis[i, 0] * f[i, 3] + axis[i, 1] * f[i, 4] + axis[i, 2] * f[i, 5]
        else:
            s_ = axis[i, 0] * f[i, 0] + axis[i, 1] * f[i, 1] + axis[i, 2] * f[i, 2]
        s_ += dof_terms[0, i] * a[iv]
        if dof_terms[1, i] != 0.0:  # (0 d: 0, also at an infinite velocity)
            s_ += dof_terms[1, i] * v[iv]
        tau[iv] = s_
        par = parents[i]
        if par > 0:
            _force_act_add(pose, i, f, i, f, par)


@_called
def _geometry(
    parents, jtype, axis, rot, trans, idx_q, mass, com, inertia_com, q, pose, mats, vecs, tmp, first
):
    """World placements oMi (pose), axes S and body inertias (mats[2]) at q.

    Joints ``first`` .. nj-1 only: those before hold their values (a perturbation of
    joint ``first``'s coordinate moves its subtree, which comes after it in Pinocchio's
    order, and the joints after the subtree are computed again unchanged).
    """
    nj = parents.shape[0]
    S = vecs[_S]
    Y0 = mats[2]
    for a_ in range(3):
        for b in range(3):
            pose[0, a_, b] = 1.0 if a_ == b else 0.0
        pose[0, 3, a_] = 0.0
    for i in range(first, nj):
        par = parents[i]
        _placement(jtype, axis, rot, trans, idx_q, q, i, pose, tmp)
        # oMi = oMpar liMi (liMi through tmp[0], tmp[1, 0])
        for a_ in range(3):
            for b in range(3):
                tmp[0, a_, b] = pose[i, a_, b]
            tmp[1, 0, a_] = pose[i, 3, a_]
        for a_ in range(3):
            for b in range(3):
                pose[i, a_, b] = (
                    pose[par, a_, 0] * tmp[0, 0, b]
                    + pose[par, a_, 1] * tmp[0, 1, b]
                    + pose[par, a_, 2] * tmp[0, 2, b]
                )
            pose[i, 3, a_] = pose[par, 3, a_] + (
                pose[par, a_, 0] * tmp[1, 0, 0]
                + pose[par, a_, 1] * tmp[1, 0, 1]
                + pose[par, a_, 2] * tmp[1, 0, 2]
            )
        ex, ey, ez = axis[i, 0], axis[i, 1], axis[i, 2]
        o0 = pose[i, 0, 0] * ex + pose[i, 0, 1] * ey + pose[i, 0, 2] * ez
        o1 = pose[i, 1, 0] * ex + pose[i, 1, 1] * ey + pose[i, 1, 2] * ez
        o2 = pose[i, 2, 0] * ex + pose[i, 2, 1] * ey + pose[i, 2, 2] * ez
        if jtype[i] != 1:
            p0, p1, p2 = pose[i, 3, 0], pose[i, 3, 1], pose[i, 3, 2]
            S[i, 0] = p1 * o2 - p2 * o1
            S[i, 1] = p2 * o0 - p0 * o2
            S[i, 2] = p0 * o1 - p1 * o0
            S[i, 3], S[i, 4], S[i, 5] = o0, o1, o2
        else:
            S[i, 0], S[i, 1], S[i, 2] = o0, o1, o2
            S[i, 3], S[i, 4], S[i, 5] = 0.0, 0.0, 0.0
        _world_inertia(mass, com, inertia_com, i, pose, Y0, tmp)


@_called
def _motion(parents, gravity, idx_v, v, a, mats, vecs, first):
    """Velocities, accelerations, momenta, forces, dY at (v, a) on `_geometry`'s state.

    Yc (mats[0]) starts as the bodies' inertias (mats[2]); the backward passes sum it
    over the subtrees. Joints ``first`` .. nj-1 only (as `_geometry`).
    """
    nj = parents.shape[0]
    Yc, dY, Y0 = mats[0], mats[1], mats[2]
    S, V, A, H, F, DV, DA, C = (
        vecs[_S],
        vecs[_V],
        vecs[_A],
        vecs[_H],
        vecs[_F],
        vecs[_DV],
        vecs[_DA],
        vecs[_C],
    )
    for k in range(6):
        DV[0, k] = 0.0
        DA[0, k] = -gravity[k]
    for i in range(first, nj):
        par = parents[i]
        iv = idx_v[i]
        # V_i = v_par x s_i; v_i = v_par + s_i qd; a_i = a_par + s_i qdd + V_i qd
        # A_i = a_par x s_i + v_par x V_i
        _mcross(DV, par, S, i, V, i)
        _mcross(DA, par, S, i, A, i)
        _mcross(DV, par, V, i, C, i)
        qd, qdd = v[iv], a[iv]
        for k in range(6):
            A[i, k] += C[i, k]
            DV[i, k] = DV[par, k] + S[i, k] * qd
            DA[i, k] = DA[par, k] + S[i, k] * qdd + V[i, k] * qd
        # h_i = Y_i v_i ; f_i = Y_i a_i + v_i x* h_i
        for a_ in range(6):
            sh = 0.0
            sf = 0.0
            for b in range(6):
                y = Y0[i, a_, b]
                Yc[i, a_, b] = y
                sh += y * DV[i, b]
                sf += y * DA[i, b]
            H[i, a_] = sh
            F[i, a_] = sf
        _fcross_add(DV, i, H, i, F, i, 1.0)
        # dY_i = v_i x* Y_i - Y_i v_i x = Cm + Cm' with Cm = v_i x* Y_i (column by column)
        w0, w1, w2 = DV[i, 3], DV[i, 4], DV[i, 5]
        u0, u1, u2 = DV[i, 0], DV[i, 1], DV[i, 2]
        for b in range(6):
            f0, f1, f2 = Yc[i, 0, b], Yc[i, 1, b], Yc[i, 2, b]
            n0, n1, n2 = Yc[i, 3, b], Yc[i, 4, b], Yc[i, 5, b]
            dY[i, 0, b] = w1 * f2 - w2 * f1
            dY[i, 1, b] = w2 * f0 - w0 * f2
            dY[i, 2, b] = w0 * f1 - w1 * f0
            dY[i, 3, b] = w1 * n2 - w2 * n1 + u1 * f2 - u2 * f1
            dY[i, 4, b] = w2 * n0 - w0 * n2 + u2 * f0 - u0 * f2
            dY[i, 5, b] = w0 * n1 - w1 * n0 + u0 * f1 - u1 * f0
        for a_ in range(6):
            for b in range(a_, 6):
                x_ = dY[i, a_, b] + dY[i, b, a_]
                dY[i, a_, b] = x_
                dY[i, b, a_] = x_


@_inline
def _columns(i, mats, vecs):
    """RY_i = Yc s_i, RB_i = Bc' s_i, Q_i and W_i of joint i (its subtree summed)."""
    Yc, dY = mats[0], mats[1]
    S, V, A, H, F, RY, RB, Q, W = (
        vecs[_S],
        vecs[_V],
        vecs[_A],
        vecs[_H],
        vecs[_F],
        vecs[_RY],
        vecs[_RB],
        vecs[_Q],
        vecs[_W],
    )
    for k in range(6):
        RY[i, k] = 0.0
        RB[i, k] = 0.0
        Q[i, k] = 0.0
        W[i, k] = 0.0
    # RB = dYc s_i + (hc x sw, hc_f x sv + hc_n x sw)
    _matvec_add(Yc, i, S, i, RY, i, 1.0)
    _matvec_add(dY, i, S, i, RB, i, 1.0)
    f0, f1, f2, n0, n1, n2 = H[i, 0], H[i, 1], H[i, 2], H[i, 3], H[i, 4], H[i, 5]
    sv0, sv1, sv2, sw0, sw1, sw2 = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
    RB[i, 0] += f1 * sw2 - f2 * sw1
    RB[i, 1] += f2 * sw0 - f0 * sw2
    RB[i, 2] += f0 * sw1 - f1 * sw0
    RB[i, 3] += f1 * sv2 - f2 * sv1 + n1 * sw2 - n2 * sw1
    RB[i, 4] += f2 * sv0 - f0 * sv2 + n2 * sw0 - n0 * sw2
    RB[i, 5] += f0 * sv1 - f1 * sv0 + n0 * sw1 - n1 * sw0
    # Q_i = Yc A_i + dYc V_i + V_i x* hc + s_i x* F_i ; W_i = 2 Yc V_i + dYc s_i + s_i x* hc
    _matvec_add(Yc, i, A, i, Q, i, 1.0)
    _matvec_add(dY, i, V, i, Q, i, 1.0)
    _fcross_add(V, i, H, i, Q, i, 1.0)
    _fcross_add(S, i, F, i, Q, i, 1.0)
    _matvec_add(Yc, i, V, i, W, i, 2.0)
    _matvec_add(dY, i, S, i, W, i, 1.0)
    _fcross_add(S, i, H, i, W, i, 1.0)


@_inline
def _to_parent(i, par, mats, vecs, weighted):
    """Add joint i's subtree sums (Yc, dY, hc, F; P, PB if weighted) to its parent's."""
    Yc, dY = mats[0], mats[1]
    H, F, P, PB = vecs[_H], vecs[_F], vecs[_P], vecs[_PB]
    for a_ in range(6):
        for b in range(6):
            Yc[par, a_, b] += Yc[i, a_, b]
            dY[par, a_, b] += dY[i, a_, b]
        H[par, a_] += H[i, a_]
        F[par, a_] += F[i, a_]
        if weighted:
            P[par, a_] += P[i, a_]
            PB[par, a_] += PB[i, a_]


@_called
def _jacobians_backward(parents, idx_v, dof_terms, v, a, mats, vecs, tau, dq, dv, M):
    """tau, dtau/dq, dtau/dv and M (armature, damping included) from `_motion`'s state."""
    nj = parents.shape[0]
    nv = v.shape[0]
    S, V, A, F, RY, RB, Q, W = (
        vecs[_S],
        vecs[_V],
        vecs[_A],
        vecs[_F],
        vecs[_RY],
        vecs[_RB],
        vecs[_Q],
        vecs[_W],
    )
    for r in range(nv):
        for c in range(nv):
            dq[r, c] = 0.0
            dv[r, c] = 0.0
            M[r, c] = 0.0
    for i in range(nj - 1, 0, -1):
        par = parents[i]
        iv = idx_v[i]
        _columns(i, mats, vecs)
        # the torque: s_i' F_i of the subtree, the armature, the damping
        s_ = _dot6(S, i, F, i) + dof_terms[0, i] * a[iv]
        if dof_terms[1, i] != 0.0:
            s_ += dof_terms[1, i] * v[iv]
        tau[iv] = s_
        # j = i and its ancestors
        j = i
        while j > 0:
            jv = idx_v[j]
            dq[iv, jv] = _dot6(RY, i, A, j) + _dot6(RB, i, V, j)
            dv[iv, jv] = 2.0 * _dot6(RY, i, V, j) + _dot6(RB, i, S, j)
            mij = _dot6(RY, i, S, j)
            M[iv, jv] = mij
            M[jv, iv] = mij
            if j != i:
                dq[jv, iv] = _dot6(S, j, Q, i)
                dv[jv, iv] = _dot6(S, j, W, i)
            j = parents[j]
        M[iv, iv] += dof_terms[0, i]
        dv[iv, iv] += dof_terms[1, i]
        if par > 0:
            _to_parent(i, par, mats, vecs, False)


@_called
def _gradient(parents, idx_v, dof_terms, w, mats, vecs, g):
    """The gradient g = (dtau/dq' w, dtau/dv' w, M w) (3nv,) of `_motion`'s state, no damping.

    Column j of ``w' dtau/dq``: ``A_j' P_j + V_j' PB_j + WA_j' Q_j`` with the subtree sums
    ``P_j = sum w_i RY_i``, ``PB_j = sum w_i RB_i`` and the ancestors' ``WA_j = sum w_i
    s_i`` (the module `ddp_pin._aba_derivatives`' entries, summed); of ``w' dtau/dv``:
    ``2 V_j' P_j + s_j' PB_j + WA_j' W_j``; of ``M w``: ``s_j' P_j + RY_j' WA_j`` and the
    armature's.
    """
    nj = parents.shape[0]
    nv = w.shape[0]
    S, V, A, RY, Q, W, P, PB, WA = (
        vecs[_S],
        vecs[_V],
        vecs[_A],
        vecs[_RY],
        vecs[_Q],
        vecs[_W],
        vecs[_P],
        vecs[_PB],
        vecs[_WA],
    )
    RB = vecs[_RB]
    for i in range(1, nj):
        par = parents[i]
        wp = w[idx_v[par]] if par > 0 else 0.0
        for k in range(6):
            WA[i, k] = WA[par, k] + wp * S[par, k] if par > 0 else 0.0
            P[i, k] = 0.0
            PB[i, k] = 0.0
    for i in range(nj - 1, 0, -1):
        par = parents[i]
        iv = idx_v[i]
        _columns(i, mats, vecs)
        wi = w[iv]
        for k in range(6):
            P[i, k] += wi * RY[i, k]
            PB[i, k] += wi * RB[i, k]
        g[iv] = _dot6(A, i, P, i) + _dot6(V, i, PB, i) + _dot6(WA, i, Q, i)
        g[nv + iv] = 2.0 * _dot6(V, i, P, i) + _dot6(S, i, PB, i) + _dot6(WA, i, W, i)
        g[2 * nv + iv] = _dot6(S, i, P, i) + _dot6(WA, i, RY, i) + dof_terms[0, i] * wi
        if par > 0:
            _to_parent(i, par, mats, vecs, True)


# --------------------------------------------------------------------------- knots
@njit
def _torques_knot(
    parents,
    jtype,
    axis,
    rot,
    trans,
    inertia6,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    qs,
    vs,
    acc,
    k,
    us,
    pose,
    vecs,
    tmp,
):
    """us[k] = rnea(qs[k], vs[k], acc[k]) + d vs[k]."""
    _rnea(
        parents,
        jtype,
        axis,
        rot,
        trans,
        inertia6,
        dof_terms,
        gravity,
        idx_v,
        idx_q,
        qs[k],
        vs[k],
        acc[k],
        us[k],
        pose,
        vecs,
        tmp,
    )


@njit
def _jacobians_knot(
    parents,
    jtype,
    axis,
    rot,
    trans,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    mass,
    com,
    inertia_com,
    qs,
    vs,
    acc,
    k,
    us,
    Gq,
    Gv,
    Ga,
    pose,
    mats,
    vecs,
    tmp,
):
    """us[k], Gq[k], Gv[k], Ga[k] at (qs[k], vs[k], acc[k])."""
    v, a = vs[k], acc[k]
    _geometry(
        parents,
        jtype,
        axis,
        rot,
        trans,
        idx_q,
        mass,
        com,
        inertia_com,
        qs[k],
        pose,
        mats,
        vecs,
        tmp,
        1,
    )
    _motion(parents, gravity, idx_v, v, a, mats, vecs, 1)
    _jacobians_backward(parents, idx_v, dof_terms, v, a, mats, vecs, us[k], Gq[k], Gv[k], Ga[k])


@_inline
def _symmetrise(Hk, nv):
    """The a-columns from the a-rows (u is affine in a), then (Hk + Hk') / 2."""
    n2 = 2 * nv
    for r in range(n2):
        for c in range(r + 1, n2):
            x_ = 0.5 * (Hk[r, c] + Hk[c, r])
            Hk[r, c] = x_
            Hk[c, r] = x_
    for r in range(n2, 3 * nv):
        for c in range(n2):
            Hk[c, r] = Hk[r, c]
        for c in range(n2, 3 * nv):
            Hk[r, c] = 0.0


@_inline
def _restore_before(first, mats, vecs):
    """Joints 1 .. first-1 back to their own Yc, dY, H and F at the unperturbed state.

    From Y0 (mats[2]), mats[3], H0 and F0: the backward passes summed their subtrees in.
    """
    Yc, dY, Y0, dY0 = mats[0], mats[1], mats[2], mats[3]
    H, F, H0, F0 = vecs[_H], vecs[_F], vecs[_H0], vecs[_F0]
    for j in range(1, first):
        for a_ in range(6):
            for b in range(6):
                Yc[j, a_, b] = Y0[j, a_, b]
                dY[j, a_, b] = dY0[j, a_, b]
            H[j, a_] = H0[j, a_]
            F[j, a_] = F0[j, a_]


@_inline
def _save_bodies(nj, mats, vecs):
    """Keep each body's own dY, H and F (`_motion`'s, before any backward pass)."""
    dY, dY0 = mats[1], mats[3]
    H, F, H0, F0 = vecs[_H], vecs[_F], vecs[_H0], vecs[_F0]
    for j in range(1, nj):
        for a_ in range(6):
            for b in range(6):
                dY0[j, a_, b] = dY[j, a_, b]
            H0[j, a_] = H[j, a_]
            F0[j, a_] = F[j, a_]


@njit
def _hessian_knot(
    parents,
    jtype,
    axis,
    rot,
    trans,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    mass,
    com,
    inertia_com,
    qs,
    vs,
    acc,
    w,
    k,
    eps,
    H,
    pose,
    mats,
    vecs,
    tmp,
    xv,
):
    """H[k]: the Hessian of w[k]' u over z_k from `_gradient` passes (see the module).

    Along q: forward differences from the gradient at z_k (nv + 1 passes), every row.
    Along v: the v-rows only, by one forward difference each (nv passes, from the same
    gradient at z_k): ``dtau/dv`` is linear in v, so that
    difference is exact whatever the step, and the step is the velocity scale (rounding
    error about eps); the q-rows come from the q-columns, the a-rows are zero (M does
    not depend on v). A perturbation of joint j's coordinate moves only the joints from j
    on (its subtree, in Pinocchio's order): the forward passes start there, the joints
    taken last to first so that those before j still hold the unperturbed state (their
    summed inertias, dY, H and F restored from `_save_bodies`').

    xv rows: 0 the perturbed q, 1 the perturbed v, 2 the tangent step, 3 the gradient
    at the perturbed state, 4 at z_k, 5 the velocity scales (set by the caller).
    """
    nv = vs.shape[1]
    nq = qs.shape[1]
    nj = parents.shape[0]
    q, v, a, wk = qs[k], vs[k], acc[k], w[k]
    qq, vv, dz = xv[0, :nq], xv[1, :nv], xv[2, :nv]
    gp, g0, scale_v = xv[3, : 3 * nv], xv[4, : 3 * nv], xv[5, :nv]
    Hk = H[k]
    _geometry(
        parents, jtype, axis, rot, trans, idx_q, mass, com, inertia_com, q, pose, mats, vecs, tmp, 1
    )
    _motion(parents, gravity, idx_v, v, a, mats, vecs, 1)
    _save_bodies(nj, mats, vecs)
    _gradient(parents, idx_v, dof_terms, wk, mats, vecs, g0)
    for j in range(nv):
        dz[j] = 0.0
    for jj in range(nj - 1, 0, -1):  # along q, forward, the last joint first
        i = idx_v[jj]
        dz[i] = eps
        _turn_q(jtype, idx_q, idx_v, q, dz, 1.0, qq)  # q (+) dz, as pin.integrate
        dz[i] = 0.0
        _restore_before(jj, mats, vecs)
        _geometry(
            parents,
            jtype,
            axis,
            rot,
            trans,
            idx_q,
            mass,
            com,
            inertia_com,
            qq,
            pose,
            mats,
            vecs,
            tmp,
            jj,
        )
        _motion(parents, gravity, idx_v, v, a, mats, vecs, jj)
        _gradient(parents, idx_v, dof_terms, wk, mats, vecs, gp)
        for r in range(3 * nv):
            Hk[r, i] = (gp[r] - g0[r]) / eps
    _geometry(
        parents, jtype, axis, rot, trans, idx_q, mass, com, inertia_com, q, pose, mats, vecs, tmp, 1
    )
    _motion(parents, gravity, idx_v, v, a, mats, vecs, 1)  # z_k again, for the v-passes
    for j in range(nv):
        vv[j] = v[j]
    for jj in range(nj - 1, 0, -1):  # along v, forward: exact in the v-rows
        i = idx_v[jj]
        h = scale_v[i]
        vv[i] = v[i] + h
        _restore_before(jj, mats, vecs)
        _motion(parents, gravity, idx_v, vv, a, mats, vecs, jj)
        _gradient(parents, idx_v, dof_terms, wk, mats, vecs, gp)
        vv[i] = v[i]
        col = nv + i
        for r in range(nv):
            Hk[r, col] = Hk[col, r]
            Hk[nv + r, col] = (gp[nv + r] - g0[nv + r]) / h
            Hk[2 * nv + r, col] = 0.0
    _symmetrise(Hk, nv)


# --------------------------------------------------------------------------- batches
@njit
def torques_batch(
    parents,
    jtype,
    axis,
    rot,
    trans,
    inertia6,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    qs,
    vs,
    acc,
    us,
    pose,
    mats,
    vecs,
    tmp,
    xv,
):
    """us[k] = rnea(qs[k], vs[k], acc[k]) + d vs[k] for k < N = acc.shape[0].

    Model arguments as `ddp_pin._aba.CompiledModel.args`; qs (>= N, nq), vs (>= N, nv),
    acc and us (N, nv); the work arrays of `make_work` (mats and xv unused).
    """
    for k in range(acc.shape[0]):
        _torques_knot(
            parents,
            jtype,
            axis,
            rot,
            trans,
            inertia6,
            dof_terms,
            gravity,
            idx_v,
            idx_q,
            qs,
            vs,
            acc,
            k,
            us,
            pose,
            vecs,
            tmp,
        )


@njit
def jacobians_batch(
    parents,
    jtype,
    axis,
    rot,
    trans,
    inertia6,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    mass,
    com,
    inertia_com,
    qs,
    vs,
    acc,
    us,
    Gq,
    Gv,
    Ga,
    pose,
    mats,
    vecs,
    tmp,
    xv,
):
    """us[k] and its Jacobians Gq[k], Gv[k], Ga[k] = M (N, nv, nv) for k < N.

    As ``pin.computeRNEADerivatives`` (Ga full and symmetric), with the damping d on the
    diagonal of Gv and d vs[k] in us[k]. Model arguments as
    `ddp_pin._aba.CompiledModel.dargs`; shapes as `torques_batch`; work from `make_work`.
    """
    for k in range(acc.shape[0]):
        _jacobians_knot(
            parents,
            jtype,
            axis,
            rot,
            trans,
            dof_terms,
            gravity,
            idx_v,
            idx_q,
            mass,
            com,
            inertia_com,
            qs,
            vs,
            acc,
            k,
            us,
            Gq,
            Gv,
            Ga,
            pose,
            mats,
            vecs,
            tmp,
        )


@njit
def weighted_hessians_batch(
    parents,
    jtype,
    axis,
    rot,
    trans,
    inertia6,
    dof_terms,
    gravity,
    idx_v,
    idx_q,
    mass,
    com,
    inertia_com,
    qs,
    vs,
    acc,
    w,
    eps,
    H,
    pose,
    mats,
    vecs,
    tmp,
    xv,
):
    """H[k] (3nv, 3nv): the Hessian of ``w[k]' u`` over z_k = (q_k, v_k, a_k), k < N.

    Forward differences of the gradient along q (step eps) and v_i (step max(1,
    max_k |vs[k, i]|)), the a-columns by symmetry, symmetrised (see the module). w (N,
    nv), H (N, 3nv, 3nv); the rest as `jacobians_batch`.
    """
    N = acc.shape[0]
    nv = acc.shape[1]
    for i in range(nv):
        m = 1.0
        for k in range(N):
            m = max(m, abs(vs[k, i]))
        xv[5, i] = m
    for k in range(N):
        _hessian_knot(
            parents,
            jtype,
            axis,
            rot,
            trans,
            dof_terms,
            gravity,
            idx_v,
            idx_q,
            mass,
            com,
            inertia_com,
            qs,
            vs,
            acc,
            w,
            k,
            eps,
            H,
            pose,
            mats,
            vecs,
            tmp,
            xv,
        )


@njit
def integrate_batch(jtype, idx_q, idx_v, q0, th, qs):
    """qs[k] = q0 (+) th[k] for every row of th (N, nv), as ``pin.integrate``."""
    for k in range(th.shape[0]):
        _turn_q(jtype, idx_q, idx_v, q0, th[k], 1.0, qs[k])


# --------------------------------------------------------------------------- Python side
def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


class InverseDynamics:
    """The kernels on one compiled model, with work arrays of their own (one per thread).

    Attributes:
        cm: the `ddp_pin._aba.CompiledModel` (``dof_terms``: armature, damping).
    """

    def __init__(self, cm: CompiledModel):
        self.cm = cm
        self.nv, self.nq = cm.nv, cm.nq
        self._work = make_work(cm.njoints, cm.nv, cm.nq)

    def integrate(self, q0: np.ndarray, th: np.ndarray) -> np.ndarray:
        """``q0 (+) th[k]`` for each row of th (n, nv): configurations (n, nq)."""
        th = _f64(th)
        qs = np.empty((th.shape[0], self.nq))
        cm = self.cm
        integrate_batch(cm.jtype, cm.idx_q, cm.idx_v, _f64(q0), th, qs)
        return qs

    def torques(self, qs: np.ndarray, vs: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """``rnea(q_k, v_k, a_k) + d v_k`` for k < N = len(acc): (N, nv)."""
        acc = _f64(acc)
        us = np.empty(acc.shape)
        torques_batch(*self.cm.args, _f64(qs), _f64(vs), acc, us, *self._work)
        return us

    def jacobians(
        self, qs: np.ndarray, vs: np.ndarray, acc: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(us, du/dq, du/dv, du/da = M), shapes (N, nv) and (N, nv, nv)."""
        acc = _f64(acc)
        N, nv = acc.shape
        us = np.empty((N, nv))
        Gq, Gv, Ga = np.empty((N, nv, nv)), np.empty((N, nv, nv)), np.empty((N, nv, nv))
        jacobians_batch(*self.cm.dargs, _f64(qs), _f64(vs), acc, us, Gq, Gv, Ga, *self._work)
        return us, Gq, Gv, Ga

    def weighted_hessians(
        self, qs: np.ndarray, vs: np.ndarray, acc: np.ndarray, w: np.ndarray
    ) -> np.ndarray:
        """The Hessians of ``w_k' u_k`` over z_k = (q_k, v_k, a_k): (N, 3nv, 3nv)."""
        acc = _f64(acc)
        N, nv = acc.shape
        H = np.empty((N, 3 * nv, 3 * nv))
        weighted_hessians_batch(
            *self.cm.dargs, _f64(qs), _f64(vs), acc, _f64(w), EPS, H, *self._work
        )
        return H


def compiled_inverse_dynamics(
    compiled_model: CompiledModel | None,
    dynamics_model: pin.Model,
    damping: np.ndarray | None,
) -> InverseDynamics | None:
    """The kernels for ``rnea(dynamics_model) + damping v``, or None (not compilable).

    ``compiled_model`` (a `ddp_pin.dynamics.DiscreteModel`'s) is reused when its
    ``dof_terms`` are the dynamics model's armature and ``damping``; otherwise
    ``dynamics_model`` is compiled here.
    """
    nv = dynamics_model.nv
    arm = np.asarray(dynamics_model.armature, dtype=float)
    damp = np.zeros(nv) if damping is None else np.asarray(damping, dtype=float)
    cm = compiled_model
    if cm is not None:
        iv = cm.idx_v[1:]
        same = (
            cm.nv == nv
            and cm.njoints == dynamics_model.njoints
            and np.array_equal(cm.dof_terms[0, 1:], arm[iv])
            and np.array_equal(cm.dof_terms[1, 1:], damp[iv])
        )
        if not same:
            cm = None
    if cm is None:
        cm = compile_model(dynamics_model, damping)
    return None if cm is None else InverseDynamics(cm)
