"""The default solver's line search in one compiled call: trial rollouts and their merit.

`backtrack` runs the backtracking of `ddp_pin.solver._BoxDdpSolver.line_search` on a
nominal without gaps: for a = 1, 1/2, ... down to ``min_step``, the closed-loop rollout
(`ddp_pin._aba.rollout`), its merit (`merit`) and the sufficient-decrease test, without
going back to Python between trials (numba ``nogil``: another thread's solve runs
meanwhile). `merit` is the same function at the nominal, so that both sides of the test
are computed alike.

Arrays: states (N+1, nq+nv), torques (N, nv), tangent vectors (2nv,); the model arguments
are `ddp_pin._aba.CompiledModel.args`; the path bounds' arguments those of
`ddp_pin._core.limit_terms`.
"""

from __future__ import annotations

import numpy as np

from . import _aba, _core
from ._core import drop_stale_cache, njit

# the kernels here call and inline those of _aba.py and _core.py
drop_stale_cache(__file__, ("_aba.py", "_core.py"))


@njit
def merit(
    jtype,
    idx_q,
    idx_v,
    xs,
    cost,
    x_end,
    lam,
    P,
    ix,
    it,
    upper,
    lower,
    mu_up,
    mu_lo,
    rho,
    derivatives,
    lx,
    lxx,
    e,
):
    """``L + lam' e + 1/2 e' P e`` plus the path bounds' term, with e written into e.

    ``cost`` is L of the torques of xs; with ``derivatives`` the bounds' gradient and
    Gauss-Newton Hessian go into lx, lxx (`ddp_pin._core.limit_terms`).
    """
    _aba.state_difference(jtype, idx_q, idx_v, x_end, xs[xs.shape[0] - 1], e)
    n = e.shape[0]
    le = 0.0
    for i in range(n):
        le += lam[i] * e[i]
    ePe = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += P[i, j] * e[j]
        ePe += e[i] * s
    value = cost + le + 0.5 * ePe
    if ix.shape[0] > 0:
        value += _core.limit_terms(
            xs, ix, it, upper, lower, mu_up, mu_lo, rho, derivatives, lx, lxx
        )
    return value


@njit
def backtrack(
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
    x0,
    ubar,
    kff,
    K,
    xbar,
    u_min,
    u_max,
    scheme,
    T,
    R,
    no_gaps,
    x_end,
    lam,
    P,
    ix,
    it,
    upper,
    lower,
    mu_up,
    mu_lo,
    rho,
    lx,
    lxx,
    merit0,
    dV1,
    dV2,
    model_excess,
    fraction,
    min_step,
    xs_out,
    us_out,
    e,
):
    """Backtracking on a (1, 1/2, ...); returns (accepted, a, trial merit, trial L).

    A trial ``u = clip(ubar + a kff + K (x (-) xbar))`` is taken when its merit falls by at
    least ``fraction`` of the model's ``-(a dV1 + a^2 dV2) - model_excess``, or, when that
    is within rounding of the merit ``merit0``, when the merit does not rise. The taken
    trial is left in xs_out, us_out; a diverging trial (non-finite) is rejected.
    """
    roundoff = 1e-13 * abs(merit0)
    a = 1.0
    while a >= min_step:
        cost = _aba.rollout(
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
            x0,
            ubar,
            kff,
            K,
            xbar,
            a,
            u_min,
            u_max,
            scheme,
            T,
            R,
            no_gaps,
            xs_out,
            us_out,
        )
        if np.isfinite(cost) and np.all(np.isfinite(xs_out)):
            m = merit(
                jtype,
                idx_q,
                idx_v,
                xs_out,
                cost,
                x_end,
                lam,
                P,
                ix,
                it,
                upper,
                lower,
                mu_up,
                mu_lo,
                rho,
                False,
                lx,
                lxx,
                e,
            )
            if np.isfinite(m):
                expected = max(-(a * dV1 + a * a * dV2) - model_excess, 0.0)
                if expected > roundoff:
                    if merit0 - m >= fraction * expected:
                        return True, a, m, cost
                elif m <= merit0 + roundoff:
                    return True, a, m, cost
        a *= 0.5
    return False, a, merit0, 0.0
