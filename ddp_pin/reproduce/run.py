"""`reproduce`: every experiment in turn, then the report."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..result import check_folder
from ..scenarios import PAPER_TESTS
from . import gains, large, loads, ma23, methods, playback, sampling, table1, weight_sweep
from .config import PERIOD, QUICK, Config
from .context import Context
from .report import ms, write_report


def reproduce(
    out_dir: str | Path,
    quick: bool = False,
    html: bool = True,
    progress: Callable[[str], Any] | None = print,
) -> list[dict]:
    """Run every experiment of the paper's section 4 and write figures, table and report.

    Args:
        out_dir: output folder (created).
        quick: a reduced, fast set (two sampling periods, two penalties, a two-point
            sweep, small PNGs) that still writes every file, and whose checks have the
            full run's verdicts (`unexpected`).
        html: also write the meshcat playback pages (skipped with a note when
            ``ddp_pin.view`` or meshcat is unavailable).
        progress: called with one line per experiment (elapsed time); None for silence.

    Returns:
        The checks of the report, each ``{"claim": str, "value": float | str,
        "holds": bool}`` (also written to ``summary.json``).

    Raises:
        DdpPinError: ``out_dir`` is a file, under a file, or where no folder can be made.
    """
    out = Path(out_dir)
    check_folder(out, f"out_dir {str(out)!r}")  # a file, under a file, not writable: one line
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(out, QUICK if quick else Config(), progress)
    sections = []
    with ctx.stage(
        f"sampling periods {', '.join(ms(d) for d in ctx.cfg.periods)} (Figs. 3-5), both methods"
    ):
        section, pairs = sampling.run(ctx)
        sections.append(section)
    test1 = (
        pairs[PERIOD]
        if PERIOD in pairs
        else ctx.solve_pair("small amplitude, T = 10 ms", ctx.small(ctx.cart))
    )
    with ctx.stage("Table 1 and the paper's penalty"):
        sections.append(table1.run(ctx, test1))
    with ctx.stage("gains and alpha (Figs. 6-8)"):
        section, reg, paper_like = gains.run(ctx, test1)
        sections.append(section)
    with ctx.stage(f"closed loop, loads {', '.join(f'{m:g}' for m in PAPER_TESTS)} kg (Fig. 9)"):
        section, small_runs = loads.run(ctx, reg, paper_like)
        sections.append(section)
    with ctx.stage("large amplitude (Figs. 10-12)"):
        section, _ = large.run(ctx)
        sections.append(section)
    with ctx.stage("MA23 (Figs. 13-14)"):
        section, ma23_runs = ma23.run(ctx)
        sections.append(section)
    with ctx.stage(f"terminal-weight sweep, {len(ctx.cfg.weights)} weights"):
        sections.append(weight_sweep.run(ctx, test1))
    with ctx.stage("method comparison"):
        sections.append(methods.run(ctx))
    if html:
        with ctx.stage("playback pages"):
            sections.append(playback.run(ctx, (test1, small_runs), ma23_runs))
    else:
        sections.append(playback.skipped())
    elapsed = time.perf_counter() - ctx.t0
    checks = write_report(out, sections, ctx.cfg, elapsed)
    if progress:
        held = sum(c["holds"] for c in checks)
        ctx.progress(
            f"[{elapsed:7.1f} s] wrote {out}/report.md: {held} of {len(checks)} checks hold"
        )
    return checks
