"""The meshcat scene: geometry, materials, camera, and one animation of every track.

`build_scene` puts every track in one meshcat scene, each robot under its own node
``/ddp-pin/<label>``, with its tool path as a line, the start and goal as small spheres,
one `meshcat.animation.Animation` holding every robot (a second ``set_animation`` would
replace the first) at one frame per sampling period, and the camera framed on the robots.

Traps of meshcat 0.3.2 and Pinocchio's visualiser, and what is done here instead:

- Colours on DAE meshes are ignored by Pinocchio's visualiser: meshes are loaded with
  trimesh and sent as triangle meshes with a Phong material of the track's colour.
- A robot with no visual geometry on its moving links (no ``<visual>``, or meshes not
  found) would animate nothing: it is drawn as a stick figure of its joint frames
  (`stick_figure`), with a warning.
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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import DdpPinError
from ._deps import import_meshcat, import_trimesh
from .recording import recording_visualizer
from .tracks import Track, ViewError

#: name of the scene's root node.
ROOT = "ddp-pin"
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
    mg = import_meshcat().geometry
    offset = {}
    if layer:
        offset = dict(
            polygonOffset=True, polygonOffsetFactor=-1.0, polygonOffsetUnits=-100.0 * layer
        )
    return mg.MeshPhongMaterial(
        color=_rgb_int(rgb),
        opacity=opacity,
        transparent=opacity < 1.0,
        shininess=30.0,
        **offset,
    )


@functools.lru_cache(maxsize=64)
def _load_mesh(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) uint32 of a mesh file, by trimesh."""
    trimesh = import_trimesh()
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
    mg = import_meshcat().geometry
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


#: colours of the stick figure (r, g, b, a): links, and the joints' spheres.
STICK_LINK_COLOR = (0.55, 0.57, 0.62, 1.0)
STICK_JOINT_COLOR = (0.2, 0.22, 0.28, 1.0)


def _stick_segments(model: pin.Model) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The stick figure's segments (parent joint, start, end), in the joint's frame [m].

    One from each joint's origin to each child joint's origin, and one from each body to
    each body fixed to it (a fixed end-effector link): the arm as its frames draw it.
    """
    segments: list[tuple[int, np.ndarray, np.ndarray]] = []
    for jid in range(1, model.njoints):
        segments.append(
            (model.parents[jid], np.zeros(3), np.array(model.jointPlacements[jid].translation))
        )
    frames = model.frames
    for f in frames:
        if f.type != pin.FrameType.BODY:
            continue
        p = frames[f.parentFrame]
        while p.type != pin.FrameType.BODY and p.parentJoint == f.parentJoint and p.parentFrame:
            p = frames[p.parentFrame]
        start = p.placement.translation if p.parentJoint == f.parentJoint else np.zeros(3)
        segments.append((f.parentJoint, np.array(start), np.array(f.placement.translation)))
    out, seen = [], set()
    for jid, a, b in segments:
        key = (jid, *np.round(a, 9), *np.round(b, 9))
        if np.linalg.norm(b - a) > 1e-9 and key not in seen:
            seen.add(key)
            out.append((jid, a, b))
    return out


def stick_figure(model: pin.Model) -> pin.GeometryModel:
    """A stick figure of a model's frames: a cylinder per segment, a sphere per joint.

    The segments are those of `_stick_segments`; their radius is 2 % of the longest (1 mm
    at least), the joints' spheres twice that. Used for a robot with no visual geometry.
    """
    coal = pin.coal  # Pinocchio's collision library (its shapes: Cylinder, Sphere)
    segments = _stick_segments(model)
    longest = max((float(np.linalg.norm(b - a)) for _, a, b in segments), default=0.1)
    radius = max(0.02 * longest, 1e-3)
    gmodel = pin.GeometryModel()
    z = np.array([0.0, 0.0, 1.0])
    for k, (jid, a, b) in enumerate(segments):
        d = b - a
        length = float(np.linalg.norm(d))
        rotation = pin.Quaternion.FromTwoVectors(z, d / length).matrix()
        go = pin.GeometryObject(
            f"stick link {k}", jid, pin.SE3(rotation, 0.5 * (a + b)), coal.Cylinder(radius, length)
        )
        go.meshColor = np.array(STICK_LINK_COLOR)
        gmodel.addGeometryObject(go)
    for jid in range(1, model.njoints):
        name = model.names[jid].replace("/", "_")
        go = pin.GeometryObject(
            f"stick joint {name}", jid, pin.SE3.Identity(), coal.Sphere(2.0 * radius)
        )
        go.meshColor = np.array(STICK_JOINT_COLOR)
        gmodel.addGeometryObject(go)
    return gmodel


def _shown_geometry(robot, warn: bool) -> pin.GeometryModel:
    """The robot's visuals, or with a stick figure when none moves (see `stick_figure`)."""
    visual = robot.visual_model
    if any(go.parentJoint != 0 for go in visual.geometryObjects):
        return visual
    if warn:
        import warnings

        warnings.warn(
            f"the robot {robot.name!r} has no visual geometry on its moving links (no "
            f"<visual> in {robot.urdf_path.name}, or its meshes were not found): the "
            "playback draws a stick figure of its joint frames instead",
            stacklevel=3,
        )
    gmodel = pin.GeometryModel()
    for go in visual.geometryObjects:  # the base's visuals, if any
        gmodel.addGeometryObject(go)
    for go in stick_figure(robot.model).geometryObjects:
        gmodel.addGeometryObject(go)
    return gmodel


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
        from .export import jupyter_html  # export builds on this module

        return jupyter_html(self)


def _common_dt(tracks: Sequence[Track], dt: float | None) -> float:
    """The sampling period shared by every track, checked."""
    periods = [tr.dt for tr in tracks if tr.dt is not None]
    if dt is None:
        if not periods:
            raise ViewError("every track has a single sample: give dt, the sampling period [s]")
        dt = periods[0]
    if not isinstance(dt, (int, float, np.integer, np.floating)) or not 0 < dt < np.inf:
        raise ViewError(f"sampling period dt={dt!r} s must be a number > 0")
    t0 = min(tr.t[0] for tr in tracks)
    for tr in tracks:
        if tr.t.size > 1:
            steps = np.diff(tr.t)
            if not np.allclose(steps, dt, rtol=1e-6, atol=1e-9):
                raise ViewError(
                    f"track {tr.label!r} is sampled at {steps.min():.6g} to {steps.max():.6g} s, "
                    f"not at the scene's period {dt:.6g} s; resample it, one frame per period"
                )
        frames = (tr.t[0] - t0) / dt
        if abs(frames - round(frames)) > 1e-6:
            raise ViewError(
                f"track {tr.label!r} starts at t = {tr.t[0]:.6g} s, between two frames of the "
                f"scene (t = {t0:.6g} + k {dt:.6g} s); shift it to a frame"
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
    assert best is not None  # the first direction has a finite score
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
    trimesh; a stick figure of its frames, with a warning, when no visual moves: see
    `stick_figure`) under ``/ddp-pin/<label>`` in its track's colour and opacity, with its tool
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
        ViewError: no track, duplicate labels, tracks with other sampling periods or off
            the scene's frames, a start or goal that is not a finite (3,) position, or
            ``repetitions`` below 1.
        MissingDependencyError: meshcat (or, for meshes, trimesh) is not installed.
    """
    meshcat = import_meshcat()
    mg = meshcat.geometry
    tracks = (tracks,) if isinstance(tracks, Track) else tuple(tracks)
    if not tracks:
        raise ViewError("no track to show")
    labels = [tr.label for tr in tracks]
    if len(set(labels)) != len(labels):
        raise ViewError(f"track labels must differ, got {labels}")
    dt = _common_dt(tracks, dt)
    t0 = min(tr.t[0] for tr in tracks)
    start_p, goal_p = _marker(start, "start"), _marker(goal, "goal")
    if isinstance(repetitions, bool) or not isinstance(repetitions, (int, np.integer)):
        raise ViewError(f"repetitions={repetitions!r}: give a whole number of plays >= 1")
    if repetitions < 1:
        raise ViewError(f"repetitions={repetitions}: give a whole number of plays >= 1")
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
        # Perturbed robots share the nominal geometry: their visuals fixed to the world
        # would lie on the nominal's, so they are drawn once.
        base_drawn = tr.robot.urdf_path in drawn_bases
        drawn_bases.add(tr.robot.urdf_path)
        model, gmodel = tr.robot.model, _shown_geometry(tr.robot, warn=not base_drawn)
        data, gdata = model.createData(), pin.GeometryData(gmodel)
        layer += tr.opacity < 1.0
        shapes = []
        for i, go in enumerate(gmodel.geometryObjects):
            if base_drawn and go.parentJoint == 0:
                continue
            obj, material, bounds = _visual_object(
                go, tr.color, tr.opacity, layer if tr.opacity < 1.0 else 0
            )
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
    start_at = paths[0][0] if start_p is None else start_p
    goal_at = paths[0][-1] if goal_p is None else goal_p
    mark = max(0.012 * radius, 0.005)
    for name, where, rgb in (("start", start_at, START_COLOR), ("goal", goal_at, GOAL_COLOR)):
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


def _marker(p: Sequence[float] | None, name: str) -> np.ndarray | None:
    """A marker position [m], shape (3,), checked finite; None stays None."""
    if p is None:
        return None
    try:
        a = np.asarray(p, float)
    except (TypeError, ValueError):
        a = np.full(0, np.nan)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ViewError(f"{name}={p!r}: give a finite world position (x, y, z) [m]")
    return a


def _translation(p: ArrayLike) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, float)
    return T
