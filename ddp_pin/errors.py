"""Exceptions of ddp-pin: one root, a few specific kinds that also inherit the built-in."""

from __future__ import annotations


class DdpPinError(Exception):
    """Root of every error ddp-pin raises on purpose."""


class RobotError(DdpPinError, ValueError):
    """A robot description that cannot be used: missing file, bad URDF, bad joint list."""


class ProblemError(DdpPinError, ValueError):
    """A transfer problem whose data are inconsistent (sizes, limits, durations)."""


class MissingDependencyError(DdpPinError, ImportError):
    """An optional package is needed for this feature; the message says what to install."""


class SimulationError(DdpPinError, RuntimeError):
    """A closed-loop simulation that cannot go on (the integrator failed, the state diverged)."""


class ViewError(DdpPinError, ValueError):
    """Tracks that cannot be shown together (shapes, sampling periods, labels)."""


class ServerError(DdpPinError, RuntimeError):
    """The meshcat server did not start, or stopped answering."""


class SpecError(ProblemError):
    """A sweep spec that cannot be run; the message names the block, the key and the value."""
