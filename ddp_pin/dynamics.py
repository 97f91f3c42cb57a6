"""The discrete model of the paper (eqns 6-9): ``x -> x+`` and its Jacobians, from Pinocchio.

State ``x = (q, q')`` with ``q`` of size ``nq`` and ``q'`` of size ``nv``; deviations ``dx``
live in the tangent space, size ``2 nv`` (``dq = pin.difference(q_ref, q)``), so continuous
joints (``nq != nv``) stay right. Jacobians are ``Fx = d x+ / d x`` (2nv x 2nv) and
``Fu = d x+ / d u`` (2nv x nv).

Two paths compute them (`DiscreteModel.derivatives_path`):

- ``"compiled"``, whenever `ddp_pin._aba.compile_model` supports the model (one-dof
  revolute, prismatic and continuous joints): the numba kernels of
  `ddp_pin._aba_derivatives` (analytical RNEA/ABA derivatives, the integrators and their
  Jacobians), one compiled call per knot (`derivatives`) or per trajectory (`linearize`);
- ``"pinocchio"`` otherwise (or with ``compiled=False``): ``pin.computeABADerivatives``
  (``da/dq``, ``da/dq'``, ``da/du = D^-1``) chained through ``pin.dIntegrate``.

Integrators (``T`` the sampling period [s], ``a = aba(q, q', u)``):

- ``euler`` (the paper's, default): ``q+ = q (+) T q'``, ``q'+ = q' + T a``;
- ``semi-implicit`` (Crocoddyl's): ``q'+ = q' + T a``, ``q+ = q (+) T q'+``;
- ``rk4``: classical Runge-Kutta on the continuous dynamics, torque held over the period.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from typing import Any, Literal, get_args

import numpy as np
import pinocchio as pin
import scipy.linalg

from . import _aba, _core
from . import _aba_derivatives as _ad
from .errors import ProblemError

#: The discretisations (see the module docstring).
Integrator = Literal["euler", "semi-implicit", "rk4"]
#: Their names, for messages and argparse ``choices``.
INTEGRATORS: tuple[Integrator, ...] = get_args(Integrator)


class DiscreteModel:
    """One step of the sampled dynamics of a Pinocchio model, with its Jacobians.

    The object owns a Pinocchio ``Data`` and work arrays: `step` and `derivatives` write
    into arrays the caller passes (``out``), so a solver can call them once per knot without
    allocating beyond what Pinocchio's bindings return.

    Args:
        model: the Pinocchio model (fixed base).
        dt: sampling period T [s], > 0.
        integrator: one of ``euler``, ``semi-implicit``, ``rk4``.
        compiled: use the compiled kernels when the model allows it (default); False
            keeps Pinocchio for every step and Jacobian (the reference path).
        damping: viscous damping of each degree of freedom [N m s/rad or N s/m], shape
            (nv,): the torque ``-damping q'`` joins the actuators' (Pinocchio's ``aba``
            leaves ``model.damping`` out). Both Euler steps take it implicitly, ``M (q'+ -
            q') / T = u - b(q, q') - damping q'+`` (stable for any damping: a URDF's light
            wrist with damping 2 N m s/rad has a time constant of 70 us), by ``T damping``
            added to the armature and ``u - damping q'`` as the torque; RK4 explicitly,
            stable only when ``T`` is below about 2.8 time constants. None (default):
            none, the paper's model.

    Attributes:
        derivatives_path: ``"compiled"`` when `step`, `derivatives` and `linearize` run the
            numba kernels of `ddp_pin._aba_derivatives`, ``"pinocchio"`` when they call
            Pinocchio (a joint the kernels do not cover, or ``compiled=False``).
        compiled_model: the `ddp_pin._aba.CompiledModel` of the compiled path, else None.
        scheme: the integrator's code in the kernels (0 euler, 1 semi-implicit, 2 rk4).
    """

    def __init__(
        self,
        model: pin.Model,
        dt: float,
        integrator: Integrator = "euler",
        compiled: bool = True,
        damping: np.ndarray | None = None,
    ):
        if integrator not in INTEGRATORS:
            valid = ", ".join(INTEGRATORS)
            raise ProblemError(f"unknown integrator {integrator!r}; valid: {valid}")
        if not (np.isfinite(dt) and dt > 0):
            raise ProblemError(f"sampling period dt must be > 0 s, got {dt}")
        self.model = model
        self.dt = float(dt)
        self.integrator = integrator
        self.damping = None if damping is None else _damping(damping, model.nv)
        #: the model the forward dynamics run on: ``model``, or with damping in an Euler
        #: step, a copy whose armature has ``T damping`` added (the implicit damping)
        self.dynamics_model = model
        implicit_dt = 0.0
        if self.damping is not None and integrator != "rk4":
            implicit_dt = self.dt
            self.dynamics_model = model.copy()
            self.dynamics_model.armature = np.asarray(model.armature) + implicit_dt * self.damping
        self.nq, self.nv = model.nq, model.nv
        self.nx, self.ndx = model.nq + model.nv, 2 * model.nv
        #: True when configuration space is a vector space (q (+) dq = q + dq).
        self.euclidean = model.nq == model.nv
        nv = self.nv
        #: True when `linearize` takes the compiled path:
        #: Euler steps, and every joint with nq = nv or a continuous one (nq = 2, nv = 1),
        #: whose integration has identity Jacobians in the tangent space as a vector
        #: space's does.
        continuous = all(
            model.joints[i].nq == model.joints[i].nv
            or (model.joints[i].nq == 2 and model.joints[i].nv == 1)
            for i in range(1, model.njoints)
        )
        self.fast = continuous and integrator in ("euler", "semi-implicit")
        #: True for Crocoddyl's semi-implicit Euler.
        self.semi_implicit = integrator == "semi-implicit"
        self._I = np.eye(nv)
        self._minv_full = _minv_full(model)
        self.scheme = _ad.SCHEMES[integrator]
        self.compiled_model = (
            _aba.compile_model(model, self.damping, implicit_dt) if compiled else None
        )
        self.derivatives_path = "pinocchio" if self.compiled_model is None else "compiled"
        if self.compiled_model is not None:
            cm = self.compiled_model
            self._args, self._dargs = cm.args, cm.dargs
            # RK4 references (`local_errors`) run the continuous dynamics: damping explicit,
            # the armature without the implicit step's T d
            self._rk4_args = cm.args
            if implicit_dt != 0.0:
                explicit = cm.dof_terms.copy()
                explicit[0] -= implicit_dt * explicit[1]
                self._rk4_args = dataclasses.replace(cm, dof_terms=explicit).args
            # the scheme's own kernels: a first solve compiles only those
            self._linearize = _ad.linearize_kernel(self.scheme)
        self._make_work()

    def _make_work(self) -> None:
        """The scratch memory of this object (Pinocchio ``Data``, the kernels' work)."""
        nv = self.nv
        self.data = self.model.createData()
        dyn = self.dynamics_model
        self._dyn_data = self.data if dyn is self.model else dyn.createData()
        # (N, 3, nv, nv): da/dq, da/dv, D^-1 of each knot (`linearize`)
        self._raw: np.ndarray | None = None
        self._xnext = np.zeros(self.nx)
        self._dI_dq = np.zeros((nv, nv))
        self._dI_dv = np.zeros((nv, nv))
        if self.compiled_model is not None:
            cm = self.compiled_model
            self._dw = _ad.make_derivatives_work(cm.njoints, nv, self.nq)
            self._sw = (np.zeros(nv), np.zeros((4, max(self.nq, nv))), *cm.make_work())
            self._xn_batch = np.zeros((0, self.nx))
        self._fd: tuple[np.ndarray, ...] | None = None  # scratch of second_derivatives

    def copy(self) -> DiscreteModel:
        """The same model with scratch memory of its own (for another solve or thread).

        The compiled model's arrays are read-only and shared; a copy is ~20 times cheaper
        than a new `DiscreteModel` (no model compilation).
        """
        new = copy.copy(self)
        new._make_work()
        return new

    # ----------------------------------------------------------------- state helpers
    def integrate_q(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q (+) dq``: configuration moved by the tangent vector dq, shape (nq,)."""
        return q + dq if self.euclidean else pin.integrate(self.model, q, dq)

    def difference_q(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``q1 (-) q0``: tangent vector from q0 to q1, shape (nv,)."""
        if self.euclidean:
            return q1 - q0
        zeros = np.zeros(self.nv)
        return self.state_difference(np.concatenate([q0, zeros]), np.concatenate([q1, zeros]))[
            : self.nv
        ]

    def state_difference(self, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
        """``x1 (-) x0`` in the tangent space, shape (2nv,)."""
        if self.euclidean:
            return x1 - x0
        return self.state_differences(np.asarray(x0)[None], np.asarray(x1)[None])[0]

    def state_differences(self, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
        """``x1[k] (-) x0[k]`` for every row of x0, x1 (K, nq+nv): shape (K, 2nv).

        A continuous joint's angle is ``atan2`` of the (cos, sin) pairs' cross and dot
        products (the compiled `ddp_pin._aba.state_difference`): ``pin.difference`` (Pinocchio
        4.1) returns exactly 0 for about one angle difference in 200 below 1e-7, where the
        dot product rounds to 1, and so would hide terminal errors near ``terminal_tol``.
        """
        nq = self.nq
        if self.euclidean:
            return x1 - x0
        out = np.empty((x0.shape[0], self.ndx))
        cm = self.compiled_model
        if cm is not None:
            x0, x1 = _f64(x0), _f64(x1)
            for k in range(x0.shape[0]):
                _aba.state_difference(cm.jtype, cm.idx_q, cm.idx_v, x0[k], x1[k], out[k])
            return out
        for k in range(x0.shape[0]):
            out[k, : self.nv] = pin.difference(self.model, x0[k, :nq], x1[k, :nq])
        out[:, self.nv :] = x1[:, nq:] - x0[:, nq:]
        return out

    def state_integrate(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """``x (+) dx``, shape (nq + nv,)."""
        nq, nv = self.nq, self.nv
        return np.concatenate([self.integrate_q(x[:nq], dx[:nv]), x[nq:] + dx[nv:]])

    def local_errors(
        self,
        xs: np.ndarray,
        us: np.ndarray,
        substeps: int | None = None,
        steps: np.ndarray | None = None,
    ) -> np.ndarray:
        """What each step of this model misses: RK4 at ``T / substeps`` from the same state.

        ``e_k = x_fine,k+1 (-) step(x_k, u_k)``, the torque held over the period, for the
        states xs (N+1, nq+nv) and torques us (N, nv): the local discretization error,
        free of the growth an open-loop replay adds on an arm that gravity destabilises.
        ``substeps`` defaults to a reference at least an order finer than the model: RK4
        at T for both Euler steps, RK4 at T/2 for RK4 (measured against T/10 on UR3,
        UR5, xArm7, Kinova paths: the same error to 2 % and 14 %). ``steps``: this model's
        steps ``step(x_k, u_k)`` (N, nq+nv) when the caller has them (``xs[1:]`` of a
        rollout), else computed. With `damping`, the reference (RK4, the damping explicit)
        takes at least enough substeps to be stable along the path, ``T / substeps`` at
        most half the fastest damping time constant (`damping_time_constant`; xArm7's
        URDF damping: about 300 substeps of 10 ms), up to `MAX_REFERENCE_SUBSTEPS`. Returns
        (N, 2nv).
        """
        if substeps is None:
            substeps = 2 if self.integrator == "rk4" else 1
        if self.damping is not None:
            tau, _ = damping_time_constant(self.model, self.damping, xs[:, : self.nq])
            stable = math.ceil(self.dt / (0.5 * tau)) if tau < math.inf else 1
            substeps = max(substeps, min(stable, MAX_REFERENCE_SUBSTEPS))
        N = us.shape[0]
        coarse = np.empty((N, self.nx)) if steps is None else steps
        ends = np.empty((N, self.nx))
        if self.compiled_model is not None:  # the whole path in (at most) two compiled calls
            xs, us = _f64(xs), _f64(us)
            runs = [(ends, 2, self.dt / substeps, substeps)]
            if steps is None:
                runs.append((coarse, self.scheme, self.dt, 1))
            held: Any = _aba.held_steps  # a numba dispatcher
            for out, scheme, T, m in runs:
                args = self._rk4_args if out is ends else self._args
                held(*args, scheme, T, xs, us, m, out, *self._sw)
        else:
            fine = DiscreteModel(
                self.model, self.dt / substeps, "rk4", compiled=False, damping=self.damping
            )
            x = np.empty(self.nx)
            for k in range(N):
                if steps is None:
                    self.step(xs[k], us[k], out=coarse[k])
                x[:] = xs[k]
                for _ in range(substeps):
                    x[:] = fine.step(x, us[k])
                ends[k] = x
        return self.state_differences(coarse, ends)

    # ----------------------------------------------------------------- dynamics terms
    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Forward dynamics ``q'' = D^-1 (u - h - g)`` [m/s^2 or rad/s^2], shape (nv,).

        With `damping`, ``u - damping q'`` in place of u (the continuous dynamics, not the
        Euler steps' implicit form).
        """
        if self.damping is not None:
            u = u - self.damping * v
        return pin.aba(self.model, self.data, q, v, u).copy()

    def _aba(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``pin.aba`` at (q, v) under u and the damping torque (Pinocchio's own array)."""
        if self.damping is not None:
            u = u - self.damping * v
        return pin.aba(self.dynamics_model, self._dyn_data, q, v, u)

    def _aba_derivatives(
        self, q: np.ndarray, v: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(a, da/dq, da/dv, M^-1)`` by ``pin.computeABADerivatives``, with the damping.

        The damping torque ``-d q'`` adds ``-M^-1 diag(d)`` to ``da/dv``; M^-1 is full.
        """
        m, d = self.dynamics_model, self._dyn_data
        if self.damping is None:
            pin.computeABADerivatives(m, d, q, v, u)
            Minv = d.Minv if self._minv_full else _sym(d.Minv)
            return d.ddq, d.ddq_dq, d.ddq_dv, Minv
        pin.computeABADerivatives(m, d, q, v, u - self.damping * v)
        Minv = d.Minv.copy() if self._minv_full else _sym(d.Minv)
        return d.ddq, d.ddq_dq, d.ddq_dv - Minv * self.damping, Minv

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix ``D(q)`` [kg or kg m^2], shape (nv, nv), symmetric."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``h(q, q') + g(q)``: Coriolis, centrifugal and gravity [N or N m], shape (nv,)."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque ``g(q)`` [N or N m], shape (nv,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    # ----------------------------------------------------------------- one step
    def step(self, x: np.ndarray, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Next state ``x+`` from state x (nq+nv,) under torque u (nv,) held for one period."""
        nq = self.nq
        q, v = x[:nq], x[nq:]
        if out is None:
            out = np.empty(self.nx)
        T = self.dt
        if self.compiled_model is not None:
            _aba.step(*self._args, self.scheme, T, _f64(x), _f64(u), out, *self._sw)
            return out
        if self.integrator == "euler":
            a = self._aba(q, v, u)
            out[:nq] = self.integrate_q(q, T * v)
            out[nq:] = v + T * a
        elif self.integrator == "semi-implicit":
            a = self._aba(q, v, u)
            vn = v + T * a
            out[:nq] = self.integrate_q(q, T * vn)
            out[nq:] = vn
        else:
            self._rk4(q, v, u, out, jac=None)
        return out

    def derivatives(
        self,
        x: np.ndarray,
        u: np.ndarray,
        Fx: np.ndarray,
        Fu: np.ndarray,
        xnext: np.ndarray | None = None,
    ) -> None:
        """Jacobians of `step` at (x, u), written into Fx (2nv, 2nv) and Fu (2nv, nv).

        If ``xnext`` (nq+nv,) is given, the next state is written there too (same cost).
        """
        T = self.dt
        if self.compiled_model is not None:
            out = self._xnext if xnext is None else xnext
            one = np.newaxis  # a batch of one knot: the batch kernel, already compiled
            if self._linearize(
                *self._dargs,
                self.scheme,
                T,
                _f64(x)[one],
                _f64(u)[one],
                Fx[one],
                Fu[one],
                out[one],
                *self._dw,
            ):
                return
            # a mass matrix not positive definite: leave it to Pinocchio
        self._derivatives_pinocchio(x, u, Fx, Fu, xnext)

    def _derivatives_pinocchio(self, x, u, Fx, Fu, xnext):
        """`derivatives` through Pinocchio (the reference path)."""
        nq, nv, T = self.nq, self.nv, self.dt
        q, v = x[:nq], x[nq:]
        if self.integrator == "rk4":
            out = xnext if xnext is not None else np.empty(self.nx)
            self._rk4(q, v, u, out, jac=(Fx, Fu))
            return
        a, da_dq, da_dv, Minv = self._aba_derivatives(q, v, u)
        if self.integrator == "euler":
            # q+ = q (+) T v ;  v+ = v + T a
            if self.euclidean:
                Fx[:nv, :nv] = self._I
                Fx[:nv, nv:] = T * self._I
            else:
                dI_dq, dI_dv = self._dintegrate(q, T * v)
                Fx[:nv, :nv] = dI_dq
                Fx[:nv, nv:] = T * dI_dv
            Fx[nv:, :nv] = T * da_dq
            Fx[nv:, nv:] = self._I + T * da_dv
            Fu[:nv] = 0.0
            Fu[nv:] = T * Minv
            if xnext is not None:
                xnext[:nq] = self.integrate_q(q, T * v)
                xnext[nq:] = v + T * a
        else:
            # v+ = v + T a ;  q+ = q (+) T v+
            vn = v + T * a
            Fx[nv:, :nv] = T * da_dq
            Fx[nv:, nv:] = self._I + T * da_dv
            Fu[nv:] = T * Minv
            if self.euclidean:
                Fx[:nv, :nv] = self._I + T * Fx[nv:, :nv]
                Fx[:nv, nv:] = T * Fx[nv:, nv:]
                Fu[:nv] = T * Fu[nv:]
            else:
                dI_dq, dI_dv = self._dintegrate(q, T * vn)
                Fx[:nv, :nv] = dI_dq + T * dI_dv @ Fx[nv:, :nv]
                Fx[:nv, nv:] = T * dI_dv @ Fx[nv:, nv:]
                Fu[:nv] = T * dI_dv @ Fu[nv:]
            if xnext is not None:
                xnext[:nq] = self.integrate_q(q, T * vn)
                xnext[nq:] = vn

    def linearize(
        self,
        xs: np.ndarray,
        us: np.ndarray,
        Fx: np.ndarray,
        Fu: np.ndarray,
        xnext: np.ndarray | None = None,
    ) -> None:
        """Jacobians of `step` at every knot: Fx[k], Fu[k] at (xs[k], us[k]), k < N.

        xs (N+1 or N, nq+nv), us (N, nv); Fx (N, 2nv, 2nv) and Fu (N, 2nv, nv) are written,
        and with ``xnext`` (N, nq+nv) the next states ``f(xs[k], us[k])`` too (the gaps of a
        multiple-shooting start, at no extra cost on the compiled path).
        On the compiled path one kernel call for all knots (`ddp_pin._aba_derivatives`);
        otherwise, on `fast` models, one Pinocchio call per knot (``computeABADerivatives``)
        and one compiled assembly for all knots, and `derivatives` knot by knot on the rest.
        """
        N = us.shape[0]
        if self.compiled_model is not None:
            if xnext is None:
                if self._xn_batch.shape[0] != N:
                    self._xn_batch = np.zeros((N, self.nx))
                xnext = self._xn_batch
            if self._linearize(
                *self._dargs, self.scheme, self.dt, _f64(xs), _f64(us), Fx, Fu, xnext, *self._dw
            ):
                return
        if not self.fast or xnext is not None:
            for k in range(N):
                self._derivatives_pinocchio(
                    xs[k], us[k], Fx[k], Fu[k], None if xnext is None else xnext[k]
                )
            return
        if self._raw is None or self._raw.shape[0] != N:
            self._raw = np.zeros((N, 3, self.nv, self.nv))
        raw, scratch, nq = self._raw, self._xnext, self.nq
        store, semi, T = _core.store_euler_step, self.semi_implicit, self.dt
        for k, (x, u) in enumerate(zip(xs, us)):
            a, da_dq, da_dv, Minv = self._aba_derivatives(x[:nq], x[nq:], u)
            # the kernel's next state (scratch) is a vector space's; only raw[k] is kept
            store(k, semi, T, x, a, da_dq, da_dv, Minv, raw, scratch)
        _core.assemble_euler_jacobians(semi, T, raw, Fx, Fu)

    def second_derivatives(
        self,
        xs: np.ndarray,
        us: np.ndarray,
        Fx: np.ndarray,
        Fu: np.ndarray,
        Txx: np.ndarray,
        Tux: np.ndarray,
        Tuu: np.ndarray | None = None,
        scales: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Second derivatives of `step` at every knot, by forward differences of `linearize`.

        xs (N+1 or N, nq+nv) and us (N, nv) are the knots, Fx (N, 2nv, 2nv) and Fu (N, 2nv,
        nv) their Jacobians. Written: ``Txx[k, i, a, b] = d2 f_i / dx_a dx_b`` (N, 2nv,
        2nv, 2nv, symmetrised), ``Tux[k, i, a, b] = d2 f_i / du_a dx_b`` (N, 2nv, nv, 2nv)
        and, when given, ``Tuu`` (N, 2nv, nv, nv); both Euler steps are linear in u, so
        theirs is zero. The step in each tangent direction is ``sqrt(eps)`` times that
        variable's largest magnitude (`second_derivative_scales`, of xs and us unless
        ``scales`` gives them: a part of a path then gets the whole path's steps, and the
        same tensors as computed in one go), so it follows the problem's units.
        """
        N = us.shape[0]
        ndx, nv = self.ndx, self.nv
        if self._fd is None or self._fd[0].shape[0] != N:
            self._fd = (
                np.zeros((N, ndx, ndx)),
                np.zeros((N, ndx, nv)),
                np.zeros((N, self.nx)),
                np.zeros((N, nv)),
            )
        Fxp, Fup, xp, up = self._fd
        root_eps = np.sqrt(np.finfo(float).eps)
        x = xs[:N]
        nq = self.nq
        scale, u_scale = scales if scales is not None else self.second_derivative_scales(xs, us)
        for j in range(ndx):
            h = root_eps * scale[j]
            if self.euclidean or j >= nv:
                xp[:] = x
                xp[:, j if self.euclidean else nq + j - nv] += h
            else:
                e = np.zeros(ndx)
                e[j] = h
                for k in range(N):
                    xp[k] = self.state_integrate(x[k], e)
            self.linearize(xp, us, Fxp, Fup)
            _core.difference_quotient(Fxp, Fx, h, Txx, j)
            _core.difference_quotient(Fup, Fu, h, Tux, j)
        _core.symmetrise(Txx)
        if Tuu is None:
            return
        for b in range(nv):
            h = root_eps * u_scale[b]
            up[:] = us
            up[:, b] += h
            self.linearize(x, up, Fxp, Fup)
            _core.difference_quotient(Fup, Fu, h, Tuu, b)
        _core.symmetrise(Tuu)

    def second_derivative_scales(
        self, xs: np.ndarray, us: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The magnitudes (2nv,) and (nv,) that `second_derivatives` steps in.

        The largest of each state and torque entry along xs (N+1 or N, nq+nv) and us (N, nv).
        """
        nq, nv = self.nq, self.nv
        x = xs[: us.shape[0]]
        v_scale = np.abs(x[:, nq:]).max(axis=0)
        if self.euclidean:
            q_scale = np.abs(x[:, :nq]).max(axis=0)
        else:
            q_scale = np.ones(nv)  # angles of continuous joints, radians of the others
        scale = np.concatenate([_nonzero(q_scale), _nonzero(v_scale)])
        return scale, _nonzero(np.abs(us).max(axis=0))

    # ----------------------------------------------------------------- internals
    def _dintegrate(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        return (
            pin.dIntegrate(m, q, dq, pin.ArgumentPosition.ARG0),
            pin.dIntegrate(m, q, dq, pin.ArgumentPosition.ARG1),
        )

    def _rk4(self, q, v, u, out, jac):
        # a diverging trial overflows to inf like the compiled path, silently: the solver
        # rejects non-finite steps
        with np.errstate(over="ignore", invalid="ignore"):
            self._rk4_step(q, v, u, out, jac)

    def _rk4_step(self, q, v, u, out, jac):
        """RK4 over one period; with ``jac=(Fx, Fu)`` also the Jacobians by the chain rule.

        Stage i evaluates at ``q_i = q (+) c_i T v_{i-1}``, ``v_i = v + c_i T a_{i-1}``;
        deviations of q_i are tangent vectors at q_i, chained with ``dIntegrate``.
        """
        T, nv = self.dt, self.nv
        cs = (0.0, 0.5, 0.5, 1.0)
        ws = (1.0, 2.0, 2.0, 1.0)
        vs: list[np.ndarray] = []
        as_: list[np.ndarray] = []
        # tangent Jacobians of (q_i, v_i, a_i) w.r.t. (dx, du): shape (nv, 2nv + nv)
        Jv_list: list[np.ndarray] = []
        Ja_list: list[np.ndarray] = []
        if jac is not None:
            Jq0 = np.zeros((nv, 3 * nv))
            Jq0[:, :nv] = self._I
            Jv0 = np.zeros((nv, 3 * nv))
            Jv0[:, nv : 2 * nv] = self._I
            Jq, Jv = Jq0, Jv0
        qi, vi = q, v
        for i, c in enumerate(cs):
            if i > 0:
                step_q = c * T * vs[-1]
                qi = self.integrate_q(q, step_q)
                vi = v + c * T * as_[-1]
                if jac is not None:
                    if self.euclidean:
                        Jq = Jq0 + c * T * Jv_list[-1]
                    else:
                        dI_dq, dI_dv = self._dintegrate(q, step_q)
                        Jq = dI_dq @ Jq0 + c * T * dI_dv @ Jv_list[-1]
                    Jv = Jv0 + c * T * Ja_list[-1]
            if jac is None:
                ai = self._aba(qi, vi, u).copy()
            else:
                a_i, da_dq, da_dv, Minv = self._aba_derivatives(qi, vi, u)
                ai = a_i.copy()
                Ja = da_dq @ Jq + da_dv @ Jv
                Ja[:, 2 * nv :] += Minv
                Jv_list.append(Jv)
                Ja_list.append(Ja)
            vs.append(vi)
            as_.append(ai)
        # the sums start from exact zeros (arrays, not the int 0: same values, typed)
        vbar = sum((w * vv for w, vv in zip(ws, vs)), np.zeros(nv)) / 6.0
        abar = sum((w * aa for w, aa in zip(ws, as_)), np.zeros(nv)) / 6.0
        out[: self.nq] = self.integrate_q(q, T * vbar)
        out[self.nq :] = v + T * abar
        if jac is not None:
            Fx, Fu = jac
            Jvbar = sum((w * J for w, J in zip(ws, Jv_list)), np.zeros((nv, 3 * nv))) / 6.0
            Jabar = sum((w * J for w, J in zip(ws, Ja_list)), np.zeros((nv, 3 * nv))) / 6.0
            if self.euclidean:
                Jqn = Jq0 + T * Jvbar
            else:
                dI_dq, dI_dv = self._dintegrate(q, T * vbar)
                Jqn = dI_dq @ Jq0 + T * dI_dv @ Jvbar
            Jvn = Jv0 + T * Jabar
            Fx[:nv] = Jqn[:, : 2 * nv]
            Fx[nv:] = Jvn[:, : 2 * nv]
            Fu[:nv] = Jqn[:, 2 * nv :]
            Fu[nv:] = Jvn[:, 2 * nv :]

    def rollout(self, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        """States from x0 under the torque sequence us (N, nv): shape (N+1, nq+nv)."""
        N = len(us)
        xs = np.empty((N + 1, self.nx))
        xs[0] = x0
        for k in range(N):
            self.step(xs[k], us[k], out=xs[k + 1])
        return xs


_MINV_FULL: list[bool] = []


def compile_pending(integrator: str, position_space: bool = False) -> bool:
    """Whether a solve with ``integrator`` will first compile numba kernels on this machine.

    True when the on-disk cache of a kernel the solve runs is missing or stale for its
    source (a new install: about one to two minutes, once); False once cached, or when
    numba's cache cannot be inspected. ``position_space``: the position-space solver's
    kernels instead (`ddp_pin.position_space`, the default solve's fallback; about 40 s
    more on a new install).
    """
    kernels: tuple[Any, ...]
    if position_space:
        from . import _inverse_dynamics as _id
        from ._newton_band import newton_band

        kernels = (_id.torques_batch, _id.jacobians_batch, _id.weighted_hessians_batch)
        kernels += (newton_band,)
    else:
        kernels = (
            _ad.linearize_kernel(_ad.SCHEMES[integrator]),
            _core.stored_backward_pass,
            _aba.rollout,
        )
    for dispatcher in kernels:
        kernel: Any = dispatcher
        try:
            # numba's cache index (private): empty when missing or stale, numba's own test
            # (a hash of the source file in numba 0.68: a file touched but not changed
            # stays cached)
            cached = kernel._cache._cache_file._load_index()
        except Exception:  # noqa: BLE001 - any numba that does not work this way
            return False
        if not cached:
            return True
    return False


#: the notice `announce_compile` gives before kernels compile (the CLI sets one), called
#: with which kernels: "solver" or "position-space"
_COMPILE_NOTICE: list[Callable[[str], None]] = []
#: the kernel groups announced in this process
_ANNOUNCED: set[str] = set()


def notify_before_compile(notice: Callable[[str], None] | None) -> None:
    """Have `announce_compile` call ``notice(kernels)`` once per kernel group (None: none)."""
    _COMPILE_NOTICE[:] = [] if notice is None else [notice]
    _ANNOUNCED.clear()


def announce_compile(integrator: str, position_space: bool = False) -> None:
    """Give the notice of `notify_before_compile` if these kernels compile now.

    Called by `ddp_pin.solve` once its inputs are checked, before its first kernel runs,
    and by the position-space solver before its own (``position_space``); each group is
    announced once; costs nothing when no notice is set.
    """
    group = "position-space" if position_space else "solver"
    if _COMPILE_NOTICE and group not in _ANNOUNCED:
        if compile_pending(integrator, position_space=position_space):
            _ANNOUNCED.add(group)
            _COMPILE_NOTICE[0](group)


def _minv_full(model: pin.Model) -> bool:
    """Whether ``computeABADerivatives`` fills the whole of ``Minv`` (Pinocchio 4 does).

    A property of the Pinocchio build: checked once per process, on the first model with
    two joints or more (a 1 x 1 ``Minv`` is symmetric whatever fills it).
    """
    if _MINV_FULL:
        return _MINV_FULL[0]
    d = model.createData()
    q = pin.neutral(model)
    pin.computeABADerivatives(model, d, q, np.zeros(model.nv), np.zeros(model.nv))
    full = bool(np.allclose(d.Minv, d.Minv.T))
    if model.nv >= 2:
        _MINV_FULL.append(full)
    return full


#: most substeps per period of `DiscreteModel.local_errors`'s reference (stiff damping)
MAX_REFERENCE_SUBSTEPS = 2048
#: RK4 takes damping explicitly: a step longer than this many damping time constants is
#: refused (its stability limit on ``v' = -v / tau`` is at 2.785)
RK4_DAMPING_STEPS = 2.5


def damping_time_constant(
    model: pin.Model, damping: np.ndarray, qs: np.ndarray
) -> tuple[float, np.ndarray]:
    """The fastest damped motion's time constant [s] over configurations qs (K, nq), and where.

    ``1 / max eig(M(q)^-1 diag(damping))``, the smallest over the rows of qs (inf when
    nothing is damped).
    """
    data = model.createData()
    D = np.diag(np.asarray(damping, dtype=float))
    best, where = math.inf, np.asarray(qs[0])
    if not np.any(D > 0):
        return best, where
    for q in np.atleast_2d(qs):
        M = pin.crba(model, data, q)
        rate = float(scipy.linalg.eigh(D, np.triu(M) + np.triu(M, 1).T, eigvals_only=True).max())
        if rate > 0 and 1.0 / rate < best:
            best, where = 1.0 / rate, np.asarray(q)
    return best, where


def _damping(damping: np.ndarray, nv: int) -> np.ndarray:
    """The damping as a read-only float array (nv,), each >= 0 and finite."""
    d = np.array(damping, dtype=float).ravel()
    if d.shape != (nv,) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ProblemError(f"damping = {d.tolist()}: need {nv} finite values >= 0")
    d.setflags(write=False)
    return d


def _f64(a: np.ndarray) -> np.ndarray:
    """The array as C-contiguous float64 (no copy when it already is)."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def _sym(M: np.ndarray) -> np.ndarray:
    """Full symmetric matrix from Pinocchio's Minv (only its upper triangle is filled)."""
    return np.triu(M) + np.triu(M, 1).T


def _nonzero(scale: np.ndarray) -> np.ndarray:
    """``scale`` with its zeros replaced by its largest entry (by 1 if all are zero)."""
    top = scale.max()
    return np.where(scale == 0.0, top if top > 0.0 else 1.0, scale)
