"""Property-based test (issue 11, fuzzing): random URDF trees and random transfers.

Random trees of 1 to 3 joints (revolute, continuous, prismatic, sometimes fixed) with
random masses, inertias, axes and limits, valid or not; random q0, q_end, durations and
torque bounds, including NaN, inf, wrong sizes, strings and extreme scales. The properties:

- nothing raises but a `DdpPinError` (a bad input is refused with a message);
- the default method never returns a torque outside the bounds, and no converged result
  (either method) is outside them by more than `ddp_pin.result.BOUND_RTOL`;
- every converged result, re-simulated by the independent rollout below (``pin.aba``
  and ``pin.integrate`` written out, not `ddp_pin.dynamics`), reaches x_end to its
  tolerance (default method).

The suite runs the ``ci`` profile: 300 derandomised examples (reproducible), about 15 s.
By hand, more and random examples::

    DDP_PIN_FUZZ=long .venv/bin/python -m pytest tests/test_fuzz.py   # 2000 examples
    DDP_PIN_FUZZ=long DDP_PIN_FUZZ_EXAMPLES=20000 .venv/bin/python -m pytest tests/test_fuzz.py
"""

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from ddp_pin import DdpPinError, load_robot, make_problem, solve
from ddp_pin.result import BOUND_RTOL

PROFILES = {
    "ci": settings(
        max_examples=300,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    ),
    "long": settings(
        max_examples=int(os.environ.get("DDP_PIN_FUZZ_EXAMPLES", "2000")),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    ),
}
PROFILE = PROFILES[os.environ.get("DDP_PIN_FUZZ", "ci")]

#: the solver's default terminal tolerance (SolverOptions.terminal_tol) on its own rollout;
#: the independent rollout repeats the same floating-point operations in another order
#: (pin.aba, no compiled kernel), so it may differ by rounding grown over N <= 30 steps:
#: 1e-6 leaves three orders of magnitude for that and still catches a wrong model or a
#: wrong integrator, which miss by the move itself (>= 1e-3 here).
ROLLOUT_TOL = 1e-6

# ------------------------------------------------------------------ strategies
finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
weird_float = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e300, 1e-300])
bad_number = st.sampled_from(["nan", "inf", "-1", "0", "1e400", "abc", ""])

#: what a drawn URDF or problem gets wrong: None (nothing) half of the time
URDF_FAULTS = [None] * 10 + ["mass", "inertia", "triangle", "axis", "limits"]
PROBLEM_FAULTS = [None] * 10 + ["q0", "q_end", "duration", "u_min", "u_max", "scale"]


def inertia_attrs(draw, fault: str | None) -> str:
    """A box's moments, or a negative, non-numeric or triangle-violating inertia."""
    a, b, c = (draw(st.floats(0.01, 1.0)) for _ in range(3))
    m = draw(st.floats(0.1, 10.0))
    values = [
        f"{m / 12 * (b * b + c * c):.9g}",
        f"{m / 12 * (a * a + c * c):.9g}",
        f"{m / 12 * (a * a + b * b):.9g}",
        "0",
        "0",
        "0",
    ]
    if fault == "inertia":
        values[draw(st.integers(0, 5))] = draw(bad_number)
    elif fault == "triangle":
        values[:3] = ["1", "0.1", "0.1"]
    keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
    return " ".join(f'{k}="{v}"' for k, v in zip(keys, values))


def axis_text(draw, fault: str | None) -> str:
    if fault == "axis":
        return draw(st.sampled_from(["0 0 0", "nan 0 1", "1 0", "inf 0 0", "1e-300 0 0"]))
    v = draw(st.sampled_from([(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, -1), None]))
    if v is None:  # an unaligned axis
        v = (draw(st.floats(0.1, 1)), draw(st.floats(-1, 1)), draw(st.floats(-1, 1)))
    return " ".join(f"{x:.6g}" for x in v)


@st.composite
def urdf(draw) -> str:
    """A URDF text: a random tree of 1 to 3 joints, with at most one fault."""
    n = draw(st.integers(1, 3))
    fault = draw(st.sampled_from(URDF_FAULTS))
    where = draw(st.integers(1, n))  # the joint or link at fault
    links = ['<link name="base"/>']
    joints = []
    for i in range(1, n + 1):
        f = fault if i == where else None
        mass = draw(bad_number) if f == "mass" else f"{draw(st.floats(0.1, 10.0)):.6g}"
        lever = " ".join(f"{draw(st.floats(-0.3, 0.3)):.4g}" for _ in range(3))
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{lever}"/><mass value="{mass}"/>'
            f"<inertia {inertia_attrs(draw, f)}/></inertial></link>"
        )
        kinds = ["revolute", "revolute", "prismatic", "continuous"] + ["fixed"] * (i > 1)
        kind = draw(st.sampled_from(kinds))
        parent = "base" if i == 1 else f"l{draw(st.integers(max(1, i - 2), i - 1))}"
        origin = " ".join(f"{draw(st.floats(-0.5, 0.5)):.4g}" for _ in range(3))
        lo, hi = draw(st.floats(-3.0, -0.1)), draw(st.floats(0.1, 3.0))
        if f == "limits":
            lo, hi = hi, lo  # lower > upper
        effort = draw(st.sampled_from([10.0, 100.0, 1000.0] * 3 + [0.0]))
        limit = (
            ""
            if kind == "fixed"
            else f'<limit lower="{lo:.4g}" upper="{hi:.4g}" effort="{effort:g}" velocity="10"/>'
        )
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{origin}"/><axis xyz="{axis_text(draw, f)}"/>{limit}</joint>'
        )
    return '<?xml version="1.0"?>\n<robot name="fuzz">' + "".join(links + joints) + "</robot>"


def configuration(draw, robot, lo_hi, broken: bool):
    """One value per joint inside the limits, or (broken) something invalid."""
    if broken:
        return draw(
            st.sampled_from(
                [
                    None,
                    "0.1",
                    [0.0] * (robot.nv + 1),
                    [math.nan] * robot.nv,
                    [math.inf] * robot.nv,
                    [1e300] * robot.nv,
                ]
            )
        )
    q = []
    lower, upper = lo_hi
    for i in range(robot.nv):
        a, b = lower[i], upper[i]
        if not (np.isfinite(a) and np.isfinite(b) and a < b):
            a, b = -math.pi, math.pi
        q.append(draw(st.floats(a, b)))
    return q


def bound(draw, broken: bool):
    """A torque bound: a scalar or one per joint; (broken) NaN, inf, a wrong size."""
    if broken:
        return draw(st.one_of(weird_float, st.just([1.0, 2.0, 3.0, 4.0]), st.just("big")))
    return draw(st.one_of(st.none(), st.sampled_from([1.0, 10.0, 100.0, 1000.0, 1e6])))


def angle_limits(robot):
    """Lower and upper limit per degree of freedom (NaN for continuous joints)."""
    m = robot.model
    lo, hi = np.full(robot.nv, np.nan), np.full(robot.nv, np.nan)
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.nq == 1:
            lo[j.idx_v], hi[j.idx_v] = m.lowerPositionLimit[j.idx_q], m.upperPositionLimit[j.idx_q]
    return lo, hi


# ------------------------------------------------------------ independent rollout
def rollout(model: pin.Model, x0: np.ndarray, us: np.ndarray, dt: float, integrator: str):
    """x_N of the torques us (N, nv) by pin.aba and pin.integrate, written out."""
    data = model.createData()
    nq = model.nq
    q, v = x0[:nq].copy(), x0[nq:].copy()

    def acc(q, v, u):
        return pin.aba(model, data, q, v, u).copy()

    for u in us:
        if integrator == "euler":
            a = acc(q, v, u)
            q, v = pin.integrate(model, q, dt * v), v + dt * a
        elif integrator == "semi-implicit":
            v = v + dt * acc(q, v, u)
            q = pin.integrate(model, q, dt * v)
        else:  # classical RK4 on the manifold
            k1v, k1a = v, acc(q, v, u)
            q2, v2 = pin.integrate(model, q, 0.5 * dt * k1v), v + 0.5 * dt * k1a
            k2v, k2a = v2, acc(q2, v2, u)
            q3, v3 = pin.integrate(model, q, 0.5 * dt * k2v), v + 0.5 * dt * k2a
            k3v, k3a = v3, acc(q3, v3, u)
            q4, v4 = pin.integrate(model, q, dt * k3v), v + dt * k3a
            k4v, k4a = v4, acc(q4, v4, u)
            q = pin.integrate(model, q, dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))
            v = v + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
    return q, v


# ------------------------------------------------------------------ the property
@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory(prefix="ddp_pin_fuzz_") as d:
        yield Path(d)


@PROFILE
@given(data=st.data())
def test_random_robots_and_transfers(workdir, data):
    draw = data.draw
    text = draw(urdf(), label="urdf")
    path = workdir / "fuzz.urdf"
    path.write_text(text)
    try:
        robot = load_robot(path)
    except DdpPinError as exc:
        event(f"robot refused: {str(exc).split(': ', 1)[-1][:40]}")
        return  # refused with a message: the property holds
    fault = draw(st.sampled_from(PROBLEM_FAULTS), label="fault")
    lo_hi = angle_limits(robot)
    q0 = configuration(draw, robot, lo_hi, fault == "q0")
    q_end = configuration(draw, robot, lo_hi, fault == "q_end")
    if fault is None and draw(st.booleans()):  # a short move: more solves converge
        q_end = [a + 0.2 * (b - a) for a, b in zip(q0, q_end)]
    dt = draw(st.sampled_from([0.01, 0.02, 0.05]))
    duration = draw(st.integers(1, 30)) * dt
    if fault == "duration":
        duration = draw(
            st.one_of(
                weird_float,
                st.just("0.4"),
                st.floats(1e-6, 1.0),
                st.just(np.array([duration])),
                st.just(1e12),
            )
        )
    u_max = bound(draw, fault == "u_max")
    u_min = bound(draw, fault == "u_min")
    if isinstance(u_min, float):
        u_min = -u_min
    if fault == "scale":  # extreme scales: micro-newtons to mega-newtons, tiny moves
        u_max = draw(st.sampled_from([1e-6, 1e-3, 1e6, 1e9]))
        u_min = -u_max
        q_end = [q + draw(st.sampled_from([1e-9, 1e-6, 0.0])) for q in q0]
    integrator = draw(st.sampled_from(["euler", "semi-implicit", "rk4"]))
    method = draw(st.sampled_from(["default", "default", "paper"]))
    try:
        problem = make_problem(
            robot,
            q0,
            q_end,
            duration,
            dt=dt,
            u_min=u_min,
            u_max=u_max,
            integrator=integrator,
            position_limits=draw(st.booleans()),
        )
        res = solve(problem, method=method, max_iter=60)
    except DdpPinError as exc:
        event(f"problem refused: {str(exc)[:30]}")
        return
    event(f"{method}: {res.status.value}")
    scale = max(1.0, float(np.max(np.abs(np.concatenate([problem.u_min, problem.u_max])))))
    if method == "default" and np.all(np.isfinite(res.u)):
        assert res.bound_violation <= 1e-9 * scale, res.message
    if not res.converged:
        return
    assert res.bound_violation <= BOUND_RTOL * scale, res.message
    if method == "default":
        q, v = rollout(robot.model, problem.x0, res.u, problem.dt, problem.integrator)
        miss = np.concatenate([pin.difference(robot.model, problem.q_end, q), v - problem.v_end])
        size = 1.0 + float(np.abs(pin.difference(robot.model, problem.q0, problem.q_end)).max())
        assert np.abs(miss).max() <= ROLLOUT_TOL * size, (res.message, miss)
