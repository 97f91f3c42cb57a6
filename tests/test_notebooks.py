"""The walkthrough notebooks: stored without outputs, and run top to bottom without error.

Each notebook checks its own key numbers in ``assert`` cells (the closed-form L, the static
errors against their formula, the bounds), so running it is a test of what it shows. There
is no limit on a notebook's wall-clock time (a busy machine is not a bug); a cell that hangs
is stopped by `CELL_TIMEOUT`.

Decision: notebooks are stored *without* outputs (small, reviewable diffs; no stale numbers
or multi-megabyte playbacks in the repository). `test_stored_without_outputs` enforces it;
`test_runs` executes each notebook headless in a temporary copy, so nothing is written back.
To read a notebook with its figures, run it (Jupyter, or ``jupyter nbconvert --execute``).
"""

import ast
import json
import shutil
import time
from pathlib import Path

import pytest

#: executing the notebooks takes a minute or more: `-m "not slow"` skips them
pytestmark = pytest.mark.slow

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = ("01_paper_cartesian.ipynb", "02_ma23.ipynb", "03_your_robot.ipynb")
#: seconds a single cell may take (the longest measured is a few seconds on 2 busy cores).
CELL_TIMEOUT = 180


def _ids(paths):
    return [p.name for p in paths]


def test_the_walkthroughs_are_there():
    assert set(EXPECTED) <= {p.name for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_stored_without_outputs(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb["nbformat"] == 4
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code, "a notebook without code cells"
    dirty = [
        i
        for i, c in enumerate(nb["cells"])
        if c["cell_type"] == "code"
        and (c.get("outputs") != [] or c.get("execution_count") is not None)
    ]
    assert not dirty, (
        f"{path.name}: cells {dirty} have outputs or an execution count; notebooks are stored "
        "without outputs: clear them (JupyterLab: Edit > Clear Outputs of All Cells, or "
        "`jupyter nbconvert --clear-output --inplace` with nbconvert installed)"
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_checks_its_numbers(path):
    """At least two cells assert on the notebook's results (not only print them)."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    checking = 0
    for c in nb["cells"]:
        if c["cell_type"] != "code":
            continue
        source = "\n".join(
            line for line in "".join(c["source"]).splitlines() if not line.startswith("%")
        )  # IPython magics are not Python
        checking += any(isinstance(n, ast.Assert) for n in ast.walk(ast.parse(source)))
    assert checking >= 2, f"{path.name}: {checking} cells with an assert"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_runs(path, tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    psutil = pytest.importorskip("psutil")

    monkeypatch.setenv("MPLBACKEND", "Agg")  # headless, inherited by the kernel
    original = path.read_bytes()
    copy = tmp_path / path.name
    shutil.copy(path, copy)
    nb = nbformat.read(copy, as_version=4)
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        allow_errors=False,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()  # raises CellExecutionError on the first failing cell (an assert too)
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors
    # nothing left running: the kernel, and no viewer server behind it
    deadline = time.monotonic() + 10.0
    while True:
        left = [p for p in psutil.Process().children(recursive=True) if p.pid not in before]
        left = [p for p in left if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert not left, f"processes left running after {path.name}: {[p.cmdline() for p in left]}"
    assert path.read_bytes() == original, f"{path.name} was written to"
