"""Energy-duration trade-off (issue 13 item 3) against the Cartesian arm's closed form."""

import csv
import json

import numpy as np
import pinocchio as pin
import pytest

from ddp_pin import ProblemError
from ddp_pin.cli import main
from ddp_pin.tradeoff import durations_from_min, tradeoff, write_tradeoff


def closed_form_energy(robot, q0, q_end, N, T):
    """Minimum energy of the explicit-Euler Cartesian arm with no active bound.

    Axis i (constant mass m_i, constant gravity torque g_i) needs ``u_k = m_i a_k + g_i``
    with ``sum a_k = 0`` (rest at the end) and ``T^2 sum a_k (N - 1 - k) = d_i``. Then
    ``sum u^2 = m^2 sum a^2 + N g^2`` (the cross term vanishes), and the least ``sum a^2``
    under the two constraints is ``a_k = c (w_k - mean w)``, ``w_k = N - 1 - k``, with
    ``sum (w - mean w)^2 = N (N^2 - 1) / 12``. So
    ``L = sum_i 6 m_i^2 d_i^2 / (T^4 N (N^2 - 1)) + N g_i^2 / 2``: falling as N^-3 while
    the move dominates, then rising as N while holding against gravity does.
    """
    m = robot.model
    data = m.createData()
    D = np.diag(pin.crba(m, data, np.asarray(q0, float)))
    g = pin.computeGeneralizedGravity(m, data, np.asarray(q0, float))
    d = np.asarray(q_end, float) - np.asarray(q0, float)
    return float(np.sum(6 * D**2 * d**2 / (T**4 * N * (N**2 - 1)) + N * g**2 / 2))


Q0, Q_END = [0.1, 0.1, 0.1], [0.3, 0.3, 0.3]
DURATIONS = [0.4, 0.6, 0.8, 1.2, 2.0, 3.0]


@pytest.fixture(scope="module")
def curve(cartesian):
    return tradeoff(cartesian, Q0, Q_END, DURATIONS)


def test_energy_follows_the_closed_form(cartesian, curve):
    """Every duration converged with no torque at a bound, and L equals the closed form to
    1e-8 relative (the terminal state is met to 1e-8 of a 0.2 m move)."""
    for row in curve.rows:
        assert row.status == "converged"
        assert row.saturated_fraction == 0.0
        assert row.cost == pytest.approx(
            closed_form_energy(cartesian, Q0, Q_END, row.N, 0.01), rel=1e-8
        )
    costs = [r.cost for r in curve.rows]
    best = int(np.argmin(costs))
    assert 0 < best < len(costs) - 1  # falls, then rises with the gravity hold


def test_continuation_starts_from_the_previous_duration(cartesian, curve):
    """The opt-in continuation finds the same optima, each solve started from the last."""
    assert not any(r.warm for r in curve.rows)
    warm = tradeoff(cartesian, Q0, Q_END, DURATIONS, warm_start=True)
    assert [r.warm for r in warm.rows] == [False] + [True] * (len(DURATIONS) - 1)
    assert [r.cost for r in warm.rows] == pytest.approx([r.cost for r in curve.rows], rel=1e-8)


def test_from_min_starts_at_t_min(cartesian):
    out = tradeoff(cartesian, Q0, Q_END, from_min=4)
    assert out.t_min == pytest.approx(out.rows[0].duration)
    assert out.min_duration.certified
    assert out.rows[-1].duration == pytest.approx(4 * out.t_min)
    assert out.rows[0].saturated_fraction > 0  # at t_min the bounds are what limits it


def test_durations_from_min_are_whole_periods():
    ds = durations_from_min(0.36, 5, 0.01)
    assert ds[0] == pytest.approx(0.36) and ds[-1] == pytest.approx(1.44)
    assert all(abs(d / 0.01 - round(d / 0.01)) < 1e-9 for d in ds)
    with pytest.raises(ProblemError, match="at least 1"):
        durations_from_min(0.36, 0, 0.01)


def test_files(cartesian, curve, tmp_path):
    paths = write_tradeoff(curve, tmp_path / "t")
    assert [p.name for p in paths] == ["tradeoff.csv", "tradeoff.json", "tradeoff.png"]
    rows = list(csv.DictReader(paths[0].open()))
    assert [float(r["duration"]) for r in rows] == DURATIONS
    assert float(rows[2]["cost"]) == pytest.approx(curve.rows[2].cost)
    assert json.loads(paths[1].read_text())["rows"][0]["N"] == 40
    assert paths[2].stat().st_size > 10_000


def test_cli_tradeoff(tmp_path, capsys):
    code = main(
        [
            "tradeoff",
            "cartesian",
            "--q0",
            *map(str, Q0),
            "--qf",
            *map(str, Q_END),
            "--durations",
            "0.4",
            "0.8",
            "--out",
            str(tmp_path / "t"),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "wrote" in text and (tmp_path / "t" / "tradeoff.png").exists()
    assert (
        main(
            [
                "tradeoff",
                "cartesian",
                "--q0",
                *map(str, Q0),
                "--qf",
                *map(str, Q_END),
                "--out",
                str(tmp_path / "u"),
            ]
        )
        == 2
    )


def test_a_duration_given_twice_is_refused_before_any_solve(cartesian, capsys, tmp_path):
    """An audit found ``--durations 0.6 0.4 0.4`` solve 0.4 s twice and write two rows."""
    with pytest.raises(ProblemError, match=r"0.4 and 0.4000000001 s are the same N = 40"):
        tradeoff(cartesian, Q0, Q_END, [0.6, 0.4, 0.4000000001])
    args = ["tradeoff", "cartesian", "--q0", *map(str, Q0), "--qf", *map(str, Q_END)]
    out = tmp_path / "t"
    assert main([*args, "--durations", "0.4", "0.8", "0.4", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1, cap
    assert "0.4 and 0.4 s are the same N = 40 periods of dt = 0.01 s" in cap.err
    assert not out.exists()


def test_from_min_shows_its_search_as_it_runs(cartesian, capsys, tmp_path):
    """The search for t_min is the long part of ``--from-min``: an audit found it silent."""
    seen = []
    tr = tradeoff(cartesian, Q0, Q_END, from_min=2, search_progress=seen.append)
    assert [s.N for s in seen] == [s.N for s in tr.min_duration.solves] and len(seen) >= 2
    args = ["tradeoff", "cartesian", "--q0", *map(str, Q0), "--qf", *map(str, Q_END)]
    assert main([*args, "--from-min", "2", "--out", str(tmp_path / "t")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "cartesian: the shortest duration first, in periods of 0.01 s"
    search = [line for line in lines if line.startswith("  N = ")]
    assert len(search) == len(seen) and "converged" in search[0]


def test_the_figure_draws_no_energy_for_a_duration_not_converged(ma23):
    """An audit: the infeasible 0.1 s point was drawn at L = 42645, the largest converged
    energy (its CSV said 143390.46). It is a dotted vertical line now, at no energy."""
    import matplotlib.pyplot as plt

    from ddp_pin.tradeoff import tradeoff_figure

    out = tradeoff(ma23, [0.1] * 3, [0.5] * 3, [0.1, 0.4])
    assert [r.status for r in out.rows] == ["infeasible", "converged"]
    ax = tradeoff_figure(out).axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert list(lines["converged"].get_xdata()) == [0.4]
    marks = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(marks) == 1 and list(marks[0].get_xdata()) == [0.1, 0.1]
    assert marks[0].get_label().startswith("not converged, no energy (infeasible)")
    plt.close("all")
