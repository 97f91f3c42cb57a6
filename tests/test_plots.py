import types

import numpy as np
import pytest
from matplotlib.figure import Figure

from ddp_pin import design_regulator, make_problem, plots, simulate_closed_loop, solve


@pytest.fixture(scope="module")
def cart_case(cartesian):
    """The small transfer at T = 50 ms (8 steps: fast), its regulator and a 6 kg run."""
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4, dt=0.05)
    res = solve(p)
    reg = design_regulator(p, res)
    run = simulate_closed_loop(reg, cartesian.with_body_mass("z", 6.0), settle_time=0.2)
    return p, res, reg, run


def _texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


@pytest.mark.parametrize(
    "quantity, unit", [("position", "[m]"), ("velocity", "[m/s]"), ("torque", "[N]")]
)
def test_plot_joint_units_and_legend(cart_case, cartesian, quantity, unit):
    _, res, _, run = cart_case
    fig = plots.plot_joint({"optimum": res, "6 kg": run}, 2, quantity, units=cartesian)
    ax = fig.axes[0]
    assert isinstance(fig, Figure)
    assert ax.get_xlabel() == "time t [s]" and ax.get_ylabel().endswith(unit)
    assert _texts(ax)[:2] == ["optimum", "6 kg"]
    plots.plt.close(fig)


def test_torque_bounds_are_dashed_lines(cart_case):
    _, res, _, _ = cart_case
    fig = plots.plot_joint(res, 0, "torque")
    ax = fig.axes[0]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    levels = sorted(float(ln.get_ydata()[0]) for ln in dashed)
    assert levels == [-100.0, 100.0]
    assert any("torque bound" in t for t in _texts(ax))
    plots.plt.close(fig)


def test_revolute_units(ma23):
    assert plots.unit("torque", "rad") == "N m"
    assert plots.unit("kp", "rad") == "N m/rad" and plots.unit("kv", "m") == "N s/m"
    p = make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4)
    reg = design_regulator(p, solve(p))
    fig = plots.plot_gains(reg, "kv", units=ma23)
    assert fig.axes[0].get_ylabel().endswith("[N m s/rad]")
    plots.plt.close(fig)


def test_gains_with_fit_and_r2(cart_case, cartesian):
    _, _, reg, _ = cart_case
    fig = plots.plot_gains(reg, "kp", units=cartesian)
    ax = fig.axes[0]
    texts = _texts(ax)
    assert sum("R² = " in t for t in texts) == 3
    r2 = reg.fit.r2[2, 2]
    assert f"R² = {r2:.3f}" in texts[5]
    # the dashed fit is the regulator's least-squares line
    fit_z = ax.get_lines()[5].get_ydata()
    assert fit_z[0] == pytest.approx(reg.fit.K0[2, 2])
    assert ax.get_ylabel().endswith("[N/m]")
    plots.plt.close(fig)


def test_alpha_error_and_sweep(cart_case, tmp_path):
    _, res, _, run = cart_case
    fig = plots.plot_alpha(res, joint_names=["x", "y", "z"])
    assert fig.axes[0].get_ylabel() == "alpha [N]"
    plots.plt.close(fig)
    fig = plots.plot_error_norm({"6 kg": run})
    ax = fig.axes[0]
    assert np.allclose(ax.get_lines()[0].get_ydata(), run.error_norm)
    assert any("t_sim" in t for t in _texts(ax))
    plots.plt.close(fig)
    fig = plots.plot_sweep(
        [1, 10, 100],
        [("gain [N/m]", {"a": [1, 2, 3]}), ("error [m]", {"b": [3, 2, 1]})],
        xlabel="W [-]",
    )
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "error [m]"
    path = plots.save_figure(fig, tmp_path / "sub" / "sweep.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_bad_arguments_say_what_is_valid(cart_case):
    _, res, reg, _ = cart_case
    with pytest.raises(ValueError, match="position, velocity, torque"):
        plots.plot_joint(res, 0, "jerk")
    with pytest.raises(ValueError, match="kp, kv"):
        plots.plot_gains(reg, "ki")
    with pytest.raises(ValueError, match="2 labels for 1"):
        plots.plot_joint(res, 0, labels=["a", "b"])


def test_panels_compose(cart_case):
    _, res, reg, _ = cart_case
    fig, axes = plots.panels(2)
    plots.plot_gains(reg, "kp", ax=axes[0])
    plots.plot_joint(res, 2, "torque", ax=axes[1])
    assert len(fig.axes) == 2 and axes[1].get_ylabel().endswith("[N]")
    plots.plt.close(fig)


# ----------------------------------------------------------------- the data of the lines
@pytest.mark.parametrize("joint", [0, 2])
def test_joint_lines_carry_the_trajectory_data(cart_case, joint):
    """Each line is the data it is labelled with: q_j, q'_j, and u_j held over each period.

    The expected arrays are read from the result's state x = (q, q') directly; position
    and velocity, or two joints, swapped in `plot_joint` make these differ (q_z runs 0.1 ->
    0.5 m, q'_z starts and ends at 0). Equality is exact: the data is copied, not computed.
    """
    _, res, _, run = cart_case
    expected = {
        "position": (res.t, res.x[:, joint], run.x[:, joint]),
        "velocity": (res.t, res.x[:, 3 + joint], run.x[:, 3 + joint]),
        "torque": (
            res.t,
            np.append(res.u[:, joint], res.u[-1, joint]),
            np.append(run.u[:, joint], run.u[-1, joint]),
        ),
    }
    for quantity, (t, y_res, y_run) in expected.items():
        fig = plots.plot_joint({"optimum": res, "6 kg": run}, joint, quantity)
        lines = fig.axes[0].get_lines()
        np.testing.assert_array_equal(lines[0].get_xdata(), t)
        np.testing.assert_array_equal(lines[0].get_ydata(), y_res)
        np.testing.assert_array_equal(lines[1].get_xdata(), run.t[: len(y_run)])
        np.testing.assert_array_equal(lines[1].get_ydata(), y_run)
        if quantity == "torque":
            assert lines[0].get_drawstyle() == "steps-post"
        plots.plt.close(fig)
    fig = plots.plot_joint(res, joint, "position", t_max=0.2)
    line = fig.axes[0].get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), res.t[res.t <= 0.2 + 1e-12])
    np.testing.assert_array_equal(line.get_ydata(), res.x[res.t <= 0.2 + 1e-12, joint])
    plots.plt.close(fig)


def test_position_and_velocity_lines_differ_as_the_motion_does(cart_case):
    """Rest to rest from 0.1 to 0.5 m: the position line spans the move, the velocity one
    starts and ends at 0 with a positive peak (a check that needs no copy of the data)."""
    _, res, _, _ = cart_case
    fig = plots.plot_joint(res, 2, "position")
    q = fig.axes[0].get_lines()[0].get_ydata()
    assert q[0] == pytest.approx(0.1, abs=1e-12) and q[-1] == pytest.approx(0.5, abs=1e-8)
    plots.plt.close(fig)
    fig = plots.plot_joint(res, 2, "velocity")
    v = fig.axes[0].get_lines()[0].get_ydata()
    assert v[0] == 0.0 and abs(v[-1]) < 1e-8 and v.max() > 1.0
    # sum of T v_k is the distance travelled (explicit Euler, q+ = q + T v)
    assert 0.05 * v[:-1].sum() == pytest.approx(0.4, abs=1e-8)
    plots.plt.close(fig)


@pytest.mark.parametrize("kind", ["kp", "kv"])
def test_gain_lines_carry_the_diagonal_gains(cart_case, kind):
    """Line 2j is K_jj(t), line 2j+1 its least-squares line in tau = t / t_sim (here from
    numpy.polyfit, to rounding: 1e-9 relative): Kp and Kv, or two joints, swapped make
    these differ."""
    p, _, reg, _ = cart_case
    K = reg.Kp if kind == "kp" else reg.Kv
    fig = plots.plot_gains(reg, kind)
    lines = fig.axes[0].get_lines()
    t = reg.t[: p.N]
    for j in range(3):
        np.testing.assert_array_equal(lines[2 * j].get_xdata(), t)
        np.testing.assert_array_equal(lines[2 * j].get_ydata(), K[:, j, j])
        fit = np.polyval(np.polyfit(t / p.duration, K[:, j, j], 1), t / p.duration)
        np.testing.assert_allclose(
            lines[2 * j + 1].get_ydata(), fit, rtol=1e-9, atol=1e-9 * np.abs(K[:, j, j]).max()
        )
    plots.plt.close(fig)


def test_alpha_lines_carry_alpha(cart_case):
    _, res, _, _ = cart_case
    fig = plots.plot_alpha(res)
    lines = fig.axes[0].get_lines()
    for j in range(3):
        np.testing.assert_array_equal(
            lines[j].get_ydata(), np.append(res.alpha[:, j], res.alpha[-1, j])
        )
    plots.plt.close(fig)


def test_tool_error_lines_and_end_of_transfer(cart_case):
    p, _, _, run = cart_case
    fig = plots.plot_error_norm({"6 kg": run}, which="tool")
    lines = fig.axes[0].get_lines()
    np.testing.assert_array_equal(lines[0].get_ydata(), run.tool_error)
    assert lines[1].get_xdata()[0] == pytest.approx(p.duration)  # t_sim, dotted
    plots.plt.close(fig)


def test_plot_joint_draws_a_continuous_joints_angle():
    """A continuous joint is (cos, sin) in x: its position curve is its angle, unwrapped
    (an audit found joint 1's curve to be sin of joint 0's angle)."""
    from ddp_pin import load_robot

    robot = load_robot("double_pendulum_continuous")
    res = solve(make_problem(robot, [0.0, 3.0], [1.0, -3.0], 0.8, u_min=-20, u_max=20))
    angles = np.array([robot.angles_from_q(x[: robot.nq]) for x in res.x])
    for joint in (0, 1):
        y = plots.plot_joint(res, joint, "position").axes[0].lines[0].get_ydata()
        assert np.abs(np.angle(np.exp(1j * (y - angles[:, joint])))).max() < 1e-9
        assert np.abs(np.diff(y)).max() < 1.0  # no jump of 2 pi
    assert y[0] == pytest.approx(3.0) and y[-1] == pytest.approx(-3.0 + 2 * np.pi)
    bare = types.SimpleNamespace(t=res.t, x=res.x, u=res.u)  # no problem, so no robot
    with pytest.raises(ValueError, match="continuous joints, as cos and sin"):
        plots.plot_joint(bare, 1, "position")


def test_plot_sweep_refuses_nothing_to_plot_and_ragged_series():
    with pytest.raises(ValueError, match="got 0 parameter values and 1 panels: nothing to plot"):
        plots.plot_sweep([], [("L", {"a": []})], xlabel="W")
    with pytest.raises(ValueError, match="series 'a' of 'L' has 1 values for 2 parameter"):
        plots.plot_sweep([1.0, 2.0], [("L", {"a": [1.0]})], xlabel="W")


def test_units_default_to_the_plotted_robots(ma23):
    """MA23's gains are in N m/rad without units= (an audit found them labelled N/m)."""
    res = solve(make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4))
    assert plots.plot_gains(design_regulator(res)).axes[0].get_ylabel().endswith("[N m/rad]")
    assert plots.plot_joint(res, 0, "torque").axes[0].get_ylabel().endswith("[N m]")
    assert plots.plot_alpha(res).axes[0].get_ylabel() == "alpha [N m]"


def test_empty_foreign_and_out_of_range_inputs_are_one_line_errors(cart_case):
    _, res, reg, run = cart_case
    cases = [
        (lambda: plots.plot_joint({}, 0), "no trajectory to plot"),
        (lambda: plots.plot_gains([], "kp"), "no regulator to plot"),
        (lambda: plots.plot_alpha({}), "no result to plot"),
        (lambda: plots.plot_error_norm([]), "no run to plot"),
        (lambda: plots.plot_joint(res, 3), r"joint 3: give an index in 0 \.\. 2"),
        # a negative index used to draw the last joint under the name "joint -1"
        (lambda: plots.plot_joint(res, -1), r"joint -1: give an index in 0 \.\. 2"),
        (lambda: plots.plot_gains(reg, joints=[7]), r"joint 7: give an index"),
        (lambda: plots.plot_gains(res), "SolveResult has no Kp, Kv, fit"),
        (lambda: plots.plot_alpha(run), "ClosedLoopResult has no alpha"),
        (lambda: plots.plot_error_norm(res), "SolveResult has no error_norm"),
        (lambda: plots.plot_joint(res, 0, t_max=float("nan")), "t_max=nan: give a time > 0"),
        (lambda: plots.plot_error_norm(run, t_max=-1.0), "t_max=-1.0: give a time > 0"),
    ]
    for call, match in cases:
        with pytest.raises(ValueError, match=match):
            call()


def test_a_trajectory_with_nan_or_no_samples_is_refused_not_drawn_with_gaps(cart_case):
    _, res, _, _ = cart_case
    x = np.array(res.x)
    x[3, 2] = np.nan
    broken = types.SimpleNamespace(t=res.t, x=x, u=res.u)
    with pytest.raises(
        ValueError, match=r"x has 1 non-finite entries \(the first at index \[3, 2\]\)"
    ):
        plots.plot_joint(broken, 2)
    empty = types.SimpleNamespace(t=np.zeros(0), x=np.zeros((0, 6)), u=np.zeros((0, 3)))
    with pytest.raises(ValueError, match="t is empty; nothing to plot"):
        plots.plot_joint(empty, 0, "torque")


def test_save_figure_writes_the_path_it_returns_or_refuses(cart_case, tmp_path):
    _, res, _, _ = cart_case
    # without a suffix matplotlib wrote <path>.png and the returned path did not exist
    for path, match in (
        (tmp_path / "fig", "matplotlib cannot write a file without a suffix"),
        (tmp_path, "it is a folder"),
        (tmp_path / "a.xyz", r"cannot write a \.xyz file; use \..*png"),
    ):
        with pytest.raises(ValueError, match=match):
            plots.save_figure(plots.plot_joint(res, 0), path)
    assert not (tmp_path / "fig.png").exists() and not tmp_path.with_suffix(".png").exists()
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        plots.save_figure(plots.plot_joint(res, 0), tmp_path / "f" / "a.png")
    out = plots.save_figure(plots.plot_joint(res, 0), tmp_path / "sub" / "a.png")
    assert out.is_file()


def test_units_of_a_closed_loop_run_and_asymmetric_bounds(ma23, cartesian):
    """An audit: `plot_joint` of MA23's closed-loop run said [N] and [m] (its joints are
    revolute; from the SolveResult it said [N m]), `plot_error_norm` [m], and z bounds of
    [0, 100] were labelled "±100 N"."""
    import matplotlib.pyplot as plt

    res = solve(make_problem(ma23, [0.1] * 3, [0.5] * 3, 0.4))
    run = simulate_closed_loop(design_regulator(res), ma23, settle_time=0.1)
    assert run.joint_units == ("rad",) * 3
    assert plots.plot_joint(run, 1, "torque").axes[0].get_ylabel() == "joint 1 torque [N m]"
    assert plots.plot_joint(run, 1, "position").axes[0].get_ylabel() == "joint 1 position [rad]"
    assert plots.plot_error_norm(run).axes[0].get_ylabel().endswith("[rad]")
    with pytest.raises(ValueError, match="unit_label = 'furlong'; valid: 'm', 'rad'"):
        plots.plot_error_norm(run, unit_label="furlong")
    p = make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.6, u_min=[-100, -100, 0], u_max=100)
    ax = plots.plot_joint(solve(p), 2, "torque").axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "torque bounds 0, 100 N" in texts
    ax = plots.plot_joint(solve(p), 0, "torque").axes[0]
    assert "torque bound ±100 N" in [t.get_text() for t in ax.get_legend().get_texts()]
    plt.close("all")
