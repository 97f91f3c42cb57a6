"""meshcat playback of trajectories: one scene, one animation, exported or served on loopback.

A `Track` is one robot moving along one trajectory (the nominal optimum, or a closed-loop
run under a mis-estimated load). `build_scene` puts every track in one meshcat scene, each
robot under its own node ``/ddp-pin/<label>``, with its tool path as a line, the start and
goal as small spheres, one `meshcat.animation.Animation` holding every robot (a second
``set_animation`` would replace the first) at one frame per sampling period, and the camera
framed on the robots. `export_html` writes the scene as one self-contained page;
`serve` shows it on a meshcat server bound to 127.0.0.1 until Ctrl-C; `jupyter_html` embeds
it in a notebook cell; `play` does one or the other. `closed_loop_tracks` simulates the
regulated robot under the mis-estimated loads (`perturbed_robots`), used by ``ddp-pin play``
is ``ddp-pin play``.

Traps of meshcat 0.3.2 (the newest on PyPI) and Pinocchio's visualiser, and what is done
here instead:

- ``Visualizer()`` needs a server process. For export and notebooks the scene is built on
  an in-process stand-in (`_RecordingWindow`) that runs the server's own command handler,
  so ``static_html()`` works with no process and no socket.
- The server's web port listens on every interface and ``close()`` does not exist. `serve`
  launches its own server process (`MeshcatServer`) with both ports on 127.0.0.1, kills it
  in a ``finally`` (also on SIGTERM and SIGHUP), and the server exits by itself within a
  second when its parent dies (killed with SIGKILL). ``vis.wait()`` is never called.
- Colours on DAE meshes are ignored by Pinocchio's visualiser: meshes are loaded with
  trimesh and sent as triangle meshes with a Phong material of the track's colour.
- The camera methods of Pinocchio's visualiser call unreleased meshcat methods. The orbit
  controls always look at the world origin, so the robots' root node, the grid and the
  axes are shifted by the centre of the robots' bounding box, and the camera is placed
  through the ``/Cameras/default/rotated/<object>`` node's ``position`` property.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
import types
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import DdpPinError, MissingDependencyError
from .robot import Robot, bundled_robots_dir

ROOT = "ddp-pin"
LOOPBACK = "127.0.0.1"

#: colours (r, g, b in [0, 1]) given to the perturbed tracks, in order.
PALETTE = (
    (0.95, 0.45, 0.05),  # orange
    (0.10, 0.45, 0.85),  # blue
    (0.15, 0.65, 0.25),  # green
    (0.70, 0.20, 0.70),  # purple
    (0.85, 0.15, 0.15),  # red
    (0.55, 0.35, 0.15),  # brown
)
#: opacity of the perturbed (ghost) tracks.
GHOST_OPACITY = 0.45
#: colour of the nominal track's tool path when the track keeps the URDF's colours.
NOMINAL_PATH_COLOR = (0.1, 0.1, 0.1)
START_COLOR = (0.1, 0.75, 0.2)
GOAL_COLOR = (0.9, 0.1, 0.1)

#: vertical field of view of meshcat's default camera [deg].
CAMERA_FOV = 75.0
#: the robots' bounding box, seen from the camera, fills this fraction of the view's
#: height (and of its width for a 4:3 view).
CAMERA_FILL = 0.85
CAMERA_ASPECT = 4.0 / 3.0
#: elevation of the camera above the horizontal plane [deg].
CAMERA_ELEVATION = 22.0
#: preferred azimuth of the camera [deg]: front right, on meshcat's default side (+x).
CAMERA_AZIMUTH = -30.0

_MESHCAT_HINT = "install it by `pip install meshcat` (ddp-pin's views need meshcat 0.3.2)"
_TRIMESH_HINT = "install it by `pip install trimesh pycollada` to show mesh geometry"


class ViewError(DdpPinError, ValueError):
    """Tracks that cannot be shown together (shapes, sampling periods, labels)."""


class ServerError(DdpPinError, RuntimeError):
    """The meshcat server did not start, or stopped answering."""


def _meshcat():
    """Import meshcat or raise `MissingDependencyError` with the install hint."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:
        raise MissingDependencyError(f"meshcat is not available ({exc}); {_MESHCAT_HINT}") from None
    return meshcat


def _trimesh():
    try:
        import trimesh
    except ImportError as exc:
        raise MissingDependencyError(f"trimesh is not available ({exc}); {_TRIMESH_HINT}") from None
    return trimesh


# --------------------------------------------------------------------------------------
# Tracks


@dataclasses.dataclass(frozen=True, eq=False)
class Track:
    """One robot moving along one trajectory.

    Attributes:
        label: name of the robot's node in the scene (``/ddp-pin/<label>``), shown in
            meshcat's scene tree; no ``/``.
        robot: the robot (perturbed-load robots share the nominal geometry).
        t: sampling instants [s], shape (K,), uniformly spaced.
        q: configurations, shape (K, nq).
        color: (r, g, b) in [0, 1] for every visual; None keeps the URDF's colours.
        opacity: 1 for the nominal, < 1 for a translucent ghost; in (0, 1].
    """

    label: str
    robot: Robot
    t: np.ndarray
    q: np.ndarray
    color: tuple[float, float, float] | None = None
    opacity: float = 1.0

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float).ravel()
        q = np.atleast_2d(np.asarray(self.q, dtype=float))
        if not self.label or "/" in self.label:
            raise ViewError(f"track label {self.label!r} must be non-empty and have no '/'")
        if q.shape != (t.size, self.robot.nq):
            raise ViewError(
                f"track {self.label!r}: q has shape {q.shape}, expected (K, nq) = "
                f"({t.size}, {self.robot.nq}) for {t.size} instants on {self.robot.name!r}"
            )
        if t.size < 1 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
            raise ViewError(f"track {self.label!r}: t and q must be finite and non-empty")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ViewError(f"track {self.label!r}: t must be increasing")
        if self.color is not None:
            c = tuple(float(x) for x in self.color)
            if len(c) != 3 or not all(0.0 <= x <= 1.0 for x in c):
                raise ViewError(f"track {self.label!r}: color {self.color} is not rgb in [0, 1]")
            object.__setattr__(self, "color", c)
        if not 0.0 < float(self.opacity) <= 1.0:
            raise ViewError(f"track {self.label!r}: opacity {self.opacity} not in (0, 1]")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "opacity", float(self.opacity))

    @property
    def dt(self) -> float | None:
        """Sampling period [s] (None for a single sample)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else None

    def tool_path(self) -> np.ndarray:
        """World positions of the tool frame [m], shape (K, 3)."""
        return np.array([self.robot.tool_position(qk) for qk in self.q])


def _trajectory(obj: Any, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of a result (``.t`` and ``.q``, or ``.x`` whose first nq columns are q)."""
    if hasattr(obj, "t") and (hasattr(obj, "q") or hasattr(obj, "x")):
        q = obj.q if hasattr(obj, "q") else np.asarray(obj.x, float)[:, :nq]
        return np.asarray(obj.t, float), np.asarray(q, float)
    try:
        t, q = obj
    except (TypeError, ValueError):
        raise ViewError(
            f"cannot read a trajectory from {type(obj).__name__}: give an object with .t and "
            ".q or .x (a SolveResult, a ClosedLoopResult) or a (t, q) pair"
        ) from None
    return np.asarray(t, float), np.asarray(q, float)


def make_tracks(
    robot: Robot,
    nominal: Any,
    perturbed: Mapping[str, Any] | None = None,
    *,
    nominal_label: str = "nominal",
    nominal_color: tuple[float, float, float] | None = None,
) -> list[Track]:
    """Tracks for a nominal trajectory and perturbed ones, coloured from `PALETTE`.

    Args:
        robot: the nominal robot (the perturbed ones have the same geometry).
        nominal: the nominal trajectory: an object with ``.t`` [s] (K,) and ``.q`` (K, nq)
            or ``.x`` (K, nq+nv), such as a `SolveResult` or a `ClosedLoopResult`, or a
            pair (t, q).
        perturbed: label -> trajectory (same forms), e.g. ``{"load 6 kg": sim}``; shown
            translucent (`GHOST_OPACITY`) in the colours of `PALETTE`.
        nominal_label: label of the nominal track.
        nominal_color: colour of the nominal robot; default the URDF's colours.

    Returns:
        The nominal track first, then the perturbed ones in the mapping's order.
    """
    t, q = _trajectory(nominal, robot.nq)
    tracks = [Track(nominal_label, robot, t, q, color=nominal_color)]
    for i, (label, traj) in enumerate((perturbed or {}).items()):
        t, q = _trajectory(traj, robot.nq)
        color = PALETTE[i % len(PALETTE)]
        tracks.append(Track(str(label), robot, t, q, color=color, opacity=GHOST_OPACITY))
    return tracks


# --------------------------------------------------------------------------------------
# A meshcat window without a server


class _Replies:
    """Collects what the server's handler would send back on its ZMQ socket."""

    def __init__(self):
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sent.append(data)


class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: runs the server's command handler in-process.

    meshcat 0.3.2 keeps the scene tree, and writes the static page, in its server
    (``ZMQWebSocketBridge.handle_zmq``); calling that handler on this object gives the same
    tree and the same page as a server would, with no process and no socket.
    """

    web_url = "about:blank"

    def __init__(self):
        _meshcat()
        from meshcat.servers.tree import SceneTree

        self._state = types.SimpleNamespace(
            tree=SceneTree(),
            web_url=self.web_url,
            zmq_socket=_Replies(),
            forward_to_websockets=lambda frames: None,
        )

    def _handle(self, frames: list[bytes]) -> bytes:
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        ZMQWebSocketBridge.handle_zmq(self._state, frames)
        return self._state.zmq_socket.sent.pop()

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        frames = [data["type"].encode(), data["path"].encode(), umsgpack.packb(data)]
        reply = self._handle(frames)
        if reply != b"ok":
            raise DdpPinError(f"meshcat refused command {data['type']!r}: {reply.decode()}")

    def get_scene(self) -> str:
        return self._handle([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        pass


def recording_visualizer():
    """A ``meshcat.Visualizer`` that needs no server; ``static_html()`` gives the page."""
    meshcat = _meshcat()
    return meshcat.Visualizer(window=_RecordingWindow())


# --------------------------------------------------------------------------------------
# Geometry


def _rgb_int(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def _material(rgb: Sequence[float], opacity: float, layer: int = 0):
    """Phong material; ``layer`` > 0 draws it just in front of coincident surfaces.

    A ghost that (nearly) coincides with the nominal robot, before their paths diverge,
    would z-fight with it (stripes); a polygon offset pulls it towards the camera by
    ``layer`` times 100 depth units (about 1 to 5 mm at 1.5 to 3 m with meshcat's
    near plane of 1 cm), so it tints the nominal instead.
    """
    mg = _meshcat().geometry
    offset = {}
    if layer:
        offset = dict(polygonOffset=True, polygonOffsetFactor=-1.0,
                      polygonOffsetUnits=-100.0 * layer)
    return mg.MeshPhongMaterial(
        color=_rgb_int(rgb), opacity=opacity, transparent=opacity < 1.0, shininess=30.0,
        **offset,
    )


@functools.lru_cache(maxsize=64)
def _load_mesh(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) uint32 of a mesh file, by trimesh."""
    trimesh = _trimesh()
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds (ValueError, KeyError, ...)
        raise DdpPinError(f"cannot load mesh {path!r} with trimesh: {exc}") from None
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if len(mesh.faces) == 0:
        raise DdpPinError(f"mesh {path!r} has no triangles")
    return np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)


def _primitive_bounds(geom) -> np.ndarray | None:
    """Local axis-aligned box (2, 3) of a coal primitive, or None if unknown."""
    name = type(geom).__name__
    if name == "Box":
        h = np.asarray(geom.halfSide, float)
    elif name in ("Cylinder", "Cone"):
        h = np.array([geom.radius, geom.radius, geom.halfLength])
    elif name == "Capsule":
        h = np.array([geom.radius, geom.radius, geom.halfLength + geom.radius])
    elif name == "Sphere":
        h = np.full(3, geom.radius)
    elif name == "Ellipsoid":
        h = np.asarray(geom.radii, float)
    else:
        return None
    return np.stack([-h, h])


def _visual_object(go: pin.GeometryObject, color, opacity: float, layer: int = 0):
    """(meshcat object or geometry, material, local bounds (2, 3)) of one visual."""
    mg = _meshcat().geometry
    rgb = color if color is not None else tuple(go.meshColor[:3])
    alpha = opacity if color is not None else opacity * float(go.meshColor[3])
    material = _material(rgb, alpha, layer)
    mesh_path = go.meshPath
    bounds = _primitive_bounds(go.geometry)
    if bounds is not None:
        from pinocchio.visualize.meshcat_visualizer import loadPrimitive

        with _quiet_warnings():
            obj = loadPrimitive(go)
        if obj is not None:
            return obj, material, bounds
    if mesh_path and Path(mesh_path).suffix.lower() in (".dae", ".stl", ".obj", ".ply"):
        vertices, faces = _load_mesh(mesh_path)
        vertices = vertices * np.asarray(go.meshScale, np.float32)
        bounds = np.stack([vertices.min(axis=0), vertices.max(axis=0)]).astype(float)
        return mg.TriangularMeshGeometry(vertices, faces), material, bounds
    raise ViewError(
        f"visual {go.name!r} ({type(go.geometry).__name__}, mesh {mesh_path!r}) cannot be shown"
    )


@contextlib.contextmanager
def _quiet_warnings():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box (2, 3)."""
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return bounds[idx, [0, 1, 2]]


# --------------------------------------------------------------------------------------
# The scene


@dataclasses.dataclass(eq=False)
class Scene:
    """A meshcat scene holding every track, its animation and its camera.

    Attributes:
        vis: the ``meshcat.Visualizer`` the scene was built on (a recording one when
            headless).
        animation: the single animation of every robot, one frame per sampling period.
        tracks: the tracks shown.
        dt: sampling period [s]; the animation runs at ``1 / dt`` frames per second.
        n_frames: number of animation frames (the longest track's samples).
        center: world point the view is centred on [m], shape (3,).
        camera: camera position relative to `center`, world axes [m], shape (3,).
        radius: half diagonal of the robots' bounding box over the motion [m].
    """

    vis: Any
    animation: Any
    tracks: tuple[Track, ...]
    dt: float
    n_frames: int
    center: np.ndarray
    camera: np.ndarray
    radius: float

    @property
    def duration(self) -> float:
        """Length of the animation [s]."""
        return (self.n_frames - 1) * self.dt

    def html(self) -> str:
        """The self-contained page (viewer JavaScript, scene, meshes and animation)."""
        return self.vis.static_html()

    def _repr_html_(self) -> str:
        return jupyter_html(self)


def _common_dt(tracks: Sequence[Track], dt: float | None) -> float:
    """The sampling period shared by every track, checked."""
    periods = [tr.dt for tr in tracks if tr.dt is not None]
    if dt is None:
        if not periods:
            raise ViewError("every track has a single sample: give dt, the sampling period [s]")
        dt = periods[0]
    if not dt > 0:
        raise ViewError(f"sampling period dt={dt} s must be > 0")
    for tr in tracks:
        if tr.t.size > 1:
            steps = np.diff(tr.t)
            if not np.allclose(steps, dt, rtol=1e-6, atol=1e-9):
                raise ViewError(
                    f"track {tr.label!r} is sampled at {steps.min():.6g} to {steps.max():.6g} s, "
                    f"not at the scene's period {dt:.6g} s; resample it, one frame per period"
                )
    return float(dt)


def _view_direction(path_extent: np.ndarray) -> np.ndarray:
    """Unit vector from the centre to the camera, `CAMERA_ELEVATION` above the horizon.

    The azimuth, within 90 deg of `CAMERA_AZIMUTH` in steps of 15 deg, shows the tool's
    motion (start to goal, ``path_extent`` [m], shape (3,)) most side-on; a small
    penalty per radian away from `CAMERA_AZIMUTH` breaks ties towards it.
    """
    e = math.radians(CAMERA_ELEVATION)
    size = float(np.linalg.norm(path_extent))
    best, best_score = None, -np.inf
    for offset in np.radians(np.arange(-90.0, 91.0, 15.0)):
        az = math.radians(CAMERA_AZIMUTH) + offset
        v = np.array([math.cos(az) * math.cos(e), math.sin(az) * math.cos(e), math.sin(e)])
        score = np.linalg.norm(np.cross(path_extent, v)) - 0.05 * size * abs(offset)
        if score > best_score + 1e-12:
            best, best_score = v, score
    return best


def _camera_distance(points: np.ndarray, direction: np.ndarray) -> float:
    """Distance from the centre at which every point (N, 3), relative to it, is in view.

    The camera sits at ``d * direction`` and looks at the centre; a point at depth
    ``d - p.v`` and lateral offsets (x, y) is inside when ``|y| <= depth tan(fov/2) fill``
    and ``|x| <= depth tan(fov/2) aspect fill``; the smallest such d over all points.
    """
    forward = -direction
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(CAMERA_FOV) / 2) * CAMERA_FILL
    along = points @ direction
    need_y = along + np.abs(points @ up) / tan_v
    need_x = along + np.abs(points @ right) / (tan_v * CAMERA_ASPECT)
    return float(max(need_y.max(), need_x.max(), along.max() + 0.05))


def build_scene(
    tracks: Sequence[Track] | Track,
    *,
    vis=None,
    dt: float | None = None,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
    play: bool = True,
    repetitions: int = 1,
) -> Scene:
    """Put every track in one meshcat scene with one animation.

    Each robot is drawn from its ``visual_model`` (primitives, and meshes loaded by
    trimesh) under ``/ddp-pin/<label>`` in its track's colour and opacity, with its tool
    path as a line; the start and goal are small spheres (green, red). Visuals fixed to
    the world (the base) are drawn once per URDF: the perturbed robots share them. The animation has
    one frame per sampling period and runs at ``1 / dt`` frames per second, so it plays in
    real time; a track shorter than the longest holds its last pose.

    Args:
        tracks: the tracks (labels must differ), or one track.
        vis: a ``meshcat.Visualizer`` to draw on (e.g. connected to a server); default a
            recording one that needs no server (see `recording_visualizer`).
        dt: sampling period [s]; default that of the tracks (they must share it).
        start: start marker position [m], shape (3,); default the first track's first
            tool position.
        goal: goal marker position [m], shape (3,); default the first track's last tool
            position (the nominal reaches the goal).
        play: start playing when the page opens.
        repetitions: how many times the animation plays (meshcat's loop count).

    Returns:
        The `Scene`.

    Raises:
        ViewError: no track, duplicate labels, or tracks with other sampling periods.
        MissingDependencyError: meshcat (or, for meshes, trimesh) is not installed.
    """
    meshcat = _meshcat()
    mg = meshcat.geometry
    tracks = (tracks,) if isinstance(tracks, Track) else tuple(tracks)
    if not tracks:
        raise ViewError("no track to show")
    labels = [tr.label for tr in tracks]
    if len(set(labels)) != len(labels):
        raise ViewError(f"track labels must differ, got {labels}")
    dt = _common_dt(tracks, dt)
    t0 = min(tr.t[0] for tr in tracks)
    vis = recording_visualizer() if vis is None else vis
    root = vis[f"/{ROOT}"]
    root.delete()

    animation = meshcat.animation.Animation(default_framerate=1.0 / dt)
    corners = []
    paths = []
    n_frames = 1
    drawn_bases = set()
    layer = 0
    for tr in tracks:
        node = root[tr.label]
        model, gmodel = tr.robot.model, tr.robot.visual_model
        data, gdata = model.createData(), pin.GeometryData(gmodel)
        # Perturbed robots share the nominal geometry: their visuals fixed to the world
        # would lie on the nominal's, so they are drawn once.
        base_drawn = tr.robot.urdf_path in drawn_bases
        drawn_bases.add(tr.robot.urdf_path)
        layer += tr.opacity < 1.0
        shapes = []
        for i, go in enumerate(gmodel.geometryObjects):
            if base_drawn and go.parentJoint == 0:
                continue
            obj, material, bounds = _visual_object(go, tr.color, tr.opacity,
                                                   layer if tr.opacity < 1.0 else 0)
            if isinstance(obj, mg.Object):
                node[go.name].set_object(obj)
            else:
                node[go.name].set_object(obj, material)
            shapes.append((i, go.name, go.parentJoint, _box_corners(bounds)))
        frames = np.rint((tr.t - t0) / dt).astype(int)
        n_frames = max(n_frames, int(frames[-1]) + 1)
        for k, qk in zip(frames, tr.q):
            pin.forwardKinematics(model, data, qk)
            pin.updateGeometryPlacements(model, data, gmodel, gdata)
            with animation.at_frame(vis, int(k)) as frame:
                for i, name, parent, local in shapes:
                    T = gdata.oMg[i].homogeneous
                    corners.append(local @ T[:3, :3].T + T[:3, 3])
                    if parent == 0:  # fixed to the world: one transform, not animated
                        if k == frames[0]:
                            node[name].set_transform(T)
                    else:
                        frame[f"/{ROOT}"][tr.label][name].set_transform(T)
        path = tr.tool_path()
        paths.append(path)
        line_rgb = tr.color if tr.color is not None else NOMINAL_PATH_COLOR
        if len(path) > 1:
            node["tool path"].set_object(
                mg.Line(
                    mg.PointsGeometry(path.T.astype(np.float32)),
                    mg.LineBasicMaterial(color=_rgb_int(line_rgb), linewidth=2),
                )
            )

    pts = np.concatenate(corners + paths)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    start = paths[0][0] if start is None else np.asarray(start, float)
    goal = paths[0][-1] if goal is None else np.asarray(goal, float)
    mark = max(0.012 * radius, 0.005)
    for name, where, rgb in (("start", start, START_COLOR), ("goal", goal, GOAL_COLOR)):
        root[name].set_object(mg.Sphere(mark), _material(rgb, 1.0))
        root[name].set_transform(_translation(where))

    # The orbit controls look at the world origin: shift the scene so that its centre is
    # there (grid and axes too, so they stay at the world's z = 0 and origin).
    shift = _translation(-center)
    for name in (f"/{ROOT}", "/Grid", "/Axes"):
        vis[name].set_transform(shift)
    direction = _view_direction(paths[0][-1] - paths[0][0])
    camera = _camera_distance(pts - center, direction) * direction
    # Camera coordinates are three.js's (y up): world (x, y, z) -> (x, z, -y).
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(camera[0]), float(camera[2]), float(-camera[1])]
    )
    vis.set_animation(animation, play=play, repetitions=repetitions)
    return Scene(vis, animation, tracks, dt, n_frames, center, camera, radius)


def _translation(p: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, float)
    return T


def _as_scene(scene_or_tracks: Scene | Sequence[Track] | Track) -> Scene:
    if isinstance(scene_or_tracks, Scene):
        return scene_or_tracks
    return build_scene(scene_or_tracks)


# --------------------------------------------------------------------------------------
# Export and notebooks


def export_html(scene_or_tracks: Scene | Sequence[Track] | Track, path: str | Path) -> Path:
    """Write one self-contained page: viewer JavaScript, scene, meshes and animation.

    The page fetches nothing from the network and works from ``file://``.

    Args:
        scene_or_tracks: a `Scene`, or tracks to build one from (`build_scene`).
        path: the ``.html`` file to write (parent folders are created).

    Returns:
        The path written.
    """
    scene = _as_scene(scene_or_tracks)
    path = Path(path)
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
    page = _as_scene(scene_or_tracks).html()
    srcdoc = page.replace("&", "&amp;").replace('"', "&quot;")
    return (
        f'<div style="height: {int(height)}px; width: 100%; overflow: hidden; resize: both">'
        f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none"></iframe>'
        "</div>"
    )


# --------------------------------------------------------------------------------------
# A meshcat server on loopback


def _loopback_server_main(argv: Sequence[str]) -> None:
    """Entry of the server process: meshcat's server with both ports on 127.0.0.1.

    Args:
        argv: [web port or "", parent pid]. The server stops when the parent dies.
    """
    import tornado.ioloop
    from meshcat.servers import zmqserver

    port = int(argv[0]) if argv[0] else None
    parent = int(argv[1])

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            app.listen = functools.partial(app.listen, address=LOOPBACK)
            return app

    bridge = LoopbackBridge(host=LOOPBACK, port=port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def watch_parent():
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


class _ServerWindow:
    """A ZMQ connection to a running meshcat server (meshcat's ``ViewerWindow``, closable)."""

    def __init__(self, zmq_url: str, web_url: str, timeout: float):
        import zmq

        self.zmq_url, self.web_url = zmq_url, web_url
        self._socket = zmq.Context.instance().socket(zmq.REQ)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        self._socket.connect(zmq_url)

    def send(self, command) -> None:
        import umsgpack
        import zmq

        data = command.lower()
        self._socket.send_multipart(
            [data["type"].encode(), data["path"].encode(), umsgpack.packb(data)]
        )
        try:
            self._socket.recv()
        except zmq.Again:
            raise ServerError(f"meshcat server at {self.zmq_url} did not answer") from None

    def get_scene(self) -> str:
        self._socket.send(b"get_scene")
        return self._socket.recv().decode("utf-8")

    def close(self) -> None:
        self._socket.close(linger=0)


class MeshcatServer:
    """A meshcat server process with its web and ZMQ ports on 127.0.0.1 only.

    Use it as a context manager; on exit (normal, exception, Ctrl-C) the process is killed
    and waited for. The process also exits by itself when this process dies.

    Attributes:
        url: the viewer's web address (``http://127.0.0.1:<port>/static/``).
        zmq_url: the command socket's address.
        process: the server's ``subprocess.Popen`` (None when closed).
    """

    def __init__(self, port: int | None = None, timeout: float = 20.0):
        """Configure; `start` (or ``with``) launches the process.

        Args:
            port: web port; default the first free one from 7000.
            timeout: how long to wait for the server to start or to answer [s].

        Raises:
            ViewError: a port that is not an integer in 1..65535.
        """
        if port is not None and (
            isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535
        ):
            raise ViewError(f"port {port!r} is not a TCP port: give an integer in 1..65535")
        self.port = port
        self.timeout = timeout
        self.url: str | None = None
        self.zmq_url: str | None = None
        self.process: subprocess.Popen | None = None
        self._windows: list[_ServerWindow] = []
        self._stderr = None

    @property
    def pid(self) -> int | None:
        """Process id of the server, None when not running."""
        return self.process.pid if self.process is not None else None

    def start(self) -> MeshcatServer:
        """Launch the server process and wait for its addresses."""
        _meshcat()
        if self.process is not None:
            return self
        code = "import sys; from ddp_pin.view import _loopback_server_main as m; m(sys.argv[1:])"
        args = [sys.executable, "-u", "-c", code, str(self.port or ""), str(os.getpid())]
        self._stderr = tempfile.TemporaryFile()
        env = dict(os.environ)
        here = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [here, env.get("PYTHONPATH")]))
        self.process = subprocess.Popen(
            args,
            bufsize=0,  # unbuffered, so that select() sees every line still unread
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            env=env,
            start_new_session=True,  # Ctrl-C in the terminal reaches us, not it
        )
        try:
            self.zmq_url = self._read_line("zmq_url=")
            self.url = self._read_line("web_url=")
        except BaseException:
            self.close()
            raise
        return self

    def _read_line(self, prefix: str) -> str:
        deadline = time.monotonic() + self.timeout
        out = self.process.stdout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ServerError(f"meshcat server gave no {prefix[:-1]} in {self.timeout} s")
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            line = out.readline().decode("utf-8", "replace").strip()
            if not line and self.process.poll() is not None:
                self._stderr.seek(0)
                err = self._stderr.read().decode("utf-8", "replace").strip().splitlines()
                raise ServerError(
                    f"meshcat server exited with code {self.process.returncode}: "
                    f"{err[-1] if err else 'no message'}"
                    + (f" (is port {self.port} in use?)" if self.port else "")
                )
            if line.startswith(prefix):
                return line[len(prefix):]

    def visualizer(self):
        """A ``meshcat.Visualizer`` talking to this server."""
        meshcat = _meshcat()
        if self.process is None:
            self.start()
        window = _ServerWindow(self.zmq_url, self.url, self.timeout)
        self._windows.append(window)
        return meshcat.Visualizer(window=window)

    def close(self) -> None:
        """Kill the server process and wait for it; safe to call twice."""
        for w in self._windows:
            w.close()
        self._windows.clear()
        proc, self.process = self.process, None
        if proc is not None:
            try:
                if proc.poll() is None:
                    proc.terminate()
                    try:
                        proc.wait(timeout=3)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait(timeout=3)
            finally:
                if proc.stdout is not None:
                    proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def __enter__(self) -> MeshcatServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def serving(
    scene_or_tracks: Sequence[Track] | Track, *, port: int | None = None, **scene_options
) -> Iterator[MeshcatServer]:
    """Context manager: a loopback meshcat server showing the tracks; killed on exit.

    Args:
        scene_or_tracks: the tracks (built on the server with `build_scene`).
        port: web port; default the first free one from 7000.
        **scene_options: passed to `build_scene`.

    Yields:
        The running `MeshcatServer` (``.url`` is the viewer's address).
    """
    with MeshcatServer(port=port) as server:
        build_scene(scene_or_tracks, vis=server.visualizer(), **scene_options)
        yield server


@contextlib.contextmanager
def _signals_raise_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP raise KeyboardInterrupt here, so ``finally`` blocks run."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    sigs = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {s: signal.signal(s, interrupt) for s in sigs}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def serve(
    tracks: Sequence[Track] | Track,
    *,
    port: int | None = None,
    file=None,
    **scene_options,
) -> None:
    """Show the tracks on a meshcat server on 127.0.0.1 until Ctrl-C or SIGTERM.

    Prints the viewer's URL, then blocks; on Ctrl-C (KeyboardInterrupt), SIGTERM or SIGHUP
    the server process is killed and waited for: no process is left behind.

    Args:
        tracks: the tracks to show.
        port: web port; default the first free one from 7000.
        file: where to print the URL; default stdout.
        **scene_options: passed to `build_scene`.
    """
    file = sys.stdout if file is None else file
    with _signals_raise_interrupt():
        try:
            with serving(tracks, port=port, **scene_options) as server:
                print(f"meshcat viewer: {server.url}  (Ctrl-C to stop)", file=file, flush=True)
                while server.process.poll() is None:
                    time.sleep(0.2)
                raise ServerError(f"meshcat server stopped (exit code {server.process.returncode})")
        except KeyboardInterrupt:
            print("meshcat server stopped", file=file, flush=True)


# --------------------------------------------------------------------------------------
# The CLI's entry


def play(
    source: Any,
    *,
    robot: Robot | None = None,
    perturbed: Mapping[str, Any] | None = None,
    html: str | Path | None = None,
    port: int | None = None,
    file=None,
) -> Path | None:
    """Show a trajectory (and perturbed ones): write a page, or serve until Ctrl-C.

    This is what ``ddp-pin play`` calls.

    Args:
        source: tracks (a `Track` or a sequence of them), or a nominal trajectory: a
            `SolveResult` (its problem's robot is used), or an object with ``.t`` and
            ``.q`` or a (t, q) pair, which then needs `robot`.
        robot: the robot of a nominal trajectory; for a `SolveResult` leave it out (one
            that is not the result's robot is refused).
        perturbed: label -> trajectory of perturbed runs, with a nominal trajectory (see
            `make_tracks`).
        html: write a self-contained page here and return its path; default serve.
        port: web port of the server (without `html`).
        file: where `serve` prints the URL; default stdout.

    Returns:
        The page's path with `html`, else None once the server is stopped.
    """
    if isinstance(source, Track):
        tracks = [source]
    elif isinstance(source, Sequence) and source and all(isinstance(s, Track) for s in source):
        tracks = list(source)
    else:
        own = getattr(getattr(source, "problem", None), "robot", None)
        if isinstance(own, Robot):
            if robot is not None and robot is not own and robot.fingerprint() != own.fingerprint():
                raise ViewError(
                    f"play(result, robot=...): the result was solved on {own.name!r} "
                    f"({own.urdf_path}), another model than robot {robot.name!r}; leave robot "
                    "out"
                )
            robot = own
        if robot is None:
            raise ViewError("play(trajectory) needs robot=: the robot the trajectory is for")
        tracks = make_tracks(robot, source, perturbed)
    if html is not None:
        return export_html(tracks, html)
    serve(tracks, port=port, file=file)
    return None


# --------------------------------------------------------------------------------------
# Closed-loop runs under mis-estimated loads, and the CLI


#: the paper's loads on the bundled arms: last body plus load [kg], against a nominal 4.
CARTESIAN_LOADS = (2.0, 6.0)
#: default payloads added at the tool of any other robot [kg]; the controller assumes none.
#: Only added mass: removing 1 kg is impossible on many tools (UR5's last body: 0.19 kg).
PAYLOADS = (1.0, 2.0)


def perturbed_robots(robot: Robot, loads: Sequence[float] | None = None) -> dict[str, Robot]:
    """The mis-estimated robots of the playback: label -> robot.

    On the bundled arms (``cartesian``, ``ma23``: the paper's tests) the body of the last
    joint, with its load, weighs ``loads`` kg (default 2 and 6 against the nominal 4), as
    in ``ddp-pin reproduce``. On any other robot a payload of ``loads`` kg is added at the
    tool (default +1 and +2 kg; a negative one removes mass, as long as the tool's body
    keeps some).
    """
    if robot.name in ("cartesian", "ma23") and robot.urdf_path.parent == bundled_robots_dir():
        joint = robot.joint_names[-1]
        loads = CARTESIAN_LOADS if loads is None else loads
        return {f"load {m:g} kg": robot.with_body_mass(joint, float(m)) for m in loads}
    loads = PAYLOADS if loads is None else loads
    return {f"payload {m:+g} kg": robot.with_payload(float(m)) for m in loads}


def closed_loop_tracks(
    result,
    loads: Sequence[float] | None = None,
    *args,
    settle_time: float = 0.5,
) -> list[Track]:
    """Tracks of the optimum and of the regulated robots under mis-estimated loads.

    The PD regulator of the solved transfer (`ddp_pin.regulator.design_regulator`, its
    defaults) drives each robot of `perturbed_robots` (`simulate_closed_loop`, RK4) through
    the transfer and ``settle_time`` of hold; the nominal optimum then holds its goal.

    Args:
        result: the `SolveResult` (its ``problem`` gives the robot). The old call
            ``closed_loop_tracks(problem, result, loads)`` still works; that problem must
            be the result's own.
        loads: see `perturbed_robots`.
        *args: the loads, in the old call.
        settle_time: hold time after the transfer [s].
    """
    import warnings

    from .regulator import design_regulator
    from .result import SolveResult
    from .simulate import simulate_closed_loop

    given = None
    if not isinstance(result, SolveResult) and isinstance(loads, SolveResult):
        given, result, loads = result, loads, (args[0] if args else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an unstable hold shows in the view
        regulator = design_regulator(result, given)
    problem = result.problem
    runs = {
        label: simulate_closed_loop(regulator, real, settle_time=settle_time)
        for label, real in perturbed_robots(problem.robot, loads).items()
    }
    return make_tracks(problem.robot, result, runs)


__all__ = [
    "GHOST_OPACITY",
    "PALETTE",
    "MeshcatServer",
    "Scene",
    "ServerError",
    "Track",
    "ViewError",
    "CARTESIAN_LOADS",
    "PAYLOADS",
    "build_scene",
    "closed_loop_tracks",
    "export_html",
    "jupyter_html",
    "make_tracks",
    "perturbed_robots",
    "play",
    "recording_visualizer",
    "serve",
    "serving",
]
