"""Matplotlib figures of solves, regulators and closed-loop runs (the paper's Figs. 3-14).

Every function takes results and returns a ``matplotlib.figure.Figure`` (or draws on the
``ax`` it is given and returns that axes' figure), so notebooks can show, restyle or
compose them; `save_figure` writes a PNG and closes the figure.

What the functions accept:

- a *trajectory*: anything with ``.t`` [s] (K+1,), ``.x`` (K+1, nq+nv) and ``.u``
  (K, nv): a `SolveResult` or a `ClosedLoopResult`;
- a *regulator*: a `Regulator` (``.t``, ``.Kp``, ``.Kv``, ``.fit``, ``.joint_names``);
- units: the unit of each degree of freedom, ``"m"`` (prismatic) or ``"rad"``
  (revolute), as given by `Robot.units`; or a `Robot`. Axis labels follow: position m /
  rad, velocity m/s / rad/s, torque N / N m, Kp N/m / N m/rad, Kv N s/m / N m s/rad.

Torques are drawn as steps (held over each period, the DAC of eqn 5) and torque bounds
as dashed lines. With no display (Linux without ``DISPLAY``) and no backend chosen by the
user (``MPLBACKEND`` or an already imported ``pyplot``), the Agg backend is selected.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np


def _select_backend() -> None:
    """Agg when nothing can show a window and the user chose nothing."""
    if "MPLBACKEND" in os.environ or "matplotlib.pyplot" in sys.modules:
        return
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if headless:
        matplotlib.use("Agg")


_select_backend()

import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)
import pinocchio as pin  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .robot import joint_units  # noqa: E402

#: figure size [in] of a single-axes figure.
FIGSIZE = (6.4, 4.0)
#: line styles given to successive results drawn on the same axes.
LINESTYLES = ("-", "--", "-.", ":")

_UNITS = {
    "position": {"m": "m", "rad": "rad"},
    "velocity": {"m": "m/s", "rad": "rad/s"},
    "torque": {"m": "N", "rad": "N m"},
    "kp": {"m": "N/m", "rad": "N m/rad"},
    "kv": {"m": "N s/m", "rad": "N m s/rad"},
}
QUANTITIES = ("position", "velocity", "torque")


def unit(quantity: str, dof_unit: str) -> str:
    """Unit of a quantity for a degree of freedom measured in ``m`` or ``rad``.

    Args:
        quantity: ``position``, ``velocity``, ``torque``, ``kp`` or ``kv``
            (``alpha`` and ``error`` map to torque and position).
        dof_unit: ``m`` or ``rad``.
    """
    quantity = {"alpha": "torque", "error": "position"}.get(quantity, quantity)
    try:
        return _UNITS[quantity][dof_unit]
    except KeyError:
        raise ValueError(
            f"no unit for quantity {quantity!r} of a {dof_unit!r} joint; quantities "
            f"{sorted(_UNITS)}, joint units 'm' or 'rad'"
        ) from None


def _unit_list(units: Any, n: int, item: Any = None) -> tuple[str, ...]:
    """Per-dof units from a Robot, a sequence, a single string, or None.

    None: those of the plotted item's robot (a `SolveResult`'s problem, a `Regulator`'s
    model), else metres.
    """
    if units is None and item is not None:
        robot: Any = getattr(getattr(item, "problem", None), "robot", None)
        model = getattr(getattr(item, "model", None), "model", None)
        own = getattr(item, "joint_units", None)  # a ClosedLoopResult's
        if robot is not None and hasattr(robot, "units"):
            units = robot.units()
        elif isinstance(model, pin.Model):
            units = joint_units(model)
        elif isinstance(own, tuple) and len(own) == n:
            units = own
    if units is None:
        return ("m",) * n
    if hasattr(units, "units"):
        units = units.units()
    if isinstance(units, str):
        return (units,) * n
    units = tuple(units)
    if len(units) != n:
        raise ValueError(f"{len(units)} units given for {n} joints")
    return units


def _label_unit(quantity: str, units: Sequence[str]) -> str:
    """One axis label unit for the joints drawn (several when they differ)."""
    seen = list(dict.fromkeys(unit(quantity, u) for u in units))
    return " | ".join(seen)


def _axes(ax: Axes | None, figsize=FIGSIZE) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure.figure, ax  # the Figure (of an Axes in a SubFigure too)
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def _labels(labels: Sequence[str] | None, n: int, prefix: str) -> list[str]:
    if labels is None:
        return [f"{prefix} {i + 1}" for i in range(n)]
    labels = list(labels)
    if len(labels) != n:
        raise ValueError(f"{len(labels)} labels for {n} {prefix}s")
    return labels


def _as_list(obj: Any) -> list:
    if isinstance(obj, Mapping):
        return list(obj.values())
    return list(obj) if isinstance(obj, (list, tuple)) else [obj]


def _labels_of(objs: Any, labels: Sequence[str] | None, prefix: str) -> tuple[list, list[str]]:
    """Objects and their labels; a mapping label -> object gives both (at least one)."""
    if isinstance(objs, Mapping) and labels is None:
        items, names = list(objs.values()), [str(k) for k in objs]
    else:
        items = _as_list(objs)
        names = _labels(labels, len(items), prefix)
    if not items:
        raise ValueError(
            f"no {prefix} to plot: give one, a sequence or a mapping label -> {prefix}"
        )
    return items, names


def _need(obj: Any, attrs: Sequence[str], what: str) -> None:
    """Refuse an object without the attributes a plot reads (``what`` names the kind)."""
    missing = [a for a in attrs if not hasattr(obj, a)]
    if missing:
        raise ValueError(
            f"{type(obj).__name__} has no {', '.join(missing)}: this plot takes {what}"
        )


def _joint_index(joint: Any, n: int) -> int:
    """A joint index in 0 .. n-1, checked (no negative index: it would name another joint)."""
    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or not 0 <= joint < n:
        raise ValueError(f"joint {joint!r}: give an index in 0 .. {n - 1} for these {n} joints")
    return int(joint)


def _check_t_max(t_max: float | None) -> None:
    if t_max is not None and not (isinstance(t_max, (int, float)) and t_max > 0):
        raise ValueError(f"t_max={t_max!r}: give a time > 0 [s], or None for everything")


def _finite(name: str, label: str, **arrays: np.ndarray) -> None:
    """Refuse non-finite data: matplotlib would leave gaps and the figure would look fine."""
    for key, a in arrays.items():
        if a.size == 0:
            raise ValueError(f"{name} {label!r}: {key} is empty; nothing to plot")
        bad = ~np.isfinite(a)
        if bad.any():
            first = np.argwhere(bad)[0].tolist()
            raise ValueError(
                f"{name} {label!r}: {key} has {int(bad.sum())} non-finite entries (the first at "
                f"index {first}); a diverged or broken result cannot be plotted"
            )


def _split_state(traj: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, v, u) of a trajectory object (``.t``, ``.x``, ``.u``), one column per joint.

    A continuous joint is stored as (cos, sin): its column of q is then its angle, unwrapped
    along the path, from the robot of the result's problem.
    """
    _need(traj, ("t", "x", "u"), "trajectories (.t, .x, .u: a SolveResult, a ClosedLoopResult)")
    t, x, u = np.asarray(traj.t, float), np.asarray(traj.x, float), np.asarray(traj.u, float)
    _finite("trajectory", type(traj).__name__, t=t, x=x, u=u)
    nv = u.shape[1]
    q, v = x[:, : x.shape[1] - nv], x[:, x.shape[1] - nv :]
    if q.shape[1] != nv:
        robot = getattr(getattr(traj, "problem", None), "robot", None)
        if robot is None or not hasattr(robot, "angles_from_q"):
            raise ValueError(
                f"{type(traj).__name__} has {q.shape[1]} configuration entries for {nv} joints "
                "(continuous joints, as cos and sin): plot a SolveResult, whose problem "
                "knows its robot"
            )
        m = robot.model
        turning = [m.joints[j].idx_v for j in range(1, m.njoints) if m.joints[j].nq == 2]
        q = np.array([robot.angles_from_q(qk) for qk in q])
        q[:, turning] = np.unwrap(q[:, turning], axis=0)
    return t, q, v, u


def _bounds_of(traj: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Torque bounds of a `SolveResult` (``problem``) or a `ClosedLoopResult`."""
    if hasattr(traj, "u_min") and hasattr(traj, "u_max"):
        return np.asarray(traj.u_min, float), np.asarray(traj.u_max, float)
    problem: Any = getattr(traj, "problem", None)
    if hasattr(problem, "u_min") and hasattr(problem, "u_max"):  # a TransferProblem
        return np.asarray(problem.u_min, float), np.asarray(problem.u_max, float)
    if isinstance(problem, Mapping) and "u_min" in problem:
        return np.asarray(problem["u_min"], float), np.asarray(problem["u_max"], float)
    return None


def _steps(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample instants and values (one more than the periods) for a ``steps-post`` line."""
    n = len(values)
    return t[: n + 1], np.append(values, values[-1])


def _clip_time(t: np.ndarray, y: np.ndarray, t_max: float | None):
    if t_max is None:
        return t, y
    keep = t <= t_max + 1e-12
    return t[keep], y[keep]


def _finish(
    ax: Axes,
    title: str | None,
    *,
    ylabel: str | None = None,
    xlabel: str | None = "time t [s]",
    logy: bool = False,
) -> None:
    """Labels, title, log scale, grid and legend of a finished axes."""
    if logy:
        ax.set_yscale("log")
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")


def plot_joint(
    trajectories: Any,
    joint: int,
    quantity: str = "position",
    *,
    labels: Sequence[str] | None = None,
    units: Any = None,
    joint_name: str | None = None,
    bounds: tuple[float, float] | None = None,
    t_max: float | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """One joint's position, velocity or torque against time, one line per trajectory.

    Args:
        trajectories: a trajectory, a sequence of them, or a mapping label -> trajectory.
        joint: index of the joint (in q, v and u; one-dof joints, so nq = nv).
        quantity: ``position``, ``velocity`` or ``torque``.
        labels: legend entry of each trajectory (default from the mapping, or numbered).
        units: per-dof units (``m``/``rad``), a `Robot`, or one string; default those of
            the first trajectory's robot (a `SolveResult`'s), else ``m``.
        joint_name: name shown in the axis label; default ``joint <index>``.
        bounds: torque bounds (lower, upper) to draw dashed; default those of the first
            trajectory (torque only).
        t_max: draw up to this time [s]; default everything.
        ax: axes to draw on; default a new figure.
        title: axes title.

    Returns:
        The figure.
    """
    if quantity not in QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r}; valid: {', '.join(QUANTITIES)}")
    items, labels = _labels_of(trajectories, labels, "trajectory")
    _check_t_max(t_max)
    _need(items[0], ("t", "x", "u"), "trajectories (.t, .x, .u: a SolveResult, a ClosedLoopResult)")
    nv = np.asarray(items[0].u).shape[1]
    joint = _joint_index(joint, nv)
    dof_unit = _unit_list(units, nv, items[0])[joint]
    fig, ax = _axes(ax)
    name = joint_name or f"joint {joint}"
    for i, (traj, label) in enumerate(zip(items, labels)):
        t, q, v, u = _split_state(traj)
        style = LINESTYLES[i % len(LINESTYLES)]
        if quantity == "torque":
            ts, ys = _clip_time(*_steps(t, u[:, joint]), t_max)
            ax.plot(ts, ys, style, drawstyle="steps-post", label=label)
        else:
            y = q[:, joint] if quantity == "position" else v[:, joint]
            ax.plot(
                *_clip_time(t, y, t_max), style, marker="." if len(t) <= 20 else None, label=label
            )
    if quantity == "torque":
        lim = bounds
        found = _bounds_of(items[0]) if lim is None else None
        if found is not None:
            lo, hi = found
            lim = (lo[joint], hi[joint])
        if lim is not None:
            low, high = float(lim[0]), float(lim[1])
            what = unit("torque", dof_unit)
            # ±b only where the bounds are symmetric (an audit: "±100 N" for [0, 100])
            text = (
                f"torque bound ±{high:g} {what}"
                if low == -high
                else f"torque bounds {low:g}, {high:g} {what}"
            )
            for k, b in enumerate((low, high)):
                ax.axhline(b, color="k", linestyle="--", linewidth=1.0, label=text if k else None)
    _finish(ax, title, ylabel=f"{name} {quantity} [{unit(quantity, dof_unit)}]")
    return fig


def plot_gains(
    regulators: Any,
    kind: str = "kp",
    *,
    labels: Sequence[str] | None = None,
    joints: Sequence[int] | None = None,
    units: Any = None,
    fit: bool = True,
    logy: bool = False,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Diagonal gains Kp_ii or Kv_ii against time, with the linear fit dashed and its R^2.

    The fit is the regulator's least-squares line in tau = t / t_sim (eqns 37-38,
    `GainFit`); the legend gives its coefficient of determination R^2.

    Args:
        regulators: a `Regulator`, a sequence, or a mapping label -> regulator.
        kind: ``kp`` (proportional, N/m or N m/rad) or ``kv`` (derivative, N s/m or
            N m s/rad).
        labels: names of the regulators in the legend (prefixed to the joint names
            when there are several).
        joints: joint indices to draw; default all.
        units: per-dof units; default those of the regulator's robot.
        fit: draw the linear fit.
        logy: logarithmic gain axis.
        ax: axes to draw on; default a new figure.
        title: axes title.
    """
    if kind not in ("kp", "kv"):
        raise ValueError(f"unknown gain kind {kind!r}; valid: kp, kv")
    regs, labels = _labels_of(regulators, labels, "regulator")
    for reg in regs:
        _need(reg, ("t", "Kp", "Kv", "fit"), "regulators (design_regulator)")
    nv = regs[0].Kp.shape[1]
    dofs = _unit_list(units, nv, regs[0])
    joints = list(range(nv)) if joints is None else [_joint_index(j, nv) for j in joints]
    fig, ax = _axes(ax)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for r_i, (reg, label) in enumerate(zip(regs, labels)):
        K = reg.Kp if kind == "kp" else reg.Kv
        t = np.asarray(reg.t, float)[: K.shape[0]]
        tau = t / float(reg.t[-1])
        offset = 0 if kind == "kp" else nv
        for c_i, j in enumerate(joints):
            color = colors[(r_i * len(joints) + c_i) % len(colors)]
            name = reg.joint_names[j] if hasattr(reg, "joint_names") else f"joint {j}"
            prefix = f"{label}: " if len(regs) > 1 else ""
            ax.plot(t, K[:, j, j], color=color, label=f"{prefix}{kind.capitalize()} {name}")
            if fit:
                g = reg.fit
                line = g.K0[j, offset + j] + (g.K1[j, offset + j] - g.K0[j, offset + j]) * tau
                ax.plot(
                    t,
                    line,
                    "--",
                    color=color,
                    linewidth=1.0,
                    label=f"{prefix}linear fit, R² = {g.r2[j, offset + j]:.3f}",
                )
    word = "proportional gain Kp" if kind == "kp" else "derivative gain Kv"
    _finish(ax, title, ylabel=f"{word} [{_label_unit(kind, [dofs[j] for j in joints])}]", logy=logy)
    return fig


def plot_alpha(
    results: Any,
    *,
    labels: Sequence[str] | None = None,
    joint_names: Sequence[str] | None = None,
    units: Any = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """The feedforward term alpha_k of a backward run against time, per joint (Fig. 8).

    Args:
        results: a `SolveResult` (its ``alpha``, shape (N, nv)), a sequence, or a
            mapping label -> result; successive results get successive line styles.
        labels: legend names of the results.
        joint_names: names of the joints; default ``joint <i>``.
        units: per-dof units; default those of the result's robot (alpha in N or N m).
        ax: axes to draw on; default a new figure.
        title: axes title.
    """
    items, labels = _labels_of(results, labels, "result")
    for res in items:
        _need(res, ("t", "alpha"), "solve results (.t, .alpha: a SolveResult)")
    fig, ax = _axes(ax)
    nv = np.asarray(items[0].alpha).shape[1]
    names = list(joint_names) if joint_names is not None else [f"joint {j}" for j in range(nv)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (res, label) in enumerate(zip(items, labels)):
        alpha = np.asarray(res.alpha, float)
        t = np.asarray(res.t, float)
        for j in range(nv):
            ts, ys = _steps(t, alpha[:, j])
            prefix = f"{label}: " if len(items) > 1 else ""
            ax.plot(
                ts,
                ys,
                LINESTYLES[i % len(LINESTYLES)],
                color=colors[j % len(colors)],
                drawstyle="steps-post",
                label=f"{prefix}{names[j]}",
            )
    _finish(ax, title, ylabel=f"alpha [{_label_unit('alpha', _unit_list(units, nv, items[0]))}]")
    return fig


#: the units `plot_error_norm` labels a position error norm with (both: a mixed arm)
ERROR_UNITS = ("m", "rad", "m, rad")


def plot_error_norm(
    runs: Any,
    *,
    labels: Sequence[str] | None = None,
    which: str = "position",
    unit_label: str | None = None,
    logy: bool = False,
    t_max: float | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Error norm of closed-loop runs against time, the end of the transfer dotted.

    Args:
        runs: a `ClosedLoopResult`, a sequence, or a mapping label -> run.
        labels: legend names of the runs.
        which: ``position`` (``|q (-) q_ref|``, joint space) or ``tool`` (distance of the
            real tool from the reference tool, Cartesian space, m).
        unit_label: unit of the position error norm, ``m``, ``rad`` or ``m, rad``; default
            that of the first run's joints (`ClosedLoopResult.joint_units`; ``tool`` is m).
        logy: logarithmic error axis.
        t_max: draw up to this time [s].
        ax: axes to draw on; default a new figure.
        title: axes title.
    """
    if which not in ("position", "tool"):
        raise ValueError(f"unknown error {which!r}; valid: position, tool")
    items, labels = _labels_of(runs, labels, "run")
    _check_t_max(t_max)
    for run in items:
        _need(run, ("t", "error_norm", "n_transfer"), "closed-loop runs (simulate_closed_loop)")
    if unit_label is None:
        own = tuple(getattr(items[0], "joint_units", ()) or ("m",))
        unit_label = ", ".join(u for u in ("m", "rad") if u in own)
    if unit_label not in ERROR_UNITS:
        raise ValueError(f"unit_label = {unit_label!r}; valid: {', '.join(map(repr, ERROR_UNITS))}")
    fig, ax = _axes(ax)
    for i, (run, label) in enumerate(zip(items, labels)):
        e = run.error_norm if which == "position" else run.tool_error
        _finite("run", label, error=np.asarray(e, float))
        ax.plot(
            *_clip_time(np.asarray(run.t), np.asarray(e), t_max),
            LINESTYLES[i % len(LINESTYLES)],
            label=label,
        )
    t_sim = float(items[0].t[items[0].n_transfer])
    ax.axvline(
        t_sim,
        color="grey",
        linestyle=":",
        linewidth=1.0,
        label=f"end of transfer t_sim = {t_sim:g} s",
    )
    what = "position error norm |q - q*|" if which == "position" else "tool position error"
    _finish(ax, title, ylabel=f"{what} [{'m' if which == 'tool' else unit_label}]", logy=logy)
    return fig


def plot_sweep(
    x: Sequence[float],
    panels: Sequence[tuple[str, Mapping[str, Sequence[float]]]],
    *,
    xlabel: str,
    xlog: bool = True,
    ylog: bool | Sequence[bool] = True,
    title: str | None = None,
) -> Figure:
    """Side-by-side panels of quantities against a swept parameter, markers joined.

    Args:
        x: parameter values, shape (M,).
        panels: one ``(ylabel, {series label: values (M,)})`` per panel; the ylabel
            carries the unit, e.g. ``"peak Kp [N/m]"``.
        xlabel: label of the parameter with its unit.
        xlog: logarithmic parameter axis.
        ylog: logarithmic value axes (one flag, or one per panel).
        title: figure title.
    """
    n = len(panels)
    if len(x) == 0 or n == 0:
        raise ValueError(
            f"plot_sweep got {len(x)} parameter values and {n} panels: nothing to plot"
        )
    for ylabel, series in panels:
        for label, values in series.items():
            if len(values) != len(x):
                raise ValueError(
                    f"plot_sweep: series {label!r} of {ylabel!r} has {len(values)} values for "
                    f"{len(x)} parameter values"
                )
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), layout="constrained", squeeze=False)
    ylogs = [ylog] * n if isinstance(ylog, bool) else list(ylog)
    for ax, (ylabel, series), logv in zip(axes[0], panels, ylogs):
        for i, (label, values) in enumerate(series.items()):
            ax.plot(x, values, LINESTYLES[i % len(LINESTYLES)], marker="o", label=label)
        if xlog:
            ax.set_xscale("log")
        _finish(ax, None, ylabel=ylabel, xlabel=xlabel, logy=logv)
    if title:
        fig.suptitle(title)
    return fig


def panels(n: int, *, width: float = 5.6, height: float = 4.0) -> tuple[Figure, list[Axes]]:
    """A figure with ``n`` axes side by side, for composing the functions above."""
    fig, axes = plt.subplots(1, n, figsize=(width * n, height), layout="constrained", squeeze=False)
    return fig, list(axes[0])


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Write the figure (format from the suffix, e.g. ``.png``), close it, return the path.

    Raises:
        ValueError: ``path`` is a folder, has no suffix matplotlib writes (matplotlib
            would add ``.png`` and write another file than the one returned), or lies
            under a file or where nothing can be written.
    """
    from .errors import DdpPinError
    from .result import check_folder

    path = Path(path)
    formats = sorted(fig.canvas.get_supported_filetypes())
    where = f"cannot save the figure as {str(path)!r}"
    if path.is_dir():
        raise ValueError(f"{where}: it is a folder; give a file name such as figure.png")
    if path.suffix.lower().lstrip(".") not in formats:
        what = f"a {path.suffix} file" if path.suffix else "a file without a suffix"
        raise ValueError(f"{where}: matplotlib cannot write {what}; use .{', .'.join(formats)}")
    try:
        check_folder(path.parent, where)
    except DdpPinError as exc:
        raise ValueError(str(exc)) from None
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


__all__ = [
    "QUANTITIES",
    "panels",
    "plot_alpha",
    "plot_error_norm",
    "plot_gains",
    "plot_joint",
    "plot_sweep",
    "save_figure",
    "unit",
]
