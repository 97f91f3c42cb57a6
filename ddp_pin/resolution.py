"""Does the answer change when the time step is refined? A solve checked against a finer one.

`SolveResult.discretization_error` says how far the integrator's local errors carry a
path; it catches the gross cases (a wrist whipped at hundreds of rad/s), not every one.
The sure test is the convergence study an engineer would run by hand: solve the same
transfer again with the period divided by ``refine``, from the same default start, and
compare the energies and the paths. A least-energy path that the time step resolves
barely moves; one that feeds on the integrator's error moves far and costs much more
(`docs/findings.md#least-energy-paths-that-exploit-the-integrator`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import ProblemError
from .result import SolveResult
from .solver import solve

#: A refined energy more than this far from the first one (relative) says the first
#: answer is the time step's more than the robot's.
ENERGY_CHANGE_MAX = 0.1


@dataclasses.dataclass
class ResolutionCheck:
    """The first solve, the refined one, and how far apart they are.

    Attributes:
        coarse: the result checked.
        fine: the same transfer at ``dt / refine``.
        energy_change: ``E_fine / E_coarse - 1`` with ``E = L dt`` (the energy integral
            ``1/2 int u' R u dt``, comparable across periods).
        path_difference: largest ``|q_fine (-) q_coarse|`` at the coarse knots, in the
            tangent space [m or rad].
    """

    coarse: SolveResult
    fine: SolveResult
    energy_change: float
    path_difference: float

    @property
    def resolved(self) -> bool:
        """True when both solves converged, within `ENERGY_CHANGE_MAX` of each other's energy."""
        return (
            self.coarse.converged
            and self.fine.converged
            and abs(self.energy_change) <= ENERGY_CHANGE_MAX
        )

    def summary(self) -> str:
        """One line for a log or the command line."""
        p = self.fine.problem
        if self.resolved:
            verdict = "resolved"
        elif not self.coarse.converged:
            verdict = f"no verdict: the first solve did not converge ({self.coarse.status.value})"
        elif not self.fine.converged:
            verdict = f"no verdict: the refined solve did not converge ({self.fine.status.value})"
        else:
            verdict = "NOT resolved: the least-energy path depends on the time step"
        return (
            f"check at dt = {p.dt * 1e3:g} ms ({p.integrator}): {self.fine.status.value}, "
            f"energy {self.energy_change:+.1%} (L dt, the integral of u'Ru/2 over time: "
            f"{self.fine.cost * p.dt:.6g} against {self.coarse.cost * self.coarse.problem.dt:.6g}"
            f"), path moved by up to "
            f"{self.path_difference:.3g}: {verdict}"
        )


def check_resolution(
    result: SolveResult, refine: int = 2, integrator: str | None = None, **options
) -> ResolutionCheck:
    """Solve ``result``'s transfer again at ``dt / refine``, and compare.

    The refined solve starts as the first one did by default (the quintic), so that both
    answers come the same way. Not from the first result's torques: on a Panda transfer
    (four joints, 0.6 s) those, rolled out at half the period, drift 1.2 from the goal and
    the solve stalls, where from the quintic it converges in 26 iterations.

    Args:
        result: a solve of the default method.
        refine: integer factor dividing the period (>= 2; 1 with another ``integrator``).
        integrator: the refined solve's integrator (default: the result's).
        **options: `ddp_pin.solver.SolverOptions` fields for the refined solve.

    Returns:
        The `ResolutionCheck`; ``.resolved`` is the verdict.
    """
    p = result.problem
    if result.method != "default":
        raise ProblemError(
            f"check_resolution compares solves of the default method; this result's method "
            f"is {result.method!r} (its penalty and multipliers are not in the result)"
        )
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or refine < 1:
        raise ProblemError(f"refine = {refine!r}: give an integer >= 1")
    integrator = integrator or p.integrator
    if refine == 1 and integrator == p.integrator:
        raise ProblemError(
            "refine = 1 with the same integrator is the same problem: give refine >= 2 "
            "or another integrator"
        )
    refine = int(refine)
    fine_problem = p.with_(dt=p.dt / refine, integrator=integrator)
    fine = solve(fine_problem, **options)
    # in the tangent space: a continuous joint's (cos, sin) compared as an angle
    turns = p.model.state_differences(result.x, fine.x[::refine])[:, : p.robot.nv]
    moved = np.abs(turns).max()
    coarse, refined = result.cost * p.dt, fine.cost * fine_problem.dt
    # no energy on either side is no change; energy from none is an infinite one
    change = 0.0 if refined == coarse else (refined / coarse - 1 if coarse > 0 else math.inf)
    return ResolutionCheck(result, fine, float(change), float(moved))


__all__ = ["ENERGY_CHANGE_MAX", "ResolutionCheck", "check_resolution"]
