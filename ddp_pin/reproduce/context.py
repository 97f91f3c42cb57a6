"""What the experiments share: the robots, the output folder, the set, the solved pairs."""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from .. import plots
from ..problem import TransferProblem, make_problem
from ..regulator import Regulator
from ..result import SolveResult
from ..robot import Robot, load_robot
from ..scenarios import PAPER_TESTS, loaded_robots, regulated_runs
from ..simulate import ClosedLoopResult
from ..solver import solve
from .config import FIGURES, PAPER_PENALTY, PERIOD, Q0, Q_SMALL, Config
from .report import Figure


@dataclasses.dataclass
class Pair:
    """One experiment solved by both methods."""

    name: str
    problem: TransferProblem
    default: SolveResult
    paper: SolveResult


class Context:
    """State of one run: output folder, set, progress, the bundled arms, the solved pairs.

    Attributes:
        out: the output folder.
        cfg: the set (`Config`, or `QUICK`).
        progress: called with one line per stage.
        comparison: every `Pair` solved so far (the method comparison's rows).
        cart, ma23: the bundled arms; ``units_cart``, ``units_ma23`` their units.
    """

    def __init__(self, out_dir: Path, config: Config, progress: Callable | None):
        self.out = out_dir
        self.cfg = config
        self.progress = progress or (lambda *_: None)
        self.t0 = time.perf_counter()
        self.comparison: list[Pair] = []
        self.cart = load_robot("cartesian")
        self.ma23 = load_robot("ma23")
        self.units_cart = self.cart.units()
        self.units_ma23 = self.ma23.units()

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Report ``name`` with the elapsed and the stage's time when the block ends."""
        start = time.perf_counter()
        yield
        now = time.perf_counter()
        self.progress(f"[{now - self.t0:7.1f} s] {name} ({now - start:.1f} s)")

    def figure(self, key: str, fig) -> Figure:
        """Save a matplotlib figure as `FIGURES` [key] at the set's resolution."""
        plots.save_figure(fig, self.out / FIGURES[key], dpi=self.cfg.dpi)
        return Figure(key, FIGURES[key])

    def solve_pair(self, name: str, problem: TransferProblem) -> Pair:
        """Solve by both methods (the paper's with `PAPER_PENALTY`); keep for comparison."""
        pair = Pair(
            name, problem, solve(problem), solve(problem, method="paper", penalty=PAPER_PENALTY)
        )
        self.comparison.append(pair)
        return pair

    def settle_time(self, reg: Regulator) -> float:
        """The configured hold [s], for a 0.4 s transfer; it scales with t_sim.

        The hold gains come from a Riccati horizon of t_sim (`design_regulator`), so the
        time constants of the hold do too.
        """
        return self.cfg.settle * reg.t_sim / 0.4

    def load_runs(
        self, reg: Regulator, robot: Robot, masses: Sequence[float] = PAPER_TESTS
    ) -> dict[float, ClosedLoopResult]:
        """Closed loop on the robot with its last body at each mass: mass [kg] -> run."""
        return regulated_runs(reg, loaded_robots(robot, masses), self.settle_time(reg))

    def small(self, robot: Robot, dt: float = PERIOD) -> TransferProblem:
        """The small transfer (0.1 -> 0.5 on every joint in 0.4 s) at period ``dt``."""
        return make_problem(robot, Q0, Q_SMALL, 0.4, dt=dt)
