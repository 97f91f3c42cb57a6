"""Output paths of every command are refused before the work: one line, exit 2.

`ddp_pin.cli._check_out_folder` (folders: ``tradeoff --out``, ``sweep --out``,
``--trajectories``, ``reproduce --out``), `ddp_pin.cli._check_plot` (``sweep --plot``) and
`ddp_pin.result.check_writable` (files: ``solve --out``, ``play --html``, ...).
"""

import importlib
import os
import time

import pytest

from ddp_pin.cli import main

TRANSFER = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5"]
SPEC = 'robot = "cartesian"\nq0 = [0.1, 0.1, 0.1]\nq_end = [0.5, 0.5, 0.5]\nduration = 0.4\n'
TRADEOFF = ["tradeoff", *TRANSFER, "--durations", "0.4", "0.5"]
SWEEP = ["sweep", "{spec}", "--workers", "0", "--no-progress"]
PROC = "/proc" if os.path.isdir("/proc") else None  # a virtual file system (Linux)


def _one_error_line(err: str) -> str:
    """The single ``ddp-pin: error:`` line of stderr (no traceback)."""
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("ddp-pin: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Record each solve or sweep that starts (none should)."""
    calls = []

    def record(*args, **kwargs):
        calls.append(args)
        raise AssertionError("the work started before the output path was checked")

    # the modules themselves: ddp_pin.tradeoff and ddp_pin.sweep name functions too
    for module, name in (
        ("ddp_pin.tradeoff", "solve"),
        ("ddp_pin.tradeoff", "min_duration"),
        ("ddp_pin.sweep", "sweep"),
        ("ddp_pin.solver", "solve"),
    ):
        monkeypatch.setattr(importlib.import_module(module), name, record)
    return calls


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        ([*TRADEOFF, "--out", "{afile}/sub"],
         "--out '{afile}/sub': '{afile}' is a file, not a folder"),
        ([*TRADEOFF, "--out", "{afile}"], "--out '{afile}': '{afile}' is a file, not a folder"),
        (["tradeoff", *TRANSFER, "--from-min", "3", "--out", "{afile}/a/b"],
         "'{afile}' is a file, not a folder"),
        ([*SWEEP, "--out", "{afile}/o.parquet"],
         "--out '{afile}/o.parquet': '{afile}' is a file, not a folder"),
        ([*SWEEP, "--out", "{tmp}/o.parquet", "--trajectories", "{afile}/t"],
         "--trajectories '{afile}/t': '{afile}' is a file, not a folder"),
        ([*SWEEP, "--out", "{tmp}/o.parquet", "--plot", "{afile}/p.png"],
         "--plot '{afile}/p.png': '{afile}' is a file, not a folder"),
        ([*SWEEP, "--out", "{tmp}/o.parquet", "--plot", "{tmp}/p.txt"],
         "--plot '{tmp}/p.txt': matplotlib cannot write a .txt file; use a "),
        ([*SWEEP, "--out", "{tmp}/o.parquet", "--plot", "{tmp}/p"],
         "--plot '{tmp}/p': matplotlib cannot write a file without a suffix; use a "),
        ([*SWEEP, "--out", "{tmp}/o.parquet", "--plot", "{tmp}"],
         "--plot '{tmp}': it is a directory; give a file name"),
        ([*SWEEP, "--out", "{tmp}/fig.parquet", "--plot"],
         "--plot '{tmp}/fig.png': it is a directory; give a file name"),
    ],
    ids=["tradeoff-under-file", "tradeoff-file", "tradeoff-from-min", "sweep-out",
         "sweep-trajectories", "sweep-plot-under-file", "sweep-plot-suffix",
         "sweep-plot-no-suffix", "sweep-plot-folder", "sweep-default-plot"],
)  # fmt: skip
def test_output_path_refused_before_any_work(tmp_path, capsys, no_work, argv, match):
    afile = tmp_path / "afile.json"
    afile.write_text("")
    (tmp_path / "fig.png").mkdir()  # where the default --plot of fig.parquet would go
    spec = tmp_path / "s.toml"
    spec.write_text("dt = 0.01\n[[transfer]]\n" + SPEC)
    before = sorted(tmp_path.iterdir())
    fill = {"afile": afile, "tmp": tmp_path, "spec": spec}
    t0 = time.perf_counter()
    assert main([a.format(**fill) for a in argv]) == 2
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    line = _one_error_line(captured.err)
    assert match.format(**fill) in line
    assert captured.out == ""  # no "1 rows, on ..." nor a row of the tradeoff
    assert not no_work and sorted(tmp_path.iterdir()) == before  # nothing solved, nothing made
    assert elapsed < 3.0  # the checks only (loading matplotlib for --plot included)


@pytest.mark.skipif(PROC is None, reason="no /proc")
@pytest.mark.parametrize(
    "argv",
    [
        [*TRADEOFF, "--out", "/proc/ddp-pin-nowhere"],
        ["solve", *TRANSFER, "--duration", "0.4", "--out", "/proc/ddp-pin-nowhere.json"],
        ["reproduce", "--quick", "--out", "/proc/ddp-pin-nowhere"],
        [*SWEEP, "--out", "/proc/ddp-pin-nowhere.parquet"],
    ],
    ids=["tradeoff", "solve", "reproduce", "sweep"],
)
def test_output_on_a_virtual_file_system_is_refused_first(tmp_path, capsys, no_work, argv):
    """/proc passes ``os.access(W_OK)`` for root, yet nothing can be made there."""
    spec = tmp_path / "s.toml"
    spec.write_text("[[transfer]]\n" + SPEC)
    assert main([a.format(spec=spec) for a in argv]) == 2
    captured = capsys.readouterr()
    line = _one_error_line(captured.err)
    assert f"'{argv[-1]}': no file can be made in '/proc'" in line
    assert captured.out == "" and not no_work


def test_sweep_default_plot_still_written(tmp_path, capsys):
    """The checks leave good paths alone: the sweep runs and draws its figure."""
    spec = tmp_path / "s.toml"
    spec.write_text("[[transfer]]\n" + SPEC)
    out = tmp_path / "new" / "o.parquet"
    argv = ["sweep", str(spec), "--out", str(out), "--workers", "0", "--no-progress"]
    assert main([*argv, "--trajectories", str(tmp_path / "t"), "--plot"]) == 0
    assert (tmp_path / "new" / "o.png").is_file() and len(list((tmp_path / "t").iterdir())) == 1
    assert not [p for p in tmp_path.rglob(".ddp-pin-probe-*")]  # the probes are removed


def test_tradeoff_writes_into_a_new_nested_folder(tmp_path, capsys):
    out = tmp_path / "a" / "b"
    assert main([*TRADEOFF, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "tradeoff.csv",
        "tradeoff.json",
        "tradeoff.png",
    ]


def test_write_tradeoff_under_a_file_is_one_line(tmp_path):
    """The API refuses too (a file made after the CLI's check), as a DdpPinError."""
    from ddp_pin import DdpPinError
    from ddp_pin.tradeoff import TradeoffResult, write_tradeoff

    (tmp_path / "f").write_text("")
    with pytest.raises(DdpPinError, match=r"out_dir '.*f/t': '.*f' is a file, not a folder"):
        write_tradeoff(TradeoffResult([], None, None, [], 0.0), tmp_path / "f" / "t")
