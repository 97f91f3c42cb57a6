"""The position-space Newton system's band, assembled in one compiled pass (numba).

``position_space._Bounds.hessian`` needs, over the free knots of the transcription,

    H = sum_k L_k' (Hz_k + Gz_k' W_k Gz_k + diag(e_k)) L_k

in upper banded storage (``scipy.linalg.cholesky_banded``'s), and the diagonal of its
Gauss-Newton part (the same sum without ``Hz_k``). ``z_k = (q_k, v_k, a_k)`` (3nv,) of step
k depends on three consecutive free knots only (``position_space._windows``: the first
``start[k]`` and the coefficients ``C[k, block, offset]``), so knots two apart couple at
most and the band is ``3 nv - 1`` wide. ``Gz_k = (du/dq, du/dv, du/da)`` (nv, 3nv), ``W_k``
(nv, nv) the torques' Gauss-Newton weight, ``e_k`` (3nv,) the limited entries' weights on
the diagonal. The numpy version it replaced (two einsum contractions, ``np.add.at``
scatters and a stacked matmul) is kept in the tests as the reference.
"""

from __future__ import annotations

import numpy as np

from ._core import njit


@njit
def newton_band(Hz, Gq, Gv, Ga, W, extra, start, C, nf, ab, gn_diagonal):
    """Fill ``ab`` (3nv, nf nv) and ``gn_diagonal`` (nf nv,) as the module says.

    Hz (N, 3nv, 3nv) symmetric; Gq, Gv, Ga, W (N, nv, nv); extra (N, 3nv); start (N,) int;
    C (N, 3, 3); nf the number of free knots. Both outputs are overwritten.
    """
    N, nv = Gq.shape[0], Gq.shape[1]
    n3 = 3 * nv
    bw = ab.shape[0] - 1
    ab[:] = 0.0
    gn_diagonal[:] = 0.0
    Gz = np.empty((nv, n3))
    WG = np.empty((nv, n3))
    Hk = np.empty((n3, n3))  # Hz_k + the Gauss-Newton term
    Gk = np.empty((n3, n3))  # the Gauss-Newton term
    for k in range(N):
        for r in range(nv):
            for c in range(nv):
                Gz[r, c] = Gq[k, r, c]
                Gz[r, nv + c] = Gv[k, r, c]
                Gz[r, 2 * nv + c] = Ga[k, r, c]
        for r in range(nv):
            for c in range(n3):
                s = 0.0
                for m in range(nv):
                    s += W[k, r, m] * Gz[m, c]
                WG[r, c] = s
        for r in range(n3):
            for c in range(r, n3):
                s = 0.0
                for m in range(nv):
                    s += Gz[m, r] * WG[m, c]
                if r == c:
                    s += extra[k, r]
                Gk[r, c] = s
                Gk[c, r] = s
                Hk[r, c] = Hz[k, r, c] + s
                Hk[c, r] = Hk[r, c]
        f0 = start[k]
        for a in range(3):
            fa = f0 + a
            if fa >= nf:
                continue
            for b in range(a, 3):
                fb = f0 + b
                if fb >= nf:
                    continue
                for i in range(nv):
                    r = fa * nv + i
                    for j in range(nv):
                        col = fb * nv + j
                        if col < r:
                            continue
                        s = 0.0
                        g = 0.0
                        for bs in range(3):
                            ca = C[k, bs, a]
                            if ca == 0.0:
                                continue
                            for bt in range(3):
                                cb = C[k, bt, b]
                                if cb == 0.0:
                                    continue
                                s += ca * cb * Hk[bs * nv + i, bt * nv + j]
                                if col == r:
                                    g += ca * cb * Gk[bs * nv + i, bt * nv + j]
                        ab[bw + r - col, col] += s
                        if col == r:
                            gn_diagonal[r] += g
