"""A mutation run you can repeat (issue 16 item 4): does the fast suite catch small bugs?

Each mutant below is one small, realistic bug: one exact piece of source text of
``ddp_pin/`` replaced by another (`MUTANTS`). For each, the script copies the checkout
into a temporary folder (sources, tests, robots; never the checkout itself), applies the
mutant there, and runs the fast suite (`FAST_TESTS`: every test file but the notebooks,
the wheel build and the browser/server tests) on the copy, with ``PYTHONPATH`` set to it
so that the copy's ``ddp_pin`` is imported, ``-x`` and a per-mutant timeout. The test
files the mutant is aimed at run first (its ``tests`` hint), then all the others: a
survivor has passed the whole fast suite. A mutant is *killed* when a test fails (or the
run times out: a hang is a detected bug); it *survives* when the fast suite passes.

The numba kernels (``_core.py``, ``_aba.py``): numba's on-disk cache is keyed by the
source file's content, and the script also deletes the copied cache entries of a
mutated kernel module, so a mutant kernel is always compiled from the mutated source.
``--no-jit`` runs everything with ``NUMBA_DISABLE_JIT=1`` instead (slow).

Before the mutants, the unmutated copy runs the same suite: tests that fail there (a
checkout being edited) are deselected for every mutant and listed.

Run by hand, not in CI (about 10-20 minutes on 2 cores)::

    .venv/bin/python benchmarks/mutation.py [--jobs 2] [--timeout 600] [--only ID ...]
    .venv/bin/python benchmarks/mutation.py --list

The last lines are ``mutation: killed=K/M`` and the survivors, one a line.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: the fast suite, in the order it runs after a mutant's own hint files.
FAST_TESTS = (
    "tests/test_mutants.py",
    "tests/test_errors_table.py",
    "tests/test_core.py",
    "tests/test_aba.py",
    "tests/test_aba_derivatives.py",
    "tests/test_dynamics.py",
    "tests/test_solver.py",
    "tests/test_limits.py",
    "tests/test_regulator.py",
    "tests/test_simulate.py",
    "tests/test_plots.py",
    "tests/test_robot.py",
    "tests/test_urdf_checks.py",
    "tests/test_cli.py",
    "tests/test_duration.py",
    "tests/test_tradeoff.py",
    "tests/test_view.py",
    "tests/test_reproduce.py",
)
#: left out of the fast suite: seconds to a minute each, or a browser.
EXCLUDE = (
    "not browser and not serve_leaves and not live_server"
    # the check that every mutant's text is in the sources fails on any mutated copy
    " and not test_every_mutant_of_the_mutation_run_applies_to_the_sources"
)

#: what is not copied: build products, environments, caches, outputs.
NOT_SOURCES = shutil.ignore_patterns(
    ".git",
    ".venv*",
    "build",
    "dist",
    "*.egg-info",
    ".pytest_cache",
    ".ruff_cache",
    "reproduction",
    ".ipynb_checkpoints",
    "docs",
    "notebooks",
)


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One bug: ``old`` (exactly once in ``path``) replaced by ``new``."""

    id: str
    area: str
    path: str
    old: str
    new: str
    why: str
    tests: tuple[str, ...] = ()


def _m(id, area, path, old, new, why, *tests):
    return Mutant(id, area, path, old, new, why, tuple(f"tests/{t}" for t in tests))


MUTANTS = (
    # ----------------------------------------------------------------- solver
    _m(
        "solver-paper-stop-or",
        "solver",
        "ddp_pin/solver.py",
        "if decrease <= tol and abs(J_upd - J_new) <= tol:",
        "if decrease <= tol or abs(J_upd - J_new) <= tol:",
        "the paper method stops when either test holds (issue 16 item 2)",
        "test_mutants.py",
        "test_solver.py",
    ),
    _m(
        "solver-multiplier-never-priced-out",
        "solver",
        "ddp_pin/solver.py",
        "return not (priced_out or stuck), priced_out",
        "return not stuck, priced_out",
        "a spent budget always moves the multiplier: an infeasible goal is never found out",
        "test_solver.py",
    ),
    _m(
        "solver-nearest-iterate-not-restored",
        "solver",
        "ddp_pin/solver.py",
        "if self.nearest is None or not self.nearest[0] < e_W:",
        "if True:",
        "a runaway multiplier goes on from where it pushed the path",
        "test_solver.py",
    ),
    _m(
        "solver-start-always-gapped",
        "solver",
        "ddp_pin/start.py",
        "    if tracked is not None:\n        return tracked",
        "    if False:\n        return tracked",
        "the start closes the quintic's gaps by feedback, far out of the velocity limits",
        "test_solver.py",
    ),
    _m(
        "solver-projection-not-kept",
        "solver",
        "ddp_pin/solver.py",
        "if self.best is None or w.nom.cost < self.best[0]:",
        "if False:",
        "a solve cut short near the goal returns its start, not its last iterate projected",
        "test_solver.py",
    ),
    _m(
        "solver-projection-open-loop",
        "solver",
        "ddp_pin/solver.py",
        "for K in (closed, self._zero_K)",
        "for K in (self._zero_K,)",
        "the projection onto the goal rolls out open loop: on an unstable path it fails",
        "test_solver.py",
    ),
    _m(
        "solver-projection-held-distance",
        "solver",
        "ddp_pin/solver.py",
        "excess = np.maximum(0.0, np.maximum(z - lim.upper[bounds], lim.lower[bounds] - z))",
        "excess = np.minimum(np.abs(z - lim.upper[bounds]), np.abs(z - lim.lower[bounds]))",
        "a held limit brought inside its bound counts against the projection's step",
        "test_solver.py",
    ),
    _m(
        "result-open-loop-gain-unscaled",
        "result",
        "ddp_pin/result.py",
        "np.concatenate([s, s / p.duration])",
        "np.ones(2 * s.size)",
        "the open-loop gain in raw units: it changes with the units of the velocities",
        "test_solver.py",
    ),
    _m(
        "solver-newton-part-own-steps",
        "solver",
        "ddp_pin/solver.py",
        "            scales=self._tensor_scales,",
        "            scales=None,",
        "each part of the Newton tensors takes finite-difference steps of its own knots",
        "test_solver.py",
    ),
    _m(
        "solver-least-squares-cut-short-silent",
        "solver",
        "ddp_pin/solver.py",
        'message += (", " if message else "") + what',
        'message += "" and what',
        "an iteration limit in the least-squares phase does not say where the solve was",
        "test_solver.py",
    ),
    _m(
        "solver-speed-proof-one-step-too-far",
        "solver",
        "ddp_pin/solver.py",
        "reach = p.dt * (end + (p.N - 1) * (vmax + tol))",
        "reach = p.dt * (end + p.N * (vmax + tol))",
        "the velocity-limit proof counts the end velocity's step as free",
        "test_limits.py",
    ),
    _m(
        "solver-shortfall-direction-from-coordinates",
        "solver",
        "ddp_pin/solver.py",
        "move = self.dm.difference_q(self.p.q0, self.p.q_end)",
        "move = (self.p.q_end - self.p.q0)[: self.dm.nv]",
        "the shortfall reads each joint's direction from the configuration coordinates",
        "test_limits.py",
    ),
    _m(
        "solver-dual-floor-from-bounds",
        "solver",
        "ddp_pin/solver.py",
        "self.u_floor = max(1e-9 * float(u), _TINY)",
        "self.u_floor = max(1e-9 * float(np.abs(self.p.u_max - self.p.u_min).max()), _TINY)",
        "the dual residual's floor comes from the bounds again (far bounds stop a solve early)",
        "test_solver.py",
    ),
    _m(
        "solver-gaps-goal-from-guess",
        "solver",
        "ddp_pin/solver.py",
        "if self.has_gaps and xs is w.nom.xs:",
        "if False:",
        "a result whose gaps never closed reports its guess's goal error (0)",
        "test_solver.py",
    ),
    _m(
        "solver-paper-limits-ignored",
        "solver",
        "ddp_pin/solver.py",
        "outside = limits > o.terminal_tol",
        "outside = False",
        "the paper method converges on a path outside the joint limits, silently",
        "test_solver.py",
    ),
    _m(
        "result-unresolved-path-not-said",
        "solver",
        "ddp_pin/result.py",
        "if not ratio > DISCRETIZATION_ERROR_MAX:",
        "if True:",
        "a least-energy path that exploits the integrator is reported as the robot's",
        "test_solver.py",
    ),
    _m(
        "solver-penalty-solve-returns-the-start",
        "solver",
        "ddp_pin/solver.py",
        'if status is not Status.CONVERGED and phase != "penalty":\n            status, message,',
        "if status is not Status.CONVERGED:\n            status, message,",
        "a penalty solve cut short returns the start, which meets the goal, not its last iterate",
        "test_solver.py",
    ),
    _m(
        "solver-penalty-solve-cut-at-inner-budget",
        "solver",
        "ddp_pin/solver.py",
        'budget=o.max_iter if phase == "penalty" else o.inner_max_iter,',
        "budget=o.inner_max_iter,",
        "a penalty solve stops after inner_max_iter iterations and says converged",
        "test_solver.py",
    ),
    _m(
        "solver-regularisation-carried-over",
        "solver",
        "ddp_pin/solver.py",
        'a false "infeasible")\n            self.reg = o.reg0',
        'a false "infeasible")\n            pass',
        "a new subproblem keeps the regularisation the last one left",
        "test_solver.py",
    ),
    _m(
        "solver-multiplier-sign",
        "solver",
        "ddp_pin/solver.py",
        "lam = lam + P @ e\n                self.update_limit_multipliers(w.nom.xs)\n"
        "                e_ref",
        "lam = lam - P @ e\n                self.update_limit_multipliers(w.nom.xs)\n"
        "                e_ref",
        "the augmented Lagrangian's multiplier update with the wrong sign",
        "test_solver.py",
    ),
    _m(
        "solver-no-penalty-growth",
        "solver",
        "ddp_pin/solver.py",
        "c = min(c * o.penalty_growth, o.penalty_max)",
        "c = min(c, o.penalty_max)",
        "the penalty never grows when the terminal error stalls",
        "test_solver.py",
    ),
    _m(
        "solver-feasible-ignores-limits",
        "solver",
        "ddp_pin/solver.py",
        "feasible = err <= o.terminal_tol and viol <= o.terminal_tol",
        "feasible = err <= o.terminal_tol",
        "a path that leaves the joint limits counts as feasible",
        "test_limits.py",
    ),
    _m(
        "solver-armijo-any-decrease",
        "solver",
        "ddp_pin/_trial.py",
        "if merit0 - m >= fraction * expected:",
        "if merit0 - m >= -abs(expected):",
        "the line search accepts steps that increase the merit",
        "test_solver.py",
    ),
    _m(
        "solver-best-iterate-worse",
        "solver",
        "ddp_pin/solver.py",
        "better = self.best is None or w.nom.cost < self.best[0]",
        "better = self.best is None or w.nom.cost > self.best[0]",
        "the kept 'best' iterate at the goal is the most expensive one",
        "test_mutants.py",
        "test_solver.py",
    ),
    # ----------------------------------------------------------------- kernels (numba)
    _m(
        "core-quu-half-r",
        "kernels",
        "ddp_pin/_core.py",
        "Quu[i, j] += R[i, j]",
        "Quu[i, j] += 0.5 * R[i, j]",
        "backward pass: the control Hessian has half the energy weight",
        "test_core.py",
        "test_solver.py",
    ),
    _m(
        "core-upper-never-clamped",
        "kernels",
        "ddp_pin/_core.py",
        "clamped = (x[i] <= lo[i] and grad[i] > 0.0) or (x[i] >= hi[i] and grad[i] < 0.0)",
        "clamped = x[i] <= lo[i] and grad[i] > 0.0",
        "box QP: an entry at its upper bound is never clamped",
        "test_core.py",
        "test_solver.py",
    ),
    _m(
        "core-newton-cross-term-sign",
        "kernels",
        "ddp_pin/_core.py",
        "Qux[a, b] += c * Tux[k, i, a, b]",
        "Qux[a, b] -= c * Tux[k, i, a, b]",
        "Newton pass: the mixed second derivative weighted with the wrong sign",
        "test_core.py",
        "test_solver.py",
    ),
    _m(
        "dynamics-second-derivative-step",
        "dynamics",
        "ddp_pin/dynamics.py",
        "_core.difference_quotient(Fup, Fu, h, Tux, j)",
        "_core.difference_quotient(Fup, Fu, 2 * h, Tux, j)",
        "second derivatives: the mixed one divided by twice its difference step",
        "test_dynamics.py",
        "test_solver.py",
    ),
    _m(
        "core-gap-sign",
        "kernels",
        "ddp_pin/_core.py",
        "s += Vxx[i, j] * gaps[k + 1, j]",
        "s -= Vxx[i, j] * gaps[k + 1, j]",
        "multiple shooting: the value gradient at a defect with the wrong sign",
        "test_solver.py",
    ),
    _m(
        "core-dv2-factor",
        "kernels",
        "ddp_pin/_core.py",
        "dV2 += 0.5 * kk[a] * qk",
        "dV2 += kk[a] * qk",
        "the expected decrease's quadratic term twice too large",
        "test_solver.py",
    ),
    _m(
        "core-upper-bound-offset",
        "kernels",
        "ddp_pin/_core.py",
        "hi[i] = u_max[i] - u[i]",
        "hi[i] = u_max[i] + u[i]",
        "backward pass: the step's upper bound measured from the wrong side",
        "test_core.py",
        "test_solver.py",
    ),
    _m(
        "core-gramian-no-transport",
        "kernels",
        "ddp_pin/_core.py",
        "s += T1[i, p] * A[j, p]",
        "s += T1[i, p] * (i == j and p == j)",
        "reachability Gramian: W not transported by Fx (W <- Fx W, not Fx W Fx')",
        "test_solver.py",
    ),
    _m(
        "aba-gravity-sign",
        "kernels",
        "ddp_pin/_aba.py",
        "wvec[ACC, 0, k] = -gravity[k]",
        "wvec[ACC, 0, k] = gravity[k]",
        "compiled forward dynamics: gravity with the wrong sign",
        "test_aba.py",
    ),
    _m(
        "aba-inertia-update-sign",
        "kernels",
        "ddp_pin/_aba.py",
        "IA[i, a, b] -= wvec[UU, i, a] * wvec[UU, i, b] * invd",
        "IA[i, a, b] += wvec[UU, i, a] * wvec[UU, i, b] * invd",
        "compiled forward dynamics: articulated inertia update with the wrong sign",
        "test_aba.py",
    ),
    # ----------------------------------------------------------------- dynamics
    _m(
        "dyn-semi-implicit-old-velocity",
        "dynamics",
        "ddp_pin/dynamics.py",
        "            vn = v + T * a\n            out[:nq] = self.integrate_q(q, T * vn)",
        "            vn = v + T * a\n            out[:nq] = self.integrate_q(q, T * v)",
        "semi-implicit Euler integrates q with the old velocity (= explicit Euler)",
        "test_dynamics.py",
    ),
    _m(
        "dyn-semi-implicit-jacobian",
        "dynamics",
        "ddp_pin/dynamics.py",
        "Fx[:nv, nv:] = T * Fx[nv:, nv:]",
        "Fx[:nv, nv:] = T * self._I",
        "semi-implicit Jacobian: dq+/dv misses T^2 da/dv",
        "test_dynamics.py",
    ),
    _m(
        "dyn-rk4-weights",
        "dynamics",
        "ddp_pin/dynamics.py",
        "ws = (1.0, 2.0, 2.0, 1.0)",
        "ws = (1.0, 2.0, 2.0, 2.0)",
        "RK4 step with a wrong weight on the last stage",
        "test_dynamics.py",
    ),
    _m(
        "dyn-rk4-nodes",
        "dynamics",
        "ddp_pin/dynamics.py",
        "cs = (0.0, 0.5, 0.5, 1.0)",
        "cs = (0.0, 0.5, 0.5, 0.5)",
        "RK4 step evaluates its last stage at mid-period",
        "test_dynamics.py",
    ),
    # ----------------------------------------------------------------- problem
    _m(
        "problem-horizon-floor",
        "problem",
        "ddp_pin/problem.py",
        "return int(round(self.duration / self.dt))",
        "return int(self.duration / self.dt)",
        "the horizon rounded down (0.6 s at 25 ms gives N = 23; issue 16 item 2)",
        "test_mutants.py",
    ),
    _m(
        "problem-R-not-checked",
        "problem",
        "ddp_pin/problem.py",
        "if smallest <= 0:",
        "if smallest < -np.inf:",
        "R's positive definiteness is not checked (issue 16 item 2)",
        "test_mutants.py",
    ),
    # ----------------------------------------------------------------- robot checks
    _m(
        "robot-planar-accepted",
        "robot checks",
        "ddp_pin/robot.py",
        'if j.type in ("floating", "planar"):',
        'if j.type in ("floating",):',
        "a planar joint is loaded (issue 16 item 2)",
        "test_mutants.py",
    ),
    _m(
        "robot-root-tag",
        "robot checks",
        "ddp_pin/robot.py",
        'if root.tag != "robot":',
        'if root.tag == "":',
        "a file whose root is not <robot> is not refused",
        "test_errors_table.py",
        "test_urdf_checks.py",
    ),
    _m(
        "robot-negative-velocity-limit",
        "robot checks",
        "ddp_pin/robot.py",
        '(key in ("effort", "velocity") and value < 0)',
        '(key in ("effort",) and value < 0)',
        "a negative velocity limit is accepted",
        "test_urdf_checks.py",
    ),
    _m(
        "robot-body-mass-zero",
        "robot checks",
        "ddp_pin/robot.py",
        "if not (mass > 0 and np.isfinite(mass)):",
        "if not np.isfinite(mass):",
        "with_body_mass accepts a zero or negative mass",
        "test_errors_table.py",
        "test_robot.py",
    ),
    _m(
        "robot-mimic-undefined",
        "robot checks",
        "ddp_pin/robot.py",
        "if j.mimic.joint not in names:",
        "if False:",
        "a joint that mimics an undefined joint is not refused",
        "test_urdf_checks.py",
    ),
    # ----------------------------------------------------------------- results
    _m(
        "result-multiplier-not-loaded",
        "results",
        "ddp_pin/result.py",
        'terminal_multiplier=np.asarray(d["terminal_multiplier"], float),',
        'terminal_multiplier=0.0 * np.asarray(d["terminal_multiplier"], float),',
        "load drops the terminal multiplier (issue 16 item 2)",
        "test_mutants.py",
    ),
    _m(
        "result-npz-float32",
        "results",
        "ddp_pin/result.py",
        "arrays = {k: np.asarray(getattr(self, k), float) for k in _ARRAYS}",
        "arrays = {k: np.asarray(getattr(self, k), np.float32) for k in _ARRAYS}",
        ".npz results stored in single precision",
        "test_mutants.py",
    ),
    _m(
        "result-load-any-suffix",
        "results",
        "ddp_pin/result.py",
        'if path.suffix.lower() not in (".json", ".npz"):\n'
        '            raise DdpPinError(f"cannot load',
        'if path.suffix.lower() in (".txt",):\n            raise DdpPinError(f"cannot load',
        "load accepts a file with another suffix",
        "test_errors_table.py",
    ),
    # ----------------------------------------------------------------- regulator
    _m(
        "reg-no-saturation",
        "regulator",
        "ddp_pin/regulator.py",
        "return np.clip(u, self.u_min, self.u_max) if saturate else u",
        "return u",
        "the regulator's torque is not saturated",
        "test_regulator.py",
    ),
    _m(
        "reg-damping-sign",
        "regulator",
        "ddp_pin/regulator.py",
        "u = ur - Kp @ dq - Kv @ (x[nq:] - xr[nq:])",
        "u = ur - Kp @ dq + Kv @ (x[nq:] - xr[nq:])",
        "the derivative term pushes the velocity error up",
        "test_regulator.py",
    ),
    _m(
        "reg-riccati-no-p-update",
        "regulator",
        "ddp_pin/_core.py",
        "s = Qxx[i, j] + Vxx[i, j] + FxV[i, j]",
        "s = Qxx[i, j]",
        "Riccati (the regulator's, in the shared LQ kernel): the cost-to-go forgets what the "
        "later controls can do",
        "test_regulator.py",
    ),
    _m(
        "reg-fit-off-by-one",
        "regulator",
        "ddp_pin/regulator.py",
        "return self.fit.gains(self.t[k] / self.t_sim)",
        "return self.fit.gains(self.t[k + 1] / self.t_sim)",
        "use_fit reads the line one period late",
        "test_regulator.py",
    ),
    _m(
        "reg-other-problem-accepted",
        "regulator",
        "ddp_pin/regulator.py",
        "if problem is not None and not own.same_as(problem):",
        "if False:",
        "a result solved for another problem (dt) is accepted (issue 16 item 2)",
        "test_mutants.py",
        "test_regulator.py",
    ),
    _m(
        "reg-hold-full-kv",
        "regulator",
        "ddp_pin/regulator.py",
        "        Kv_hold = np.diag(np.diag(Kv_hold))\n",
        "",
        "diagonal=True keeps the full hold damping matrix",
        "test_regulator.py",
    ),
    # ----------------------------------------------------------------- simulation
    _m(
        "sim-rk4-stage",
        "simulation",
        "ddp_pin/_aba.py",
        "c = 0.0 if st == 0 else (0.5 if st < 3 else 1.0)",
        "c = 0.0 if st == 0 else 0.5",
        "the plant's RK4 (the compiled step it integrates with) takes its last stage at mid-period",
        "test_simulate.py",
    ),
    _m(
        "sim-no-clip",
        "simulation",
        "ddp_pin/simulate.py",
        "u[k] = np.clip(u_req[k], regulator.u_min, regulator.u_max)",
        "u[k] = u_req[k]",
        "the simulated actuators deliver any torque",
        "test_simulate.py",
    ),
    _m(
        "sim-static-error-sign",
        "simulation",
        "ddp_pin/simulate.py",
        "F = g - regulator.u_hold + Kp @ e",
        "F = g - regulator.u_hold - Kp @ e",
        "predicted static error with the hold stiffness's sign flipped",
        "test_simulate.py",
    ),
    _m(
        "sim-saturated-upper-only",
        "simulation",
        "ddp_pin/simulate.py",
        "clipped = (self.u_requested > self.u_max) | (self.u_requested < self.u_min)",
        "clipped = self.u_requested > self.u_max",
        "saturated_fraction counts the upper bound only",
        "test_simulate.py",
    ),
    # ----------------------------------------------------------------- plots
    _m(
        "plots-position-velocity-swap",
        "plots",
        "ddp_pin/plots.py",
        'y = q[:, joint] if quantity == "position" else v[:, joint]',
        'y = v[:, joint] if quantity == "position" else q[:, joint]',
        "position and velocity swapped in a figure (issue 16 item 3)",
        "test_plots.py",
    ),
    _m(
        "plots-torque-step-end",
        "plots",
        "ddp_pin/plots.py",
        "return t[: n + 1], np.append(values, values[-1])",
        "return t[: n + 1], np.append(values[1:], [values[-1], values[-1]])",
        "torque steps drawn one period early",
        "test_plots.py",
    ),
    _m(
        "plots-fit-in-seconds",
        "plots",
        "ddp_pin/plots.py",
        "line = g.K0[j, offset + j] + (g.K1[j, offset + j] - g.K0[j, offset + j]) * tau",
        "line = g.K0[j, offset + j] + (g.K1[j, offset + j] - g.K0[j, offset + j]) * t",
        "the gain fit drawn against t instead of tau = t / t_sim",
        "test_plots.py",
    ),
    _m(
        "plots-tool-position-swap",
        "plots",
        "ddp_pin/plots.py",
        'e = run.error_norm if which == "position" else run.tool_error',
        'e = run.tool_error if which == "position" else run.error_norm',
        "joint-space and tool error swapped",
        "test_plots.py",
    ),
    # ----------------------------------------------------------------- view
    _m(
        "view-ghost-opaque",
        "view",
        "ddp_pin/view/tracks.py",
        "color=color, opacity=GHOST_OPACITY))",
        "color=color, opacity=1.0))",
        "perturbed robots drawn opaque over the nominal",
        "test_view.py",
    ),
    _m(
        "view-framerate",
        "view",
        "ddp_pin/view/scene.py",
        "meshcat.animation.Animation(default_framerate=1.0 / dt)",
        "meshcat.animation.Animation(default_framerate=30)",
        "the animation plays at 30 fps whatever the sampling period",
        "test_view.py",
    ),
    _m(
        "view-last-frame-dropped",
        "view",
        "ddp_pin/view/scene.py",
        "n_frames = max(n_frames, int(frames[-1]) + 1)",
        "n_frames = max(n_frames, int(frames[-1]))",
        "the animation stops one frame before the goal",
        "test_view.py",
    ),
    # ----------------------------------------------------------------- issue 10 and 14
    _m(
        "solver-no-limit-guesses",
        "solver",
        "ddp_pin/solver.py",
        "LIMIT_GUESSES = 3",
        "LIMIT_GUESSES = 0",
        "the limits a step reaches are never guessed active",
        "test_limits.py",
    ),
    _m(
        "kernel-rnea-derivative-factor",
        "dynamics",
        "ddp_pin/_aba_derivatives.py",
        "dv[iv, jv] = 2.0 * _dot6(RY, i, V, j)",
        "dv[iv, jv] = 1.0 * _dot6(RY, i, V, j)",
        "a factor of the compiled RNEA velocity derivative halved",
        "test_aba_derivatives.py",
    ),
    _m(
        "kernel-rk4-weights",
        "dynamics",
        "ddp_pin/_aba.py",
        "w = 1.0 if (st == 0 or st == 3) else 2.0",
        "w = 1.0 if (st == 0) else 2.0",
        "RK4's last stage weighted 2 (the compiled step and its Jacobians)",
        "test_aba_derivatives.py",
    ),
    # ----------------------------------------------------------------- reproduce / CLI
    _m(
        "cli-strict-ignored",
        "cli",
        "ddp_pin/cli.py",
        "if args.strict and wrong:",
        "if False:",
        "reproduce --strict exits 0 whatever holds (issue 16 item 3)",
        "test_reproduce.py",
    ),
)


# --------------------------------------------------------------------------- running
def _copy_tree(dst: Path, src: Path = REPO) -> Path:
    shutil.copytree(src, dst, ignore=NOT_SOURCES, copy_function=shutil.copy2, symlinks=True)
    return dst


def _env(root: Path, no_jit: bool) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root)
    env["MPLBACKEND"] = "Agg"
    env.pop("CI", None)  # the browser tests are deselected anyway
    if no_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    return env


def _pytest(root: Path, files, deselect, timeout: float, no_jit: bool, stop_first: bool):
    """Run pytest in ``root``; returns (returncode or None on timeout, failed ids, seconds)."""
    junit = root / ".mutation-junit.xml"
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        "-k",
        EXCLUDE,
        f"--junitxml={junit}",
        *files,
    ]
    if stop_first:
        cmd.append("-x")
    for d in deselect:
        cmd += ["--deselect", d]
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd,
            cwd=root,
            env=_env(root, no_jit),
            capture_output=True,
            text=True,
            timeout=timeout,
            start_new_session=True,
        )
    except subprocess.TimeoutExpired:
        return None, [], time.perf_counter() - start
    failed = []
    if junit.is_file():
        for case in ET.parse(junit).getroot().iter("testcase"):
            if case.find("failure") is not None or case.find("error") is not None:
                path = case.get("classname", "").replace(".", "/") + ".py"
                failed.append(f"{path}::{case.get('name')}")
    if proc.returncode not in (0, 1) and not failed:  # collection error, crash
        tail = (proc.stdout + proc.stderr).strip().splitlines()[-1:] or ["?"]
        failed.append(f"pytest exit {proc.returncode}: {tail[0]}")
    return proc.returncode, failed, time.perf_counter() - start


def apply(mutant: Mutant, root: Path) -> None:
    """Apply ``mutant`` to the copy at ``root`` (the text must occur exactly once)."""
    path = root / mutant.path
    text = path.read_text(encoding="utf-8")
    n = text.count(mutant.old)
    if n != 1:
        raise LookupError(f"{mutant.id}: {n} occurrences of its text in {mutant.path}")
    path.write_text(text.replace(mutant.old, mutant.new), encoding="utf-8")
    if path.name in ("_core.py", "_aba.py"):
        # no stale compiled kernel of the unmutated source (numba also checks the source)
        stem = path.stem
        for f in (path.parent / "__pycache__").glob(f"{stem}.*.nb[ic]"):
            f.unlink()


def run_mutant(mutant: Mutant, base: Path, work: Path, deselect, timeout, no_jit):
    root = _copy_tree(work / mutant.id, base)
    try:
        apply(mutant, root)
        files = list(dict.fromkeys(mutant.tests + FAST_TESTS))
        rc, failed, secs = _pytest(root, files, deselect, timeout, no_jit, stop_first=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if rc is None:
        return "killed", f"timeout after {secs:.0f} s", secs
    if rc == 0:
        return "survived", "", secs
    return "killed", failed[0] if failed else f"pytest exit {rc}", secs


def check_mutants(mutants) -> list[str]:
    """Problems with the mutant table against the current sources (stale text, ids)."""
    problems = []
    ids = [m.id for m in mutants]
    if len(set(ids)) != len(ids):
        problems.append("duplicate mutant ids")
    for m in mutants:
        n = (REPO / m.path).read_text(encoding="utf-8").count(m.old)
        if n != 1:
            problems.append(f"{m.id}: {n} occurrences of its text in {m.path}")
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="mutants run at once (default 2)")
    ap.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        help="seconds per mutant before it counts as killed (default 600)",
    )
    ap.add_argument("--only", nargs="+", metavar="ID", help="run these mutants only")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--no-jit", action="store_true", help="NUMBA_DISABLE_JIT=1 everywhere")
    args = ap.parse_args(argv)

    mutants = [m for m in MUTANTS if not args.only or m.id in args.only]
    if args.list:
        for m in mutants:
            print(f"{m.id:34s} {m.area:13s} {m.path:22s} {m.why}")
        areas = sorted({m.area for m in mutants})
        print(f"{len(mutants)} mutants over {len(areas)} areas: {', '.join(areas)}")
        return 0
    problems = check_mutants(mutants)
    if problems:
        print("mutation: the mutant table does not match the sources:", *problems, sep="\n  ")
        return 2

    with tempfile.TemporaryDirectory(prefix="ddp-pin-mutation-") as tmp:
        work = Path(tmp)
        base = _copy_tree(work / "base")
        print(f"baseline: the fast suite on an unmutated copy ({base}) ...", flush=True)
        rc, failed, secs = _pytest(
            base, FAST_TESTS, [], 3 * args.timeout, args.no_jit, stop_first=False
        )
        if rc is None:
            print(f"baseline timed out after {secs:.0f} s")
            return 2
        deselect = [f for f in failed if "::" in f]
        if len(deselect) != len(failed):
            print("baseline could not run:", *failed, sep="\n  ")
            return 2
        print(
            f"baseline: {secs:.0f} s, {len(deselect)} failing tests deselected"
            + "".join(f"\n  {f}" for f in deselect),
            flush=True,
        )
        results = {}
        with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
            jobs = {
                pool.submit(run_mutant, m, base, work, deselect, args.timeout, args.no_jit): m
                for m in mutants
            }
            for i, job in enumerate(concurrent.futures.as_completed(jobs), 1):
                m = jobs[job]
                verdict, detail, secs = job.result()
                results[m.id] = (verdict, detail)
                print(
                    f"[{i:2d}/{len(mutants)}] {m.id:34s} {verdict:8s} {secs:6.1f} s"
                    + (f"  {detail}" if detail else ""),
                    flush=True,
                )
    killed = sum(v == "killed" for v, _ in results.values())
    survivors = [m for m in mutants if results[m.id][0] == "survived"]
    print(
        f"mutation: killed={killed}/{len(mutants)}"
        + (f" ({100 * killed / len(mutants):.0f} %)" if mutants else "")
    )
    for m in survivors:
        print(f"  survived: {m.id} ({m.path}): {m.why}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
