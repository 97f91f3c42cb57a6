"""Shared fixtures: robots are loaded once per session (loading UR5 meshes costs ~0.1 s)."""

import pytest

from ddp_pin import load_robot


@pytest.fixture(scope="session")
def cartesian():
    return load_robot("cartesian")


@pytest.fixture(scope="session")
def ma23():
    return load_robot("ma23")


@pytest.fixture(scope="session")
def ur5():
    return load_robot("ur5")
