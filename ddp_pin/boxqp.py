"""Box-constrained QP by projected Newton (Tassa, Mansard, Todorov, ICRA 2014).

``min 1/2 x' H x + g' x  s.t.  lo <= x <= hi`` with H symmetric positive definite, small.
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
