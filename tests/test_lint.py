"""The tree passes the linter and the formatter configured in pyproject.toml (``[tool.ruff]``).

Run inside the suite, so that `.ci/run` (the README's test command) checks it too.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    try:
        import ruff  # noqa: F401  (the test extra installs it)
    except ImportError:
        exe = shutil.which("ruff")
        if exe is None:
            pytest.fail("ruff is not installed: pip install -e '.[test]'")
        return [exe]
    return [sys.executable, "-m", "ruff"]


def test_ruff_check_is_clean():
    out = subprocess.run(
        [*_ruff(), "check", "--no-cache", str(REPO)], capture_output=True, text=True, cwd=REPO
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_format_leaves_the_tree_unchanged():
    out = subprocess.run(
        [*_ruff(), "format", "--check", "--no-cache", str(REPO)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 0, "run `ruff format .`:\n" + out.stdout + out.stderr
