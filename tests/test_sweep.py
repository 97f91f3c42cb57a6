"""Batch sweeps (ddp_pin/sweep.py): the spec, a real Dask cluster, worker loss, resume.

A ``dask scheduler`` and two ``dask worker`` processes run on 127.0.0.1 for the module;
every test that uses them waits for its conditions by polling, never by sleeping a fixed
time. The Cartesian arm keeps each solve near 10 ms.
"""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")
pytest.importorskip("pyarrow")

from dask.distributed import Client  # noqa: E402

from ddp_pin import load_robot, make_problem, solve, sweep, sweep_plots  # noqa: E402
from ddp_pin.cli import main  # noqa: E402
from ddp_pin.errors import DdpPinError, ProblemError  # noqa: E402
from ddp_pin.result import SolveResult  # noqa: E402
from ddp_pin.sweep import (  # noqa: E402
    CHUNKS_PER_WORKER,
    MAX_BATCH,
    SpecError,
    _Progress,
    batch_sizes,
    load_spec,
    read_results,
)

DASK = Path(sys.executable).with_name("dask")

# 16 rows: 2 starts x 2 goals x 2 durations x 2 payloads
SPEC16 = """
dt = 0.01

[[transfer]]
robot = "cartesian"
q0 = [[0.1, 0.1, 0.1], [0.2, 0.3, 0.1]]
q_end = [[0.5, 0.5, 0.5], [0.6, 0.2, 0.4]]
duration = [0.4, 0.6]
payload = [0.0, 1.5]
"""

# 48 rows of longer horizons (N = 100..250, ~15-30 ms each): long enough to kill something
# while it runs
SPEC48 = """
dt = 0.01

[[transfer]]
robot = "cartesian"
q0 = [0.1, 0.1, 0.1]
q_end = { grid = [4, 3, 1], low = [0.3, 0.3, 0.5], high = [0.9, 0.7, 0.5] }
duration = [1.0, 1.5, 2.0, 2.5]
"""


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _poll(condition, timeout, what):
    """Wait until condition() is true (checked every 5 ms), or fail after timeout [s]."""
    t_end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > t_end:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


class Cluster:
    """A dask scheduler and named workers (no nanny: a killed worker stays dead)."""

    def __init__(self, tmp):
        self.tmp = tmp
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.procs = {}
        self.scheduler = self._spawn(
            "scheduler",
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                self.address.rsplit(":", 1)[1],
                "--no-dashboard",
            ],
        )
        self.client = None

    def _spawn(self, name, args):
        log = open(self.tmp / f"{name}.log", "w")
        return subprocess.Popen([str(DASK), *args], stdout=log, stderr=subprocess.STDOUT)

    def start_worker(self, name):
        self.procs[name] = self._spawn(
            name,
            [
                "worker",
                self.address,
                "--name",
                name,
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
            ],
        )

    def connect(self):
        t_end = time.monotonic() + 30
        while self.client is None:
            try:
                self.client = Client(self.address, timeout="2s")
            except OSError:
                if time.monotonic() > t_end or self.scheduler.poll() is not None:
                    raise
        return self.client

    def alive(self):
        return sorted(
            w["name"] for w in self.client.scheduler_info(n_workers=-1)["workers"].values()
        )

    def ensure(self, names=("w0", "w1")):
        for n in names:
            if n not in self.procs or self.procs[n].poll() is not None:
                self.start_worker(n)
        _poll(lambda: self.alive() == sorted(names), 60, f"workers {names}")

    def kill(self, name):
        self.procs[name].send_signal(signal.SIGKILL)
        self.procs[name].wait()

    def stop(self):
        if self.client is not None:
            self.client.close()
        for p in [*self.procs.values(), self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in [*self.procs.values(), self.scheduler]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        c.start_worker("w0")
        c.start_worker("w1")
        c.connect()
        yield c
    finally:
        c.stop()


@pytest.fixture()
def cluster(dask_cluster):
    """The module's cluster with both workers up (a test may have killed one)."""
    dask_cluster.ensure()
    return dask_cluster


@pytest.fixture(scope="module")
def serial48(tmp_path_factory):
    """SPEC48 solved in this process, without Dask: the reference table."""
    out = tmp_path_factory.mktemp("serial") / "serial.parquet"
    return {r["id"]: r for r in sweep(SPEC48, out, workers=0, progress=False).table.to_pylist()}


def _rows_in(out):
    """Rows in the finished part files of out (each renamed into place whole)."""
    import pyarrow.parquet as pq

    return sum(pq.ParquetFile(p).metadata.num_rows for p in out.glob("part-*.parquet"))


def _same_rows(rows, reference):
    """Each row as its serial twin: same status and iterations, cost to 1e-9."""
    assert {r["id"] for r in rows} == set(reference)
    for r in rows:
        ref = reference[r["id"]]
        assert r["status"] == ref["status"], r["id"]
        assert r["iterations"] == ref["iterations"], r["id"]
        # the same code on the same data: equal up to the summation order of BLAS calls
        assert math.isclose(r["cost"], ref["cost"], rel_tol=1e-9), (r["id"], r["cost"])


# ------------------------------------------------------------------------- the cluster


def test_sweep_on_a_dask_cluster_equals_serial_solves(cluster, tmp_path, capsys):
    spec, out, traj = _write(tmp_path, SPEC16), tmp_path / "r.parquet", tmp_path / "traj"
    code = main(
        [
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--scheduler",
            cluster.address,
            "--trajectories",
            str(traj),
            "--batch-size",
            "2",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "16 rows" in text and "converged 15, infeasible 1" in text
    rows = read_results(out).to_pylist()
    assert len(rows) == 16 and len({r["id"] for r in rows}) == 16
    assert [r["index"] for r in rows] == list(range(16))
    assert {r["worker"] for r in rows} == {"w0", "w1"}  # both workers took batches
    base = load_robot("cartesian")
    for r in rows:
        problem = make_problem(
            base.with_payload(r["payload"]), r["q0"], r["q_end"], r["duration"], dt=0.01
        )
        ref = solve(problem)
        assert r["status"] == ref.status.value
        assert r["iterations"] == len(ref.iterations)
        # same code, same data: equal up to the summation order of BLAS calls
        assert math.isclose(r["cost"], ref.cost, rel_tol=1e-9)
        assert abs(r["terminal_error"] - ref.terminal_error) <= 1e-12
        assert r["u_max"] == [100.0] * 3 and r["u_min"] == [-100.0] * 3
        assert math.isclose(r["peak_torque"], np.abs(ref.u).max(), rel_tol=1e-9)
        at_bound = np.isclose(np.abs(ref.u), 100.0, rtol=0, atol=1e-4).mean()
        assert r["saturated_fraction"] == pytest.approx(at_bound, abs=1e-12)
        # the Cartesian arm's paths are resolved at 10 ms (0.02-0.04)
        assert r["discretization_error"] == pytest.approx(ref.discretization_error, rel=1e-6)
        assert r["discretization_error"] < 0.5
        saved = SolveResult.load(traj / f"{r['id']}.npz")
        np.testing.assert_allclose(saved.u, ref.u, atol=1e-6)  # N, BLAS order as above
        np.testing.assert_allclose(saved.beta, ref.beta, atol=1e-6 * np.abs(ref.beta).max())
        assert saved.x.shape == (problem.N + 1, 6)
    # energy grows with payload and falls with duration, transfer by transfer
    by = {
        (tuple(r["q0"]), tuple(r["q_end"]), r["duration"], r["payload"]): r["cost"]
        for r in rows
        if r["status"] == "converged"
    }
    assert len(by) == 15
    for (q0, qe, d, p), c in by.items():
        if p == 0.0 and (q0, qe, d, 1.5) in by:
            assert by[(q0, qe, d, 1.5)] > c
        if d == 0.4:
            assert by[(q0, qe, 0.6, p)] < c


def test_default_batches_run_every_row_once(cluster, tmp_path, serial48):
    out = tmp_path / "r.parquet"
    res = sweep(SPEC48, out, scheduler=cluster.address, progress=False)
    import pyarrow.parquet as pq

    # one part per task, of the default sizes: 12 tasks for 48 rows, not 48
    parts = sorted(out.glob("part-*.parquet"))
    assert sorted(pq.ParquetFile(p).metadata.num_rows for p in parts) == sorted(batch_sizes(48, 2))
    rows = read_results(out).to_pylist()
    assert len(rows) == 48 and sorted(r["index"] for r in rows) == list(range(48))
    _same_rows(rows, serial48)
    assert {r["worker"] for r in rows} == {"w0", "w1"}
    # the returned table is the rows as written, equal to the folder read back
    assert res.table.equals(read_results(out)) and res.new == 48 and res.lost == 0


@pytest.mark.parametrize("batch_size", [1, None], ids=["single-rows", "default-batches"])
def test_a_worker_killed_mid_sweep_loses_no_row(cluster, tmp_path, serial48, batch_size):
    out = tmp_path / "r.parquet"
    box = {}

    def run():
        try:
            box["result"] = sweep(
                SPEC48, out, scheduler=cluster.address, batch_size=batch_size, progress=False
            )
        except BaseException as exc:  # noqa: BLE001 - reported by the main thread
            box["error"] = exc

    t = threading.Thread(target=run)
    t.start()
    # with default batches the first part holds 12 rows: w1 is then inside its 9-row batch
    _poll(lambda: _rows_in(out) >= 4 or not t.is_alive(), 60, "four finished rows")
    cluster.kill("w1")
    done_at_kill = _rows_in(out)
    assert done_at_kill < 48, "the sweep ended before the worker could be killed"
    print(f"killed w1 after {done_at_kill} of 48 rows")
    t.join(120)
    assert not t.is_alive() and "error" not in box, box.get("error")
    res = box["result"]
    assert res.lost == 0 and res.new == 48
    rows = read_results(out).to_pylist()
    assert len(rows) == 48 and sorted(r["index"] for r in rows) == list(range(48))
    _same_rows(rows, serial48)
    assert cluster.alive() == ["w0"]
    # the rows finished after the kill ran on the survivor
    assert {r["worker"] for r in rows} <= {"w0", "w1"}
    assert sum(r["worker"] == "w0" for r in rows) >= 48 - done_at_kill


@pytest.mark.parametrize(
    "batch", [["--batch-size", "1"], []], ids=["single-rows", "default-batches"]
)
def test_resume_after_a_killed_run(cluster, tmp_path, serial48, capsys, batch):
    spec, out = _write(tmp_path, SPEC48), tmp_path / "r.parquet"
    args = [
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--scheduler",
        cluster.address,
        *batch,
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ddp_pin.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        _poll(lambda: _rows_in(out) >= 3 or proc.poll() is not None, 90, "three finished rows")
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
    first = read_results(out).to_pylist()
    assert 3 <= len(first) < 48, "the run ended before it could be killed"
    # without --resume the folder is refused
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    text = capsys.readouterr().out
    assert f"({48 - len(first)} solved now, {len(first)} already there, 0 lost)" in text
    rows = read_results(out).to_pylist()
    assert len(rows) == 48 and len({r["id"] for r in rows}) == 48
    _same_rows(rows, serial48)
    kept = {r["id"]: r for r in rows}
    for r in first:  # the rows of the killed run are kept as they were
        assert kept[r["id"]] == r
    # a second resume has nothing left to do
    assert main([*args, "--resume"]) == 0
    assert "(0 solved now, 48 already there" in capsys.readouterr().out


def test_default_local_cluster(tmp_path, capsys):
    spec = _write(
        tmp_path,
        SPEC16.replace("duration = [0.4, 0.6]", 'duration = [0.6, "min"]').replace(
            "payload = [0.0, 1.5]", "payload = 0.0"
        ),
    )
    out = tmp_path / "r.parquet"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--plot"]) == 0
    text = capsys.readouterr().out
    assert "on a local cluster of 2 workers" in text and "2 workers" in text
    assert (tmp_path / "r.png").stat().st_size > 10_000
    rows = read_results(out).to_pylist()
    assert len(rows) == 8 and {r["worker"] for r in rows} == {"0", "1"}
    serial = {
        r["id"]: r
        for r in sweep(spec, tmp_path / "s.parquet", workers=0, progress=False).table.to_pylist()
    }
    _same_rows(rows, serial)
    for r in rows:
        if r["min_duration"]:
            # the search's answer is a certified whole number of periods
            assert r["t_min_certified"] and r["duration"] == r["t_min"]
            assert round(r["t_min"] / 0.01) * 0.01 == pytest.approx(r["t_min"], abs=1e-12)
            assert r["t_min"] < 0.6 and r["status"] == "converged"
        else:
            assert r["t_min"] is None and r["duration"] == 0.6


# ------------------------------------------------------------------------- batches


@pytest.mark.parametrize(
    "n, workers", [(1, 1), (7, 1), (36, 2), (48, 2), (1000, 2), (5000, 64), (3, 8)]
)
def test_default_batches_shrink_to_single_rows(n, workers):
    sizes = batch_sizes(n, workers)
    assert sum(sizes) == n and all(1 <= s <= MAX_BATCH for s in sizes)
    assert sizes == sorted(sizes, reverse=True)
    # once no more rows are left than CHUNKS_PER_WORKER per worker, every task is one
    # row; the task before leaves at least one fewer
    ones = len(sizes) - sizes.index(1)
    assert sizes[-ones:] == [1] * ones
    assert ones >= min(n, CHUNKS_PER_WORKER * workers - 1)
    # far fewer tasks than rows when rows are many (at most MAX_BATCH rows a task)
    assert len(sizes) <= n // MAX_BATCH + CHUNKS_PER_WORKER * workers * (1 + math.log(n))


def test_batch_sizes_examples():
    assert batch_sizes(36, 2) == [9, 7, 5, 4, 3, 2, 2, 1, 1, 1, 1]  # the docstring's
    assert batch_sizes(10, 3, batch_size=4) == [4, 4, 2]
    assert batch_sizes(0, 2) == [] and batch_sizes(0, 2, batch_size=3) == []


# ------------------------------------------------------------------------- the spec


def test_expansion_order_grid_and_random():
    sw = load_spec("""
[[transfer]]
robot = "cartesian"
q0 = { random = 3, seed = 7, low = [0.1, 0.1, 0.1], high = [0.3, 0.3, 0.3] }
q_end = { grid = [3, 2, 1], low = [0.5, 0.6, 0.2], high = [0.7, 0.8, 0.6] }
duration = [0.5, 0.7]
payload = [0.0, 1.0]
""")
    rows = sw.rows
    assert len(rows) == 2 * 2 * 3 * 6
    # the goal varies fastest, then the start, the duration, the payload
    goals = [tuple(r["q_end"]) for r in rows[:6]]
    assert goals == [(x, y, 0.4) for x in (0.5, 0.6, 0.7) for y in (0.6, 0.8)]
    assert rows[6]["q0"] != rows[0]["q0"] and rows[6]["q_end"] == rows[0]["q_end"]
    assert rows[18]["duration_spec"] == 0.7 and rows[36]["payload"] == 1.0
    starts = np.array([r["q0"] for r in rows[:18:6]])
    np.testing.assert_array_equal(
        starts, np.random.default_rng(7).uniform([0.1] * 3, [0.3] * 3, size=(3, 3))
    )
    assert len({r["id"] for r in rows}) == len(rows)
    assert [r["index"] for r in rows] == list(range(len(rows)))
    # ids are stable: the same spec gives the same ids
    assert [r["id"] for r in load_spec(SPEC16).rows] == [r["id"] for r in load_spec(SPEC16).rows]


def test_defaults_per_block_and_duplicates():
    sw = load_spec("""
u_max = 80.0
u_min = -80.0
dt = 0.02

[[transfer]]
robot = "cartesian"
q0 = [0.1, 0.1, 0.1]
q_end = [0.5, 0.5, 0.5]
duration = [0.4, 0.4]

[[transfer]]
robot = "cartesian"
q0 = [0.1, 0.1, 0.1]
q_end = [0.5, 0.5, 0.5]
duration = 0.4
u_max = [90.0, 90.0, 95.0]
""")
    assert sw.duplicates == 1 and len(sw.rows) == 2
    a, b = sw.rows
    assert a["u_max"] == [80.0] * 3 and a["u_min"] == [-80.0] * 3 and a["dt"] == 0.02
    assert b["u_max"] == [90.0, 90.0, 95.0] and b["u_min"] == [-80.0] * 3
    assert a["id"] != b["id"]


def test_urdf_path_is_relative_to_the_spec(tmp_path):
    import shutil

    from ddp_pin.robot import bundled_robots_dir

    shutil.copy(bundled_robots_dir() / "cartesian.urdf", tmp_path / "arm.urdf")
    (tmp_path / "sub").mkdir()
    spec = _write(tmp_path / "sub", SPEC16.replace('"cartesian"', '"../arm.urdf"'))
    sw = load_spec(spec)
    assert sw.rows[0]["robot"] == str(tmp_path / "arm.urdf")
    rec = sweep(sw, tmp_path / "r.parquet", workers=0, progress=False).table.to_pylist()[0]
    assert rec["status"] == "converged" and rec["robot"] == str(tmp_path / "arm.urdf")


BAD_SPECS = [
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = []\n",
        '[[transfer]] 1: duration = []: need at least one duration or "min"',
    ),
    (
        "max_duration = 0.001\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = [0.5, 0.5, 0.5]\nduration = 'min'\n",
        "max_duration = 0.001: need at least one period dt = 0.01 s",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\n",
        "[[transfer]] 1: q0 = [0.1, 0.1]: need 3 numbers",
    ),
    (
        "[[transfer]]\nrobot = 'nosuchbot'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\n",
        "[[transfer]] 1: robot = \"nosuchbot\": unknown robot 'nosuchbot'",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\nspeed = 3\n",
        "[[transfer]] 1: speed = 3: unknown key; valid: robot",
    ),
    (
        "dtt = 0.01\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = [0.5, 0.5, 0.5]\nduration = 0.4\n",
        "top level: dtt = 0.01: unknown key",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = [0.4, 0.405]\n",
        "[[transfer]] 1: duration = 0.405: duration 0.405 s is not",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = [[0.5, 0.5, 0.5], [0.5, 0.5, 2.0]]\nduration = 0.4\n",
        "[[transfer]] 1: q_end[1] = [0.5, 0.5, 2.0]: q_end[2] = 2 (joint 'z') is outside",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\nu_min = 50\nu_max = 10\n",
        "[[transfer]] 1: u_min = 50.0: u_min = 50 > u_max = 10 for joint 'x'",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\nu_max = [10, 10]\n",
        "[[transfer]] 1: u_max = [10.0, 10.0]: u_max has 2",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\npayload = [0.0, -10.0]\n",
        "[[transfer]] 1: payload = -10.0: payload -10.0 kg leaves body",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = { grid = [2, 2] }\n"
        "duration = 0.4\n",
        "[[transfer]] 1: q_end.grid = [2, 2]: need an integer >= 1 or 3",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = { grid = 2, random = 3 }\nduration = 0.4\n",
        "give exactly one of grid",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = { random = 3, low = [0, 0, -1] }\nduration = 0.4\n",
        "[[transfer]] 1: q_end.low = [0, 0, -1]: low[2] = -1 is below the joint limit 0",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 'max'\n",
        '[[transfer]] 1: duration = "max": need a number of seconds > 0 or',
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\njoints = ['x', 'wrist']\nq0 = [0.1, 0.1]\n"
        "q_end = [0.5, 0.5]\nduration = 0.4\n",
        '[[transfer]] 1: joints = ["x", "wrist"]: unknown joint',
    ),
    (
        "integrator = 'rk5'\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = [0.5, 0.5, 0.5]\nduration = 0.4\n",
        'top level: integrator = "rk5": valid: euler',
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "duration = 0.4\n",
        "[[transfer]] 2: q_end is missing",
    ),
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\nmax_iter = 0\n",
        "[[transfer]] 1: max_iter = 0: max_iter must be an",
    ),
    # a URDF without effort limits and no bounds: the message names u_min/u_max, not dt
    (
        "[[transfer]]\nrobot = 'double_pendulum'\nq0 = [0.5, 0.0]\nq_end = [0.3, 0.0]\n"
        "duration = 1.0\n",
        "[[transfer]] 1: u_min and u_max are not given and the URDF gives no finite effort "
        "limit for joints ['joint1 (effort 0)', 'joint2 (effort 0)']: give u_min and u_max",
    ),
    (
        "u_min = -5.0\n[[transfer]]\nrobot = 'double_pendulum'\nq0 = [0.5, 0.0]\n"
        "q_end = [0.3, 0.0]\nduration = 1.0\n",
        "[[transfer]] 1: u_max is not given and the URDF gives no finite effort limit",
    ),
    # continuous joints: one angle per joint, or Pinocchio's form, nothing else
    (
        "u_max = 5.0\nu_min = -5.0\n[[transfer]]\nrobot = 'double_pendulum_continuous'\n"
        "q0 = [0.5, 0.0, 1.0]\nq_end = [0.3, 0.0]\nduration = 1.0\n",
        "[[transfer]] 1: q0 = [0.5, 0.0, 1.0]: need 2 numbers, one per joint of "
        "'double_pendulum_continuous' (joint1, joint2), an angle [rad] for continuous joints",
    ),
    (
        "u_max = 5.0\nu_min = -5.0\n[[transfer]]\nrobot = 'double_pendulum_continuous'\n"
        "q0 = [0.5, 0.0]\nq_end = [-0.99913, 0.04158, 1.0, 0.0]\nduration = 1.0\n",
        "q_end = [-0.99913, 0.04158, 1.0, 0.0]: q_end[0:2] = (-0.99913, 0.04158) for "
        "continuous joint 'joint1' is not a unit (cos, sin) pair",
    ),
    (
        "u_max = 5.0\nu_min = -5.0\n[[transfer]]\nrobot = 'double_pendulum'\n"
        "q0 = [0.5, 0.0]\nq_end = { grid = 3 }\nduration = 1.0\n",
        "[[transfer]] 1: q_end = {\"grid\": 3}: joints ['joint1', 'joint2'] have no position "
        "limits in the URDF: give low (and high), 2 numbers",
    ),
    # an audit found these run: no payload gave 0 rows and exit 0, a max_duration of more
    # than 1e9 periods error rows at run time, and velocity limits named the value twice
    (
        "[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n"
        "duration = 0.4\npayload = []\n",
        "[[transfer]] 1: payload = []: need at least one mass in kg (0.0: none)",
    ),
    (
        "max_duration = 1e9\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = [0.5, 0.5, 0.5]\nduration = ['min']\n",
        "top level (for [[transfer]] 1, 'cartesian'): max_duration = 1000000000.0: 1e+11 "
        "periods of dt = 0.01 s, more than 1e+09: give a shorter max_duration or a larger dt",
    ),
    (
        "velocity_limits = [-1.0, 1.0, 1.0]\n[[transfer]]\nrobot = 'cartesian'\n"
        "q0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\nduration = 0.4\n",
        "top level (for [[transfer]] 1, 'cartesian'): velocity_limits = [-1.0, 1.0, 1.0]: "
        "need 3 values > 0 (inf for none)",
    ),
    ("dt = 0.01\n", "top level: transfer = null: need one or more [[transfer]] blocks"),
    ("dt = [\n", "not valid TOML"),
]


@pytest.mark.parametrize("text, match", BAD_SPECS)
def test_bad_spec_is_one_line_exit_2_before_anything_runs(tmp_path, capsys, text, match):
    spec, out = _write(tmp_path, text), tmp_path / "r.parquet"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 2
    cap = capsys.readouterr()
    assert cap.err.startswith("ddp-pin: error: ") and cap.err.count("\n") == 1, cap.err
    assert match in cap.err, cap.err
    assert cap.out == "" and not out.exists()  # refused before any engine started


@pytest.mark.parametrize("via_cli", [True, False])
def test_more_local_workers_than_cores_is_refused_before_anything_runs(
    tmp_path, capsys, monkeypatch, via_cli
):
    # 1000 worker processes on 2 cores would each load the robot models: refused, naming
    # the value, the range this machine allows and the way to a cluster
    # (the module, not the function `ddp_pin.sweep` that the package exports)
    monkeypatch.setattr(sys.modules["ddp_pin.sweep"], "usable_cores", lambda: 2)
    spec, out = _write(tmp_path, SPEC16), tmp_path / "r.parquet"
    if via_cli:
        assert main(["sweep", str(spec), "--out", str(out), "--workers", "3"]) == 2
        cap = capsys.readouterr()
        assert cap.err.count("\n") == 1 and cap.out == "", cap
        assert "--workers 3: this process may use 2 cores" in cap.err, cap.err
        assert "0 to 2 workers" in cap.err and "--scheduler ADDRESS" in cap.err, cap.err
    else:
        with pytest.raises(DdpPinError, match=r"workers = 3: .* 0 to 2 workers .* scheduler="):
            sweep(spec, out, workers=3)
    assert not out.exists()


def test_a_sweep_says_once_that_it_compiles_and_only_for_a_good_spec(tmp_path, capsys, monkeypatch):
    import ddp_pin.dynamics

    monkeypatch.setattr(
        ddp_pin.dynamics, "compile_pending", lambda integrator, position_space=False: True
    )
    spec, out = (
        _write(tmp_path, SPEC16.replace("[[transfer]]", "max_iter = 2\n[[transfer]]")),
        tmp_path / "r",
    )
    bad = _write(tmp_path, "dt = [\n", "bad.toml")
    assert main(["sweep", str(bad), "--out", str(out), "--workers", "0"]) == 2
    assert "compiling" not in capsys.readouterr().err
    main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--no-progress"])
    cap = capsys.readouterr()
    assert cap.err.count("compiling the solver numba kernels") == 1, cap.err
    assert cap.out.startswith(f"{spec}: 16 rows")  # the header first, then the notice


def test_a_sweep_row_with_damping_is_the_direct_damped_solve(tmp_path):
    spec = _write(
        tmp_path,
        "dt = 0.01\nintegrator = 'semi-implicit'\n[[transfer]]\nrobot = 'ma23'\n"
        "q0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\nduration = 0.4\n"
        "damping = [2.0, 5.0, 1.0]\n",
    )
    out = tmp_path / "r"
    sweep(spec, out, workers=0, progress=False)
    table = read_results(out).to_pylist()
    assert len(table) == 1 and table[0]["damping"] == [2.0, 5.0, 1.0]
    direct = solve(
        make_problem(
            "ma23", [0.1] * 3, [0.5] * 3, 0.4, integrator="semi-implicit", damping=[2.0, 5.0, 1.0]
        )
    )
    assert table[0]["cost"] == direct.cost and table[0]["status"] == "converged"
    with pytest.raises(SpecError, match=r"\[\[transfer\]\] 1: damping = \[1.0\]: need 3"):
        load_spec(
            _write(
                tmp_path,
                SPEC16.replace("robot", "damping = [1.0]\nrobot").replace("cartesian", "ma23"),
                "bad.toml",
            )
        )


# ------------------------------------------------ URDFs without effort limits, continuous joints


@pytest.mark.parametrize(
    "spec",
    [
        "[[transfer]]\nrobot = 'double_pendulum'\nu_min = -5.0\nu_max = 5.0\n"
        "q0 = [0.5, 0.0]\nq_end = [0.3, 0.0]\nduration = 1.0\n",
        "u_min = -5.0\nu_max = [5.0, 5.0]\n[[transfer]]\nrobot = 'double_pendulum'\n"
        "q0 = [0.5, 0.0]\nq_end = [0.3, 0.0]\nduration = 1.0\n",
    ],
    ids=["in-the-block", "at-the-top-level"],
)
def test_a_urdf_without_effort_limits_runs_with_the_spec_bounds(tmp_path, spec):
    """example-robot-data's double pendulum has effort = 0: the spec's u_min/u_max are used
    (a tester found every such spec refused, the message blaming dt)."""
    res = sweep(spec, tmp_path / "r.parquet", workers=0, progress=False)
    (row,) = res.table.to_pylist()
    assert row["u_min"] == [-5.0, -5.0] and row["u_max"] == [5.0, 5.0]
    ref = solve(make_problem("double_pendulum", [0.5, 0.0], [0.3, 0.0], 1.0, u_min=-5, u_max=5))
    assert row["status"] == ref.status.value == "converged"
    # the same problem and solver, deterministic: equal but for nothing
    assert row["cost"] == pytest.approx(ref.cost, rel=1e-12)


#: two continuous joints (nq = 4, nv = 2), effort limits given (the tester's cont.urdf)
CONT = """<robot name="chain"><link name="base"/>
  <link name="l0"><inertial><origin xyz="0 0 0.25"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j0" type="continuous"><parent link="base"/><child link="l0"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/><limit effort="100" velocity="5"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.25"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="l0"/><child link="l1"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/><limit effort="100" velocity="5"/></joint>
</robot>
"""


def test_continuous_joints_take_one_angle_per_joint(tmp_path):
    """q0/q_end take one angle per continuous joint, as ``ddp-pin solve`` and make_problem
    do (a tester found them refused, the message asking for exactly that); Pinocchio's
    (cos, sin) form gives the same rows, in angles."""
    urdf = tmp_path / "cont.urdf"
    urdf.write_text(CONT)
    q0, q_end = [3.1, -3.1], [-3.1, 3.1]
    pin_form = [v for a in q0 for v in (math.cos(a), math.sin(a))]
    spec = f'[[transfer]]\nrobot = "{urdf}"\nq0 = {q0}\nq_end = {q_end}\nduration = 1.0\n'
    rows = load_spec(spec).rows
    assert rows[0]["q0"] == q0 and rows[0]["q_end"] == q_end
    (pin_row,) = load_spec(spec.replace(f"q0 = {q0}", f"q0 = {pin_form}")).rows
    # atan2 of (cos, sin) rounds the angle by a few ulps
    np.testing.assert_allclose(pin_row["q0"], q0, rtol=0, atol=1e-15)
    res = sweep(spec, tmp_path / "r.parquet", workers=0, progress=False)
    (row,) = res.table.to_pylist()
    assert row["q0"] == q0 and row["q_end"] == q_end
    ref = solve(make_problem(load_robot(urdf), q0, q_end, 1.0))
    assert row["status"] == ref.status.value == "converged"
    assert row["cost"] == pytest.approx(ref.cost, rel=1e-12)  # the same problem


def test_grids_and_random_samples_over_continuous_joints_are_in_angle(tmp_path):
    """A grid or random sample on a robot with continuous joints has one angle per joint,
    [-pi, pi] by default on a continuous joint (they were refused for nq != nv)."""
    head = "u_min = -5.0\nu_max = 5.0\n[[transfer]]\nrobot = 'double_pendulum_continuous'\n"
    rows = load_spec(
        head + "q0 = { random = 4, seed = 3, low = [-4.0, -1.0], high = [4.0, 1.0] }\n"
        "q_end = { grid = [3, 2] }\nduration = 1.0\n"
    ).rows
    assert len(rows) == 4 * 6
    goals = [r["q_end"] for r in rows[:6]]
    assert goals == [[a, b] for a in (-math.pi, 0.0, math.pi) for b in (-math.pi, math.pi)]
    starts = np.array([r["q0"] for r in rows[::6]])
    np.testing.assert_array_equal(
        starts, np.random.default_rng(3).uniform([-4.0, -1.0], [4.0, 1.0], size=(4, 2))
    )
    # a row of a grid solves the transfer between those angles
    spec = (
        head + "q0 = [0.5, 0.0]\nq_end = { grid = [1, 2], low = [0.3, -0.2], high = [0.3, 0.2] }\n"
    )
    spec += "duration = 1.0\n"
    res = sweep(spec, tmp_path / "r.parquet", workers=0, progress=False)
    for row in res.table.to_pylist():
        assert row["q_end"] in ([0.3, -0.2], [0.3, 0.2])
        ref = solve(
            make_problem(
                "double_pendulum_continuous", [0.5, 0.0], row["q_end"], 1.0, u_min=-5, u_max=5
            )
        )
        assert row["status"] == ref.status.value
        assert row["cost"] == pytest.approx(ref.cost, rel=1e-12)  # the same problem


def test_samples_on_an_arm_with_continuous_joints():
    """The Kinova arm (3 of its 6 joints continuous): its default box is its URDF limits
    on the revolute joints and [-pi, pi] on the continuous ones, in angle."""
    robot = load_robot("kinova")
    m = robot.model
    assert len(robot.continuous_joints()) == 3 and (robot.nq, robot.nv) == (9, 6)
    low, high = [], []
    for jid in range(1, m.njoints):
        j = m.joints[jid]
        if j.nq == 2:
            low.append(-math.pi)
            high.append(math.pi)
        else:
            low.append(robot.lower_limit[j.idx_q])
            high.append(robot.upper_limit[j.idx_q])
    sw = load_spec(
        "[[transfer]]\nrobot = 'kinova'\nq0 = { random = 5, seed = 1 }\n"
        "q_end = { grid = 1 }\nduration = 1.0\n"
    )
    starts = np.array([r["q0"] for r in sw.rows])
    np.testing.assert_array_equal(starts, np.random.default_rng(1).uniform(low, high, (5, 6)))
    mid = [(a + b) / 2 for a, b in zip(low, high)]
    assert all(r["q_end"] == mid for r in sw.rows)


def test_bad_spec_from_the_api_raises_spec_error():
    with pytest.raises(SpecError, match=r"q0 = \[0.1\]: need 3 numbers") as info:
        sweep(
            {
                "transfer": [
                    {"robot": "cartesian", "q0": [0.1], "q_end": [0.5] * 3, "duration": 0.4}
                ]
            },
            "never-written.parquet",
            workers=0,
        )
    assert isinstance(info.value, ValueError)
    assert not Path("never-written.parquet").exists()


def test_out_must_be_a_folder_and_engine_arguments(tmp_path):
    f = tmp_path / "r.parquet"
    f.write_text("x")
    with pytest.raises(Exception, match="is a file; it names a folder"):
        sweep(SPEC16, f, workers=0)
    with pytest.raises(Exception, match="workers = -1: need an integer >= 0"):
        sweep(SPEC16, tmp_path / "a", workers=-1)
    with pytest.raises(Exception, match="not both"):
        sweep(SPEC16, tmp_path / "a", workers=2, scheduler="tcp://127.0.0.1:1")


def test_unreachable_scheduler(tmp_path):
    port = _free_port()  # nothing listens there
    with pytest.raises(
        DdpPinError, match=f"cannot reach the Dask scheduler 'tcp://127.0.0.1:{port}'"
    ):
        sweep(SPEC16, tmp_path / "r", scheduler=f"tcp://127.0.0.1:{port}", timeout=0.5)


def _foreign_server(mode):
    """A TCP server on 127.0.0.1 that is no Dask scheduler; its port.

    ``silent`` accepts and never answers; ``http`` answers like a web server.
    """
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def loop():
        while True:
            conn, _ = srv.accept()
            held.append(conn)  # a silent server keeps its connections open
            if mode == "http":
                conn.recv(100)
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 4)

    threading.Thread(target=loop, daemon=True).start()
    return srv.getsockname()[1]


@pytest.mark.parametrize(
    "mode, match",
    [
        ("silent", "accepted the connection but sent no Dask handshake within 1 s"),
        ("http", "does not answer as a Dask scheduler (its reply is not Dask's protocol"),
    ],
)
def test_a_scheduler_address_that_is_no_dask_scheduler(tmp_path, capsys, mode, match):
    """An audit found a silent server hang the sweep for ever (distributed waits for the
    handshake without a deadline) and an HTTP server end it in a 3 EiB MemoryError."""
    addr = f"tcp://127.0.0.1:{_foreign_server(mode)}"
    box = []

    def run():
        try:
            sweep(SPEC16, tmp_path / "r", scheduler=addr, timeout=0.5, progress=False)
        except BaseException as exc:  # noqa: BLE001 - checked below
            box.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(30)
    assert not thread.is_alive(), "the sweep still waits for the scheduler after 30 s"
    assert len(box) == 1 and isinstance(box[0], DdpPinError), box
    assert match in str(box[0]) and addr in str(box[0])
    if mode == "http":  # the command line: one line, exit 2
        spec = _write(tmp_path, SPEC16)
        assert main(["sweep", str(spec), "--out", str(tmp_path / "s"), "--scheduler", addr]) == 2
        err = capsys.readouterr().err
        assert err.startswith("ddp-pin: error: ") and err.count("\n") == 1, err
        assert match in err


def test_an_out_folder_with_other_files_is_refused(tmp_path, capsys):
    """pyarrow reads every file of the folder as Parquet: an audit found a sweep write its
    parts beside a README, after which ``pyarrow.parquet.read_table(out)`` failed."""
    import pyarrow.parquet as pq

    spec, out = _write(tmp_path, SPEC16), tmp_path / "r.parquet"
    args = ["sweep", str(spec), "--workers", "0", "--no-progress"]
    out.mkdir()
    (out / "README.txt").write_text("my study")
    assert main([*args, "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1, cap  # before the header line too
    assert "holds files that are not a sweep's part-*.parquet (README.txt)" in cap.err
    assert sorted(p.name for p in out.iterdir()) == ["README.txt"]
    # --trajectories inside --out: its .npz files would be read as Parquet too
    fresh = tmp_path / "fresh.parquet"
    assert main([*args, "--out", str(fresh), "--trajectories", str(fresh / "traj")]) == 2
    assert "is inside --out" in capsys.readouterr().err and not (fresh / "traj").exists()
    # a clean run is readable by plain pyarrow; hidden names (pyarrow skips them) are allowed
    assert main([*args, "--out", str(fresh)]) == 0
    (fresh / ".notes").write_text("kept")
    assert pq.read_table(fresh).num_rows == 16 == read_results(fresh).num_rows
    # a broken part: one line naming it, not a pyarrow traceback
    (fresh / "part-zzzz-00000.parquet").write_text("not parquet")
    assert main([*args, "--out", str(fresh), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "part-zzzz-00000.parquet' cannot be read as a part of a sweep" in err, err
    assert err.count("\n") == 1


def test_a_resume_with_another_spec_says_which_rows_are_not_its_own(tmp_path, capsys):
    """The folder keeps the rows of the earlier spec; the summary says so (an audit found
    them counted among the new spec's rows without a word)."""
    out = tmp_path / "r.parquet"
    sweep(SPEC16, out, workers=0, progress=False)
    other = SPEC16.replace("duration = [0.4, 0.6]", "duration = [0.4, 0.5]")
    res = sweep(other, out, workers=0, progress=False, resume=True)
    assert (res.new, res.skipped, res.stale, res.table.num_rows) == (8, 8, 8, 24)
    assert "note: 8 of these rows are not rows of this spec" in res.summary()
    again = sweep(SPEC16, tmp_path / "s.parquet", workers=0, progress=False)
    assert again.stale == 0 and "note:" not in again.summary()


def test_a_resume_with_an_edited_spec_reads_back_in_its_order(tmp_path):
    """A duration inserted before the others moves the kept rows: their stored index was
    the old spec's, two rows shared an index and the table came back out of spec order
    (session 22's audit)."""
    out = tmp_path / "r.parquet"
    sweep(SPEC16, out, workers=0, progress=False)
    edited = SPEC16.replace("duration = [0.4, 0.6]", "duration = [0.3, 0.4, 0.6]")
    res = sweep(edited, out, workers=0, progress=False, resume=True)
    assert (res.new, res.skipped, res.stale) == (8, 16, 0)
    want = [(r["id"], r["block"], r["index"]) for r in load_spec(edited).rows]
    for table in (res.table, read_results(out)):
        got = list(zip(*(table.column(c).to_pylist() for c in ("id", "block", "index"))))
        assert got == want
    assert res.table.column("cost").to_pylist() == read_results(out).column("cost").to_pylist()


def test_a_script_without_a_main_guard_is_told_why_the_cluster_fails(tmp_path):
    """Dask's workers import the calling script again: without ``if __name__ ==
    '__main__':`` the cluster cannot start; an audit found only 'Nanny failed to start'."""
    script = tmp_path / "study.py"
    script.write_text(
        "from ddp_pin import sweep\n"
        f"sweep({SPEC16!r}, {str(tmp_path / 'r.parquet')!r}, workers=1, progress=False)\n"
    )
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode != 0
    assert "DdpPinError: cannot start a local Dask cluster of 1 worker (" in proc.stderr
    assert "call sweep under `if __name__ == '__main__':`" in proc.stderr


# ------------------------------------------------------------------------- output, views


def test_error_rows_are_data(tmp_path, monkeypatch):
    """A row whose solve raises is written with status error and its message."""
    import ddp_pin.sweep as sweep_module

    sw = load_spec(SPEC16)
    calls = []

    def boom(problem, options=None, initial_guess=None):
        calls.append(problem.duration)
        raise RuntimeError("kaputt")

    monkeypatch.setattr(sys.modules["ddp_pin.sweep"], "solve", boom)
    assert sweep_module is not None
    res = sweep(sw, tmp_path / "r.parquet", workers=0, progress=False)
    assert res.counts == {"error": 16} and len(calls) == 16
    row = res.table.to_pylist()[0]
    assert row["error"] == "RuntimeError: kaputt" and row["cost"] is None
    assert (
        main(
            [
                "sweep",
                str(_write(tmp_path, SPEC16)),
                "--out",
                str(tmp_path / "s"),
                "--workers",
                "0",
                "--no-progress",
            ]
        )
        == 1
    )


def test_progress_bar_on_a_terminal_and_in_a_log():
    class Tty(list):
        def write(self, s):
            self.append(s)

        def flush(self):
            pass

        def isatty(self):
            return True

    tty = Tty()
    bar = _Progress(4, tty)
    bar.update([{"status": "converged"}] * 3)
    bar.update([{"status": "infeasible"}])
    text = "".join(tty)
    assert text.startswith("\r[") and text.endswith("\n")
    assert "4/4 rows  1 not converged" in text and "ETA 0:00" in text

    class Log(Tty):
        def isatty(self):
            return False

    log = Log()
    bar = _Progress(20, log)
    for _ in range(20):
        bar.update([{"status": "converged"}])
    lines = "".join(log).splitlines()
    assert len(lines) == 10 and lines[-1].startswith("[" + "#" * 24 + "] 20/20 rows")


def test_sweep_plots(tmp_path):
    spec = """
[[transfer]]
robot = "cartesian"
q0 = [0.1, 0.1, 0.1]
q_end = { grid = [3, 3, 1], low = [0.3, 0.3, 0.9], high = [1.3, 1.3, 0.9] }
duration = [0.4, 0.6]
payload = [0.0, 2.0]
"""
    res = sweep(spec, tmp_path / "r.parquet", workers=0, progress=False)
    assert res.counts["converged"] > 0 and res.counts.get("infeasible", 0) > 0
    fig = sweep_plots(res.table)
    ax1, ax2, ax3 = fig.axes[:3]
    assert ax1.get_xlabel() == "duration [s]" and ax1.get_yscale() == "log"
    legend = [t.get_text() for t in ax1.get_legend().get_texts()]
    assert legend[0].startswith("0 kg (") and legend[1].startswith("2 kg (")
    assert ax2.get_xlabel() == "q_end[0]" and ax2.get_ylabel() == "q_end[1]"
    # the bars are the fraction of rows not converged, per duration and payload
    rows = res.table.to_pylist()
    heights = [b.get_height() for b in ax3.patches]
    expected = [
        np.mean(
            [r["status"] != "converged" for r in rows if r["payload"] == p and r["duration"] == d]
        )
        for p in (0.0, 2.0)
        for d in (0.4, 0.6)
    ]
    assert heights == pytest.approx(expected)
    fig2 = sweep_plots(tmp_path / "r.parquet", heat=("q_end[1]", "q_end[0]"))
    assert fig2.axes[1].get_xlabel() == "q_end[1]"
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(fig2)


def test_sweep_plots_draw_one_robot_a_figure(tmp_path, capsys):
    """Two robots on one grid: their heat-map cells were the median of the Cartesian arm's
    cost and MA23's (52000, no transfer's), in m and rad at once. The plots now take one
    robot (``robot=``, refused without it when there are several) and the CLI writes one
    figure per robot; unknown coordinates are refused with the valid ones named."""
    spec = tmp_path / "two.toml"
    block = (
        "q0 = [0.1, 0.1, 0.1]\nq_end = {{ grid = [2, 2, 1], low = [0.3, 0.3, 0.5], high = "
        "[0.7, 0.7, 0.5] }}\nduration = [0.5]\n"
    )
    spec.write_text(
        "".join(f'[[transfer]]\nrobot = "{r}"\n' + block.format() for r in ("cartesian", "ma23"))
    )
    out = tmp_path / "r.parquet"
    argv = ["sweep", str(spec), "--out", str(out), "--workers", "0", "--no-progress"]
    assert main([*argv, "--plot", str(tmp_path / "m.png")]) == 0
    assert "m_cartesian.png" in capsys.readouterr().out
    assert (tmp_path / "m_cartesian.png").is_file() and (tmp_path / "m_ma23.png").is_file()
    assert not (tmp_path / "m.png").exists()
    with pytest.raises(ProblemError, match=r"holds 2 robots \(cartesian, ma23\): give robot="):
        sweep_plots(out)
    rows = [r for r in read_results(out).to_pylist() if r["robot"] == "ma23"]
    fig = sweep_plots(out, robot="ma23")
    grid = fig.axes[1].collections[0].get_array()
    assert sorted(np.asarray(grid).ravel().tolist()) == pytest.approx(
        sorted(r["cost"] for r in rows)
    )
    assert fig._suptitle.get_text() == "ma23"
    for kw, match in (
        ({"robot": "x"}, "robot = 'x' is not in the table; its robots: cartesian, ma23"),
        ({"robot": "ma23", "heat": ("q_end[0]", "foo")}, "heat = 'foo' names no coordinate"),
        ({"robot": "ma23", "heat": ("q_end[7]", "q_end[0]")}, r"0 <= i < 3"),
        ({"robot": "ma23", "value": "foo"}, "value = 'foo' names no coordinate"),
    ):
        with pytest.raises(ProblemError, match=match):
            sweep_plots(out, **kw)
    import matplotlib.pyplot as plt

    plt.close("all")


def test_read_results_json_roundtrip(tmp_path):
    res = sweep(SPEC16, tmp_path / "r.parquet", workers=0, progress=False)
    rows = res.table.to_pylist()
    assert json.loads(json.dumps(rows, default=str))[0]["id"] == rows[0]["id"]
    assert res.table.schema.field("q0").type.value_type.bit_width == 64
    assert os.path.basename(str(res.out)) == "r.parquet"


SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="cart"><inertial><mass value="{mass}"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-5" upper="5" effort="10" velocity="10"/></joint>
</robot>
"""


def test_a_resumed_sweep_solves_again_the_rows_of_a_changed_urdf(tmp_path):
    """Row ids hash the robot's model, not only its path: after the URDF's mass doubles, a
    resumed sweep solves its rows again (an audit found the old, lighter answers kept)."""
    urdf = tmp_path / "slider.urdf"
    spec = tmp_path / "s.toml"
    spec.write_text(
        f'[[transfer]]\nrobot = "{urdf}"\nq0 = [0.0]\nq_end = [1.0]\nduration = [1.0, 2.0]\n'
    )
    out = tmp_path / "r.parquet"
    urdf.write_text(SLIDER.format(mass=2.0))
    first = sweep(spec, out, workers=0, progress=False)
    urdf.write_text(SLIDER.format(mass=4.0))
    again = sweep(spec, out, workers=0, progress=False, resume=True)
    assert (first.new, again.new, again.skipped) == (2, 2, 0)
    from ddp_pin.sweep import load_spec

    ids = {r["id"] for r in load_spec(spec).rows}  # the spec's rows on the heavy slider
    heavy = {r["duration"]: r["cost"] for r in again.table.to_pylist() if r["id"] in ids}
    ref = solve(make_problem(load_robot(urdf), [0.0], [1.0], 1.0))
    assert heavy[1.0] == pytest.approx(ref.cost, rel=1e-9)
    unchanged = sweep(spec, out, workers=0, progress=False, resume=True)
    assert (unchanged.new, unchanged.skipped) == (0, 2)


def test_plots_of_a_sweep_of_min_rows_none_found(tmp_path):
    """A sweep of ``duration = "min"`` rows only, none feasible up to max_duration: an
    audit found ``--plot`` end in a numpy traceback (no fixed duration to name)."""
    spec = (
        "max_duration = 0.05\n[[transfer]]\nrobot = 'cartesian'\nq0 = [0.1, 0.1, 0.1]\n"
        "q_end = { grid = [2, 2, 1], low = [0.5, 0.5, 0.5], high = [0.6, 0.6, 0.5] }\n"
        "duration = 'min'\n"
    )
    res = sweep(spec, tmp_path / "r.parquet", workers=0, progress=False)
    assert res.counts == {"infeasible": 4}
    fig = sweep_plots(res.table)
    assert fig.axes[1].get_title() == "cost at 0 kg (blank: not converged)"


@pytest.mark.parametrize("longest", ["stalled", "infeasible"])
def test_a_min_row_without_a_feasible_duration_is_not_called_infeasible_unproved(
    monkeypatch, longest
):
    """An audit found every such row written ``infeasible``, also when the longest solve
    of the search had stalled (no verdict): the row takes that solve's status."""
    from ddp_pin.duration import DurationSolve, MinDurationResult

    sweep_module = sys.modules["ddp_pin.sweep"]  # ddp_pin.sweep is also the function

    solves = [
        DurationSolve(1, 0.01, "infeasible", 0.4, 3, 0.01, False),
        DurationSolve(5, 0.05, longest, 0.02, 500, 0.5, False),
        DurationSolve(3, 0.03, "infeasible", 0.1, 9, 0.02, False),
    ]
    found = MinDurationResult(math.nan, 0, 0.01, False, None, None, solves, 0.6, "none")
    monkeypatch.setattr(sweep_module, "min_duration", lambda *a, **k: found)
    spec = SPEC16.replace("duration = [0.4, 0.6]", "duration = 'min'\nmax_duration = 0.05")
    rec, res = sweep_module.solve_row(load_spec(spec).rows[0])
    assert res is None and rec["error"] is None
    assert rec["status"] == longest and rec["iterations"] == 512
    assert rec["terminal_error"] == 0.02 and math.isnan(rec["cost"])


def test_two_durations_of_the_same_periods_and_a_file_that_is_no_table(tmp_path):
    """An audit's spec ran N = 40 twice as two rows (0.4 and 0.40000000001 s; `tradeoff`
    refuses that), and `read_results` of a TOML file raised pyarrow's ArrowInvalid."""
    spec = (
        '[[transfer]]\nrobot = "cartesian"\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\n'
        "duration = [0.4, 0.40000000001]\n"
    )
    with pytest.raises(SpecError, match=r"0.4 s and 0.40000000001 s are both N = 40 periods"):
        load_spec(spec)
    assert len(load_spec(spec.replace("0.40000000001", "0.4")).rows) == 1  # a duplicate
    toml = tmp_path / "s.toml"
    toml.write_text(spec)
    with pytest.raises(DdpPinError, match="is not a Parquet table"):
        read_results(toml)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ProblemError, match="no rows: nothing to plot"):
        sweep_plots(tmp_path / "empty")
