import json
import re

import pytest

from ddp_pin.cli import main

SMALL = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--qf", "0.5", "0.5", "0.5", "--duration", "0.4"]


def test_solve_writes_json_and_exits_0(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", *SMALL, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "L(u)" in text and "converged" in text
    d = json.loads(out.read_text())
    for key in ("cost", "t", "x", "u", "alpha", "beta", "terminal_error", "status", "iterations"):
        assert key in d
    assert d["status"] == "converged" and d["terminal_error"] <= 1e-8
    assert abs(d["cost"] - 205618.526) < 0.01
    assert len(d["u"]) == 40 and len(d["x"]) == 41 and len(d["beta"][0][0]) == 6


def test_solve_position_space(tmp_path, capsys):
    """The experimental phase from the command line: the same optimum as the box DDP."""
    out = tmp_path / "r.json"
    assert main(["solve", *SMALL, "--position-space", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "position-space iterations" in text
    d = json.loads(out.read_text())
    assert d["status"] == "converged" and abs(d["cost"] - 205618.526) < 0.01
    # refused where it does not apply, with exit 2 and the option named
    assert main(["solve", *SMALL, "--position-space", "--method", "paper"]) == 2
    assert "position_space" in capsys.readouterr().err
    assert main(["solve", *SMALL, "--no-position-space-fallback", "--method", "paper"]) == 2
    assert "position_space_fallback" in capsys.readouterr().err


def test_solve_npz_and_paper_method(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["solve", *SMALL, "--method", "paper", "--out", str(out), "--quiet"]) == 0
    assert out.exists()
    assert "paper method converged" in capsys.readouterr().out


def test_infeasible_exits_nonzero_and_still_writes(tmp_path, capsys):
    out = tmp_path / "r.json"
    args = [
        "solve",
        "cartesian",
        "--q0",
        "0.1",
        "0.1",
        "0.1",
        "--qf",
        "1",
        "1",
        "1",
        "--duration",
        "0.4",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main(args) == 1
    assert "infeasible" in capsys.readouterr().out
    assert json.loads(out.read_text())["status"] == "infeasible"


@pytest.mark.parametrize(
    "change, match",
    [
        (["--q0", "0.1", "0.1"], "q0 has 2 entries"),
        (["--qf", "0.5", "0.5", "3"], "outside the joint limits"),
        (["--umin", "50", "--umax", "10"], "u_min = 50 > u_max = 10"),
        (["--dt", "-0.01"], "dt = -0.01"),
        (["--duration", "0.405"], "not a whole number of periods"),
        (["--joints", "x", "wrist"], "unknown joint"),
        (["--velocity-limits", "1", "fast", "1"], "--velocity-limits 1 fast 1: give 'urdf' or"),
        (["--velocity-limits", "1", "1"], r"velocity_limits = [1.0, 1.0]: need 3 values > 0"),
        (["--dt", "1e-320"], "= inf steps, more than 1e+09"),
        (["--dt", "1e-300"], "= 4e+299 steps, more than 1e+09"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, change, match):
    args = ["solve", *SMALL, *change]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err


def test_unknown_robot(capsys):
    assert main(["info", "r2d2"]) == 2
    assert "unknown robot 'r2d2'" in capsys.readouterr().err


def test_info_prints_both_robots(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "robot 'cartesian'" in out and "robot 'ma23'" in out


def test_limits_on_the_command_line(tmp_path, capsys):
    """Velocity limits from the command line are held and reported; the position limits are
    on unless ``--ignore-position-limits`` (recorded in the result)."""
    out = tmp_path / "v.json"
    args = [
        "solve",
        *SMALL[:-1],
        "0.6",
        "--quiet",
        "--velocity-limits",
        "1",
        "1",
        "1",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "limit x velocity upper = 1 active" in text
    d = json.loads(out.read_text())
    assert d["problem"]["velocity_limits"] == [1.0, 1.0, 1.0]
    assert d["problem"]["position_limits"] is True
    assert max(abs(v) for row in d["x"] for v in row[3:]) <= 1.0 + 1e-8
    out2 = tmp_path / "free.json"
    assert main(["solve", *SMALL, "--quiet", "--ignore-position-limits", "--out", str(out2)]) == 0
    assert json.loads(out2.read_text())["problem"]["position_limits"] is False


def test_version_and_python_m(capsys):
    import subprocess
    import sys

    import ddp_pin

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"ddp-pin {ddp_pin.__version__}"
    out = subprocess.run(
        [sys.executable, "-m", "ddp_pin", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"ddp-pin {ddp_pin.__version__}"


def test_q_end_is_the_name_and_qf_its_alias(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    common = ["solve", "cartesian", "--q0", "0.1", "0.1", "0.1", "--duration", "0.4", "--quiet"]
    assert main([*common, "--q-end", "0.5", "0.5", "0.5", "--out", str(a)]) == 0
    assert main([*common, "--qf", "0.5", "0.5", "0.5", "--out", str(b)]) == 0
    assert json.loads(a.read_text())["cost"] == json.loads(b.read_text())["cost"]


def test_simulation_error_is_a_ddp_pin_error():
    from ddp_pin import DdpPinError, SimulationError

    assert issubclass(SimulationError, DdpPinError) and issubclass(SimulationError, RuntimeError)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["sweep", "{tmp}", "--out", "{tmp}/o.parquet"], "is a folder (give a .toml file)"),
        (
            ["sweep", "{spec}", "--out", "{tmp}/o.parquet", "--workers", "0",
             "--trajectories", "{spec}"],
            "s.toml' is a file, not a folder",
        ),
        (["min-duration", *SMALL[:-2], "--dt", "1e-320"], "= inf steps, more than 1e+09"),
        (
            ["tradeoff", "cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5",
             "0.5", "--durations", "0.3", "0.305", "--out", "{tmp}/t"],
            "duration 0.305 s is not a whole number of periods",
        ),
        (
            ["play", *SMALL, "--loads", "-1", "--html", "{tmp}/p.html"],
            "--loads -1: mass for joint 'z' must be > 0 kg, got -1.0",
        ),
        (
            ["tradeoff", "cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5",
             "0.5", "--from-min", "0"],
            "--from-min 0: need at least 1 duration",
        ),
        (
            ["solve", *SMALL, "--method", "paper", "--damping", "1", "1", "1"],
            "method='paper' solves the paper's model, without joint damping",
        ),
    ],
    ids=["sweep-spec-folder", "sweep-trajectories-file", "min-duration-steps", "tradeoff-grid",
         "play-load", "tradeoff-from-min", "solve-paper-damping"],
)  # fmt: skip
def test_bad_input_of_the_other_commands_is_one_line_before_any_solve(
    tmp_path, capsys, argv, match
):
    """Each is refused before the work starts: nothing solved, nothing written."""
    spec = tmp_path / "s.toml"
    spec.write_text(
        'dt = 0.01\n[[transfer]]\nrobot = "cartesian"\nq0 = [0.1, 0.1, 0.1]\n'
        "q_end = [0.5, 0.5, 0.5]\nduration = 0.4\n"
    )
    argv = [a.format(tmp=tmp_path, spec=spec) for a in argv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert match in captured.err and "Traceback" not in captured.err
    assert captured.err.count("\n") == 1
    assert "converged" not in captured.out  # no solve before the refusal
    assert not (tmp_path / "o.parquet").exists() and not (tmp_path / "t").exists()
    if argv[0] in ("solve", "tradeoff"):
        assert captured.out == ""  # not even a header line


#: The arrays of a result's .npz archive (beside its "meta" JSON).
NPZ_ARRAYS = ("t", "x", "u", "alpha", "beta", "terminal_multiplier")


@pytest.fixture(scope="module")
def saved_result(tmp_path_factory):
    """A converged result of the small transfer, as its JSON dict (N = 40, dt = 0.01 s)."""
    from ddp_pin import make_problem, solve

    p = make_problem("cartesian", [0.1] * 3, [0.5] * 3, 0.4)
    return solve(p).to_dict()


def _t_zeros(t):
    return [0.0] * len(t)


def _t_swapped(t):
    return [*t[:3], t[4], t[3], *t[5:]]


@pytest.mark.parametrize(
    ("corrupt", "match"),
    [
        (_t_zeros, r"\(got t\[1\] = 0 s, not 0\.01 s\)"),
        (lambda t: t[::-1], r"\(got t\[0\] = 0\.4 s, not 0 s\)"),
        (lambda t: [v + 0.01 for v in t], r"\(got t\[0\] = 0\.01 s, not 0 s\)"),
        (lambda t: [2 * v for v in t], r"\(got t\[1\] = 0\.02 s, not 0\.01 s\)"),
        (_t_swapped, r"\(got t\[3\] = 0\.04 s, not 0\.03 s\)"),
        (lambda t: [*t[:7], None, *t[8:]], r"\(got t\[7\] = nan s, not 0\.07 s\)"),
    ],
    ids=["zeros", "reversed", "shifted", "dt-doubled", "swapped", "null"],
)
@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_play_refuses_a_result_whose_t_is_not_the_knots(
    tmp_path, capsys, saved_result, corrupt, match, suffix
):
    """t must be 0, dt, ..., N dt: fit_gains on repeated times was a LinAlgError."""
    import numpy as np

    d = dict(saved_result, t=corrupt(saved_result["t"]))
    path = tmp_path / f"r{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps(d))
    else:
        arrays = {k: np.asarray(d.pop(k), float) for k in NPZ_ARRAYS}
        np.savez(path, meta=np.asarray(json.dumps(d)), **arrays)
    html = tmp_path / "p.html"
    assert main(["play", str(path), "--html", str(html)]) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{path}: broken result: t must be 0, dt, 2 dt, ..., N dt with dt = 0.01 s" in err
    assert re.search(match, err), err
    assert captured.out == "" and not html.exists()


@pytest.mark.parametrize(
    "text",
    [
        "[" * 200_000 + "]" * 200_000,
        '{"problem": ' + "[" * 100_000 + "]" * 100_000 + "}",
        '{"t": ' + '{"a": ' * 50_000 + "1" + "}" * 50_000 + "}",
    ],
    ids=["list", "problem", "t"],
)
def test_play_refuses_a_deeply_nested_json(tmp_path, capsys, text):
    """Nesting beyond the recursion limit was a RecursionError traceback."""
    path = tmp_path / "deep.json"
    path.write_text(text)
    assert main(["play", str(path), "--html", str(tmp_path / "p.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{path}: not a ddp-pin result (JSON nested too deeply to read" in err


def test_load_result_refuses_deep_npz_meta(tmp_path, saved_result):
    import numpy as np

    from ddp_pin import DdpPinError, load_result

    path = tmp_path / "deep.npz"
    arrays = {k: np.asarray(saved_result[k], float) for k in NPZ_ARRAYS}
    np.savez(path, meta=np.asarray("[" * 100_000 + "]" * 100_000), **arrays)
    with pytest.raises(DdpPinError, match=r"not a ddp-pin result \(its meta is JSON nested too"):
        load_result(path)


def test_a_solve_cut_short_goes_on_from_its_saved_result(tmp_path, capsys):
    """An iteration limit says how to go on; ``--initial-guess`` takes the saved result
    (torques, terminal multiplier and penalty) and the solve converges from it in fewer
    iterations than from scratch. A result of another transfer is refused before any
    output."""
    ma23 = ["ma23", "--q0", "0.1", "0.1", "0.1", "--qf", "0.5", "0.5", "0.5", "--quiet"]
    cut = tmp_path / "cut.json"
    assert main(["solve", *ma23, "--duration", "0.4", "--max-iter", "3", "--out", str(cut)]) == 1
    text = capsys.readouterr().out
    assert "iteration limit after 3 iterations" in text
    assert "to go on, solve again from this result" in text and "--initial-guess FILE" in text
    fresh = tmp_path / "fresh.json"
    assert main(["solve", *ma23, "--duration", "0.4", "--out", str(fresh)]) == 0
    capsys.readouterr()
    assert main(["solve", *ma23, "--duration", "0.4", "--initial-guess", str(cut)]) == 0
    text = capsys.readouterr().out
    n_fresh = len(json.loads(fresh.read_text())["iterations"])
    n_more = int(re.search(r"^cost L = .*, (\d+) iterations, ", text, re.M).group(1))
    assert re.search(r"^converged: L = ", text, re.M), text
    assert n_more < n_fresh, text
    assert main(["solve", *ma23, "--duration", "0.5", "--initial-guess", str(cut)]) == 2
    err = capsys.readouterr()
    assert err.out == ""
    assert re.search(
        r"--initial-guess .*cut\.json: its torques have shape \(40, 3\); this transfer needs "
        r"\(N, nv\) = \(50, 3\)",
        err.err,
    )


def _two_joint_urdf(tmp_path, effort="10", visual=""):
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" '
        'iyz="0"/></inertial>'
    )
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="{p}"/><child link="l{i}"/>'
        f'<origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>'
        f'<limit lower="-3" upper="3" effort="{effort if i == 1 else 100}" velocity="5"/></joint>'
        for i, p in ((1, "base"), (2, "l1"))
    )
    path = tmp_path / "arm.urdf"
    path.write_text(
        f'<?xml version="1.0"?><robot name="t"><link name="base"/>'
        f'<link name="l1">{inertial}{visual}</link><link name="l2">{inertial}</link>'
        f"{joints}</robot>"
    )
    return path


def test_effort_0_asks_for_the_torque_bounds(tmp_path, capsys):
    """effort="0" means no limit in URDF terms: 'no finite effort limit' said neither that
    nor which options to give."""
    path = _two_joint_urdf(tmp_path, effort="0")
    transfer = ["--q0", "0", "0", "--q-end", "0.5", "0.5", "--duration", "0.2", "--dt", "0.02"]
    assert main(["solve", str(path), *transfer, "--umax", "100"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ddp-pin: error: arm: the URDF gives ")
    assert "effort 0 (no limit in URDF terms) for 'j1'" in err and "give --umin [N or N m]" in err
    assert main(["solve", str(path), *transfer, "--umin", "-100", "--umax", "100", "--quiet"]) == 0


def test_warnings_print_as_one_line_without_source(tmp_path, capsys):
    """A warning printed as '/.../ddp_pin/cli.py:338: UserWarning: ...' and the source
    line; the CLI prints 'ddp-pin: warning: ...', and the Python API's warnings stay."""
    import warnings

    mesh = '<visual><geometry><mesh filename="package://nopkg/m.stl"/></geometry></visual>'
    path = _two_joint_urdf(tmp_path, visual=mesh)
    before = warnings.showwarning
    assert main(["info", str(path)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("ddp-pin: warning: ") and err.count("\n") == 1, err
    assert "'package://nopkg/m.stl' (link 'l1')" in err
    assert "UserWarning" not in err and "cli.py" not in err
    assert warnings.showwarning is before


@pytest.mark.parametrize("pending", [True, False])
def test_a_first_solve_says_it_compiles_the_kernels(monkeypatch, capsys, pending):
    """On a new install (numba's cache empty: `compile_pending`) a solving command says on
    stderr, before it starts, why it takes minutes; once cached it says nothing."""
    import ddp_pin.dynamics

    asked = []
    monkeypatch.setattr(
        ddp_pin.dynamics,
        "compile_pending",
        lambda integrator, position_space=False: asked.append(integrator) or pending,
    )
    argv = ["solve", "cartesian", "--q0", "0.1", "0.1", "0.1", "--qf", "0.2", "0.1", "0.1"]
    assert main([*argv, "--duration", "0.4", "--integrator", "rk4", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert ("compiling the solver numba kernels" in err) is pending
    assert asked == ["rk4"]
    assert main(["robots"]) == 0  # a command that does not solve asks nothing
    assert asked == ["rk4"]
    # bad input is refused before the notice: the error is the only line
    assert main([*argv, "--duration", "-1", "--integrator", "rk4"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ddp-pin: error: ") and err.count("\n") == 1, err
    assert asked == ["rk4"]


def test_the_position_space_kernels_are_announced_on_their_own(monkeypatch, capsys):
    """The position-space solver's kernels are compiled apart (about 40 s on a new
    install, in the default solve's fallback too): a solve that reaches them says so
    before they compile, once, even when the solver's kernels were cached."""
    import ddp_pin.dynamics

    monkeypatch.setattr(
        ddp_pin.dynamics,
        "compile_pending",
        lambda integrator, position_space=False: position_space,
    )
    argv = ["solve", "cartesian", "--q0", "0.1", "0.1", "0.1", "--qf", "0.2", "0.1", "0.1"]
    assert main([*argv, "--duration", "0.4", "--quiet"]) == 0
    assert "compiling" not in capsys.readouterr().err
    assert main([*argv, "--duration", "0.4", "--position-space", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.count("compiling the position-space numba kernels") == 1, err
    assert "solver numba kernels" not in err


def _other_problem(d):
    """The result with the problem block of an MA23 transfer (nq = nv = 3, N = 40 too)."""
    from ddp_pin import make_problem

    ma23 = make_problem("ma23", [0.1] * 3, [0.5] * 3, 0.4)
    return dict(d, problem=ma23.summary())


@pytest.mark.parametrize(
    "corrupt, match",
    [
        (_other_problem, r"its states are not its problem's path under its torques \(step 0"),
        (lambda d: dict(d, cost=float("nan")), r"its cost nan is not the energy of its torques"),
        (lambda d: dict(d, cost=d["cost"] * 1.01), r"is not the energy of its torques"),
        (
            lambda d: dict(d, problem=dict(d["problem"], q_end=[0.3, 0.5, 0.5])),
            r"its path ends 0\.2 from its problem's x_end, where the result says [0-9.e-]+:",
        ),
        (
            lambda d: dict(d, problem=dict(d["problem"], q0=[0.2, 0.1, 0.1])),
            r"its path starts 0\.1 from its problem's x0",
        ),
    ],
    ids=["another problem", "nan cost", "edited cost", "edited goal", "edited start"],
)
def test_play_refuses_a_result_that_is_not_its_problems(
    tmp_path, capsys, saved_result, corrupt, match
):
    """A Cartesian result with an MA23 problem block played MA23 driven by the Cartesian
    torques, exit 0, and a NaN cost went through: each state must be the problem's step from
    the one before, the cost the energy of the torques."""
    from ddp_pin import DdpPinError, load_result

    path = tmp_path / "r.json"
    path.write_text(json.dumps(corrupt(saved_result)))
    html = tmp_path / "p.html"
    assert main(["play", str(path), "--html", str(html)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert not html.exists()
    with pytest.raises(DdpPinError, match=match):
        load_result(path)
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps(saved_result))
    assert load_result(ok).cost == saved_result["cost"]


def test_play_of_a_result_refuses_bad_loads_before_any_output(tmp_path, capsys, saved_result):
    """``play RESULT --loads -1`` printed the result's "converged" line, then an error that
    did not name --loads."""
    path = tmp_path / "r.json"
    path.write_text(json.dumps(saved_result))
    assert main(["play", str(path), "--loads", "-1", "--html", str(tmp_path / "p.html")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "--loads -1: mass for joint 'z' must be > 0 kg" in captured.err


def test_tradeoff_uses_the_penalty_given(tmp_path, capsys):
    """`tradeoff --method paper --penalty 1e4` solved with 1e8 (an audit: L = 203806.56
    either way), where `solve` with the same options gives 22665.46."""
    base = ["--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5", "--method", "paper"]
    assert main(["solve", "cartesian", *base, "--duration", "0.4", "--penalty", "1e4"]) == 0
    solved = re.search(r"L = ([0-9.]+)", capsys.readouterr().out).group(1)
    argv = ["tradeoff", "cartesian", *base, "--penalty", "1e4", "--durations", "0.4"]
    assert main([*argv, "--out", str(tmp_path / "t")]) == 0
    row = json.loads((tmp_path / "t" / "tradeoff.json").read_text())["rows"][0]
    assert abs(row["cost"] - float(solved)) <= 1e-6 * float(solved)


@pytest.mark.parametrize(
    "method", [["--method", "paper"], ["--method", "paper", "--penalty", "1e4"]]
)
def test_min_duration_refuses_a_relaxation_before_any_output(method, capsys):
    """The paper method converges off the goal: its "t_min = 0.32 s at most" was false
    (the exact terminal state proves 0.35 s infeasible). Refused, exit 2, no header."""
    argv = ["cartesian", "--q0", "0.1", "0.1", "0.1", "--q-end", "0.5", "0.5", "0.5", *method]
    assert main(["min-duration", *argv]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "min_duration needs the goal reached exactly" in out.err
    assert main(["tradeoff", *argv, "--from-min", "2"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "the goal reached exactly" in out.err


def test_play_reads_a_result_whatever_the_suffix_case(tmp_path, capsys):
    """An audit: `play small.JSON` was read as a URDF ("not valid XML")."""
    out = tmp_path / "small.JSON"
    assert main(["solve", *SMALL, "--quiet", "--out", str(out)]) == 0
    page = tmp_path / "p.html"
    assert main(["play", str(out), "--html", str(page), "--loads", "2"]) == 0
    assert page.is_file()
    assert main(["play", str(out), "--html", str(page), "--loads", "2", "2"]) == 2
    assert "--loads 2 2: loads = [2.0, 2.0]: 2 kg is given twice" in capsys.readouterr().err


def test_the_paper_methods_iterations_are_counted_once(capsys):
    """Notebook 01 said 6 iterations in one cell and 7 in its table (the paper's log
    starts with its initial guess): `SolveResult.iterations_done` is the one count."""
    from ddp_pin import load_robot, make_problem, solve

    p = make_problem(load_robot("cartesian"), [0.1] * 3, [0.5] * 3, 0.4)
    paper, default = solve(p, method="paper"), solve(p)
    assert paper.iterations_done == len(paper.iterations) - 1
    assert default.iterations_done == len(default.iterations)
    assert f"iterations={paper.iterations_done}," in repr(paper)
    assert main(["solve", *SMALL, "--method", "paper", "--quiet"]) == 0
    assert f", {paper.iterations_done} iterations, " in capsys.readouterr().out
