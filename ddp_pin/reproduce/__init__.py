"""``ddp-pin reproduce``: every experiment of Bestaoui (1991), section 4, on the bundled arms.

`reproduce` writes to its output folder:

- ``fig03_position_T.png`` .. ``fig14_kv_ma23.png``: the paper's Figs. 3-14 (`FIGURES`),
  and two figures of the regulator design question (``fig15``, ``fig16``);
- ``table1.csv``: the paper's Table 1 from the paper-method solve of test 1;
- ``report.md``: each figure beside what the paper says of it and whether it holds here,
  the default method beside the paper's, and the terminal-weight sweep;
- ``summary.json``: every check of the report, ``{"claim", "value", "holds"}``, computed;
- with ``html=True``: ``cartesian_playback.html`` and ``ma23_playback.html`` (meshcat).

One module per experiment, each returning a `Section` of the report (`report`):
`sampling` (Figs. 3-5), `table1` (Table 1 and the penalty p), `gains` (Figs. 6-8),
`loads` (Fig. 9), `large` (Figs. 10-12), `ma23` (Figs. 13-14), `weight_sweep` (the
regulator's terminal weight), `methods` (the default method beside the paper's) and
`playback` (the meshcat pages); `run` calls them in turn and `report.write_report`
renders them. `config` holds the constants and the sets, `context` what the experiments
share. The measures are in `ddp_pin.metrics`, the loads in `ddp_pin.scenarios`.

Choices made here where the paper or the issue is silent (the report repeats them):

- Sampling periods 2.5, 10, 25 and 50 ms: the paper's text says "2.5, 10, 20 and 50 ms"
  once and then describes curves for 25 ms; 25 is used.
- The reference trajectories of every figure are the exact optimum (default method,
  exact terminal state); the paper method is solved beside it for Table 1 and the
  comparison table, with the penalty `PAPER_PENALTY` (p = 1e7): the paper's suggested
  p = 10 .. 1000 leave the z axis falling under gravity (the report's penalty table),
  p = 1e7 misses the goal by ~2 cm at T = 10 ms and its Table 1 has the paper's shape
  (L decreasing after the first row, rho = 1, differences shrinking); p = 1e8 misses by
  2.5 mm but its L then rises from row to row. p = 1e7 is also the regulator's default
  weight (W = 2p).
- Gains (Figs. 6, 7, 13, 14): the default Riccati design (`DEFAULT_TERMINAL_WEIGHT`,
  W = 2e7 I) beside a paper-like weight `PAPER_LIKE_WEIGHT` (W = 2e4 I, p = 1e4, equal
  on the Cartesian arm to -beta of the paper-method solve with that p).
- alpha (Fig. 8): at convergence alpha vanishes (it is the remaining Newton step), so the
  figure shows the alpha of the first backward run from the initial guess (gravity
  compensation), for two penalties, which is what "alpha depends strongly on the
  initial choice of Q and c" is about.
- MA23: the paper gives no duration; 0.4 s as for the Cartesian small amplitude. Its
  closed-loop tests (playback) change the forearm mass (4 kg nominal, with the load) to
  2 and 6 kg, as the third axis plus load of the Cartesian arm
  (`ddp_pin.scenarios.PAPER_TESTS`).
- Smoothness of sampling (`smoothness`): the largest distance between the third joint's
  trajectory at period T and at the finest period, relative to the amplitude of the
  move; "smooth" when at most `SMOOTH_TOL` (2 %, the width of a plotted line at this
  scale: the curves then coincide on the figure, the paper's "curve 1").

The claims this reproduction finds do not hold are `FINDINGS`
(docs/findings.md#claims-of-the-paper-that-do-not-hold).
"""

from ..metrics import (
    diag_r2,
    feedback_peak,
    monotone_decreasing,
    position_miss,
    smoothness,
    torque_step,
)
from .config import (
    FIGURES,
    FINDINGS,
    PAPER_LIKE_WEIGHT,
    PAPER_PENALTY,
    PENALTIES,
    PERIOD,
    PERIODS,
    PLAYBACKS,
    QUICK,
    R2_LINEAR,
    REFERENCE_COSTS,
    SETTLE,
    SMOOTH_TOL,
    STATIC_RTOL,
    WEIGHTS,
    Config,
)
from .context import Pair
from .report import Check, Figure, Section, Table, unexpected
from .run import reproduce

__all__ = [
    "FIGURES",
    "FINDINGS",
    "PAPER_LIKE_WEIGHT",
    "PAPER_PENALTY",
    "PENALTIES",
    "PERIOD",
    "PERIODS",
    "PLAYBACKS",
    "QUICK",
    "R2_LINEAR",
    "REFERENCE_COSTS",
    "SETTLE",
    "SMOOTH_TOL",
    "STATIC_RTOL",
    "WEIGHTS",
    "Check",
    "Config",
    "Figure",
    "Pair",
    "Section",
    "Table",
    "diag_r2",
    "feedback_peak",
    "monotone_decreasing",
    "position_miss",
    "reproduce",
    "smoothness",
    "torque_step",
    "unexpected",
]
