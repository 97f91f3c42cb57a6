"""A meshcat server on loopback: `serve` until Ctrl-C, and `play`, the CLI's entry.

meshcat 0.3.2's server listens on every interface and its ``close()`` does not exist.
`MeshcatServer` launches its own server process with both ports on 127.0.0.1, kills it
in a ``finally`` (also on SIGTERM and SIGHUP: `serve`), and the server exits by itself
within a second when its parent dies (killed with SIGKILL). ``vis.wait()`` is never
called.
"""

from __future__ import annotations

import contextlib
import functools
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from ..errors import ServerError
from ..robot import Robot
from ._deps import import_meshcat
from .export import export_html
from .scene import build_scene
from .tracks import Track, ViewError, make_tracks

LOOPBACK = "127.0.0.1"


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
        self._socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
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
        self._stderr: IO[bytes] | None = None

    @property
    def pid(self) -> int | None:
        """Process id of the server, None when not running."""
        return self.process.pid if self.process is not None else None

    def start(self) -> MeshcatServer:
        """Launch the server process and wait for its addresses."""
        import_meshcat()
        if self.process is not None:
            return self
        code = (
            "import sys; from ddp_pin.view.server import _loopback_server_main as m; "
            "m(sys.argv[1:])"
        )
        args = [sys.executable, "-u", "-c", code, str(self.port or ""), str(os.getpid())]
        self._stderr = stderr = tempfile.TemporaryFile()
        env = dict(os.environ)
        here = str(Path(__file__).resolve().parents[2])  # the folder holding ddp_pin
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [here, env.get("PYTHONPATH")]))
        self.process = process = subprocess.Popen(
            args,
            bufsize=0,  # unbuffered, so that select() sees every line still unread
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=stderr,
            env=env,
            start_new_session=True,  # Ctrl-C in the terminal reaches us, not it
        )
        try:
            self.zmq_url = self._read_line(process, stderr, "zmq_url=")
            self.url = self._read_line(process, stderr, "web_url=")
        except BaseException:
            self.close()
            raise
        return self

    def _read_line(self, process: subprocess.Popen, stderr: IO[bytes], prefix: str) -> str:
        deadline = time.monotonic() + self.timeout
        out = process.stdout
        assert out is not None  # stdout=PIPE
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ServerError(f"meshcat server gave no {prefix[:-1]} in {self.timeout} s")
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            line = out.readline().decode("utf-8", "replace").strip()
            if not line and process.poll() is not None:
                stderr.seek(0)
                err = stderr.read().decode("utf-8", "replace").strip().splitlines()
                raise ServerError(
                    f"meshcat server exited with code {process.returncode}: "
                    f"{err[-1] if err else 'no message'}"
                    + (f" (is port {self.port} in use?)" if self.port else "")
                )
            if line.startswith(prefix):
                return line[len(prefix) :]

    def visualizer(self):
        """A ``meshcat.Visualizer`` talking to this server."""
        meshcat = import_meshcat()
        if self.process is None:
            self.start()
        assert self.zmq_url is not None and self.url is not None  # read by start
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
                process = server.process
                assert process is not None  # started by serving
                while process.poll() is None:
                    time.sleep(0.2)
                raise ServerError(f"meshcat server stopped (exit code {process.returncode})")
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
