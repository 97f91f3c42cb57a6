"""Compiled kernels of the solver (numba).

The backward pass with its box QPs, and the assembly of the Euler Jacobians from
Pinocchio's ABA derivatives over all knots. The compiled forward dynamics of the
line-search rollouts is in `ddp_pin._aba`.

They are plain loops over small dense matrices, compiled once (``cache=True`` keeps the
machine code in ``__pycache__``, so later runs start in milliseconds). The reference
implementation in plain numpy is in the tests (``tests/reference.py``), compared with
these to 1e-9.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba
import numpy as np

#: every kernel: compiled once and cached on disk, IEEE arithmetic, the GIL released
njit = numba.njit(cache=True, fastmath=False, nogil=True)


def drop_stale_cache(module_file: str, deps: tuple[str, ...]) -> None:
    """Delete a module's numba cache when one of the files it compiles in has changed.

    Numba keys a cached kernel by its own source file only: a module whose kernels inline
    or call those of ``deps`` (file names beside it) would otherwise keep stale machine
    code after an edit there. The hash of ``deps`` is stamped beside the cache.
    """
    here = Path(module_file).resolve()
    cache = here.parent / "__pycache__"
    try:
        key = hashlib.sha256(b"".join(here.with_name(f).read_bytes() for f in deps)).hexdigest()
        stamp = cache / f"{here.stem}.deps"
        if stamp.is_file() and stamp.read_text() == key:
            return
        for f in cache.glob(f"{here.stem}.*.nb[ic]"):
            f.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(key)
    except OSError:  # a read-only install: numba then does not cache there either
        pass


@njit
def abs_max(a):
    """``max |a_i|`` over a contiguous array of any shape (0.0 when empty; NaN if any is).

    One compiled call in place of ``float(np.abs(a).max())``, which costs a few us of
    numpy dispatch on the small arrays the solver checks every iteration.
    """
    m = 0.0
    for v in a.ravel():
        if v != v:
            return np.nan
        m = max(m, abs(v))
    return m


@njit
def box_excess(us, lo, hi):
    """Largest excursion of the rows of us (N, n) past ``lo``, ``hi`` (n,), at least 0."""
    m = 0.0
    for k in range(us.shape[0]):
        for i in range(us.shape[1]):
            if us[k, i] != us[k, i]:
                return np.nan
            m = max(m, us[k, i] - hi[i], lo[i] - us[k, i])
    return m


@njit
def _cholesky(A, L):
    """Lower Cholesky factor of the n x n SPD matrix A into L; False if not SPD."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit
def _cho_solve_vec(L, b, out):
    """Solve (L L') out = b for a vector b."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * out[p]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for p in range(i + 1, n):
            s -= L[p, i] * out[p]
        out[i] = s / L[i, i]


@njit
def _active_set(H, g, x, lo, hi, grad, free, idx):
    """Gradient of the box QP at x; free[i] is False on clamped entries; returns nf."""
    n = g.size
    for i in range(n):
        s = g[i]
        for j in range(n):
            s += H[i, j] * x[j]
        grad[i] = s
    nf = 0
    for i in range(n):
        clamped = (x[i] <= lo[i] and grad[i] > 0.0) or (x[i] >= hi[i] and grad[i] < 0.0)
        free[i] = not clamped
        if not clamped:
            idx[nf] = i
            nf += 1
    return nf


@njit
def _box_qp(H, g, lo, hi, x, free, L, work):
    """Projected Newton for min 1/2 x'Hx + g'x, lo <= x <= hi (x holds the warm start).

    On return x is the minimiser, free[i] is True for unclamped entries and L[:nf, :nf]
    the Cholesky factor of H restricted to the free entries (nf = free.sum()). Returns
    False if a factorisation failed.
    """
    n = g.size
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    grad = work[0]
    dx = work[1]
    xn = work[2]
    idx = np.empty(n, np.int64)
    Hf = np.empty((n, n))
    gf = np.empty(n)
    sf = np.empty(n)
    gscale = 1.0
    for i in range(n):
        gscale = max(gscale, abs(g[i]))
    for _ in range(100):
        nf = _active_set(H, g, x, lo, hi, grad, free, idx)
        if nf == 0:
            return True
        gmax = 0.0
        for a in range(nf):
            gmax = max(gmax, abs(grad[idx[a]]))
        for a in range(nf):
            for b in range(nf):
                Hf[a, b] = H[idx[a], idx[b]]
            gf[a] = grad[idx[a]]
        if not _cholesky(Hf[:nf, :nf], L[:nf, :nf]):
            return False
        if gmax <= 1e-13 * gscale:
            return True
        _cho_solve_vec(L[:nf, :nf], gf[:nf], sf[:nf])
        for i in range(n):
            dx[i] = 0.0
        for a in range(nf):
            dx[idx[a]] = -sf[a]
        f0 = 0.0
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += H[i, j] * x[j]
            f0 += x[i] * (0.5 * s + g[i])
        step = 1.0
        moved = 0.0
        while step > 1e-12:
            for i in range(n):
                xn[i] = min(max(x[i] + step * dx[i], lo[i]), hi[i])
            fn = 0.0
            lin = 0.0
            for i in range(n):
                s = 0.0
                for j in range(n):
                    s += H[i, j] * xn[j]
                fn += xn[i] * (0.5 * s + g[i])
                lin += grad[i] * (xn[i] - x[i])
            if fn - f0 <= 0.1 * lin:
                break
            step *= 0.5
        for i in range(n):
            moved = max(moved, abs(xn[i] - x[i]))
            x[i] = xn[i]
        if moved <= 1e-15 * (1.0 + gscale):
            break
    # final active set and factor
    nf = _active_set(H, g, x, lo, hi, grad, free, idx)
    for a in range(nf):
        for b in range(nf):
            Hf[a, b] = H[idx[a], idx[b]]
    if nf > 0 and not _cholesky(Hf[:nf, :nf], L[:nf, :nf]):
        return False
    return True


@njit
def _at_b(A, B, out):
    """Write A' B into out (small dense matrices; BLAS dgemm through numba)."""
    np.dot(A.T, B, out)


@njit
def _a_b(A, B, out):
    """Write A B into out (small dense matrices; BLAS dgemm through numba)."""
    np.dot(A, B, out)


@njit
def difference_quotient(Fp, F, h, T, j):
    """``T[:, :, :, j] = (Fp - F) / h``: Jacobians (N, ndx, m) into column j of T (N, ndx, m, n)."""
    N, rows, cols = F.shape
    for k in range(N):
        for i in range(rows):
            for c in range(cols):
                T[k, i, c, j] = (Fp[k, i, c] - F[k, i, c]) / h


@njit
def symmetrise(T):
    """``T[k, i, a, b] = T[k, i, b, a] = their mean`` for a tensor (N, ndx, n, n), in place."""
    N, rows, n, _ = T.shape
    for k in range(N):
        for i in range(rows):
            for a in range(n):
                for b in range(a + 1, n):
                    mean = 0.5 * (T[k, i, a, b] + T[k, i, b, a])
                    T[k, i, a, b] = mean
                    T[k, i, b, a] = mean


@njit
def _add_second_order(k, Vg, Txx, Tux, Tuu, Qxx, Qux, Quu):
    """Qxx, Qux, Quu += sum_i Vg_i d2 f_i (the step's curvature weighted by the costate)."""
    ndx = Qxx.shape[0]
    nv = Quu.shape[0]
    with_uu = Tuu.shape[0] > 0
    for i in range(ndx):
        c = Vg[i]
        if c == 0.0:
            continue
        for a in range(ndx):
            for b in range(ndx):
                Qxx[a, b] += c * Txx[k, i, a, b]
        for a in range(nv):
            for b in range(ndx):
                Qux[a, b] += c * Tux[k, i, a, b]
        if with_uu:
            for a in range(nv):
                for b in range(nv):
                    Quu[a, b] += c * Tuu[k, i, a, b]


@njit
def backward_pass(Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx):
    """Gauss-Newton backward pass of box DDP: `newton_backward_pass` without the tensors."""
    none = np.zeros((0, 1, 1, 1))
    return newton_backward_pass(
        Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx, none, none, none
    )


@njit
def newton_backward_pass(
    Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx, Txx, Tux, Tuu
):
    """Backward pass of box DDP over all knots: `stored_backward_pass` with nothing stored."""
    ndx = Fx.shape[1]
    return stored_backward_pass(
        Fu.shape[0], Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx,
        lxx, Txx, Tux, Tuu, np.zeros((0, ndx)), np.zeros((0, ndx, ndx)), np.zeros((0, 2)),
    )  # fmt: skip


@njit
def stored_backward_pass(
    top, Fx, Fu, us, R, u_min, u_max, Vx_N, Vxx_N, reg, kff, K, gaps, Sreg, lx, lxx, Txx, Tux,
    Tuu, Vs, Vxxs, dVs,
):  # fmt: skip
    """Backward pass of box DDP over knots ``top - 1 .. 0``, with multiple-shooting gaps.

    ``top = N`` starts from the terminal value ``Vx_N``, ``Vxx_N``; ``top < N`` resumes a
    pass whose model has not changed at knots ``top .. N``, from the value it stored at
    knot ``top`` (``Vs[top]``, ``Vxxs[top]``, and ``dVs[top]``, the expected change of
    knots ``top .. N - 1``). The value at every knot of the pass is stored: ``Vs`` (N+1,
    ndx), ``Vxxs`` (N+1, ndx, ndx), ``dVs`` (N+1, 2); stores of length 0 keep nothing (and
    allow only ``top = N``). The gains of knots ``top .. N - 1`` are left as they are.

    The LQ model of knot k is ``dx+ = Fx dx + Fu du + gaps[k+1]`` (FDDP, Mastalli et al.
    2020): the next value gradient seen from knot k is ``V'x + V'xx gaps[k+1]``.

    Args:
        Fx: state Jacobians, (N, ndx, ndx).
        Fu: torque Jacobians, (N, ndx, nv).
        us: nominal torques, (N, nv).
        R: torque weight, (nv, nv).
        u_min: lower bounds, (nv,).
        u_max: upper bounds, (nv,).
        Vx_N: terminal value gradient, (ndx,).
        Vxx_N: terminal value Hessian, (ndx, ndx).
        reg: state regularisation (Tassa, Erez, Todorov 2012): the gains are computed with
            ``V'xx + reg Sreg`` in place of ``V'xx``, which keeps the trial near the
            nominal states (the right damping for arms that gravity destabilises) and
            shrinks the step in the problem's own metric.
        kff: feedforward, (N, nv), output (holds the previous one as warm start).
        K: feedback gains, (N, nv, ndx), output.
        gaps: defects ``f(x_k, u_k) (-) x_{k+1}`` at index k+1, (N+1, ndx); zeros for a
            dynamically feasible nominal trajectory.
        Sreg: metric of the state regularisation, (ndx, ndx), symmetric PSD.
        lx: gradient of a running state cost at each knot, (N + 1, ndx) (the path
            constraints' augmented Lagrangian); row N is the caller's, inside Vx_N.
        lxx: its Gauss-Newton Hessian, diagonal, (N + 1, ndx).
        Txx: second derivatives of the step, ``d2 f_i / dx_a dx_b``, (N, ndx, ndx, ndx)
            (`ddp_pin.dynamics.DiscreteModel.second_derivatives`). Weighted by the value
            gradient at the defect, they enter Qxx, Qux and Quu: DDP's second-order terms
            (Newton). Shape (0, 1, 1, 1) leaves all three tensors out (Gauss-Newton).
        Tux: ``d2 f_i / du_a dx_b``, (N, ndx, nv, ndx).
        Tuu: ``d2 f_i / du_a du_b``, (N, ndx, nv, nv); shape (0, 1, 1, 1) when the step
            is linear in u, as both Euler steps are.
        top: the pass covers knots ``top - 1 .. 0`` (N: all of them).
        Vs: value gradient at each knot, (N+1, ndx), stored (and read at ``top``).
        Vxxs: value Hessian at each knot, (N+1, ndx, ndx), likewise.
        dVs: expected change of the knots from k on, (N+1, 2), likewise.

    Returns:
        (dV1, dV2, ok): expected change ``a dV1 + a^2 dV2`` for a step a; ok is False
        when a Quu was not positive definite.
    """
    N, ndx, nv = Fu.shape
    store = Vs.shape[0] > 0
    if top >= N or not store:
        top = N
        Vx = Vx_N.copy()
        Vxx = Vxx_N.copy()
        dV1 = 0.0
        dV2 = 0.0
        if store:
            Vs[N] = Vx
            Vxxs[N] = Vxx
            dVs[N, 0] = 0.0
            dVs[N, 1] = 0.0
    else:
        Vx = Vs[top].copy()
        Vxx = Vxxs[top].copy()
        dV1 = dVs[top, 0]
        dV2 = dVs[top, 1]
    Qx = np.empty(ndx)
    Qu = np.empty(nv)
    FuV = np.empty((nv, ndx))
    FxV = np.empty((ndx, ndx))
    Quu = np.empty((nv, nv))
    H = np.empty((nv, nv))
    Qux = np.empty((nv, ndx))
    Qxx = np.empty((ndx, ndx))
    L = np.zeros((nv, nv))
    lo = np.empty(nv)
    hi = np.empty(nv)
    kk = np.empty(nv)
    col = np.empty(nv)
    rhs = np.empty(nv)
    free = np.empty(nv, np.bool_)
    work = np.empty((3, nv))
    idx = np.empty(nv, np.int64)
    Lf = np.zeros((nv, nv))
    Vg = np.empty(ndx)
    SB = np.empty((nv, ndx))
    Quxr = np.empty((nv, ndx))
    second = Txx.shape[0] > 0
    for k in range(top - 1, -1, -1):
        A = Fx[k]
        B = Fu[k]
        u = us[k]
        # value gradient at the defect: V'x + V'xx gap
        for i in range(ndx):
            s = Vx[i]
            for j in range(ndx):
                s += Vxx[i, j] * gaps[k + 1, j]
            Vg[i] = s
        # Q terms (Gauss-Newton)
        for i in range(ndx):
            s = lx[k, i]
            for j in range(ndx):
                s += A[j, i] * Vg[j]
            Qx[i] = s
        for i in range(nv):
            s = 0.0
            for j in range(nv):
                s += R[i, j] * u[j]
            for j in range(ndx):
                s += B[j, i] * Vg[j]
            Qu[i] = s
        _at_b(B, Vxx, FuV)  # Fu' V'xx
        _at_b(A, Vxx, FxV)  # Fx' V'xx
        _a_b(FuV, B, Quu)
        _a_b(FuV, A, Qux)
        _a_b(FxV, A, Qxx)
        for i in range(ndx):
            Qxx[i, i] += lxx[k, i]
        if second:
            _add_second_order(k, Vg, Txx, Tux, Tuu, Qxx, Qux, Quu)
        if reg != 0.0:
            _at_b(B, Sreg, SB)  # Fu' Sreg
            _a_b(SB, B, H)
            _a_b(SB, A, Quxr)
        for i in range(nv):
            for j in range(nv):
                Quu[i, j] += R[i, j]
                H[i, j] = Quu[i, j] + reg * H[i, j] if reg != 0.0 else Quu[i, j]
            for j in range(ndx):
                Quxr[i, j] = Qux[i, j] + reg * Quxr[i, j] if reg != 0.0 else Qux[i, j]
        # feedforward: unconstrained first, box QP if it leaves the box
        if not _cholesky(H, L):
            return dV1, dV2, False
        inside = True
        for i in range(nv):
            lo[i] = u_min[i] - u[i]
            hi[i] = u_max[i] - u[i]
        _cho_solve_vec(L, Qu, kk)
        for i in range(nv):
            kk[i] = -kk[i]
            if kk[i] < lo[i] or kk[i] > hi[i]:
                inside = False
        if inside:
            for j in range(ndx):
                for i in range(nv):
                    rhs[i] = Quxr[i, j]
                _cho_solve_vec(L, rhs, col)
                for i in range(nv):
                    K[k, i, j] = -col[i]
        else:
            for i in range(nv):
                kk[i] = kff[k, i]
            if not _box_qp(H, Qu, lo, hi, kk, free, Lf, work):
                return dV1, dV2, False
            nf = 0
            for i in range(nv):
                if free[i]:
                    idx[nf] = i
                    nf += 1
            for i in range(nv):
                for j in range(ndx):
                    K[k, i, j] = 0.0
            for j in range(ndx):
                for a in range(nf):
                    rhs[a] = Quxr[idx[a], j]
                _cho_solve_vec(Lf[:nf, :nf], rhs[:nf], col[:nf])
                for a in range(nf):
                    K[k, idx[a], j] = -col[a]
        for i in range(nv):
            kff[k, i] = kk[i]
        # value function, with QuuK = Quu K + Qux (nv x ndx) and Quuk = Quu k + Qu (nv)
        Kk = K[k]
        for a in range(nv):
            s = Qu[a]
            for b in range(nv):
                s += Quu[a, b] * kk[b]
            col[a] = s
        _a_b(Quu, Kk, FuV)
        for a in range(nv):
            for j in range(ndx):
                FuV[a, j] += Qux[a, j]
        for i in range(ndx):
            s = Qx[i]
            for a in range(nv):
                s += Kk[a, i] * col[a] + Qux[a, i] * kk[a]
            Vx[i] = s
        # V'xx = Qxx + K' (Quu K + Qux) + Qux' K, symmetric in exact arithmetic: the upper
        # triangle, mirrored
        _at_b(Kk, FuV, Vxx)
        _at_b(Qux, Kk, FxV)
        for i in range(ndx):
            for j in range(i, ndx):
                s = Qxx[i, j] + Vxx[i, j] + FxV[i, j]
                Vxx[i, j] = s
                Vxx[j, i] = s
        for a in range(nv):
            qk = 0.0
            for b in range(nv):
                qk += Quu[a, b] * kk[b]
            dV1 += kk[a] * Qu[a]
            dV2 += 0.5 * kk[a] * qk
        if store:
            Vs[k] = Vx
            Vxxs[k] = Vxx
            dVs[k, 0] = dV1
            dVs[k, 1] = dV2
    return dV1, dV2, True


@njit
def limit_terms(xs, ix, it, upper, lower, mu_up, mu_lo, rho, derivatives, lx, lxx):
    """The path bounds' augmented Lagrangian (Powell-Hestenes-Rockafellar) at the states xs.

    Bound j holds the state entry ``z = xs[k, ix[j]]`` (tangent index ``it[j]``) inside
    ``[lower[j], upper[j]]`` at the knots k = 1..N, with multipliers ``mu_up``, ``mu_lo``
    (N, nb) and penalties ``rho`` (nb,): the sum of
    ``(max(0, mu + rho g)^2 - mu^2) / (2 rho)`` over both sides. With ``derivatives``, its
    gradient and Gauss-Newton Hessian (diagonal) in the tangent state go into rows 1..N of
    ``lx``, ``lxx`` (N+1, ndx), columns ``it``.
    """
    N = xs.shape[0] - 1
    nb = ix.shape[0]
    value = 0.0
    for k in range(N):
        for j in range(nb):
            z = xs[k + 1, ix[j]]
            mu, ml, r = mu_up[k, j], mu_lo[k, j], rho[j]
            up = max(0.0, mu + r * (z - upper[j]))
            down = max(0.0, ml + r * (lower[j] - z))
            value += ((up * up - mu * mu) + (down * down - ml * ml)) / (2.0 * r)
            if derivatives:
                lx[k + 1, it[j]] = up - down
                lxx[k + 1, it[j]] = r if (up > 0.0 or down > 0.0) else 0.0
    return value


@njit
def guess_limits(xs, pred, ix, it, upper, lower, mu_up, mu_lo, rho, max_error, lx, lxx):
    """Path bounds a step is predicted to reach, added to the LQ model as active.

    ``pred`` (N, nb) is the step's predicted change of each bounded entry at knots 1..N
    (`predict_step`). A bound inactive at the nominal (``lxx`` zero there) whose term
    ``mu + rho g`` the step makes positive gets its gradient ``+-(mu + rho g)`` and
    curvature ``rho`` in ``lx``, ``lxx`` (N+1, ndx), if the error this makes at the nominal,
    ``(mu + rho g)^2 / (2 rho)``, is at most ``max_error``. Returns (any added, the sum
    of those errors, the last knot 1..N where one was added: 0 when none).
    """
    N, nb = pred.shape
    grown = False
    excess = 0.0
    last = 0
    for k in range(N):
        for j in range(nb):
            col = it[j]
            if lxx[k + 1, col] > 0.0:
                continue
            z = xs[k + 1, ix[j]]
            up = mu_up[k, j] + rho[j] * (z - upper[j])
            down = mu_lo[k, j] + rho[j] * (lower[j] - z)
            if up + rho[j] * pred[k, j] > 0.0:
                g, sign = up, 1.0
            elif down - rho[j] * pred[k, j] > 0.0:
                g, sign = down, -1.0
            else:
                continue
            error = g * g / (2.0 * rho[j])
            if error > max_error:
                continue
            lx[k + 1, col] = sign * g
            lxx[k + 1, col] = rho[j]
            excess += error
            grown = True
            last = k + 1
    return grown, excess, last


@njit
def assemble_euler_jacobians(semi_implicit, T, raw, Fx, Fu):
    """Fx, Fu of (semi-implicit) Euler on a vector space, from da/dq, da/dv, D^-1.

    Args:
        semi_implicit: False for explicit Euler (q+ = q + T v), True for q+ = q + T v+.
        T: sampling period [s].
        raw: ABA derivatives per knot (da/dq, da/dv, D^-1), (N, 3, nv, nv).
        Fx: output, (N, 2nv, 2nv).
        Fu: output, (N, 2nv, nv).
    """
    N, nv = raw.shape[0], raw.shape[2]
    for k in range(N):
        for i in range(nv):
            for j in range(nv):
                dvq = T * raw[k, 0, i, j]
                dvv = T * raw[k, 1, i, j] + (1.0 if i == j else 0.0)
                dvu = T * raw[k, 2, i, j]
                Fx[k, nv + i, j] = dvq
                Fx[k, nv + i, nv + j] = dvv
                Fu[k, nv + i, j] = dvu
                if semi_implicit:
                    Fx[k, i, j] = (1.0 if i == j else 0.0) + T * dvq
                    Fx[k, i, nv + j] = T * dvv
                    Fu[k, i, j] = T * dvu
                else:
                    Fx[k, i, j] = 1.0 if i == j else 0.0
                    Fx[k, i, nv + j] = T if i == j else 0.0
                    Fu[k, i, j] = 0.0


@njit
def store_euler_step(k, semi_implicit, T, x, a, da_dq, da_dv, minv, raw, xnext):
    """Keep the ABA derivatives of knot k and write the next state.

    raw[k] = (da/dq, da/dv, D^-1); xnext is the (semi-implicit) Euler step.
    """
    nv = a.size
    for i in range(nv):
        for j in range(nv):
            raw[k, 0, i, j] = da_dq[i, j]
            raw[k, 1, i, j] = da_dv[i, j]
            raw[k, 2, i, j] = minv[i, j]
        vn = x[nv + i] + T * a[i]
        xnext[nv + i] = vn
        xnext[i] = x[i] + T * (vn if semi_implicit else x[nv + i])


@njit
def projected_gradient(Fx, Fu, us, R, Rinv, u_min, u_max, pN, lx):
    """Gradient of ``L(u) + sum_k l_k(x_k) + phi(x_N)`` in u, projected on the torque box.

    The costates are ``p_N = d phi / d x_N`` and ``p_k = Fx_k' p_{k+1} + lx_k``; the
    gradient at knot k is ``g_k = R u_k + Fu_k' p_{k+1}``, with the entries that push a
    torque out of its bound set to zero (a torque at ``u_min`` with ``g > 0``, or at ``u_max`` with
    ``g < 0``, cannot move that way).

    Args:
        Fx: state Jacobians of the rollout, (N, ndx, ndx).
        Fu: torque Jacobians, (N, ndx, nv).
        us: torques, (N, nv).
        R: torque weight, (nv, nv).
        Rinv: its inverse, (nv, nv).
        u_min: lower bounds, (nv,).
        u_max: upper bounds, (nv,).
        pN: terminal costate, (ndx,).
        lx: gradients of the running state cost, (N + 1, ndx); row N is inside pN.

    Returns:
        ``(max_k |g_k|_{R^-1}, max_k |u_k|_R)``: the projected gradient and the torque
        scale in the metric of the cost, so that their ratio is free of units.
    """
    N, ndx, nv = Fu.shape
    p = pN.copy()
    pn = np.empty(ndx)
    g = np.empty(nv)
    gmax = 0.0
    umax = 0.0
    for k in range(N - 1, -1, -1):
        A = Fx[k]
        B = Fu[k]
        u = us[k]
        for i in range(nv):
            s = 0.0
            for j in range(nv):
                s += R[i, j] * u[j]
            for j in range(ndx):
                s += B[j, i] * p[j]
            if (u[i] <= u_min[i] and s > 0.0) or (u[i] >= u_max[i] and s < 0.0):
                s = 0.0
            g[i] = s
        gg = 0.0
        uu = 0.0
        for i in range(nv):
            for j in range(nv):
                gg += g[i] * Rinv[i, j] * g[j]
                uu += u[i] * R[i, j] * u[j]
        gmax = max(gmax, gg)
        umax = max(umax, uu)
        for i in range(ndx):
            s = 0.0
            for j in range(ndx):
                s += A[j, i] * p[j]
            pn[i] = s
        for i in range(ndx):
            p[i] = pn[i] + lx[k, i]
    return np.sqrt(gmax), np.sqrt(umax)


@njit
def predict_step(Fx, Fu, us, kff, K, gaps, u_min, u_max, it, out):
    """The full step's linear prediction of the states, at the entries ``it`` of each knot.

    ``dx_0 = 0``, ``du_k = clip(kff_k + K_k dx_k, u_min - u_k, u_max - u_k)``,
    ``dx_(k+1) = Fx_k dx_k + Fu_k du_k + gaps[k+1]``; ``out[k] = dx_(k+1)[it]``.

    Args:
        Fx: state Jacobians, (N, ndx, ndx).
        Fu: torque Jacobians, (N, ndx, nv).
        us: nominal torques, (N, nv).
        kff: feedforward, (N, nv).
        K: feedback gains, (N, nv, ndx).
        gaps: defects at index k+1, (N+1, ndx).
        u_min: lower bounds, (nv,).
        u_max: upper bounds, (nv,).
        it: tangent indices of the predicted entries, (nb,).
        out: the prediction, (N, nb), written.
    """
    N, ndx, nv = Fu.shape
    dx = np.zeros(ndx)
    nxt = np.empty(ndx)
    du = np.empty(nv)
    for k in range(N):
        for i in range(nv):
            s = kff[k, i]
            for j in range(ndx):
                s += K[k, i, j] * dx[j]
            lo = u_min[i] - us[k, i]
            hi = u_max[i] - us[k, i]
            du[i] = lo if s < lo else (hi if s > hi else s)
        for i in range(ndx):
            s = gaps[k + 1, i]
            for j in range(ndx):
                s += Fx[k, i, j] * dx[j]
            for j in range(nv):
                s += Fu[k, i, j] * du[j]
            nxt[i] = s
        for i in range(ndx):
            dx[i] = nxt[i]
        for b in range(it.size):
            out[k, b] = dx[it[b]]


@njit
def reachability_gramian(Fx, Fu, Rinv, W):
    """``W = sum_k Phi(N, k+1) Fu_k R^-1 Fu_k' Phi(N, k+1)'`` of the LTV model, into W.

    By the recursion ``W <- Fx_k W Fx_k' + Fu_k R^-1 Fu_k'``; ``x_N`` moves by ``C du``
    with ``C R^-1 C' = W``, so ``1/2 e' W^-1 e`` is the least energy that moves x_N by e.
    """
    N, ndx, nv = Fu.shape
    T1 = np.empty((ndx, ndx))
    BR = np.empty((ndx, nv))
    for i in range(ndx):
        for j in range(ndx):
            W[i, j] = 0.0
    for k in range(N):
        A = Fx[k]
        B = Fu[k]
        _a_b(A, W, T1)
        for i in range(ndx):
            for j in range(ndx):
                s = 0.0
                for p in range(ndx):
                    s += T1[i, p] * A[j, p]
                W[i, j] = s
        _a_b(B, Rinv, BR)
        for i in range(ndx):
            for j in range(ndx):
                s = 0.0
                for p in range(nv):
                    s += BR[i, p] * B[j, p]
                W[i, j] += s
    for i in range(ndx):
        for j in range(i + 1, ndx):
            s = 0.5 * (W[i, j] + W[j, i])
            W[i, j] = s
            W[j, i] = s


@njit
def open_loop_gain(Fx, scale):
    """``max_k |D^-1 Phi(N, k) D|_F``: how much a state error at a knot grows by the goal.

    Fx (N, ndx, ndx) the step Jacobians along a path, ``Phi(N, k) = Fx_N-1 ... Fx_k``, D =
    diag(scale) (ndx,) the state's own scales (each joint's move, over the duration for
    its velocity): unit-free. By the backward sweep ``G <- G D^-1 Fx_k D``, renormalised
    on the way (a log kept) so that a gain past 1e300 does not overflow; returns log10 of
    the gain (at least 0: an error at knot N itself; inf if a Jacobian is not finite).
    """
    N, ndx, _ = Fx.shape
    G = np.eye(ndx)
    T = np.empty((ndx, ndx))
    log_g = 0.0  # log10 of the factor taken out of G
    best = 0.0
    for k in range(N - 1, -1, -1):
        A = Fx[k]
        for i in range(ndx):
            for j in range(ndx):
                s = 0.0
                for p in range(ndx):
                    s += G[i, p] * A[p, j] * (scale[j] / scale[p])
                T[i, j] = s
        f = 0.0
        for i in range(ndx):
            for j in range(ndx):
                G[i, j] = T[i, j]
                f += T[i, j] * T[i, j]
        if not f < np.inf:
            return np.inf
        if f == 0.0:
            return best  # every earlier error is cancelled
        lf = 0.5 * np.log10(f)
        best = max(best, log_g + lf)
        if lf > 100.0 or lf < -100.0:
            c = 10.0**-lf
            for i in range(ndx):
                for j in range(ndx):
                    G[i, j] *= c
            log_g += lf
    return best
