"""Export: one self-contained page, or a notebook cell, of a scene (no server needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DdpPinError, ViewError
from ..result import check_folder
from .scene import Scene, build_scene
from .tracks import Track


def _as_scene(scene_or_tracks: Scene | Sequence[Track] | Track) -> Scene:
    if isinstance(scene_or_tracks, Scene):
        return scene_or_tracks
    return build_scene(scene_or_tracks)


def export_html(scene_or_tracks: Scene | Sequence[Track] | Track, path: str | Path) -> Path:
    """Write one self-contained page: viewer JavaScript, scene, meshes and animation.

    The page fetches nothing from the network and works from ``file://``.

    Args:
        scene_or_tracks: a `Scene`, or tracks to build one from (`build_scene`).
        path: the ``.html`` file to write (parent folders are created).

    Returns:
        The path written.

    Raises:
        ViewError: ``path`` is a folder or not a ``.html`` file, or lies under a file or
            where nothing can be written (checked before the scene is built).
    """
    path = Path(path)
    where = f"cannot write the page {str(path)!r}"
    if path.is_dir():
        raise ViewError(f"{where}: it is a folder; give a file name such as page.html")
    if path.suffix.lower() not in (".html", ".htm"):
        raise ViewError(f"{where}: give a .html file (a page for a browser), such as page.html")
    try:
        check_folder(path.parent, where)
    except DdpPinError as exc:
        raise ViewError(str(exc)) from None
    scene = _as_scene(scene_or_tracks)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(scene.html(), encoding="utf-8")
    return path


def jupyter_html(scene_or_tracks: Scene | Sequence[Track] | Track, height: int = 480) -> str:
    """HTML that embeds the scene in a notebook cell (an iframe with the page inline).

    Works with no server and on a remote kernel, like meshcat's ``render_static``. A
    `Scene` shown as the last expression of a cell renders the same way.

    Args:
        scene_or_tracks: a `Scene`, or tracks to build one from.
        height: height of the cell's view [px].
    """
    if isinstance(height, bool) or not isinstance(height, (int, np.integer)) or height < 1:
        raise ViewError(
            f"height = {height!r}: give the view's height in pixels, a whole number >= 1"
        )
    page = _as_scene(scene_or_tracks).html()
    srcdoc = page.replace("&", "&amp;").replace('"', "&quot;")
    return (
        f'<div style="height: {int(height)}px; width: 100%; overflow: hidden; resize: both">'
        f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none"></iframe>'
        "</div>"
    )
