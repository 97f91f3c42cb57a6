"""The wheel ships the bundled robots: a non-editable install, used from another folder."""

import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_install_loads_cartesian_outside_the_repo(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
        capture_output=True, text=True,
    )
    if build.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{build.stdout}\n{build.stderr}")
    wheel = next(wheels.glob("ddp_pin-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()
    # The dependencies (pinocchio, numpy, ...) come from this environment, added after the
    # new venv's own site-packages; ddp_pin is found first in the new venv (from the wheel).
    deps = sysconfig.get_paths()["purelib"]
    Path(site, "zz_deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
         str(wheel)],
        check=True,
    )
    code = (
        "import ddp_pin, sys; r = ddp_pin.load_robot('cartesian'); "
        "print(ddp_pin.__file__); print(r.urdf_path); print(r.nv)"
    )
    out = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    module_file, urdf, nv = out.stdout.split()
    assert module_file.startswith(str(venv)), module_file
    assert urdf.startswith(str(venv)) and nv == "3"
