"""The report's pieces (`Check`, `Figure`, `Table`, `Section`) and its one renderer.

Every experiment returns a `Section`; `write_report` writes ``report.md`` (a head, each
section in turn, the table of every check) and ``summary.json`` (the checks, in the
order they were made: ``[{"claim", "value", "holds"}, ...]``).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .config import FINDINGS, Config


# --------------------------------------------------------------------------- formatting
def fmt(x: Any, digits: int = 4) -> str:
    """A value as the report shows it: ``yes``/``no``, ``-`` for non-finite, 4 digits."""
    if isinstance(x, str):
        return x
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not np.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e6:
        return f"{x:.{digits}g}"
    return f"{x:.{max(digits - 2, 1)}e}"


def table_markdown(headers: Sequence[str], rows: Sequence[Sequence[Any]], digits: int = 4) -> str:
    """A markdown table, each cell by `fmt`."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(c, digits) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def w(x: float) -> str:
    """A weight or penalty as ``2e7``, ``1e4``, ``100``."""
    if 1 <= abs(x) < 1e4:
        return f"{x:g}"
    m, e = f"{x:.1e}".split("e")
    return f"{float(m):g}e{int(e)}"


def ms(dt: float) -> str:
    """A sampling period [s] in milliseconds: ``10 ms``."""
    return f"{dt * 1e3:g} ms"


def json_value(v: Any) -> float | str:
    """A check's value as ``summary.json`` holds it: a float, or a string (non-finite too)."""
    if isinstance(v, str):
        return v
    v = float(v)
    return v if np.isfinite(v) else str(v)


# --------------------------------------------------------------------------- pieces
@dataclasses.dataclass(frozen=True)
class Check:
    """One claim, the value that judges it, and whether it holds.

    Attributes:
        claim: what is claimed, with the measure and the threshold in words.
        value: the measure, as ``summary.json`` holds it (float, or a string).
        holds: the verdict.
        shown: the value as the report's line shows it (`fmt` of the measure).
    """

    claim: str
    value: float | str
    holds: bool
    shown: str = dataclasses.field(default="", repr=False, compare=False)

    @classmethod
    def of(cls, claim: str, value: Any, holds: bool) -> Check:
        """The check of ``claim`` judged by ``value`` (any number, or a string)."""
        return cls(claim, json_value(value), bool(holds), fmt(value))

    def as_dict(self) -> dict:
        """``{"claim", "value", "holds"}``, one entry of ``summary.json``."""
        return {"claim": self.claim, "value": self.value, "holds": self.holds}

    def markdown(self) -> str:
        """The report's line of the check."""
        shown = self.shown or fmt(self.value)
        return f"- **{'holds' if self.holds else 'does not hold'}**: {self.claim}: {shown}"


@dataclasses.dataclass(frozen=True)
class Figure:
    """A figure written in the output folder: its key (``fig03``) and file name."""

    key: str
    file: str

    def markdown(self) -> str:
        """The report's image link."""
        return f"![{self.key}]({self.file})"


@dataclasses.dataclass(frozen=True)
class Table:
    """A table of the report: headers and rows of values (`fmt`, ``digits`` digits)."""

    headers: tuple[str, ...]
    rows: tuple[tuple, ...]
    digits: int = 4

    def markdown(self) -> str:
        """The markdown table."""
        return table_markdown(self.headers, self.rows, self.digits)


#: an item of a section's body: a line of prose (may be empty), or a figure, table, check.
Block = str | Figure | Table | Check


@dataclasses.dataclass(frozen=True)
class Section:
    """What one experiment reports.

    Attributes:
        title: the heading (``## <title>``).
        figures: the figures written, in order.
        tables: the tables shown.
        checks: the checks, in the order they were made (that of ``summary.json``).
        notes: the prose, one markdown line each (quotes of the paper, choices made).
        body: the report's order of all of them, with the empty lines between.
    """

    title: str
    figures: tuple[Figure, ...]
    tables: tuple[Table, ...]
    checks: tuple[Check, ...]
    notes: tuple[str, ...]
    body: tuple[Block, ...]

    def markdown_lines(self) -> list[str]:
        """The section's lines of ``report.md``."""
        return [f"## {self.title}", ""] + [
            b if isinstance(b, str) else b.markdown() for b in self.body
        ]


class SectionWriter:
    """Builds a `Section` in the report's order (checks are recorded as they are made)."""

    def __init__(self, title: str):
        self.title = title
        self.body: list[Block] = []
        self.checks: list[Check] = []

    def text(self, *lines: str) -> None:
        """Append lines of prose (``""`` for an empty line)."""
        self.body.extend(lines)

    def place(self, *items: Figure | Table | Check) -> None:
        """Append figures, tables or already-made checks."""
        self.body.extend(items)

    def table(
        self, headers: Sequence[str], rows: Sequence[Sequence[Any]], digits: int = 4
    ) -> Table:
        """Append a table; return it."""
        table = Table(tuple(headers), tuple(tuple(r) for r in rows), digits)
        self.body.append(table)
        return table

    def check(self, claim: str, value: Any, holds: bool, *, place: bool = True) -> Check:
        """Make and record a check (`Check.of`); append it unless ``place`` is False."""
        check = Check.of(claim, value, holds)
        self.checks.append(check)
        if place:
            self.body.append(check)
        return check

    def section(self) -> Section:
        """The `Section` written so far."""
        body = tuple(self.body)
        return Section(
            self.title,
            figures=tuple(b for b in body if isinstance(b, Figure)),
            tables=tuple(b for b in body if isinstance(b, Table)),
            checks=tuple(self.checks),
            notes=tuple(b for b in body if isinstance(b, str) and b),
            body=body,
        )


# --------------------------------------------------------------------------- verdicts
def unexpected(checks: Sequence[dict]) -> list[dict]:
    """The checks whose verdict is not the documented one (what ``--strict`` fails on).

    Args:
        checks: the list `reproduce` returns.

    Returns:
        Each check that does not hold although it is not one of `FINDINGS`, and each
        finding that holds (the report's account of it would then be wrong), in order.
    """
    return [c for c in checks if c["holds"] == c["claim"].startswith(FINDINGS)]


# --------------------------------------------------------------------------- rendering
def write_report(
    out: Path, sections: Sequence[Section], config: Config, elapsed: float
) -> list[dict]:
    """Write ``report.md`` and ``summary.json`` in ``out``; return the checks as dicts.

    Args:
        out: the output folder.
        sections: the experiments' sections, in the report's order.
        config: the run's set (the quick one is announced in the head).
        elapsed: wall-clock time of the run [s], shown in the head.
    """
    import pinocchio

    checks = [c.as_dict() for s in sections for c in s.checks]
    held = sum(c["holds"] for c in checks)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    head = [
        "# Reproduction of Bestaoui (1991), section 4",
        "",
        f"Written by `ddp-pin reproduce`{' --quick' if config.quick else ''} on "
        f"{datetime.datetime.now().isoformat(timespec='seconds')} in {elapsed:.1f} s "
        f"({os.cpu_count()} cores, load average {load[0]:.2f}; Python "
        f"{platform.python_version()}, Pinocchio {pinocchio.__version__}).",
        "",
    ]
    if config.quick:
        head += [
            "**Quick run**: a reduced set (periods "
            f"{', '.join(ms(d) for d in config.periods)}, {config.settle:g} s of "
            "hold, a short sweep); its values are not the reproduction.",
            "",
        ]
    head += [
        "Every transfer is posed with the URDF position limits at every knot (the default "
        "of `make_problem`; the paper's problem has none). The default method holds them; "
        "the paper's method does not (its solves that leave them are marked stalled in the "
        "tables). The Cartesian and MA23 optima of the paper stay inside them, so the "
        "figures are those of the paper's problem as stated (`--ignore-position-limits` "
        "gives the same).",
        "",
        f"**{held} of {len(checks)} checks hold** (list at the end, and in "
        "`summary.json`). Figures 15 and 16 are not in the paper.",
        "",
    ]
    body = [line for s in sections for line in s.markdown_lines()]
    tail = [
        "## Checks",
        "",
        table_markdown(
            ["claim", "value", "holds"], [[c["claim"], c["value"], c["holds"]] for c in checks]
        ),
        "",
    ]
    (out / "report.md").write_text("\n".join(head + body + tail), encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(checks, indent=1), encoding="utf-8")
    return checks
