"""Compiled analytical derivatives of the forward dynamics, and the three integrators (numba).

RNEA derivatives after Carpentier and Mansard (2018, "Analytical derivatives of rigid body
dynamics algorithms"), in the world frame, for the models `ddp_pin._aba.compile_model`
accepts (one-dof revolute, prismatic and continuous joints); the ABA derivatives follow as
``da/dq = -M^-1 dtau/dq``, ``da/dv = -M^-1 dtau/dv``, ``da/dtau = M^-1`` with ``M`` (the
armature on its diagonal) from the same pass (a world-frame CRBA) and its Cholesky factor;
a joint's viscous damping ``d`` (`ddp_pin._aba.CompiledModel.dof_terms`) adds ``d`` to the
diagonal of ``dtau/dv``.

The recursion. With ``s_j`` the world motion axis of joint j and ``l(j)`` its parent, a
change of ``q_j`` moves the subtree of j rigidly about ``s_j``: a world motion m of a body
of that subtree changes by ``s_j x m`` plus a part common to the whole subtree,

- velocity: ``d v_k/d q_j = s_j x v_k + V_j``, ``V_j = v_l(j) x s_j``;
- acceleration: ``d a_k/d q_j = s_j x a_k + A_j - v_k x V_j``,
  ``A_j = a_l(j) x s_j + v_l(j) x V_j``;
- with respect to ``q'_j``: ``d v_k = s_j``, ``d a_k = 2 V_j - v_k x s_j``.

The body force ``f_k = Y_k a_k + v_k x* Y_k v_k`` then changes by ``s_j x* f_k + Y_k A_j +
B_k V_j``, ``B_k V = dY_k V + V x* h_k`` (``dY_k = v_k x* Y_k - Y_k v_k x``, symmetric,
``h_k = Y_k v_k``), which is linear in (Y, dY, h) and so sums over a subtree (``Yc``,
``dYc``, ``hc``, ``F`` the subtree force). For ``tau_i = s_i' F_i``, the ``s_j x`` terms
cancel when j is i or one of its ancestors, and:

- j ancestor of i or i itself: ``dtau_i/dq_j = s_i' (Yc_i A_j + Bc_i V_j)``,
  ``dtau_i/dq'_j = s_i' (2 Yc_i V_j + Bc_i s_j)``;
- j descendant of i: ``dtau_i/dq_j = s_i' (Yc_j A_j + Bc_j V_j + s_j x* F_j)``,
  ``dtau_i/dq'_j = s_i' (2 Yc_j V_j + Bc_j s_j)``;
- zero otherwise; ``M_ij = s_i' Yc_i s_j`` (j ancestor of i or i).

Conventions are Pinocchio's (see `ddp_pin._aba`); derivatives are in the tangent space, so a
continuous joint's column is its angle's.

Integrators (``scheme``: 0 explicit Euler, 1 semi-implicit Euler, 2 RK4), ``T`` [s]: the
next state and ``Fx = d x+/d x`` (2nv, 2nv), ``Fu = d x+/d u`` (2nv, nv) in the tangent space
(each joint's integration has identity Jacobians there). RK4's by the chain rule of its four
stages ``q_i = q (+) c_i T v_(i-1)``, ``v_i = v + c_i T a_(i-1)``.

Usage::

    cm = compile_model(model)
    dw = make_derivatives_work(cm.njoints, cm.nv, cm.nq)
    aba_derivatives(*cm.dargs, q, v, tau, a, da_dq, da_dv, minv, *dw)
    linearize = linearize_kernel(scheme)  # Euler's or RK4's
    linearize(*cm.dargs, scheme, T, xs, us, Fx, Fu, xnext, *dw)
    cost = rollout(*cm.args, x0, ubar, kff, K, xbar, alpha, u_min, u_max, scheme, T, R,
                   xs_out, us_out)

All kernels are ``nogil``: threads run independent models in parallel.
"""

from __future__ import annotations

import numba
import numpy as np

from ._core import drop_stale_cache  # noqa: E402

# the kernels here inline those of _aba.py and _core.py
drop_stale_cache(__file__, ("_aba.py", "_core.py"))

from ._aba import _aba_inline, _inline, _rk4_stage, _turn_q  # noqa: E402
from ._core import _cholesky as _cholesky_kernel  # noqa: E402

#: The kernels: as `ddp_pin._core.njit`, with numpy's error model (a division by zero gives
#: inf or nan, and the derivatives then report M not positive definite, instead of raising).
#: Numba increfs and decrefs each array argument and view of a kernel (an atomic operation
#: each: on a small arm they cost as much as the arithmetic) unless its reference-count
#: pruning can prove them redundant, which a raising branch, a call to another kernel (its
#: error check) or a call of more than 30 arguments (CPython passes those as ``*args``, a
#: tuple) defeats. Hence: each knot is one call of a kernel that calls no other
#: (`_euler_knot`, `_rk4_knot`; ``aba``, the RNEA derivatives and the Cholesky factor
#: inlined, ``inline="always"``), every call has at most 30 arguments, and nothing raises.
njit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
_cholesky = _inline(_cholesky_kernel.py_func)

EULER, SEMI_IMPLICIT, RK4 = 0, 1, 2
SCHEMES = {"euler": EULER, "semi-implicit": SEMI_IMPLICIT, "rk4": RK4}

# rows of the (NVEC, nj, 6) work array of `aba_derivatives`
_S, _V, _A, _H, _F, _DV, _DA, _RY, _RB, _Q, _W, _C = range(12)
NVEC = 12


def make_derivatives_work(njoints: int, nv: int, nq: int) -> tuple[np.ndarray, ...]:
    """Work arrays of `aba_derivatives` and `linearize_euler` / `linearize_rk4`, in order.

    (mats (2, nj, 6, 6) subtree inertias and their variations; vecs (NVEC, nj, 6); nmat
    (9, nv, nv) M, L, dtau/dq, dtau/dv, da/dq, da/dv, M^-1 and two scratch; jac (6, nv, 3nv)
    RK4 stage Jacobians; xv (8, max(nq, nv)) stage states; then the five work arrays of
    `ddp_pin._aba.aba`, whose placements ``pose`` (nj, 4, 3) the derivatives turn from the
    joints' into the world's.)
    """
    n = max(nq, nv)
    return (
        np.zeros((2, njoints, 6, 6)),
        np.zeros((NVEC, njoints, 6)),
        np.zeros((9, nv, nv)),
        np.zeros((6, nv, 3 * nv)),
        np.zeros((8, n)),
        np.zeros((njoints, 6, 6)),
        np.zeros((njoints, 4, 3)),
        np.zeros((6, njoints, 6)),
        np.zeros((2, njoints)),
        np.zeros((6, 3, 3)),
    )


@_inline
def _mcross(m, im, n, jn, out, jo):
    """out[jo] = m[im] x n[jn] (motion cross product; out must differ from m and n)."""
    v0, v1, v2, w0, w1, w2 = m[im, 0], m[im, 1], m[im, 2], m[im, 3], m[im, 4], m[im, 5]
    a0, a1, a2, b0, b1, b2 = n[jn, 0], n[jn, 1], n[jn, 2], n[jn, 3], n[jn, 4], n[jn, 5]
    out[jo, 0] = w1 * a2 - w2 * a1 + v1 * b2 - v2 * b1
    out[jo, 1] = w2 * a0 - w0 * a2 + v2 * b0 - v0 * b2
    out[jo, 2] = w0 * a1 - w1 * a0 + v0 * b1 - v1 * b0
    out[jo, 3] = w1 * b2 - w2 * b1
    out[jo, 4] = w2 * b0 - w0 * b2
    out[jo, 5] = w0 * b1 - w1 * b0


@_inline
def _fcross_add(m, im, f, jf, out, jo, scale):
    """out[jo] += scale * (m[im] x* f[jf]) (force cross product)."""
    v0, v1, v2, w0, w1, w2 = m[im, 0], m[im, 1], m[im, 2], m[im, 3], m[im, 4], m[im, 5]
    f0, f1, f2, n0, n1, n2 = f[jf, 0], f[jf, 1], f[jf, 2], f[jf, 3], f[jf, 4], f[jf, 5]
    out[jo, 0] += scale * (w1 * f2 - w2 * f1)
    out[jo, 1] += scale * (w2 * f0 - w0 * f2)
    out[jo, 2] += scale * (w0 * f1 - w1 * f0)
    out[jo, 3] += scale * (w1 * n2 - w2 * n1 + v1 * f2 - v2 * f1)
    out[jo, 4] += scale * (w2 * n0 - w0 * n2 + v2 * f0 - v0 * f2)
    out[jo, 5] += scale * (w0 * n1 - w1 * n0 + v0 * f1 - v1 * f0)


@_inline
def _matvec_add(Mt, i, x, jx, out, jo, scale):
    """out[jo] += scale * Mt[i] @ x[jx] (6x6 times 6)."""
    for a in range(6):
        s = 0.0
        for b in range(6):
            s += Mt[i, a, b] * x[jx, b]
        out[jo, a] += scale * s


@_inline
def _dot6(x, i, y, j):
    return (
        x[i, 0] * y[j, 0]
        + x[i, 1] * y[j, 1]
        + x[i, 2] * y[j, 2]
        + x[i, 3] * y[j, 3]
        + x[i, 4] * y[j, 4]
        + x[i, 5] * y[j, 5]
    )


@_inline
def _aba_derivatives(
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
    q,
    v,
    tau,
    out_a,
    da_dq,
    da_dv,
    minv,
    mats,
    vecs,
    nmat,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """`aba_derivatives` (inlined), without the RK4 work arrays."""
    _aba_inline(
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
        tau,
        out_a,
        IA,
        pose,
        wvec,
        wsc,
        tmp,
    )
    return _rnea_derivatives(
        parents,
        jtype,
        axis,
        dof_terms,
        gravity,
        idx_v,
        mass,
        com,
        inertia_com,
        v,
        out_a,
        da_dq,
        da_dv,
        minv,
        pose,
        mats,
        vecs,
        nmat,
        tmp,
    )


@njit
def aba_derivatives(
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
    q,
    v,
    tau,
    out_a,
    da_dq,
    da_dv,
    minv,
    mats,
    vecs,
    nmat,
    jac,
    xv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Forward dynamics and its derivatives at (q, v, tau), no allocation.

    Writes out_a = aba(q, v, tau) (nv,), da_dq, da_dv (nv, nv) (tangent space) and
    minv = M(q)^-1 (nv, nv, full, armature included). Model arguments as
    `CompiledModel.dargs`; work arrays from `make_derivatives_work`. Returns False if M
    was not positive definite (then the outputs are not valid).
    """
    return _aba_derivatives(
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
        q,
        v,
        tau,
        out_a,
        da_dq,
        da_dv,
        minv,
        mats,
        vecs,
        nmat,
        IA,
        pose,
        wvec,
        wsc,
        tmp,
    )


@_inline
def _world_inertia(mass, com, inertia_com, i, pose, Y, tmp):
    """Y[i] = the 6x6 inertia of body i about the world origin (tmp[2], tmp[3] scratch)."""
    m = mass[i]
    cl0, cl1, cl2 = com[i, 0], com[i, 1], com[i, 2]
    c0 = pose[i, 3, 0] + pose[i, 0, 0] * cl0 + pose[i, 0, 1] * cl1 + pose[i, 0, 2] * cl2
    c1 = pose[i, 3, 1] + pose[i, 1, 0] * cl0 + pose[i, 1, 1] * cl1 + pose[i, 1, 2] * cl2
    c2 = pose[i, 3, 2] + pose[i, 2, 0] * cl0 + pose[i, 2, 1] * cl1 + pose[i, 2, 2] * cl2
    # I = R Ic R'
    for a_ in range(3):
        for b in range(3):
            tmp[2, a_, b] = (
                inertia_com[i, a_, 0] * pose[i, b, 0]
                + inertia_com[i, a_, 1] * pose[i, b, 1]
                + inertia_com[i, a_, 2] * pose[i, b, 2]
            )
    for a_ in range(3):
        for b in range(3):
            tmp[3, a_, b] = (
                pose[i, a_, 0] * tmp[2, 0, b]
                + pose[i, a_, 1] * tmp[2, 1, b]
                + pose[i, a_, 2] * tmp[2, 2, b]
            )
    # [[m 1, -m [c]x], [m [c]x, I + m (|c|^2 1 - c c')]]
    cc = c0 * c0 + c1 * c1 + c2 * c2
    mc0, mc1, mc2 = m * c0, m * c1, m * c2
    for a_ in range(3):
        for b in range(3):
            Y[i, a_, b] = m if a_ == b else 0.0
    Y[i, 0, 4], Y[i, 0, 5] = mc2, -mc1
    Y[i, 1, 3], Y[i, 1, 5] = -mc2, mc0
    Y[i, 2, 3], Y[i, 2, 4] = mc1, -mc0
    Y[i, 0, 3] = Y[i, 1, 4] = Y[i, 2, 5] = 0.0
    for a_ in range(3):
        for b in range(3):
            Y[i, 3 + b, a_] = Y[i, a_, 3 + b]
    for a_ in range(3):
        ca = c0 if a_ == 0 else (c1 if a_ == 1 else c2)
        for b in range(3):
            cb = c0 if b == 0 else (c1 if b == 1 else c2)
            Y[i, 3 + a_, 3 + b] = tmp[3, a_, b] + m * ((cc if a_ == b else 0.0) - ca * cb)


@_inline
def _rnea_derivatives(
    parents,
    jtype,
    axis,
    dof_terms,
    gravity,
    idx_v,
    mass,
    com,
    inertia_com,
    v,
    a,
    da_dq,
    da_dv,
    minv,
    pose,
    mats,
    vecs,
    nmat,
    tmp,
):
    """dtau/dq, dtau/dv and M at (q, v, a), then the ABA derivatives (see the module).

    pose (nj, 4, 3): on entry the joints' placements ``liMi`` of `ddp_pin._aba.aba` at q
    (rotation rows 0-2, translation row 3), on return the world's ``oMi``.
    """
    nj = parents.shape[0]
    nv = v.shape[0]
    Yc = mats[0]
    dY = mats[1]
    S, V, A, H, F = vecs[_S], vecs[_V], vecs[_A], vecs[_H], vecs[_F]
    DV, DA, RY, RB, Q, W, C = (
        vecs[_DV],
        vecs[_DA],
        vecs[_RY],
        vecs[_RB],
        vecs[_Q],
        vecs[_W],
        vecs[_C],
    )
    # DV: world velocities v_k, DA: world accelerations a_k (index 0: the universe)
    for k in range(6):
        DV[0, k] = 0.0
        DA[0, k] = -gravity[k]
    for a_ in range(3):
        for b in range(3):
            pose[0, a_, b] = 1.0 if a_ == b else 0.0
        pose[0, 3, a_] = 0.0
    # ---- forward: placements, axes, velocities, accelerations, inertias, body forces
    for i in range(1, nj):
        par = parents[i]
        iv = idx_v[i]
        ex, ey, ez = axis[i, 0], axis[i, 1], axis[i, 2]
        # local placement liMi (from `aba`, same q) into tmp[0] (rotation), tmp[1, 0]
        for a_ in range(3):
            for b in range(3):
                tmp[0, a_, b] = pose[i, a_, b]
            tmp[1, 0, a_] = pose[i, 3, a_]
        # world placement oMi = oMpar liMi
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
        # world axis s_i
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
        _world_inertia(mass, com, inertia_com, i, pose, Yc, tmp)
        # h_i = Y_i v_i ; f_i = Y_i a_i + v_i x* h_i (into F, summed over subtrees below)
        for a_ in range(6):
            sh = 0.0
            sf = 0.0
            for b in range(6):
                sh += Yc[i, a_, b] * DV[i, b]
                sf += Yc[i, a_, b] * DA[i, b]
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
    # ---- backward: subtree sums, then the rows and columns of joint i
    dq = nmat[2]
    dv = nmat[3]
    M = nmat[0]
    for r in range(nv):
        for c in range(nv):
            dq[r, c] = 0.0
            dv[r, c] = 0.0
            M[r, c] = 0.0
    for i in range(nj - 1, 0, -1):
        par = parents[i]
        iv = idx_v[i]
        # RY = Yc s_i, RB = Bc' s_i = dYc s_i + (hc x sw, hc_f x sv + hc_n x sw)
        for k in range(6):
            RY[i, k] = 0.0
            RB[i, k] = 0.0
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
        for k in range(6):
            Q[i, k] = 0.0
            W[i, k] = 0.0
        _matvec_add(Yc, i, A, i, Q, i, 1.0)
        _matvec_add(dY, i, V, i, Q, i, 1.0)
        _fcross_add(V, i, H, i, Q, i, 1.0)
        _fcross_add(S, i, F, i, Q, i, 1.0)
        _matvec_add(Yc, i, V, i, W, i, 2.0)
        _matvec_add(dY, i, S, i, W, i, 1.0)
        _fcross_add(S, i, H, i, W, i, 1.0)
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
        dv[iv, iv] += dof_terms[1, i]  # the damping torque d q' is part of dtau / dq'
        if par > 0:
            for a_ in range(6):
                for b in range(6):
                    Yc[par, a_, b] += Yc[i, a_, b]
                    dY[par, a_, b] += dY[i, a_, b]
                H[par, a_] += H[i, a_]
                F[par, a_] += F[i, a_]
    # ---- M^-1 by Cholesky (L in nmat[1], L^-1 in nmat[7]); da = -M^-1 dtau
    L = nmat[1]
    Li = nmat[7]
    ok = _cholesky(M, L)
    if ok:  # (one exit: numba then prunes the reference counts of the views)
        for c in range(nv):
            for r in range(nv):
                if r < c:
                    Li[r, c] = 0.0
                    continue
                s_ = 1.0 if r == c else 0.0
                for p in range(c, r):
                    s_ -= L[r, p] * Li[p, c]
                Li[r, c] = s_ / L[r, r]
        for r in range(nv):
            for c in range(r, nv):
                s_ = 0.0
                for p in range(c, nv):
                    s_ += Li[p, r] * Li[p, c]
                minv[r, c] = s_
                minv[c, r] = s_
        # row r of da: a combination of the rows of dtau, the inner loops contiguous
        for r in range(nv):
            for c in range(nv):
                da_dq[r, c] = 0.0
                da_dv[r, c] = 0.0
            for p in range(nv):
                m_rp = minv[r, p]
                for c in range(nv):
                    da_dq[r, c] += m_rp * dq[p, c]
                    da_dv[r, c] += m_rp * dv[p, c]
            for c in range(nv):
                da_dq[r, c] = -da_dq[r, c]
                da_dv[r, c] = -da_dv[r, c]
    return ok


@_inline
def _euler_jacobians(semi, T, nv, da_dq, da_dv, minv, Fx, Fu):
    """Fx, Fu of (semi-implicit) Euler in the tangent space from the ABA derivatives."""
    for i in range(nv):
        for j in range(nv):
            dvq = T * da_dq[i, j]
            dvv = T * da_dv[i, j] + (1.0 if i == j else 0.0)
            dvu = T * minv[i, j]
            Fx[nv + i, j] = dvq
            Fx[nv + i, nv + j] = dvv
            Fu[nv + i, j] = dvu
            if semi:
                Fx[i, j] = (1.0 if i == j else 0.0) + T * dvq
                Fx[i, nv + j] = T * dvv
                Fu[i, j] = T * dvu
            else:
                Fx[i, j] = 1.0 if i == j else 0.0
                Fx[i, nv + j] = T if i == j else 0.0
                Fu[i, j] = 0.0


@njit
def _euler_knot(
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
    semi,
    T,
    xs,
    us,
    k,
    Fx,
    Fu,
    xnext,
    mats,
    vecs,
    nmat,
    xv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Knot k of `linearize` by (semi-implicit) Euler: Fx[k], Fu[k], xnext[k]."""
    nv = us.shape[1]
    nq = xs.shape[1] - nv
    q = xs[k, :nq]
    v = xs[k, nq:]
    u = us[k]
    a = xv[0, :nv]
    da_dq = nmat[4]
    da_dv = nmat[5]
    minv = nmat[6]
    ok = _aba_derivatives(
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
        q,
        v,
        u,
        a,
        da_dq,
        da_dv,
        minv,
        mats,
        vecs,
        nmat,
        IA,
        pose,
        wvec,
        wsc,
        tmp,
    )
    _euler_jacobians(semi, T, nv, da_dq, da_dv, minv, Fx[k], Fu[k])
    xn = xnext[k]
    for i in range(nv):
        xn[nq + i] = v[i] + T * a[i]
    _turn_q(jtype, idx_q, idx_v, q, xn[nq:] if semi else v, T, xn)
    return ok


@njit
def _rk4_knot(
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
    T,
    xs,
    us,
    k,
    Fx,
    Fu,
    xnext,
    mats,
    vecs,
    nmat,
    jac,
    xv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Knot k of `linearize` by RK4: Fx[k], Fu[k], xnext[k] (see the module)."""
    nv = us.shape[1]
    nq = xs.shape[1] - nv
    q = xs[k, :nq]
    v = xs[k, nq:]
    u = us[k]
    a = xv[0, :nv]
    da_dq = nmat[4]
    da_dv = nmat[5]
    minv = nmat[6]
    # stage Jacobians w.r.t. (dq, dv, du), shape (nv, 3nv):
    # jac[0] Jq_i, jac[1] Jv_i, jac[2] Ja_i, jac[3] sum w Jv, jac[4] sum w Ja
    Jq, Jv, Ja, Jvs, Jas = jac[0], jac[1], jac[2], jac[3], jac[4]
    qi = xv[1, :nq]
    vi = xv[2, :nv]
    vs = xv[3, :nv]
    as_ = xv[4, :nv]
    ok = True
    for i in range(nv):
        vs[i] = 0.0
        as_[i] = 0.0
        for j in range(3 * nv):
            Jvs[i, j] = 0.0
            Jas[i, j] = 0.0
    for st in range(4):
        # q_i = q (+) c T v_(i-1); v_i = v + c T a_(i-1) (vi still holds v_(i-1))
        c, w = _rk4_stage(st, T, jtype, idx_q, idx_v, q, v, a, qi, vi)
        if st > 0:
            # Jq_i = [I 0 0] + c T Jv_(i-1) ; Jv_i = [0 I 0] + c T Ja_(i-1)
            for i in range(nv):
                for j in range(3 * nv):
                    Jq[i, j] = c * T * Jv[i, j]
                    Jv[i, j] = c * T * Ja[i, j]
                Jq[i, i] += 1.0
                Jv[i, nv + i] += 1.0
        ok = (
            _aba_derivatives(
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
                qi,
                vi,
                u,
                a,
                da_dq,
                da_dv,
                minv,
                mats,
                vecs,
                nmat,
                IA,
                pose,
                wvec,
                wsc,
                tmp,
            )
            and ok
        )
        if st == 0:
            for i in range(nv):
                for j in range(3 * nv):
                    Jv[i, j] = 0.0
                Jv[i, nv + i] = 1.0
                for j in range(nv):
                    Ja[i, j] = da_dq[i, j]
                    Ja[i, nv + j] = da_dv[i, j]
                    Ja[i, 2 * nv + j] = minv[i, j]
        else:
            # Ja_i = da/dq Jq_i + da/dv Jv_i + [0 0 M^-1]
            for i in range(nv):
                for j in range(3 * nv):
                    Ja[i, j] = 0.0
                for p in range(nv):
                    dq_ip, dv_ip = da_dq[i, p], da_dv[i, p]
                    for j in range(3 * nv):
                        Ja[i, j] += dq_ip * Jq[p, j] + dv_ip * Jv[p, j]
                for j in range(nv):
                    Ja[i, 2 * nv + j] += minv[i, j]
        for i in range(nv):
            vs[i] += w * vi[i]
            as_[i] += w * a[i]
            for j in range(3 * nv):
                Jvs[i, j] += w * Jv[i, j]
                Jas[i, j] += w * Ja[i, j]
    h = T / 6.0
    xn = xnext[k]
    for i in range(nv):
        xn[nq + i] = v[i] + h * as_[i]
    _turn_q(jtype, idx_q, idx_v, q, vs, h, xn)
    Fxk = Fx[k]
    Fuk = Fu[k]
    for i in range(nv):
        for j in range(2 * nv):
            Fxk[i, j] = h * Jvs[i, j]
            Fxk[nv + i, j] = h * Jas[i, j]
        Fxk[i, i] += 1.0
        Fxk[nv + i, nv + i] += 1.0
        for j in range(nv):
            Fuk[i, j] = h * Jvs[i, 2 * nv + j]
            Fuk[nv + i, j] = h * Jas[i, 2 * nv + j]
    return ok


@njit
def linearize_euler(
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
    scheme,
    T,
    xs,
    us,
    Fx,
    Fu,
    xnext,
    mats,
    vecs,
    nmat,
    jac,
    xv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Fx[k], Fu[k] and xnext[k] = f(xs[k], us[k]) for k < N = us.shape[0], one call.

    scheme: 0 explicit Euler, 1 semi-implicit Euler; T [s]. xs (N+1 or N, nq+nv), us (N,
    nv), Fx (N, 2nv, 2nv), Fu (N, 2nv, nv), xnext (N, nq+nv). Returns False if a mass
    matrix was not positive definite. (Each knot is one call of a kernel that calls no
    other: see `njit`. One kernel per scheme family, so that a first solve compiles only
    its own: `_euler_knot` and `_rk4_knot` take about a minute each.)
    """
    ok = True
    semi = scheme == 1
    for k in range(us.shape[0]):
        ok_k = _euler_knot(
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
            semi,
            T,
            xs,
            us,
            k,
            Fx,
            Fu,
            xnext,
            mats,
            vecs,
            nmat,
            xv,
            IA,
            pose,
            wvec,
            wsc,
            tmp,
        )
        ok = ok_k and ok
    return ok


@njit
def linearize_rk4(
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
    scheme,
    T,
    xs,
    us,
    Fx,
    Fu,
    xnext,
    mats,
    vecs,
    nmat,
    jac,
    xv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """`linearize_euler` for RK4 (``scheme`` 2, the argument kept for one signature)."""
    ok = True
    for k in range(us.shape[0]):
        ok_k = _rk4_knot(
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
            T,
            xs,
            us,
            k,
            Fx,
            Fu,
            xnext,
            mats,
            vecs,
            nmat,
            jac,
            xv,
            IA,
            pose,
            wvec,
            wsc,
            tmp,
        )
        ok = ok_k and ok
    return ok


def linearize_kernel(scheme: int):
    """The `linearize_euler` or `linearize_rk4` kernel of ``scheme`` (`SCHEMES`).

    One step's derivatives are a batch of one knot: ``x[np.newaxis]``, ... (same types,
    no other compilation).
    """
    return linearize_rk4 if scheme == RK4 else linearize_euler
