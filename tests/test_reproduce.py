import csv
import json
import sys

import pytest

from ddp_pin.cli import main
from ddp_pin.reproduce import (
    FIGURES,
    QUICK,
    _write_playbacks,
    monotone_decreasing,
    reproduce,
    smoothness,
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One quick reproduction (no playback pages), shared by the tests of this module."""
    out = tmp_path_factory.mktemp("reproduction")
    lines = []
    checks = reproduce(out, quick=True, html=False, progress=lines.append)
    return out, checks, lines


def test_quick_run_writes_every_figure(quick_run):
    out, _, _ = quick_run
    for name in FIGURES.values():
        path = out / name
        assert path.is_file(), name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_table1_has_header_and_decreasing_cost(quick_run):
    out, _, _ = quick_run
    with open(out / "table1.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert set(rows[0]) >= {"iteration", "L", "rho", "difference"}
    assert [int(r["iteration"]) for r in rows] == list(range(1, len(rows) + 1))
    assert len(rows) >= 3
    # the first row is the initial guess (no difference, as in the paper's Table 1); after
    # it the energy L decreases as the multipliers pull the torques back into the bounds,
    # and every step decreases the function it minimises
    assert rows[0]["difference"] == ""
    L = [float(r["L"]) for r in rows[1:]]
    assert monotone_decreasing(L)
    assert all(float(r["difference"]) > 0 for r in rows[1:])


def test_report_mentions_every_figure(quick_run):
    out, _, _ = quick_run
    text = (out / "report.md").read_text()
    for name in FIGURES.values():
        assert f"]({name})" in text, name
    assert "Quick run" in text and "Table 1" in text


def test_summary_is_the_list_of_checks(quick_run):
    out, checks, _ = quick_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary == checks
    assert isinstance(summary, list) and len(summary) >= 20
    for c in summary:
        assert set(c) == {"claim", "value", "holds"}
        assert isinstance(c["claim"], str) and c["claim"]
        assert isinstance(c["value"], (int, float, str))
        assert isinstance(c["holds"], bool)
    # claims that do not depend on the reduced set: the default method meets its goal and
    # bounds, the costs agree with REFERENCE.md's independent solvers
    by_claim = {c["claim"]: c for c in summary}
    for key in ("every experiment reaches its goal", "equals REFERENCE.md's 205618.526",
                "equals REFERENCE.md's 171717.686", "Default method: no torque outside"):
        match = [c for claim, c in by_claim.items() if key in claim]
        assert match and all(c["holds"] for c in match), key


def test_progress_one_line_per_experiment_with_time(quick_run):
    _, _, lines = quick_run
    assert len(lines) >= 8
    assert all(line.startswith("[") and " s] " in line for line in lines)
    assert "report.md" in lines[-1]


def test_no_playback_without_html(quick_run):
    out, _, _ = quick_run
    assert not list(out.glob("*.html"))


def test_playbacks_skip_with_a_note_when_view_is_missing(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ddp_pin.view", None)  # import raises ImportError
    notes = []
    assert _write_playbacks(tmp_path, [("x.html", None, None, {})], notes.append) == []
    assert notes and "skipped" in notes[0]


def test_smoothness_of_identical_and_shifted_trajectories():
    import types

    import numpy as np

    t = np.linspace(0.0, 0.4, 41)
    q = np.column_stack([0.1 + t, 0.1 + t, 0.1 + t])
    a = types.SimpleNamespace(t=t, q=q)
    b = types.SimpleNamespace(t=t[::4], q=q[::4] + 0.004)
    assert smoothness(a, a, 2, 0.4) == 0.0
    assert smoothness(a, b, 2, 0.4) == pytest.approx(0.01)  # 4 mm of 0.4 m


def test_cli_reproduce_quick(tmp_path, capsys):
    out = tmp_path / "repro"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-html"]) == 0
    assert "checks hold" in capsys.readouterr().out
    assert (out / "report.md").is_file() and (out / "summary.json").is_file()


def test_quick_config_is_reduced():
    assert QUICK.quick and len(QUICK.periods) < 4 and len(QUICK.weights) <= 2
