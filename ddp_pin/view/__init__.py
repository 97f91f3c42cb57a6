"""meshcat playback of trajectories: one scene, one animation, exported or served on loopback.

A `Track` is one robot moving along one trajectory (the nominal optimum, or a closed-loop
run under a mis-estimated load). `build_scene` puts every track in one meshcat scene with
one animation and the camera framed on the robots. `export_html` writes the scene as one
self-contained page; `serve` shows it on a meshcat server bound to 127.0.0.1 until
Ctrl-C; `jupyter_html` embeds it in a notebook cell; `play` does one or the other.
`closed_loop_tracks` simulates the regulated robot under the mis-estimated loads
(`perturbed_robots`, from `ddp_pin.scenarios`); ``ddp-pin play`` uses it.

The modules, in the order they build on each other:

- `tracks`: `Track`, `make_tracks`, `closed_loop_tracks`, the colours of the ghosts;
- `recording`: a meshcat window that needs no server (meshcat 0.3.2's own handler);
- `scene`: geometry (primitives, trimesh meshes), materials, camera, `build_scene`;
- `export`: the self-contained page and the notebook cell;
- `server`: the loopback server, its signals, `serve`, and `play`.

Each module's docstring lists the traps of meshcat 0.3.2 and Pinocchio's visualiser it
works around.
"""

from ..scenarios import LOADS as CARTESIAN_LOADS
from ..scenarios import PAYLOADS, perturbed_robots
from .export import export_html, jupyter_html
from .recording import recording_visualizer
from .scene import Scene, build_scene
from .server import MeshcatServer, ServerError, play, serve, serving
from .tracks import GHOST_OPACITY, PALETTE, Track, ViewError, closed_loop_tracks, make_tracks

__all__ = [
    "CARTESIAN_LOADS",
    "GHOST_OPACITY",
    "PALETTE",
    "PAYLOADS",
    "MeshcatServer",
    "Scene",
    "ServerError",
    "Track",
    "ViewError",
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
