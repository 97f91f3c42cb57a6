"""The package type-checks: ``mypy`` (configured in pyproject's ``[tool.mypy]``) is clean.

Also the typed constructor of `TransferProblem`: its fields are annotated with what they
hold after validation, and a ``TYPE_CHECKING``-only ``__init__`` states what it accepts;
that signature must list the same fields, in the same order, with the same defaults.
"""

import ast
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from ddp_pin.problem import TransferProblem

REPO = Path(__file__).resolve().parents[1]


def test_mypy_is_clean():
    pytest.importorskip("mypy", reason="mypy is not installed (pip install -e '.[test]')")
    out = subprocess.run(
        [sys.executable, "-m", "mypy"],  # files and options from pyproject's [tool.mypy]
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 0, f"mypy found errors:\n{out.stdout}{out.stderr}"
    assert "Success: no issues found" in out.stdout, out.stdout


def test_py_typed_marker():
    assert (REPO / "ddp_pin" / "py.typed").is_file()


def _init_stub(cls_name: str, path: Path) -> ast.FunctionDef:
    tree = ast.parse(path.read_text())
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls_name)
    for node in cls.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for f in node.body:
                if isinstance(f, ast.FunctionDef) and f.name == "__init__":
                    return f
    raise AssertionError(f"{cls_name} has no `if TYPE_CHECKING: def __init__`")


def test_transfer_problem_init_stub_matches_fields():
    stub = _init_stub("TransferProblem", REPO / "ddp_pin" / "problem.py")
    names = [a.arg for a in stub.args.args[1:]]  # after self
    fields = dataclasses.fields(TransferProblem)
    assert names == [f.name for f in fields]
    # defaults of the trailing arguments; a field filled in by __post_init__ defaults to None
    defaults = [ast.literal_eval(d) for d in stub.args.defaults]
    with_default = [f for f in fields if f.default is not dataclasses.MISSING]
    assert len(defaults) == len(with_default)
    assert defaults == [f.default for f in with_default]
