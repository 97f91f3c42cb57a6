"""Plain numpy reference implementations of the solver's compiled kernels (tests only).

`backward_pass_reference` is `ddp_pin._core.backward_pass` written again with numpy and
`box_qp` (projected Newton, Tassa, Mansard, Todorov, ICRA 2014) for its box QPs; the tests
compare the compiled kernels and the compiled solver with them.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def box_qp(
    H: np.ndarray,
    g: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x0: np.ndarray | None = None,
    max_iter: int = 100,
    tol: float = 1e-13,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve the box QP; return the minimiser, the free mask and the Cholesky of ``H_ff``.

    Args:
        H: Hessian, shape (n, n), symmetric positive definite.
        g: gradient at 0, shape (n,).
        lo: lower bounds, shape (n,), lo <= hi.
        hi: upper bounds, shape (n,).
        x0: warm start, shape (n,), projected into the box; default the unconstrained
            minimiser.
        max_iter: Newton iterations at most.
        tol: stop when the norm of the free gradient is below this (relative to |g| + 1).

    Returns:
        ``(x, free, L)``: minimiser (n,), boolean mask of free (not clamped) entries (n,),
        lower Cholesky factor of ``H[free][:, free]`` (n_free, n_free).
    """
    n = g.size
    # Fast path: the unconstrained minimiser lies inside the box (most knots).
    L_full = np.linalg.cholesky(H)
    x_unc = -sla.cho_solve((L_full, True), g)
    if np.all(x_unc >= lo) and np.all(x_unc <= hi):
        return x_unc, np.ones(n, bool), L_full
    x = np.clip(x_unc if x0 is None else x0, lo, hi)
    scale = tol * (1.0 + np.abs(g).max())
    free = np.ones(n, bool)
    L = L_full
    old_clamped = None
    for _ in range(max_iter):
        grad = g + H @ x
        clamped = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
        free = ~clamped
        if not free.any():
            break
        if old_clamped is None or np.any(clamped != old_clamped):
            L = np.linalg.cholesky(H[np.ix_(free, free)])
            old_clamped = clamped
        gf = grad[free]
        if np.abs(gf).max() <= scale:
            break
        dx = np.zeros(n)
        dx[free] = -sla.cho_solve((L, True), gf)
        f0 = x @ (0.5 * H @ x + g)
        step = 1.0
        while step > 1e-12:
            xn = np.clip(x + step * dx, lo, hi)
            fn = xn @ (0.5 * H @ xn + g)
            if fn - f0 <= 0.1 * grad @ (xn - x):
                break
            step *= 0.5
        if np.abs(xn - x).max() <= 1e-15 * (1 + np.abs(x).max()):
            x = xn
            break
        x = xn
    grad = g + H @ x
    clamped = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
    free = ~clamped
    if free.any() and (old_clamped is None or np.any(clamped != old_clamped)):
        L = np.linalg.cholesky(H[np.ix_(free, free)])
    elif not free.any():
        L = np.zeros((0, 0))
    return x, free, L


def backward_pass_reference(
    Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx
):
    """`ddp_pin._core.backward_pass` written again in plain numpy, for the tests.

    Gauss-Newton Q terms at the gap-corrected value gradient, box QP per knot
    (unconstrained solve first), feedback rows zero on clamped controls, value update;
    returns ``(dV1, dV2, ok)``.
    """
    none = np.zeros((0, 1, 1, 1))
    return newton_backward_pass_reference(
        Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx, none, none, none
    )


def newton_backward_pass_reference(
    Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx, Txx, Tux, Tuu
):
    """`ddp_pin._core.newton_backward_pass` in plain numpy: the Q terms also get the step's
    second derivatives weighted by the value gradient at the defect, ``sum_i Vg_i d2 f_i``
    (tensors of shape (0, 1, 1, 1) left out)."""
    N, ndx, nv = Fu.shape
    Vx, Vxx = Vx_N.copy(), Vxx_N.copy()
    dV1 = dV2 = 0.0
    for k in range(N - 1, -1, -1):
        A, B, u = Fx[k], Fu[k], us[k]
        Vg = Vx + Vxx @ gaps[k + 1]
        Qx = A.T @ Vg + lx[k]
        Qu = R @ u + B.T @ Vg
        FuV = B.T @ Vxx
        Quu = R + FuV @ B
        Qux = FuV @ A
        Qxx = A.T @ Vxx @ A + np.diag(lxx[k])
        if Txx.shape[0]:
            Qxx = Qxx + np.einsum("i,iab->ab", Vg, Txx[k])
            Qux = Qux + np.einsum("i,iab->ab", Vg, Tux[k])
        if Tuu.shape[0]:
            Quu = Quu + np.einsum("i,iab->ab", Vg, Tuu[k])
        H = Quu + reg * B.T @ Sreg @ B
        Quxr = Qux + reg * B.T @ Sreg @ A
        lo, hi = u_min - u, u_max - u
        try:
            np.linalg.cholesky(H)  # positive definite, as the kernel's Cholesky requires
            sol = np.linalg.solve(H, np.column_stack([Qu, Quxr]))
        except np.linalg.LinAlgError:
            return dV1, dV2, False
        kk = -sol[:, 0]
        if np.all(kk >= lo) and np.all(kk <= hi):
            KK = -sol[:, 1:]
        else:
            kk, free, L = box_qp(H, Qu, lo, hi, x0=kff[k])
            KK = np.zeros((nv, ndx))
            if free.any():
                KK[free] = -np.linalg.solve(L @ L.T, Quxr[free])
        kff[k] = kk
        K[k] = KK
        Vx = Qx + KK.T @ (Quu @ kk) + KK.T @ Qu + Qux.T @ kk
        Vxx = Qxx + KK.T @ Quu @ KK + KK.T @ Qux + Qux.T @ KK
        Vxx = 0.5 * (Vxx + Vxx.T)
        dV1 += kk @ Qu
        dV2 += 0.5 * kk @ Quu @ kk
    return dV1, dV2, True


def riccati_gains_reference(Fx, Fu, R, W):
    """Time-varying LQR gains for a terminal cost only (``du = -K dx``), in numpy.

    The recursion `ddp_pin.regulator.riccati_gains` ran before it shared the solver's
    compiled backward pass: ``K = (R + B' P B)^-1 B' P A``, ``P <- A' P A - A' P B K``.
    """
    N, ndx, nv = Fu.shape
    K = np.empty((N, nv, ndx))
    P = np.array(W, float)
    for k in range(N - 1, -1, -1):
        A, B = Fx[k], Fu[k]
        PB = P @ B
        Qux = PB.T @ A
        K[k] = np.linalg.solve(R + B.T @ PB, Qux)
        P = A.T @ P @ A - Qux.T @ K[k]
        P = 0.5 * (P + P.T)
    return K


def kkt_residual(
    problem, xs: np.ndarray, us: np.ndarray, active_tol: float = 1e-7, clamp_tol: float = 1e-9
) -> float:
    """How far a path is from a KKT point of the minimum-energy transfer, checked apart
    from the solver's own multipliers.

    The gradient of the energy ``R u`` (N nv) must be explained by multipliers on the
    terminal state, on the position limits touched (within ``active_tol``) and on the
    clamped torques. The terminal and limit multipliers are fitted by least squares on
    the free torques, with the single-shooting sensitivities ``dx_k / du`` chained from
    the model's step Jacobians; a clamped torque (within ``clamp_tol`` of its bound's
    width) counts only with the wrong sign (pulling it into the box). Returns the
    unexplained part over ``|R u|``. In double precision this is meaningful only where
    those sensitivities are well-conditioned (the result's ``open_loop_gain`` below about
    1e8).
    """
    dm, b = problem.model, problem.path_bounds
    N, nv = us.shape
    ndx = dm.ndx
    Fx, Fu = np.zeros((N, ndx, ndx)), np.zeros((N, ndx, nv))
    dm.linearize(xs, us, Fx, Fu)
    D = np.zeros((ndx, N * nv))  # dx_k / du, k = 1..N in turn
    rows = []
    for k in range(N):
        D = Fx[k] @ D
        D[:, k * nv : (k + 1) * nv] += Fu[k]
        z = xs[k + 1, b.ix]
        touched = (z >= b.upper - active_tol) | (z <= b.lower + active_tol)
        rows += [D[i].copy() for i in b.it[touched]]
    A = np.vstack([D, *rows])  # the terminal error's Jacobian is the identity at e = 0
    g = (us @ problem.R).ravel()
    u = us.ravel()
    lo, hi = np.tile(problem.u_min, N), np.tile(problem.u_max, N)
    width = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    at_hi, at_lo = u >= hi - clamp_tol * width, u <= lo + clamp_tol * width
    free = ~(at_hi | at_lo)
    lam = np.linalg.lstsq(A[:, free].T, -g[free], rcond=None)[0]
    r = g + A.T @ lam
    wrong = np.concatenate([r[free], np.maximum(r[at_hi], 0.0), np.minimum(r[at_lo], 0.0)])
    return float(np.linalg.norm(wrong) / np.linalg.norm(g))


# ----------------------------------------------------------- the position-space band
def newton_band_reference(Hz, G, W, extra, windows, nf: int, nv: int):
    """`ddp_pin._newton_band.newton_band` in numpy: (upper band, Gauss-Newton diagonal).

    ``sum_k L_k' (Hz_k + Gz_k' W_k Gz_k + diag(extra_k)) L_k`` and the diagonal of its
    Gauss-Newton part, as position_space assembled them until session 19.
    """
    Gz = np.concatenate(G, axis=2)  # (N, nv, 3nv)
    Hgn = np.swapaxes(Gz, 1, 2) @ (W @ Gz)
    idx = np.arange(3 * nv)
    Hgn[:, idx, idx] += extra
    return _assemble_reference(Hz + Hgn, windows, nf, nv), _diagonal_reference(Hgn, windows, nf, nv)


def _assemble_reference(Hz: np.ndarray, windows: tuple, nf: int, nv: int) -> np.ndarray:
    """sum_k L_k' Hz_k L_k over the free knots, in upper banded storage (bandwidth 3 knots).

    ``L_k`` maps the free knots' displacements to z_k = (q_k, v_k, a_k) (`_windows`: each
    is a combination of three consecutive knots), so the result couples knots at most two
    apart. ``Hz`` (N, 3nv, 3nv); ``nf`` free knots of ``nv`` joints.
    """
    start, C = windows
    N = Hz.shape[0]
    n = nf * nv
    bw = 3 * nv - 1  # superdiagonals: knots two apart, all joints
    Hk = Hz.reshape(N, 3, nv, 3, nv)
    # (N, 3, nv, 3, nv), in two contractions (one three-operand einsum loops naively)
    B = np.einsum("ktb,kaitj->kaibj", C, np.einsum("ksa,ksitj->kaitj", C, Hk))
    band = np.zeros((nf + 3, 3, nv, nv))  # band[f, d]: the block of knots (f, f + d)
    for a in range(3):
        for b in range(a, 3):
            np.add.at(band[:, b - a], start + a, B[:, a, :, b, :])
    rows, cols, src = _band_indices(nf, nv)
    ab = np.zeros((bw + 1, n))
    ab[bw + rows - cols, cols] = band[src]
    return ab


def _diagonal_reference(Hz: np.ndarray, windows: tuple, nf: int, nv: int) -> np.ndarray:
    """The diagonal of ``sum_k L_k' Hz_k L_k`` (`_assemble_reference`), shape (nf nv,)."""
    start, C = windows
    N = Hz.shape[0]
    Hk = Hz.reshape(N, 3, nv, 3, nv)
    Hd = np.einsum("ksiti->ksti", Hk)  # (N, 3, 3, nv): the blocks' diagonals
    D = np.einsum("ksa,kta,ksti->kai", C, C, Hd, optimize=True)  # (N, 3 offsets, nv)
    out = np.zeros((nf + 3, nv))
    for a in range(3):
        np.add.at(out, start + a, D[:, a])
    return out[:nf].reshape(-1)


def _band_indices(nf: int, nv: int) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Rows, columns and block indices (f, d, i, j) of the upper band's entries."""
    f, d, i, j = np.meshgrid(
        np.arange(nf), np.arange(3), np.arange(nv), np.arange(nv), indexing="ij"
    )
    r, c = f * nv + i, (f + d) * nv + j
    keep = (c >= r) & (f + d < nf)
    return r[keep], c[keep], (f[keep], d[keep], i[keep], j[keep])
