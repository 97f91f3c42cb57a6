import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ddp_pin import plots
from ddp_pin.cli import main
from ddp_pin.metrics import monotone_decreasing
from ddp_pin.reproduce import (
    FIGURES,
    FINDINGS,
    QUICK,
    reproduce,
    unexpected,
)
from ddp_pin.reproduce.playback import write_playbacks

#: claims that must be among the checks, each holding (beginnings of the claim): the
#: experiments of the paper whose outcome this code is responsible for.
NAMED_CLAIMS = (
    "Figs. 3-5: at T <= 11 ms",
    "Figs. 3-5: at T = 50 ms",
    "Figs. 3-5: S(T) grows",
    "Closed loop on the exact model tracks",
    "Fig. 5: the optimal torques never exceed",
    "Table 1: every step decreases",
    "Table 1: L(u) decreases",
    "Table 1: rho = 1",
    "Paper method, p = 1e7: terminal error",
    "Default method: goal reached",
    "Default method: L(u*) of test 1 equals",
    "Figs. 6-7 (Cartesian): Kp close to linear in tau, paper-like",
    "Fig. 8: alpha depends",
    "Fig. 9, exact load 4 kg: no static error",
    "Fig. 9, real load 2 kg: a static error",
    "Fig. 9, real load 6 kg: a static error",
    "Fig. 9: applied torques within",
    "Fig. 9: every run settles",
    "Fig. 12, exact load 4 kg",
    "Fig. 12, real load 2 kg",
    "Fig. 12, real load 6 kg",
    "Fig. 12: every run settles",
    "Fig. 11: the optimal torques",
    "Large amplitude: L(u*)",
    "MA23 closed loop, exact load 4 kg",
    "MA23 closed loop, real load 2 kg",
    "MA23 closed loop, real load 6 kg",
    "MA23 closed loop: every run settles",
    "MA23: the optimal torques",
    "Design sweep: the peak gain grows",
    "Design sweep: W = 2e7",
    "Default method: every experiment reaches",
    "Default method: no torque outside",
)


#: file name -> per axes (ylabel, [(label, xdata, ydata), ...]) of each figure the quick run
#: saved (filled by `quick_run`): what the PNGs show, without reading pixels.
FIGURE_DATA: dict = {}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One quick reproduction (no playback pages), shared by the tests of this module."""
    out = tmp_path_factory.mktemp("reproduction")
    lines = []
    save = plots.save_figure

    def record(fig, path, **kwargs):
        FIGURE_DATA[Path(path).name] = [
            (
                ax.get_ylabel(),
                [
                    (
                        ln.get_label(),
                        np.asarray(ln.get_xdata(), float),
                        np.asarray(ln.get_ydata(), float),
                    )
                    for ln in ax.get_lines()
                ],
            )
            for ax in fig.axes
        ]
        return save(fig, path, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots, "save_figure", record)
        checks = reproduce(out, quick=True, html=False, progress=lines.append)
    return out, checks, lines


def test_quick_run_writes_every_figure(quick_run):
    out, _, _ = quick_run
    for name in FIGURES.values():
        path = out / name
        assert path.is_file(), name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_figures_3_to_5_show_position_velocity_and_torque(quick_run):
    """The data of Figs. 3-5, one line per period: the third joint rests at 0.1 m and then
    at 0.5 m (position), starts and ends at rest with a positive peak (velocity), and its
    torque stays in +-100 N with the gravity share 4 g0 = 39.24 N on average (the mean of
    u_z over the move is m_z g0 exactly: the momentum is 0 at both ends). Position and
    velocity swapped, or another joint drawn, fail these."""
    quick_run  # noqa: B018  (fills FIGURE_DATA)
    periods = {f"T = {dt * 1e3:g} ms" for dt in QUICK.periods}
    curves = {}
    for key in ("fig03", "fig04", "fig05"):
        ((ylabel, lines),) = FIGURE_DATA[FIGURES[key]]
        curves[key] = [(x, y) for label, x, y in lines if label.split(" (")[0] in periods]
        assert len(curves[key]) == len(periods), (key, [ln[0] for ln in lines])
    assert FIGURE_DATA[FIGURES["fig03"]][0][0].endswith("position [m]")
    for t, q in curves["fig03"]:
        assert t[-1] == pytest.approx(0.4) and q[0] == pytest.approx(0.1, abs=1e-12)
        assert q[-1] == pytest.approx(0.5, abs=1e-8) and q.max() < 0.5 + 1e-8
    for t, v in curves["fig04"]:
        assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-8 and v.max() > 1.0
        # explicit Euler: the distance is the sum of T v_k
        assert (t[1] - t[0]) * v[:-1].sum() == pytest.approx(0.4, abs=1e-8)
    for _, u in curves["fig05"]:
        assert np.abs(u).max() <= 100.0 + 1e-9
        assert u[:-1].mean() == pytest.approx(4 * 9.81, rel=1e-6)
    dashed = sorted(
        y[0]
        for label, _, y in FIGURE_DATA[FIGURES["fig05"]][0][1]
        if label.startswith("torque bound") or label.startswith("_")
    )
    assert dashed[0] == -100.0 and dashed[-1] == 100.0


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
    # bounds, the costs agree with the independent solvers' (docs/findings.md#reference-costs)
    by_claim = {c["claim"]: c for c in summary}
    for key in (
        "every experiment reaches its goal",
        "equals docs/findings.md's 205618.526",
        "equals docs/findings.md's 171717.686",
        "Default method: no torque outside",
    ):
        match = [c for claim, c in by_claim.items() if key in claim]
        assert match and all(c["holds"] for c in match), key


def test_named_claims_hold_and_findings_do_not(quick_run):
    """The quick set keeps the full hold, so its verdicts are the reproduction's: every
    named claim is there and holds, each of the paper's refuted claims is there and does
    not hold, and nothing else differs from the documented verdict."""
    _, checks, _ = quick_run
    for key in NAMED_CLAIMS:
        match = [c for c in checks if c["claim"].startswith(key)]
        assert len(match) == 1 and match[0]["holds"], (key, match)
    for key in FINDINGS:
        match = [c for c in checks if c["claim"].startswith(key)]
        assert match and not any(c["holds"] for c in match), (key, match)
    assert unexpected(checks) == []


def test_unexpected_flags_a_failing_claim_and_a_finding_that_holds():
    ok = {"claim": "Table 1: rho = 1 most times", "value": 1.0, "holds": True}
    bad = {"claim": "Table 1: rho = 1 most times", "value": 0.1, "holds": False}
    refuted = {"claim": FINDINGS[0] + " within 1 cm", "value": 0.9, "holds": False}
    confirmed = dict(refuted, holds=True)
    assert unexpected([ok, refuted]) == []
    assert unexpected([ok, bad, refuted, confirmed]) == [bad, confirmed]


def test_cli_strict_exits_1_on_an_unexpected_verdict(tmp_path, capsys, monkeypatch):
    import ddp_pin.reproduce as rp

    bad = {"claim": "Fig. 9: every run settles", "value": 0.5, "holds": False}
    monkeypatch.setattr(rp, "reproduce", lambda *a, **k: [bad])
    args = ["reproduce", "--quick", "--out", str(tmp_path / "r"), "--no-html"]
    assert main(args) == 0  # not strict: the report is the output
    assert main(args + ["--strict"]) == 1
    captured = capsys.readouterr()
    assert "unexpected: does not hold: Fig. 9: every run settles" in captured.out
    assert "--strict: 1 checks" in captured.err
    monkeypatch.setattr(rp, "reproduce", lambda *a, **k: [dict(bad, holds=True)])
    assert main(args + ["--strict"]) == 0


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
    assert write_playbacks(tmp_path, [("x.html", None, None, {})], notes.append) == []
    assert notes and "skipped" in notes[0]


def test_cli_reproduce_quick(tmp_path, capsys):
    """--strict: exit 0 only when every check has its documented verdict."""
    out = tmp_path / "repro"
    assert main(["reproduce", "--quick", "--strict", "--out", str(out), "--no-html"]) == 0
    text = capsys.readouterr().out
    assert "checks hold" in text and "unexpected" not in text
    assert (out / "report.md").is_file() and (out / "summary.json").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert unexpected(summary) == [] and len(summary) >= len(NAMED_CLAIMS) + len(FINDINGS)


def test_quick_config_is_reduced():
    assert QUICK.quick and len(QUICK.periods) < 4 and len(QUICK.weights) <= 2


def test_a_section_keeps_the_report_order_and_the_checks_in_the_order_made():
    """summary.json lists the checks as they were made; report.md places them where the
    experiment put them (a check made early may be shown after a later one)."""
    import dataclasses

    from ddp_pin.reproduce.report import SectionWriter

    s = SectionWriter("T")
    late = s.check("b", 2, True, place=False)
    s.text("x", "")
    s.check("a", float("nan"), False)
    s.place(late)
    section = s.section()
    assert [c.claim for c in section.checks] == ["b", "a"]
    assert section.notes == ("x",)
    assert section.markdown_lines() == [
        "## T",
        "",
        "x",
        "",
        "- **does not hold**: a: -",
        "- **holds**: b: 2",
    ]
    assert section.checks[1].as_dict() == {"claim": "a", "value": "nan", "holds": False}
    with pytest.raises(dataclasses.FrozenInstanceError):
        late.holds = False


def _table_after(text: str, heading: str) -> list[list[str]]:
    """The rows (cells stripped) of the first markdown table after ``heading``."""
    lines = text[text.index(heading) :].splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| "))
    rows = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        if not ln.startswith("|---"):
            rows.append([c.strip() for c in ln.strip("|").split(" | ")])
    return rows


def test_penalty_table_gives_each_solves_status(quick_run):
    """p = 1000 leaves the joint limits and the solver says stalled: the table says so too."""
    out, _, _ = quick_run
    rows = _table_after((out / "report.md").read_text(), "### The penalty p")
    assert rows[0][:2] == ["method", "status"]
    status = {r[0]: r[1] for r in rows[1:]}
    assert status["paper, p = 1000"] == "stalled"
    assert status["paper, p = 1e7"] == "converged"
    assert status["default (exact terminal state)"] == "converged"


def test_closed_loop_tables_say_how_far_a_run_leaves_the_joint_range(quick_run):
    """The simulated arm has no end stops: the paper-like hold with 2 kg ends at
    q_z = 0.5 + 1.805 m, 0.805 m above the 1.5 m limit (Delta m g / Kp_hold, Kp_hold =
    10.36 N/m: docs/closed_forms.md); the large amplitude's 2 kg hold 0.031 m above it."""
    out, _, _ = quick_run
    text = (out / "report.md").read_text()
    rows = _table_after(text, "Paper-like design (W = 2e4 I)")
    assert rows[0][-1] == "outside the joint range [m]"
    excess = {r[0]: float(r[-1]) for r in rows[1:]}
    assert excess["4 kg"] == 0.0
    assert excess["2 kg"] == pytest.approx(0.805, abs=2e-3)
    assert excess["6 kg"] == pytest.approx(1.445, abs=2e-3)
    large = {r[0]: float(r[-1]) for r in _table_after(text, "## Large amplitude")[1:]}
    assert large["2 kg"] == pytest.approx(0.0308, abs=1e-3) and large["6 kg"] == 0.0
    assert "Outside the joint range (by): 2 kg by 0.0308 m" in text


def test_header_does_not_say_every_solve_holds_the_position_limits(quick_run):
    out, _, _ = quick_run
    text = (out / "report.md").read_text()
    assert "solved with the URDF position limits held at every knot" not in text
    assert "the paper's method does not" in text


def test_exact_model_claim_says_the_error_grows_with_the_period(quick_run):
    _, checks, _ = quick_run
    (claim,) = [c["claim"] for c in checks if c["claim"].startswith("Closed loop on the exact")]
    assert "which grows with T" in claim and "shrinks" not in claim


def test_reproduce_refuses_an_out_dir_that_is_a_file_in_one_line(tmp_path):
    from ddp_pin.errors import DdpPinError

    f = tmp_path / "taken"
    f.write_text("")
    with pytest.raises(DdpPinError, match=r"out_dir '.*taken': '.*taken' is a file, not a folder"):
        reproduce(f, quick=True, html=False, progress=None)
    with pytest.raises(DdpPinError, match="is a file, not a folder"):
        reproduce(f / "sub", quick=True, html=False, progress=None)
