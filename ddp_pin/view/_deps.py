"""The optional imports of the views, with what to install when they are missing."""

from __future__ import annotations

from ..errors import MissingDependencyError

MESHCAT_HINT = "install it by `pip install meshcat` (ddp-pin's views need meshcat 0.3.2)"
TRIMESH_HINT = "install it by `pip install trimesh pycollada` to show mesh geometry"


def import_meshcat():
    """Import meshcat (with its animation and geometry modules), or raise with the hint.

    Raises:
        MissingDependencyError: meshcat is not installed.
    """
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:
        raise MissingDependencyError(f"meshcat is not available ({exc}); {MESHCAT_HINT}") from None
    return meshcat


def import_trimesh():
    """Import trimesh, or raise `MissingDependencyError` with the hint."""
    try:
        import trimesh
    except ImportError as exc:
        raise MissingDependencyError(f"trimesh is not available ({exc}); {TRIMESH_HINT}") from None
    return trimesh
