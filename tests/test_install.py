"""The wheel ships the bundled robots: a non-editable install, used from another folder.

The wheel is built from a temporary copy of the sources (no ``build/``, ``*.egg-info`` or
venv of the checkout: a stale ``build/lib`` once hid a removed package-data entry), and
every subprocess runs with ``PYTHONPATH`` unset, so the checkout cannot leak in.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: what is not a source: build products, environments, caches, outputs.
NOT_SOURCES = shutil.ignore_patterns(
    ".git",
    ".venv*",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    "reproduction",
    ".ipynb_checkpoints",
    "*.pyc",
)


def _env() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    return env


@pytest.mark.slow
def test_wheel_install_loads_cartesian_outside_the_repo(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=NOT_SOURCES)
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(src)],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=tmp_path,
    )
    if build.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{build.stdout}\n{build.stderr}")
    wheel = next(wheels.glob("ddp_pin-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    # every module, subpackages included (ddp_pin/reproduce/, ddp_pin/view/)
    sources = {
        p.relative_to(REPO).as_posix()
        for p in (REPO / "ddp_pin").rglob("*.py")
        if "__pycache__" not in p.parts
    }
    robots = {
        f"ddp_pin/robots/{p.name}"
        for p in (REPO / "robots").iterdir()
        if p.suffix in (".urdf", ".md")
    }
    assert "ddp_pin/robots/cartesian.urdf" in robots and "ddp_pin/robots/ma23.urdf" in robots
    assert sources | robots <= names, sorted((sources | robots) - names)
    assert "ddp_pin/py.typed" in names  # the package is typed (PEP 561)
    venv = tmp_path / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, env=_env()
    )
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
        env=_env(),
    ).stdout.strip()
    # The dependencies (pinocchio, numpy, ...) come from this environment, added after the
    # new venv's own site-packages; ddp_pin is found first in the new venv (from the wheel).
    deps = sysconfig.get_paths()["purelib"]
    Path(site, "zz_deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "--no-deps",
            "-q",
            str(wheel),
        ],
        check=True,
        env=_env(),
    )
    code = (
        "import ddp_pin, ddp_pin.reproduce, ddp_pin.view, sys; "
        "r = ddp_pin.load_robot('cartesian'); "
        "print(ddp_pin.__file__); print(r.urdf_path); print(r.nv)"
    )
    out = subprocess.run(
        [str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path, env=_env()
    )
    assert out.returncode == 0, out.stderr
    module_file, urdf, nv = out.stdout.split()
    assert module_file.startswith(str(venv)), module_file
    assert urdf.startswith(str(venv)) and nv == "3"
