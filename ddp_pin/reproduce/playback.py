"""The meshcat playback pages of the Cartesian and MA23 closed loops (``html=True``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from pathlib import Path

from ..errors import MissingDependencyError
from ..scenarios import NOMINAL_LOAD, load_label
from .config import PLAYBACKS
from .context import Context, Pair
from .report import Section, SectionWriter


def write_playbacks(
    out_dir: Path, entries: Sequence[tuple], progress: Callable | None = None
) -> list[Path]:
    """Write one meshcat page per entry ``(file name, robot, nominal, {load: run})``.

    ``ddp_pin.view`` is imported here, so that a missing meshcat (or view package) skips
    the pages with a printed note instead of failing the reproduction; any other error
    in building a page is a bug and raises.

    Args:
        out_dir: the output folder.
        entries: per page, its file name, the nominal robot, the nominal `SolveResult`
            and mass [kg] -> closed-loop run (the nominal mass is left out of the page).
        progress: called with the notes of skipped pages; default print.

    Returns:
        The pages written.
    """
    say = progress or print
    try:
        view = importlib.import_module("..view", __package__)
    except ImportError as exc:
        say(f"playback pages skipped: ddp_pin.view unavailable ({exc})")
        return []
    written = []
    for name, robot, nominal, runs in entries:
        perturbed = {load_label(m): r for m, r in runs.items() if m != NOMINAL_LOAD}
        try:
            tracks = view.make_tracks(robot, nominal, perturbed)
            written.append(view.export_html(tracks, Path(out_dir) / name))
        except MissingDependencyError as exc:  # meshcat, or trimesh for a mesh
            say(f"playback page {name} skipped: {type(exc).__name__}: {exc}")
    return written


def run(ctx: Context, cart: tuple[Pair, dict], ma23: tuple[Pair, dict]) -> Section:
    """Write the pages: the optimum and its closed-loop runs, per arm."""
    written = write_playbacks(
        ctx.out,
        [
            (PLAYBACKS[0], ctx.cart, cart[0].default, cart[1]),
            (PLAYBACKS[1], ctx.ma23, ma23[0].default, ma23[1]),
        ],
        ctx.progress,
    )
    s = SectionWriter("Playback")
    if written:
        s.text(
            *(
                f"- [{p.name}]({p.name}): the optimum (solid) and the closed-loop runs "
                "with 2 and 6 kg (translucent), self-contained meshcat pages."
                for p in written
            )
        )
    else:
        s.text("Not written (html=False or ddp_pin.view unavailable).")
    s.text("")
    return s.section()


def skipped() -> Section:
    """The section of a run without pages (``--no-html``)."""
    s = SectionWriter("Playback")
    s.text("Not written (`--no-html`).", "")
    return s.section()
