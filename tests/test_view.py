"""ddp_pin.view: the exported page (offline, one frame per period), a real browser, the server."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeoutError
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")
psutil = pytest.importorskip("psutil")
umsgpack = pytest.importorskip("umsgpack")

from ddp_pin.errors import MissingDependencyError  # noqa: E402
from ddp_pin.problem import make_problem  # noqa: E402
from ddp_pin.robot import load_robot  # noqa: E402
from ddp_pin.solver import solve  # noqa: E402
from ddp_pin.view import (  # noqa: E402
    MeshcatServer,
    Scene,
    Track,
    ViewError,
    build_scene,
    export_html,
    jupyter_html,
    make_tracks,
    play,
    serving,
)

# A colour far from meshcat's blue background, its grey grid and its red/green/blue axes.
NOMINAL_RGB = (1.0, 0.55, 0.0)
GHOST_RGB = (0.1, 0.3, 1.0)
K = 41  # 0.4 s at T = 10 ms: 40 periods, 41 samples
DT = 0.01


def _tracks(robot_name: str) -> list[Track]:
    r = load_robot(robot_name)
    s = np.linspace(0.0, 1.0, K)[:, None]
    if robot_name == "cartesian":
        q0, q1 = np.full(3, 0.1), np.full(3, 0.5)
    else:
        q0 = r.neutral()
        q1 = q0.copy()
        q1[:3] += [0.8, -0.6, 0.9]
    q = q0 + s * (q1 - q0)
    ghost = q + 0.04 * np.sin(np.pi * s)
    t = DT * np.arange(K)
    return [
        Track("nominal", r, t, q, color=NOMINAL_RGB),
        Track("load 6 kg", r, t, ghost, color=GHOST_RGB, opacity=0.4),
    ]


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict[str, tuple[Scene, Path]]:
    out = tmp_path_factory.mktemp("pages")
    result = {}
    for name in ("cartesian", "ur5"):
        scene = build_scene(_tracks(name))
        result[name] = (scene, export_html(scene, out / f"{name}.html"))
    return result


def _commands(page: str) -> list[dict]:
    """The meshcat commands embedded in a static page, decoded."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', page)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


# --------------------------------------------------------------------------------------
# The page


@pytest.mark.parametrize("name", ["cartesian", "ur5"])
def test_page_is_self_contained(pages, name):
    scene, path = pages[name]
    page = path.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in page  # the viewer's JavaScript is inline ...
    assert not re.search(r"""<script[^>]*\bsrc\s*=""", page, re.I)  # ... not loaded
    # nothing remote: no src/href to another host, no fetch/import/CSS url() of http(s)
    assert not re.search(r"""\b(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", page, re.I)
    assert not re.search(r"""\b(?:fetch|import)\s*\(\s*["'`]\s*(?:https?:)?//""", page, re.I)
    assert not re.search(r"""url\(\s*["']?\s*https?://""", page, re.I)
    assert not re.search(r"""<link\b""", page, re.I)
    fetched = re.findall(r"""fetch\(\s*["'`]([a-z]+):""", page)
    assert fetched and set(fetched) == {"data"}


@pytest.mark.parametrize("name", ["cartesian", "ur5"])
def test_page_has_one_animation_with_one_frame_per_period(pages, name):
    scene, path = pages[name]
    cmds = _commands(path.read_text(encoding="utf-8"))
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1, "one animation for every robot (a second replaces the first)"
    clips = anims[0]["animations"]
    robot = scene.tracks[0].robot
    moving = [g.name for g in robot.visual_model.geometryObjects if g.parentJoint != 0]
    for tr in scene.tracks:
        paths = {f"/ddp-pin/{tr.label}/{g}" for g in moving}
        assert paths <= {c["path"] for c in clips}, f"every moving visual of {tr.label!r}"
    for c in clips:
        clip = c["clip"]
        # frame rate true to the sampling period: 100 frames per second for T = 10 ms
        assert clip["fps"] == pytest.approx(1.0 / DT, rel=1e-9)
        for track in clip["tracks"]:
            times = [key["time"] for key in track["keys"]]
            assert times == list(range(K)), "one key per sampling period"
        duration = (K - 1) / clip["fps"]
        assert duration == pytest.approx(scene.tracks[0].t[-1], rel=1e-9)  # 0.4 s
    assert scene.n_frames == K and scene.dt == pytest.approx(DT)


def test_page_objects_colours_and_nodes(pages):
    scene, path = pages["ur5"]
    cmds = _commands(path.read_text(encoding="utf-8"))
    objects = {c["path"]: c["object"] for c in cmds if c["type"] == "set_object"}
    robot = scene.tracks[0].robot
    for n, tr in enumerate(scene.tracks):
        for g in robot.visual_model.geometryObjects:
            path = f"/ddp-pin/{tr.label}/{g.name}"
            if g.parentJoint == 0 and n > 0:  # the base is drawn once, with the nominal
                assert path not in objects
                continue
            obj = objects[path]
            assert obj["geometries"][0]["type"] == "BufferGeometry"  # trimesh's triangles
            mat = obj["materials"][0]
            want = tuple(round(255 * c) for c in tr.color)
            got = ((mat["color"] >> 16) & 255, (mat["color"] >> 8) & 255, mat["color"] & 255)
            assert got == want
            assert mat["opacity"] == pytest.approx(tr.opacity)
            assert mat["transparent"] == (tr.opacity < 1)
        assert objects[f"/ddp-pin/{tr.label}/tool path"]["object"]["type"] == "Line"
    assert {"/ddp-pin/start", "/ddp-pin/goal"} <= set(objects)
    camera = [c for c in cmds if c["path"] == "/Cameras/default/rotated/<object>"]
    assert camera and camera[0]["property"] == "position"


def test_tracks_are_checked():
    r = load_robot("cartesian")
    t = DT * np.arange(5)
    with pytest.raises(ViewError, match="shape"):
        Track("a", r, t, np.zeros((5, 2)))
    with pytest.raises(ViewError, match="'/'"):
        Track("a/b", r, t, np.zeros((5, 3)))
    with pytest.raises(ViewError, match="opacity"):
        Track("a", r, t, np.zeros((5, 3)), opacity=0.0)
    with pytest.raises(ViewError, match="period"):
        build_scene([Track("a", r, t, np.zeros((5, 3))), Track("b", r, 2 * t, np.zeros((5, 3)))])
    with pytest.raises(ViewError, match="differ"):
        build_scene([Track("a", r, t, np.zeros((5, 3)))] * 2)


def test_missing_meshcat_says_what_to_install(monkeypatch):
    from ddp_pin.view._deps import import_meshcat

    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(MissingDependencyError, match="pip install meshcat"):
        import_meshcat()


def test_jupyter_html_embeds_the_page_without_a_server(pages):
    scene, _ = pages["cartesian"]
    before = psutil.Process().children(recursive=True)
    cell = jupyter_html(scene)
    assert cell.startswith("<div") and '<iframe srcdoc="' in cell
    assert "127.0.0.1" not in cell and "&quot;" in cell
    assert scene._repr_html_() == cell
    assert psutil.Process().children(recursive=True) == before  # no server started


def test_a_page_is_a_html_file_and_a_view_has_a_height(pages, tmp_path):
    """An audit: export_html wrote a page to v.txt, jupyter_html took height=-5."""
    scene, _ = pages["cartesian"]
    with pytest.raises(ViewError, match="give a .html file"):
        export_html(scene, tmp_path / "v.txt")
    assert export_html(scene, tmp_path / "V.HTML").is_file()
    for height in (-5, 0, 2.5, True):
        with pytest.raises(ViewError, match=f"height = {height!r}: give the view's height"):
            jupyter_html(scene, height=height)


def test_play_writes_the_page_of_a_solved_transfer(tmp_path):
    r = load_robot("cartesian")
    res = solve(make_problem(r, [0.1] * 3, [0.5] * 3, 0.4))
    ghost = (res.t, res.q + 0.02)
    out = play(res, robot=r, perturbed={"load 6 kg": ghost}, html=tmp_path / "p.html")
    assert out == tmp_path / "p.html" and out.stat().st_size > 500_000
    cmds = _commands(out.read_text(encoding="utf-8"))
    labels = {c["path"].split("/")[2] for c in cmds if c["path"].startswith("/ddp-pin/")}
    assert {"nominal", "load 6 kg"} <= labels
    tracks = make_tracks(r, res, {"load 6 kg": ghost})
    assert tracks[0].opacity == 1 and tracks[1].opacity < 1 and tracks[1].color is not None


# --------------------------------------------------------------------------------------
# A real browser

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _in_ci() -> bool:
    """CI=true (or 1), as CI services set it."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def _require_chromium() -> str:
    """The browser; without one the test skips, or fails under CI=true (CI must run it)."""
    if CHROMIUM is None:
        reason = (
            "no chromium on PATH (.ci/install_browser.sh installs Debian's where apt-get works)"
        )
        if _in_ci():
            pytest.fail(f"{reason}; CI=true, where the browser test must run", pytrace=False)
        pytest.skip(reason)
    return CHROMIUM


@pytest.fixture
def chromium() -> str:
    return _require_chromium()


needs_chromium = pytest.mark.usefixtures("chromium")


def test_a_missing_browser_fails_under_ci(monkeypatch):
    """What the browser tests do without a browser: skip locally, fail with CI=true."""
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", None)
    for ci, outcome in (("", pytest.skip.Exception), ("true", pytest.fail.Exception)):
        monkeypatch.setenv("CI", ci)
        with pytest.raises(outcome, match="no chromium on PATH"):
            _require_chromium()


def _screenshot(page: Path, png: Path, netlog: Path | None = None, budget_ms: int = 3000):
    """Render ``page`` in headless chromium (WebGL on SwiftShader) into ``png``."""
    with tempfile.TemporaryDirectory() as profile:
        args = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-extensions",
            f"--user-data-dir={profile}",
            f"--screenshot={png}",
            "--window-size=800,600",
            f"--virtual-time-budget={budget_ms}",
            "--hide-scrollbars",
        ]
        if netlog is not None:
            args.append(f"--log-net-log={netlog}")
        args.append(page.resolve().as_uri() if page.exists() else str(page))
        subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=90)
    assert png.is_file(), f"chromium wrote no screenshot of {page}"
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _orange(img: np.ndarray) -> np.ndarray:
    """Mask of the nominal robot's pixels: orange, shaded and seen through the blue ghost.

    Measured: about (160, 112, 96); the background is blue (r < b), the grid grey, the axes
    and the goal marker thin or small.
    """
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > b + 35) & (r > g + 20)


def _with_script(page: Path, out: Path, js: str) -> Path:
    """A copy of the page that runs ``js`` once the animation is loaded."""
    script = textwrap.dedent(f"""
        <script>
        var __ddp = setInterval(function () {{
            if (viewer.animator.duration > 0) {{ clearInterval(__ddp); {js}; viewer.set_dirty(); }}
        }}, 10);
        </script>
        """)
    html = page.read_text(encoding="utf-8")
    out.write_text(html.replace("</body>", script + "</body>"), encoding="utf-8")
    return out


@pytest.mark.slow
@needs_chromium
def test_browser_renders_the_robot_and_its_motion(pages, tmp_path):
    scene, page = pages["cartesian"]
    _, ur5_page = pages["ur5"]
    end = scene.duration
    variants = {
        "first": _with_script(
            page, tmp_path / "first.html", "viewer.animator.pause(); viewer.animator.seek(0)"
        ),
        "last": _with_script(
            page, tmp_path / "last.html", f"viewer.animator.pause(); viewer.animator.seek({end})"
        ),
        "hidden": _with_script(
            page,
            tmp_path / "hidden.html",
            "viewer.animator.pause(); viewer.animator.seek(0); "
            'viewer.scene_tree.find(["ddp-pin"]).object.visible = false',
        ),
        "ur5": _with_script(
            ur5_page, tmp_path / "ur5.html", "viewer.animator.pause(); viewer.animator.seek(0)"
        ),
    }
    with ThreadPoolExecutor(len(variants)) as pool:
        jobs = {k: pool.submit(_screenshot, p, tmp_path / f"{k}.png") for k, p in variants.items()}
        shots = {k: job.result() for k, job in jobs.items()}
    masks = {k: _orange(img) for k, img in shots.items()}
    frac = {k: float(m.mean()) for k, m in masks.items()}
    # The robot is there, and fills a good part of the view; hidden, its colour is gone.
    assert frac["first"] > 0.02, frac
    assert frac["hidden"] < 0.001, frac
    assert frac["ur5"] > 0.01, frac
    for k in ("first", "ur5"):
        rows, cols = np.nonzero(masks[k])
        span = max((rows.max() - rows.min()) / 600, (cols.max() - cols.min()) / 800)
        assert span > 0.4, f"{k}: robot spans {span:.0%} of the view"
    # The animation moves it (the carriage goes 0.4 m along x, y and z): frames 0 and K-1
    # differ, and where they differ is the robot in one or the other.
    changed = np.abs(shots["first"] - shots["last"]).sum(axis=2) > 40
    assert changed.mean() > 0.003, changed.mean()
    robot = masks["first"] | masks["last"]
    assert (changed & robot).sum() > 0.5 * changed.sum()


def _page_requests(netlog: Path) -> list[str]:
    """URLs of the http(s)/ws requests a page started (not chromium's own background ones)."""
    data = json.loads(netlog.read_text())
    start = data["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    urls = []
    for e in data["events"]:
        p = e.get("params", {})
        if e["type"] == start and p.get("initiator") != "not an origin":
            if re.match(r"(https?|wss?)://", p.get("url", "")):
                urls.append(p["url"])
    return urls


@pytest.mark.slow
@needs_chromium
def test_browser_page_makes_no_network_request(pages, tmp_path):
    _, page = pages["ur5"]
    control = tmp_path / "control.html"
    control.write_text('<html><body><img src="http://127.0.0.1:9/remote.png"></body></html>')
    with ThreadPoolExecutor(2) as pool:
        a = pool.submit(_screenshot, page, tmp_path / "a.png", tmp_path / "a.json")
        b = pool.submit(_screenshot, control, tmp_path / "b.png", tmp_path / "b.json", 500)
        a.result(), b.result()
    # The check sees a remote fetch where there is one ...
    assert any("127.0.0.1:9" in u for u in _page_requests(tmp_path / "b.json"))
    # ... and the exported page has none.
    assert _page_requests(tmp_path / "a.json") == []


# --------------------------------------------------------------------------------------
# The live server


def _port_is_free(port: int) -> bool:
    """Nothing listens on the port, and a new server can bind it (SO_REUSEADDR, as servers
    do: connections of the test's own clients may linger in TIME_WAIT)."""
    for host in ("127.0.0.1", "0.0.0.0"):
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
            except OSError:
                return False
    return True


def _gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


async def _scene_over_websocket(port: int) -> list[str]:
    """Types of the commands the server sends a new client, until 1 s of silence."""
    import asyncio

    import tornado.websocket

    conn = await tornado.websocket.websocket_connect(f"ws://127.0.0.1:{port}/")
    types = []
    try:
        while True:
            try:
                msg = await asyncio.wait_for(conn.read_message(), 1.0)
            except asyncio.TimeoutError:
                return types
            assert msg is not None, "server closed the websocket"
            types.append(umsgpack.unpackb(msg)["type"])
    finally:
        conn.close()


@pytest.mark.slow
def test_live_server_is_loopback_only_and_leaves_nothing(tmp_path):
    import asyncio

    tracks = _tracks("cartesian")
    with serving(tracks) as srv:
        pid, port = srv.pid, int(re.search(r":(\d+)/", srv.url).group(1))
        assert srv.url == f"http://127.0.0.1:{port}/static/"
        with urllib.request.urlopen(srv.url, timeout=10) as resp:
            assert resp.status == 200 and b"MeshCat" in resp.read()
        with urllib.request.urlopen(srv.url + "main.min.js", timeout=10) as resp:
            assert resp.status == 200
        listening = [
            c.laddr
            for c in psutil.Process(pid).net_connections("inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert listening and all(a.ip == "127.0.0.1" for a in listening), listening
        assert not _port_is_free(port)  # the check sees a server that is there
        # a client connects: the websocket delivers the scene (the nominal's visuals, the
        # ghost's moving ones, 2 tool paths, start and goal) and the one animation
        visuals = tracks[0].robot.visual_model.geometryObjects
        n_objects = len(visuals) + sum(g.parentJoint != 0 for g in visuals) + 4
        types = asyncio.run(asyncio.wait_for(_scene_over_websocket(port), 30))
        assert types.count("set_object") == n_objects and types.count("set_animation") == 1
    assert _gone(pid), "the server process survived close"
    assert _port_is_free(port)
    assert not [p for p in psutil.Process().children(recursive=True) if p.pid == pid]


def test_server_close_is_idempotent():
    srv = MeshcatServer().start()
    pid = srv.pid
    srv.close()
    srv.close()
    assert _gone(pid) and srv.pid is None


_SERVE = """
import numpy as np
from ddp_pin.robot import load_robot
from ddp_pin.view import Track, serve
r = load_robot("cartesian")
q = np.linspace([0.1] * 3, [0.5] * 3, 41)
serve([Track("nominal", r, 0.01 * np.arange(41), q)])
"""


def _readline(stream, timeout: float) -> str:
    """One line of a child's pipe, or a test failure after ``timeout`` seconds (a server
    that never prints would otherwise hang the run; the caller kills the child, which
    ends the reading thread)."""
    pool = ThreadPoolExecutor(1)
    try:
        return pool.submit(stream.readline).result(timeout=timeout)
    except FutureTimeoutError:
        pytest.fail(f"no line on the server's stdout in {timeout:g} s")
    finally:
        pool.shutdown(wait=False)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_serve_leaves_no_process_when_stopped(sig):
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVE],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        line = _readline(proc.stdout, timeout=60.0)
        url = re.search(r"http://127\.0\.0\.1:(\d+)/static/", line)
        assert url, f"serve printed {line!r}; stderr: {proc.stderr.read() if not line else ''}"
        port = int(url.group(1))
        servers = psutil.Process(proc.pid).children(recursive=True)
        assert len(servers) == 1
        with urllib.request.urlopen(url.group(0), timeout=10) as resp:
            assert resp.status == 200
        proc.send_signal(getattr(signal, sig))
        rc = proc.wait(timeout=15)
        assert rc == (-signal.SIGKILL if sig == "SIGKILL" else 0)
        # SIGKILL gives no chance to clean up: the server notices its parent is gone.
        assert _gone(servers[0].pid), f"meshcat server left running after {sig}"
        assert _port_is_free(port)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --------------------------------------------------------------------------------------
# ddp-pin play


def _labels_and_frames(page: Path) -> tuple[set[str], dict[str, int]]:
    cmds = _commands(page.read_text(encoding="utf-8"))
    labels = {c["path"].split("/")[2] for c in cmds if c["path"].startswith("/ddp-pin/")}
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    frames = {}
    for a in anim["animations"]:
        label = a["path"].split("/")[2]
        frames[label] = max(len(t["keys"]) for t in a["clip"]["tracks"])
    return labels, frames


def test_cli_play_html_shows_the_paper_loads(tmp_path, capsys):
    from ddp_pin.cli import main

    out = tmp_path / "cartesian_playback.html"
    rc = main(
        [
            "play",
            "cartesian",
            "--q0",
            "0.1",
            "0.1",
            "0.1",
            "--qf",
            "0.5",
            "0.5",
            "0.5",
            "--duration",
            "0.4",
            "--umin",
            "-100",
            "--umax",
            "100",
            "--html",
            str(out),
        ]
    )
    assert rc == 0 and out.is_file()
    assert f"wrote {out}" in capsys.readouterr().out
    labels, frames = _labels_and_frames(out)
    assert {"nominal", "load 2 kg", "load 6 kg", "start", "goal"} <= labels
    # the optimum: 40 periods; the closed loops: 40 periods and 0.5 s of hold
    assert frames["nominal"] == 41 and frames["load 6 kg"] == 41 + 50


def test_cli_play_result_json(tmp_path, capsys):
    from ddp_pin.cli import main

    res = tmp_path / "ma23.json"
    assert (
        main(
            [
                "solve",
                "ma23",
                "--q0",
                "0",
                "0.2",
                "0.5",
                "--qf",
                "1",
                "0.8",
                "1.2",
                "--duration",
                "0.6",
                "--quiet",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    out = tmp_path / "ma23_playback.html"
    assert main(["play", str(res), "--html", str(out)]) == 0
    labels, frames = _labels_and_frames(out)
    assert {"nominal", "load 2 kg", "load 6 kg"} <= labels  # the forearm with its load
    assert frames["nominal"] == 61


def test_perturbed_robots_elsewhere_add_a_payload_at_the_tool(ur5):
    from ddp_pin.view import perturbed_robots

    robots = perturbed_robots(ur5)
    assert list(robots) == ["payload +1 kg", "payload +2 kg"]
    total = sum(ur5.model.inertias[i].mass for i in range(1, ur5.model.njoints))
    for m, r in zip((1.0, 2.0), robots.values()):
        got = sum(r.model.inertias[i].mass for i in range(1, r.model.njoints))
        assert got == pytest.approx(total + m, rel=1e-12)


def test_cli_play_shows_the_minimum_duration_transfer_beside(tmp_path, capsys):
    """``play ... --with-min-duration``: the asked transfer (0.6 s) and the same one at its
    certified minimum duration (0.36 s: the x axis, 8 kg at 100 N, bang-bang) in one page."""
    from ddp_pin.cli import main

    page = tmp_path / "p.html"
    code = main(
        [
            "play",
            "cartesian",
            "--q0",
            "0.1",
            "0.1",
            "0.1",
            "--q-end",
            "0.5",
            "0.5",
            "0.5",
            "--duration",
            "0.6",
            "--loads",
            "6",
            "--with-min-duration",
            "--html",
            str(page),
        ]
    )
    assert code == 0
    assert "t_min = 0.36 s" in capsys.readouterr().out
    cmds = _commands(page.read_text(encoding="utf-8"))
    labels = {c["path"].split("/")[2] for c in cmds if c["path"].startswith("/ddp-pin/")}
    assert {"nominal", "t_min 0.36 s"} <= labels


def test_a_robot_without_visuals_plays_as_a_stick_figure(tmp_path):
    """No <visual> (or no mesh found): the page animated nothing and `play` reported
    success. Now a stick figure of the frames, with a warning; its cylinders end at the
    joints' and the fixed tool's positions (Pinocchio's forward kinematics)."""
    import pinocchio as pin

    from ddp_pin.view.scene import stick_figure

    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" '
        'iyz="0"/></inertial>'
    )
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="{p}"/><child link="l{i}"/>'
        f'<origin xyz="0 0.1 0.5"/><axis xyz="0 1 0"/>'
        '<limit lower="-3" upper="3" effort="100" velocity="5"/></joint>'
        for i, p in ((1, "base"), (2, "l1"))
    )
    tool = (
        '<joint name="f" type="fixed"><parent link="l2"/><child link="tool"/>'
        '<origin xyz="0.3 0 0"/></joint>'
    )
    path = tmp_path / "bare.urdf"
    path.write_text(
        f'<?xml version="1.0"?><robot name="t"><link name="base"/><link name="l1">{inertial}'
        f'</link><link name="l2">{inertial}</link><link name="tool"/>{joints}{tool}</robot>'
    )
    r = load_robot(path)
    assert r.visual_model.ngeoms == 0
    t = DT * np.arange(K)
    q = np.linspace([0.0, 0.0], [0.8, -0.6], K)
    with pytest.warns(UserWarning, match=r"'bare' has no visual geometry.*stick figure"):
        scene = build_scene([Track("nominal", r, t, q), Track("ghost", r, t, q + 0.1, opacity=0.5)])
    cmds = _commands(scene.html())
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    moving = {c["path"] for c in anim["animations"]}
    for label in ("nominal", "ghost"):
        assert {f"/ddp-pin/{label}/stick joint j1", f"/ddp-pin/{label}/stick joint j2"} <= moving
    sticks = stick_figure(r.model)
    data = r.model.createData()
    qk = q[-1]
    pin.framesForwardKinematics(r.model, data, qk)
    ends = [data.oMi[j].translation for j in (0, 1, 2)] + [r.tool_position(qk)]
    cylinders = [g for g in sticks.geometryObjects if type(g.geometry).__name__ == "Cylinder"]
    assert len(cylinders) == 3  # base -> j1 -> j2 -> tool
    for g in cylinders:
        M = data.oMi[g.parentJoint] * g.placement
        for s in (-1.0, 1.0):
            end = M.act(np.array([0.0, 0.0, s * g.geometry.halfLength]))
            assert min(np.linalg.norm(end - e) for e in ends) < 1e-12


def test_track_arguments_of_the_wrong_type_are_one_line_view_errors():
    r = load_robot("cartesian")
    t, q = DT * np.arange(5), np.zeros((5, 3))
    with pytest.raises(ViewError, match="label 2 must be a non-empty string"):
        Track(2, r, t, q)
    with pytest.raises(ViewError, match="opacity 'x' is not a number"):
        Track("a", r, t, q, opacity="x")
    with pytest.raises(ViewError, match=r"color 'red' is not \(r, g, b\)"):
        Track("a", r, t, q, color="red")
    with pytest.raises(ViewError, match="t and q must be numbers"):
        Track("a", r, t, [["a"] * 3] * 5)


def test_build_scene_refuses_bad_markers_repetitions_and_off_frame_tracks():
    r = load_robot("cartesian")
    t, q = DT * np.arange(5), np.full((5, 3), 0.2)
    one = Track("a", r, t, q)
    with pytest.raises(ViewError, match=r"start=\[1, 2\]: give a finite world position"):
        build_scene(one, start=[1, 2])
    with pytest.raises(ViewError, match="goal=.*nan.*finite world position"):
        build_scene(one, goal=[np.nan, 0.0, 0.0])
    for bad in (0, -1, 1.5):
        with pytest.raises(ViewError, match=f"repetitions={bad}"):
            build_scene(one, repetitions=bad)
    with pytest.raises(ViewError, match="dt='x' s must be a number > 0"):
        build_scene(one, dt="x")
    # half a period late: it used to be rounded onto a frame, shown out of time
    with pytest.raises(ViewError, match="starts at t = 0.005 s, between two frames"):
        build_scene([one, Track("b", r, t + DT / 2, q)])
    assert build_scene([one, Track("b", r, t + DT, q)]).n_frames == 6


@pytest.mark.parametrize("where", ["folder", "under a file", "proc"])
def test_export_html_refuses_a_path_it_cannot_write_in_one_line(tmp_path, where):
    r = load_robot("cartesian")
    track = Track("a", r, DT * np.arange(3), np.full((3, 3), 0.2))
    (tmp_path / "f.json").write_text("{}")
    path, match = {
        "folder": (tmp_path, "it is a folder; give a file name"),
        "under a file": (tmp_path / "f.json" / "p.html", "is a file, not a folder"),
        "proc": (Path("/proc/p.html"), "no file can be made in '/proc'"),
    }[where]
    with pytest.raises(ViewError, match=match):
        export_html(track, path)
    with pytest.raises(ViewError, match=match):
        play(track, html=path)


def test_notebooks_call_closed_loop_tracks_with_the_result_alone():
    """The current call is ``closed_loop_tracks(result, loads)``; the (problem, result) form
    is kept for old code, not shown to new users."""
    import ast

    for path in sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        for c in cells:
            if c["cell_type"] != "code":
                continue
            src = "\n".join(ln for ln in "".join(c["source"]).splitlines() if ln[:1] != "%")
            for node in ast.walk(ast.parse(src)):
                if (
                    isinstance(node, ast.Call)
                    and getattr(node.func, "attr", getattr(node.func, "id", ""))
                    == "closed_loop_tracks"
                ):
                    first = node.args[0] if node.args else None
                    assert not (isinstance(first, ast.Name) and first.id.startswith("p")), (
                        f"{path.name}: closed_loop_tracks({ast.unparse(first)}, ...): "
                        "pass the result"
                    )
