"""Compiled forward dynamics (numba): Featherstone's articulated-body algorithm.

For a fixed-base kinematic tree of one-dof revolute, continuous (unbounded revolute, q =
(cos, sin)) or prismatic joints, axes principal or unaligned, `compile_model` copies what
`pin.aba` needs from a Pinocchio model into plain numpy arrays; `aba` is a numba kernel on
those arrays, so a whole rollout (`rollout_euler`) runs in one compiled call instead of one
Python binding call per knot.

Conventions are Pinocchio's: spatial 6-vectors are ``[linear; angular]``, each joint's
quantities are expressed in its own frame, ``liMi = jointPlacements[i] * M_joint(q_i)``,
gravity enters as a base acceleration ``a_0 = -model.gravity``, and the armature
``model.armature`` is added to the joint's articulated inertia. A joint's viscous damping
``d`` (not Pinocchio's: `pin.aba` leaves ``model.damping`` out) takes ``d q'`` from its
torque when the caller asks for it (`compile_model`). Joint 0 is the universe.

Usage::

    cm = compile_model(model)          # None: not supported, use Pinocchio
    a = cm.aba(q, v, tau)              # Python convenience (allocates)
    work = cm.make_work()
    aba(*cm.args, q, v, tau, out_a, *work)   # from numba code, no allocation
    cost = rollout_euler(*cm.args, x0, ubar, kff, K, xbar, alpha, u_min, u_max,
                         semi_implicit, T, R, xs_out, us_out)
    cost = rollout(*cm.args, x0, ubar, kff, K, xbar, alpha, u_min, u_max,
                   scheme, T, R, gaps, xs_out, us_out)   # 0 Euler, 1 semi-implicit, 2 RK4
    step(*cm.args, scheme, T, x, u, xn, a, sv, *work)  # one step, no allocation

Analytical derivatives and the integrators' Jacobians: `ddp_pin._aba_derivatives`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

from ._core import njit

#: small helpers inlined into the kernels that call them
_inline = numba.njit(cache=True, nogil=True, inline="always")

REVOLUTE, PRISMATIC, CONTINUOUS = 0, 1, 2

_A = np.ndarray
#: `CompiledModel.args`: the ten model arrays that begin every kernel's arguments. Tuples of
#: a fixed length, so that mypy can count the arguments of a call ``kernel(*args, ...)``.
ModelArgs = tuple[_A, _A, _A, _A, _A, _A, _A, _A, _A, _A]
#: `CompiledModel.dargs`: `ModelArgs`, then mass, com and inertia_com.
DerivativeArgs = tuple[_A, _A, _A, _A, _A, _A, _A, _A, _A, _A, _A, _A, _A]

_PRINCIPAL = {
    "JointModelRX": (REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRY": (REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRZ": (REVOLUTE, (0.0, 0.0, 1.0)),
    "JointModelPX": (PRISMATIC, (1.0, 0.0, 0.0)),
    "JointModelPY": (PRISMATIC, (0.0, 1.0, 0.0)),
    "JointModelPZ": (PRISMATIC, (0.0, 0.0, 1.0)),
}
_UNALIGNED = {
    "JointModelRevoluteUnaligned": REVOLUTE,
    "JointModelPrismaticUnaligned": PRISMATIC,
    "JointModelRevoluteUnboundedUnaligned": CONTINUOUS,
}
# continuous joints (nq = 2: cos, sin) about a principal axis
_CONTINUOUS = {
    "JointModelRUBX": (1.0, 0.0, 0.0),
    "JointModelRUBY": (0.0, 1.0, 0.0),
    "JointModelRUBZ": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class CompiledModel:
    """The arrays of a Pinocchio model that `aba` reads (index 0: the universe, unused).

    Attributes:
        parents: (njoints,) int64, parent joint index.
        jtype: (njoints,) int64, 0 revolute, 1 prismatic, 2 continuous.
        axis: (njoints, 3) unit joint axis in the joint frame.
        rot, trans: (njoints, 3, 3), (njoints, 3) joint placements in the parent frame.
        mass, com, inertia_com: (njoints,), (njoints, 3), (njoints, 3, 3) body inertias
            (rotational inertia about the centre of mass), as in ``model.inertias``.
        inertia6: (njoints, 6, 6) the same as spatial inertia matrices in the joint frame.
        dof_terms: (2, njoints) of each joint's degree of freedom: row 0 its armature
            [kg m^2 or kg], row 1 its viscous damping [N m s/rad or N s/m] (0: none).
        gravity: (6,) ``model.gravity`` (linear; angular).
        idx_v: (njoints,) int64, velocity index of each joint (-1 for the universe).
        idx_q: (njoints,) int64, configuration index (a continuous joint: cos, sin there).
        nv: number of degrees of freedom.
        nq: size of the configuration.
    """

    parents: np.ndarray
    jtype: np.ndarray
    axis: np.ndarray
    rot: np.ndarray
    trans: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia_com: np.ndarray
    inertia6: np.ndarray
    dof_terms: np.ndarray
    gravity: np.ndarray
    idx_v: np.ndarray
    idx_q: np.ndarray
    nv: int
    nq: int

    @property
    def njoints(self) -> int:
        return self.parents.shape[0]

    @property
    def args(self) -> ModelArgs:
        """The model arguments of `aba` and `rollout_euler`, in order."""
        return (
            self.parents,
            self.jtype,
            self.axis,
            self.rot,
            self.trans,
            self.inertia6,
            self.dof_terms,
            self.gravity,
            self.idx_v,
            self.idx_q,
        )

    @property
    def dargs(self) -> DerivativeArgs:
        """The model arguments of the derivative kernels (`ddp_pin._aba_derivatives`).

        `args` followed by mass, com, inertia_com.
        """
        return self.args + (self.mass, self.com, self.inertia_com)

    def make_work(self) -> tuple[np.ndarray, ...]:
        """Work arrays of `aba`, in order (see `make_work`)."""
        return make_work(self.njoints)

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations, shape (nv,) (allocates; for tests and one-off calls)."""
        out = np.empty(self.nv)
        f = np.ascontiguousarray
        aba(
            *self.args,
            f(q, dtype=float),
            f(v, dtype=float),
            f(tau, dtype=float),
            out,
            *self.make_work(),
        )
        return out


def make_work(njoints: int) -> tuple[np.ndarray, ...]:
    """Work arrays of `aba` for a model of njoints joints (universe included), in order."""
    return (
        np.zeros((njoints, 6, 6)),
        np.zeros((njoints, 4, 3)),
        np.zeros((6, njoints, 6)),
        np.zeros((2, njoints)),
        np.zeros((6, 3, 3)),
    )


def _spatial_inertia(m: np.ndarray, c: np.ndarray, Ic: np.ndarray) -> np.ndarray:
    """6x6 spatial inertias [linear; angular] about the frame origins, shape (n, 6, 6).

    m (n,), c (n, 3) centres of mass, Ic (n, 3, 3) rotational inertias about them.
    """
    n = m.shape[0]
    cx = np.zeros((n, 3, 3))
    cx[:, 0, 1], cx[:, 0, 2], cx[:, 1, 2] = -c[:, 2], c[:, 1], -c[:, 0]
    cx[:, 1, 0], cx[:, 2, 0], cx[:, 2, 1] = c[:, 2], -c[:, 1], c[:, 0]
    mcx = m[:, None, None] * cx
    out = np.zeros((n, 6, 6))
    out[:, :3, :3] = m[:, None, None] * np.eye(3)
    out[:, :3, 3:] = -mcx
    out[:, 3:, :3] = mcx
    out[:, 3:, 3:] = Ic - mcx @ cx
    return out


def compile_model(
    model: pin.Model, damping: np.ndarray | None = None, implicit_dt: float = 0.0
) -> CompiledModel | None:
    """The arrays of model for `aba`, or None when a joint is not supported.

    ``damping``: viscous damping of each degree of freedom [N m s/rad or N s/m], shape
    (nv,), in the dynamics as the torque ``-damping q'``; None: none. ``implicit_dt`` T
    > 0 takes it implicitly over a step of T (`ddp_pin.dynamics.DiscreteModel`): ``T
    damping`` joins the armature, so that ``v + T aba(q, v, u)`` solves
    ``M (v+ - v) / T = u - b(q, v) - damping v+``.

    Supported: every joint (but the universe) one-dof revolute, continuous or prismatic,
    about a principal axis (RX..PZ, RUBX..RUBZ) or an unaligned one. None otherwise (the
    caller falls back to Pinocchio).
    """
    nj = model.njoints
    jtype = np.zeros(nj, dtype=np.int64)
    axis = np.zeros((nj, 3))
    idx_v = np.full(nj, -1, dtype=np.int64)
    idx_q = np.full(nj, -1, dtype=np.int64)
    for i in range(1, nj):
        jm = model.joints[i]
        name = jm.shortname()
        if jm.nv != 1 or jm.nq != (2 if "Unbounded" in name or name in _CONTINUOUS else 1):
            return None
        if name in _CONTINUOUS:
            jtype[i] = CONTINUOUS
            axis[i] = _CONTINUOUS[name]
        elif name in _PRINCIPAL:
            jtype[i], ax = _PRINCIPAL[name]
            axis[i] = ax
        elif name in _UNALIGNED:
            jtype[i] = _UNALIGNED[name]
            given = getattr(jm.extract(), "axis", None)
            if given is None:  # RevoluteUnboundedUnaligned has no .axis in the bindings
                jd = jm.createData()
                jm.calc(jd, pin.neutral(model))
                S = np.asarray(jd.S, dtype=float).ravel()  # (linear, angular)
                given = S[:3] if jtype[i] == PRISMATIC else S[3:]
            direction = np.asarray(given, dtype=float)
            n = np.linalg.norm(direction)
            if not n > 0:
                return None
            axis[i] = direction / n
        else:
            return None
        idx_v[i] = jm.idx_v
        idx_q[i] = jm.idx_q
    rot = np.zeros((nj, 3, 3))
    trans = np.zeros((nj, 3))
    mass = np.zeros(nj)
    com = np.zeros((nj, 3))
    inertia_com = np.zeros((nj, 3, 3))
    dof_terms = np.zeros((2, nj))
    arm = np.asarray(model.armature, dtype=float)
    damp = np.zeros(model.nv) if damping is None else np.asarray(damping, dtype=float)
    for i in range(nj):
        M = model.jointPlacements[i]
        rot[i] = M.rotation
        trans[i] = M.translation
        Y = model.inertias[i]
        mass[i] = Y.mass
        com[i] = Y.lever
        inertia_com[i] = Y.inertia
        if i > 0:
            dof_terms[0, i] = arm[idx_v[i]] + implicit_dt * damp[idx_v[i]]
            dof_terms[1, i] = damp[idx_v[i]]
    inertia6 = _spatial_inertia(mass, com, inertia_com)
    g = np.asarray(model.gravity.vector, dtype=float).copy()
    return CompiledModel(
        parents=np.asarray(model.parents, dtype=np.int64),
        jtype=jtype,
        axis=axis,
        rot=rot,
        trans=trans,
        mass=mass,
        com=com,
        inertia_com=inertia_com,
        inertia6=inertia6,
        dof_terms=dof_terms,
        gravity=g,
        idx_v=idx_v,
        idx_q=idx_q,
        nv=int(model.nv),
        nq=int(model.nq),
    )


@_inline
def _motion_inv(pose, i, m, jm, out, jo):
    """out[jo] = the motion m[jm] (parent frame) seen in the frame of joint i.

    pose[i] = (R rows 0-2, p row 3): ``w' = R' w``, ``v' = R' (v - p x w)``. Indices rather
    than views: in numba a view costs a reference count.
    """
    p0, p1, p2 = pose[i, 3, 0], pose[i, 3, 1], pose[i, 3, 2]
    w0, w1, w2 = m[jm, 3], m[jm, 4], m[jm, 5]
    u0 = m[jm, 0] - (p1 * w2 - p2 * w1)
    u1 = m[jm, 1] - (p2 * w0 - p0 * w2)
    u2 = m[jm, 2] - (p0 * w1 - p1 * w0)
    for a in range(3):
        out[jo, a] = pose[i, 0, a] * u0 + pose[i, 1, a] * u1 + pose[i, 2, a] * u2
        out[jo, 3 + a] = pose[i, 0, a] * w0 + pose[i, 1, a] * w1 + pose[i, 2, a] * w2


@_inline
def _force_act_add(pose, i, f, jf, out, jo):
    """out[jo] += f[jf] (frame of joint i) in the parent frame: ``R f, R n + p x (R f)``."""
    p0, p1, p2 = pose[i, 3, 0], pose[i, 3, 1], pose[i, 3, 2]
    g0 = pose[i, 0, 0] * f[jf, 0] + pose[i, 0, 1] * f[jf, 1] + pose[i, 0, 2] * f[jf, 2]
    g1 = pose[i, 1, 0] * f[jf, 0] + pose[i, 1, 1] * f[jf, 1] + pose[i, 1, 2] * f[jf, 2]
    g2 = pose[i, 2, 0] * f[jf, 0] + pose[i, 2, 1] * f[jf, 1] + pose[i, 2, 2] * f[jf, 2]
    out[jo, 0] += g0
    out[jo, 1] += g1
    out[jo, 2] += g2
    out[jo, 3] += p1 * g2 - p2 * g1
    out[jo, 4] += p2 * g0 - p0 * g2
    out[jo, 5] += p0 * g1 - p1 * g0
    for a in range(3):
        out[jo, 3 + a] += (
            pose[i, a, 0] * f[jf, 3] + pose[i, a, 1] * f[jf, 4] + pose[i, a, 2] * f[jf, 5]
        )


@_inline
def _inertia_act_add(pose, i, IA, par, tmp):
    """IA[par] += X* IA[i] X^-1: the symmetric 6x6 inertia of joint i in its parent's frame.

    Blocks ``IA[i] = [[A, B], [B', C]]`` rotated (``A' = R A R'`` ...), then moved by p
    (``P = [p]x``): ``[[A', B' - A'P], [.., C' + P B' + (P B')' - P A' P]]``, with
    ``A'P = -(P A')'`` as A' is symmetric. tmp (6, 3, 3) scratch.
    """
    # tmp[0..2] = A', B', C' (R M R' through tmp[5] = M R')
    for blk in range(3):
        r0 = 0 if blk < 2 else 3
        c0 = 0 if blk == 0 else 3
        for a in range(3):
            for b in range(3):
                tmp[5, a, b] = (
                    IA[i, r0 + a, c0] * pose[i, b, 0]
                    + IA[i, r0 + a, c0 + 1] * pose[i, b, 1]
                    + IA[i, r0 + a, c0 + 2] * pose[i, b, 2]
                )
        for a in range(3):
            for b in range(3):
                tmp[blk, a, b] = (
                    pose[i, a, 0] * tmp[5, 0, b]
                    + pose[i, a, 1] * tmp[5, 1, b]
                    + pose[i, a, 2] * tmp[5, 2, b]
                )
    p0, p1, p2 = pose[i, 3, 0], pose[i, 3, 1], pose[i, 3, 2]
    # tmp[3] = P A', tmp[4] = P B'
    for k in range(2):
        for b in range(3):
            tmp[3 + k, 0, b] = p1 * tmp[k, 2, b] - p2 * tmp[k, 1, b]
            tmp[3 + k, 1, b] = p2 * tmp[k, 0, b] - p0 * tmp[k, 2, b]
            tmp[3 + k, 2, b] = p0 * tmp[k, 1, b] - p1 * tmp[k, 0, b]
    # tmp[5] = P A' P = -P (P A')'
    for b in range(3):
        tmp[5, 0, b] = -(p1 * tmp[3, b, 2] - p2 * tmp[3, b, 1])
        tmp[5, 1, b] = -(p2 * tmp[3, b, 0] - p0 * tmp[3, b, 2])
        tmp[5, 2, b] = -(p0 * tmp[3, b, 1] - p1 * tmp[3, b, 0])
    for a in range(3):
        for b in range(3):
            bb = tmp[1, a, b] + tmp[3, b, a]
            IA[par, a, b] += tmp[0, a, b]
            IA[par, a, 3 + b] += bb
            IA[par, 3 + b, a] += bb
            IA[par, 3 + a, 3 + b] += tmp[2, a, b] + tmp[4, a, b] + tmp[4, b, a] - tmp[5, a, b]


@_inline
def _axis_rotation(c, s, ex, ey, ez, out):
    """Rodrigues: rotation by (cos c, sin s) about the unit axis (ex, ey, ez), into out."""
    t = 1.0 - c
    out[0, 0] = c + t * ex * ex
    out[0, 1] = t * ex * ey - s * ez
    out[0, 2] = t * ex * ez + s * ey
    out[1, 0] = t * ex * ey + s * ez
    out[1, 1] = c + t * ey * ey
    out[1, 2] = t * ey * ez - s * ex
    out[2, 0] = t * ex * ez - s * ey
    out[2, 1] = t * ey * ez + s * ex
    out[2, 2] = c + t * ez * ez


@njit
def aba(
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
):
    """Forward dynamics ``out_a = M(q)^-1 (tau - b(q, v))`` of a compiled model, no allocation.

    Model arguments as `CompiledModel.args`; q (nq,); v, tau, out_a: (nv,); work arrays from
    `make_work`: IA (nj, 6, 6) articulated inertias; pose (nj, 4, 3) joint placements
    ``liMi`` (rotation rows 0-2, translation row 3); wvec (6, nj, 6) = (velocities, bias
    accelerations, bias forces, U = I^A S, accelerations, S); wsc (2, nj) = (D, u);
    tmp (6, 3, 3) scratch.
    """
    nj = parents.shape[0]
    # rows of wvec: 0 velocities, 1 bias accelerations c, 2 bias forces pA, 3 U, 4 a, 5 S
    VEL, CB, PA, UU, ACC, SS = 0, 1, 2, 3, 4, 5
    for k in range(6):
        wvec[VEL, 0, k] = 0.0
        wvec[ACC, 0, k] = -gravity[k]
    vel = wvec[VEL]
    acc = wvec[ACC]
    # ---- pass 1: joint placements, velocities, bias terms (root to leaves)
    for i in range(1, nj):
        iv = idx_v[i]
        qi = q[idx_q[i]]
        ex, ey, ez = axis[i, 0], axis[i, 1], axis[i, 2]
        if jtype[i] != 1:
            # liMi = placement * (Rj, 0): R = Rp Rj (Rodrigues), p = pp; a continuous
            # joint holds (cos, sin) itself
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
                wvec[SS, i, a] = 0.0
                wvec[SS, i, 3 + a] = axis[i, a]
        else:
            # liMi = placement * (I, e q): R = Rp, p = pp + Rp e q
            for a in range(3):
                for b in range(3):
                    pose[i, a, b] = rot[i, a, b]
                pose[i, 3, a] = trans[i, a] + qi * (
                    rot[i, a, 0] * ex + rot[i, a, 1] * ey + rot[i, a, 2] * ez
                )
                wvec[SS, i, a] = axis[i, a]
                wvec[SS, i, 3 + a] = 0.0
        # v_i = X v_parent + S qd ; c_i = v_i x S qd ; pA = v_i x* (I v_i)
        par = parents[i]
        qd = v[iv]
        _motion_inv(pose, i, vel, par, vel, i)
        for a in range(6):
            vel[i, a] += wvec[SS, i, a] * qd
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        wx, wy, wz = vel[i, 3], vel[i, 4], vel[i, 5]
        sx, sy, sz = wvec[SS, i, 0] * qd, wvec[SS, i, 1] * qd, wvec[SS, i, 2] * qd
        tx, ty, tz = wvec[SS, i, 3] * qd, wvec[SS, i, 4] * qd, wvec[SS, i, 5] * qd
        # motion cross (v, w) x (s, t) = (w x s + v x t, w x t)
        wvec[CB, i, 0] = wy * sz - wz * sy + vy * tz - vz * ty
        wvec[CB, i, 1] = wz * sx - wx * sz + vz * tx - vx * tz
        wvec[CB, i, 2] = wx * sy - wy * sx + vx * ty - vy * tx
        wvec[CB, i, 3] = wy * tz - wz * ty
        wvec[CB, i, 4] = wz * tx - wx * tz
        wvec[CB, i, 5] = wx * ty - wy * tx
        # momentum h = I v into wvec[UU, i] (scratch: U is written in pass 2)
        for a in range(6):
            s_ = 0.0
            for b in range(6):
                IA[i, a, b] = inertia6[i, a, b]
                s_ += inertia6[i, a, b] * vel[i, b]
            wvec[UU, i, a] = s_
        fx, fy, fz = wvec[UU, i, 0], wvec[UU, i, 1], wvec[UU, i, 2]
        nx, ny, nz = wvec[UU, i, 3], wvec[UU, i, 4], wvec[UU, i, 5]
        # force cross (v, w) x* (f, n) = (w x f, w x n + v x f)
        wvec[PA, i, 0] = wy * fz - wz * fy
        wvec[PA, i, 1] = wz * fx - wx * fz
        wvec[PA, i, 2] = wx * fy - wy * fx
        wvec[PA, i, 3] = wy * nz - wz * ny + vy * fz - vz * fy
        wvec[PA, i, 4] = wz * nx - wx * nz + vz * fx - vx * fz
        wvec[PA, i, 5] = wx * ny - wy * nx + vx * fy - vy * fx
    # ---- pass 2: articulated inertias and bias forces (leaves to root)
    for i in range(nj - 1, 0, -1):
        d = dof_terms[0, i]
        su = tau[idx_v[i]] - dof_terms[1, i] * v[idx_v[i]]
        for a in range(6):
            s_ = 0.0
            for b in range(6):
                s_ += IA[i, a, b] * wvec[SS, i, b]
            wvec[UU, i, a] = s_
            d += wvec[SS, i, a] * s_
            su -= wvec[SS, i, a] * wvec[PA, i, a]
        wsc[0, i] = d
        wsc[1, i] = su
        par = parents[i]
        if par == 0:
            continue
        # Ia = IA - U U'/D ; pa = pA + Ia c + U u/D (into acc[i], scratch until pass 3)
        invd = 1.0 / d
        for a in range(6):
            for b in range(6):
                IA[i, a, b] -= wvec[UU, i, a] * wvec[UU, i, b] * invd
        for a in range(6):
            s_ = wvec[PA, i, a] + wvec[UU, i, a] * su * invd
            for b in range(6):
                s_ += IA[i, a, b] * wvec[CB, i, b]
            acc[i, a] = s_
        _force_act_add(pose, i, acc, i, wvec[PA], par)
        _inertia_act_add(pose, i, IA, par, tmp)
    # ---- pass 3: accelerations (root to leaves)
    for i in range(1, nj):
        _motion_inv(pose, i, acc, parents[i], acc, i)
        s_u = wsc[1, i]
        for a in range(6):
            acc[i, a] += wvec[CB, i, a]
            s_u -= wvec[UU, i, a] * acc[i, a]
        qdd = s_u / wsc[0, i]
        out_a[idx_v[i]] = qdd
        for a in range(6):
            acc[i, a] += wvec[SS, i, a] * qdd


#: `aba` inlined into the kernels that call it (``ddp_pin._aba_derivatives``): a call between
#: kernels increfs and decrefs each array argument (an atomic operation each), which on a
#: small arm costs as much as the dynamics
_aba_inline = _inline(aba.py_func)


@_inline
def state_difference(jtype, idx_q, idx_v, x0, x1, dx):
    """Write ``x1 (-) x0`` (tangent, 2nv) into dx: a continuous joint's angle difference."""
    nv = dx.shape[0] // 2
    nq = x1.shape[0] - nv
    for j in range(1, jtype.shape[0]):
        iq, iv = idx_q[j], idx_v[j]
        if jtype[j] == CONTINUOUS:
            c, s = x1[iq], x1[iq + 1]
            cb, sb = x0[iq], x0[iq + 1]
            dx[iv] = np.arctan2(cb * s - sb * c, cb * c + sb * s)
        else:
            dx[iv] = x1[iq] - x0[iq]
    for i in range(nv):
        dx[nv + i] = x1[nq + i] - x0[nq + i]


@_inline
def _turn_q(jtype, idx_q, idx_v, q, dq, scale, out):
    """Write q (+) scale dq into out: a continuous joint's (cos, sin) turned by its angle.

    As Pinocchio's SO(2) integrate, the turned pair is renormalised to first order
    (``(3 - |z|^2) / 2``): an unnormalised pair of norm > 1 would make ``pin.difference``
    return 0 for small angles (its log takes a trace above 2 for 0).
    """
    for j in range(1, jtype.shape[0]):
        iq = idx_q[j]
        w = scale * dq[idx_v[j]]
        if jtype[j] == 2:
            c, s_ = q[iq], q[iq + 1]
            cw, sw = np.cos(w), np.sin(w)
            c2 = cw * c - sw * s_
            s2 = sw * c + cw * s_
            r = 0.5 * (3.0 - (c2 * c2 + s2 * s2))
            out[iq] = c2 * r
            out[iq + 1] = s2 * r
        else:
            out[iq] = q[iq] + w


@_inline
def _rk4_stage(st, T, jtype, idx_q, idx_v, q, v, a, qi, vi):
    """RK4 stage ``st`` (0..3) into (qi, vi); returns its time fraction c and weight w.

    From the previous stage's acceleration ``a`` and velocity ``vi``:
    ``q_i = q (+) c T v_(i-1)``, ``v_i = v + c T a_(i-1)``; c = 0, 1/2, 1/2, 1 and weights
    1, 2, 2, 1.
    """
    c = 0.0 if st == 0 else (0.5 if st < 3 else 1.0)
    w = 1.0 if (st == 0 or st == 3) else 2.0
    if st == 0:
        for i in range(q.shape[0]):
            qi[i] = q[i]
        for i in range(v.shape[0]):
            vi[i] = v[i]
    else:
        _turn_q(jtype, idx_q, idx_v, q, vi, c * T, qi)
        for i in range(v.shape[0]):
            vi[i] = v[i] + c * T * a[i]
    return c, w


@njit
def _step(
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
    scheme,
    T,
    x,
    u,
    xn,
    a,
    sv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Write into xn one step of ``scheme`` (0 Euler, 1 semi-implicit, 2 RK4) from (x, u).

    a (nv,) holds the last acceleration on return; sv (4, max(nq, nv)) scratch (RK4).
    """
    nv = u.shape[0]
    nq = x.shape[0] - nv
    q = x[:nq]
    v = x[nq:]
    if scheme != 2:
        aba(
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
            u,
            a,
            IA,
            pose,
            wvec,
            wsc,
            tmp,
        )
        for i in range(nv):
            xn[nq + i] = v[i] + T * a[i]
        _turn_q(jtype, idx_q, idx_v, q, xn[nq:] if scheme == 1 else v, T, xn)
        return
    # RK4, stages q_i = q (+) c_i T v_(i-1), v_i = v + c_i T a_(i-1), torque held
    qi = sv[0, :nq]
    vi = sv[1, :nv]
    vs = sv[2, :nv]
    as_ = sv[3, :nv]
    for i in range(nv):
        vs[i] = 0.0
        as_[i] = 0.0
    for st in range(4):
        c, w = _rk4_stage(st, T, jtype, idx_q, idx_v, q, v, a, qi, vi)
        aba(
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
            qi,
            vi,
            u,
            a,
            IA,
            pose,
            wvec,
            wsc,
            tmp,
        )
        for i in range(nv):
            vs[i] += w * vi[i]
            as_[i] += w * a[i]
    h = T / 6.0
    for i in range(nv):
        xn[nq + i] = v[i] + h * as_[i]
    _turn_q(jtype, idx_q, idx_v, q, vs, h, xn)


@njit
def step(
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
    scheme,
    T,
    x,
    u,
    xn,
    a,
    sv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """Write into xn (nq+nv,) one step of ``scheme`` (0 Euler, 1 semi-implicit, 2 RK4).

    T [s]; a (nv,) receives the (last stage's) acceleration; sv (4, max(nq, nv)) scratch;
    the other work arrays from `make_work`. No allocation.
    """
    _step(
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
        scheme,
        T,
        x,
        u,
        xn,
        a,
        sv,
        IA,
        pose,
        wvec,
        wsc,
        tmp,
    )


@njit
def held_steps(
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
    scheme,
    T,
    xs,
    us,
    substeps,
    out,
    a,
    sv,
    IA,
    pose,
    wvec,
    wsc,
    tmp,
):
    """``out[k]``: ``substeps`` steps of ``scheme`` (each of T [s]) from xs[k] under us[k].

    xs (>= N, nq+nv), us (N, nv), out (N, nq+nv); the work arrays as for `step`. One
    call for a whole path: what `ddp_pin.dynamics.DiscreteModel.local_errors` compares.
    """
    nx = out.shape[1]
    x = np.empty(nx)
    xn = np.empty(nx)
    for k in range(us.shape[0]):
        for i in range(nx):
            x[i] = xs[k, i]
        for _ in range(substeps):
            _step(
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
                scheme,
                T,
                x,
                us[k],
                xn,
                a,
                sv,
                IA,
                pose,
                wvec,
                wsc,
                tmp,
            )
            for i in range(nx):
                x[i] = xn[i]
        for i in range(nx):
            out[k, i] = x[i]


@njit
def rollout(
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
    alpha,
    u_min,
    u_max,
    scheme,
    T,
    R,
    gaps,
    xs_out,
    us_out,
):
    """Forward rollout under the clipped affine law with the integrator ``scheme``.

    As `rollout_euler`, with scheme 0 (explicit Euler), 1 (semi-implicit Euler) or 2 (RK4,
    torque held over the period), and the multiple-shooting gaps of FDDP: with gaps of
    shape (N+1, 2nv), ``x_(k+1) = f(x_k, u_k) (+) (-gaps[k+1])``; shape (0, 2nv): none.
    Returns ``1/2 sum_k u_k' R u_k``.
    """
    N = ubar.shape[0]
    nv = ubar.shape[1]
    nx = x0.shape[0]
    nq = nx - nv
    nj = parents.shape[0]
    IA = np.zeros((nj, 6, 6))
    pose = np.zeros((nj, 4, 3))
    wvec = np.zeros((6, nj, 6))
    wsc = np.zeros((2, nj))
    tmp = np.zeros((6, 3, 3))
    a = np.empty(nv)
    sv = np.zeros((4, max(nq, nv)))
    dx = np.empty(2 * nv)
    for j in range(nx):
        xs_out[0, j] = x0[j]
    cost = 0.0
    for k in range(N):
        x = xs_out[k]
        xb = xbar[k]
        state_difference(jtype, idx_q, idx_v, xb, x, dx)
        for i in range(nv):
            s = ubar[k, i] + alpha * kff[k, i]
            for j in range(2 * nv):
                # a zero gain adds nothing, not 0 x inf: a rollout without feedback that
                # overflows keeps its torques, clip(ubar)
                g = K[k, i, j]
                if g != 0.0:
                    s += g * dx[j]
            us_out[k, i] = min(max(s, u_min[i]), u_max[i])
        u = us_out[k]
        for i in range(nv):
            s = 0.0
            for j in range(nv):
                s += R[i, j] * u[j]
            cost += 0.5 * u[i] * s
        xn = xs_out[k + 1]
        _step(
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
            scheme,
            T,
            x,
            u,
            xn,
            a,
            sv,
            IA,
            pose,
            wvec,
            wsc,
            tmp,
        )
        if gaps.shape[0] > 0:
            # x+ (+) (-gap): sv[0] holds a copy of the configuration part
            for i in range(nq):
                sv[0, i] = xn[i]
            _turn_q(jtype, idx_q, idx_v, sv[0], gaps[k + 1], -1.0, xn)
            for i in range(nv):
                xn[nq + i] -= gaps[k + 1, nv + i]
    return cost


@njit
def rollout_euler(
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
    alpha,
    u_min,
    u_max,
    semi_implicit,
    T,
    R,
    xs_out,
    us_out,
):
    """Forward rollout under the clipped affine law, (semi-implicit) Euler; returns the cost.

    For k = 0..N-1: ``u_k = clip(ubar[k] + alpha kff[k] + K[k] (x_k (-) xbar[k]), u_min,
    u_max)``, ``a = aba(q_k, v_k, u_k)``; explicit: ``q+ = q (+) T v, v+ = v + T a``;
    semi-implicit: ``v+ = v + T a, q+ = q (+) T v+`` (``(+)``, ``(-)``: a continuous joint's
    (cos, sin) turned by the angle, its angle difference). Shapes: x0 (nq+nv,), ubar, kff,
    us_out (N, nv), K (N, nv, 2nv), xbar (N+1 or N, nq+nv), u_min, u_max (nv,), R (nv, nv),
    xs_out (N+1, nq+nv) with xs_out[0] = x0. Returns ``1/2 sum_k u_k' R u_k``. (`rollout`
    with scheme 0 or 1.)
    """
    return rollout(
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
        alpha,
        u_min,
        u_max,
        1 if semi_implicit else 0,
        T,
        R,
        np.zeros((0, 2 * ubar.shape[1])),
        xs_out,
        us_out,
    )
