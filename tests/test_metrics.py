"""ddp_pin.metrics: the measures of the reproduction, on trajectories with known values."""

import types

import numpy as np
import pytest

from ddp_pin.metrics import monotone_decreasing, position_miss, smoothness, torque_step


def _traj(t, q, u=None):
    return types.SimpleNamespace(t=t, q=q, u=u)


def test_smoothness_of_identical_and_shifted_trajectories():
    t = np.linspace(0.0, 0.4, 41)
    q = np.column_stack([0.1 + t, 0.1 + t, 0.1 + t])
    a, b = _traj(t, q), _traj(t[::4], q[::4] + 0.004)
    assert smoothness(a, a, 2, 0.4) == 0.0
    assert smoothness(a, b, 2, 0.4) == pytest.approx(0.01)  # 4 mm of 0.4 m


@pytest.mark.parametrize(
    "u, step",
    [
        ([0.0, 1.0, 2.0, 3.0, 4.0], 0.25),  # a ramp: each step a quarter of the range
        ([0.0, 0.0, 4.0, 4.0], 1.0),  # one jump over the whole range
        ([2.0, 2.0], 0.0),  # constant: no range
    ],
)
def test_torque_step_is_the_largest_jump_over_the_range(u, step):
    res = _traj(None, None, np.column_stack([u, u]))
    assert torque_step(res, 1) == pytest.approx(step)


def test_position_miss_and_monotone_decreasing():
    problem = types.SimpleNamespace(q_end=np.array([0.5, 0.5]))
    res = _traj(None, np.array([[0.1, 0.1], [0.49, 0.53]]))
    assert position_miss(problem, res) == pytest.approx(0.03)
    assert monotone_decreasing([3.0, 2.0, 2.0, 1.0]) and not monotone_decreasing([1.0, 2.0])
