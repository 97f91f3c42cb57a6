"""A meshcat window without a server: the scene built in-process, for pages and notebooks.

``meshcat.Visualizer()`` needs a server process. meshcat 0.3.2 keeps the scene tree, and
writes the static page, in its server (``ZMQWebSocketBridge.handle_zmq``); the window
here runs that handler in-process, so ``static_html()`` works with no process and no
socket. It drives those 0.3.2 internals, hence the pin ``meshcat>=0.3.2,<0.4``.
"""

from __future__ import annotations

import types

from ..errors import DdpPinError
from ._deps import import_meshcat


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
        import_meshcat()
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
    meshcat = import_meshcat()
    return meshcat.Visualizer(window=_RecordingWindow())
