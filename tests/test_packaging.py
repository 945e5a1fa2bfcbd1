"""The package installs like a real one: a wheel built from this tree, installed into a
fresh virtual environment, runs from another directory with the experiments and URDFs it
ships (importlib finds them; no checkout needed), and ``python -m replicate`` works."""

from __future__ import annotations

import site
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_a_built_wheel_runs_from_outside_the_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("fomena_vs_replicator-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    target = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", target,
         str(wheel)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert install.returncode == 0, install.stderr
    # the dependencies come from the test environment (appended after the wheel, so the
    # wheel's replicate is the one imported, never this checkout's)
    (Path(target) / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()

    def replicate(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(python), "-m", "replicate", *args], cwd=elsewhere,
                              capture_output=True, text=True, timeout=300)  # fmt: skip

    where = subprocess.run([str(python), "-c", "import replicate; print(replicate.__file__)"],
                           cwd=elsewhere, capture_output=True, text=True)  # fmt: skip
    assert where.stdout.startswith(target), where.stdout + where.stderr
    listed = replicate("list")
    assert listed.returncode == 0 and "A1" in listed.stdout and "panda" in listed.stdout
    ran = replicate("run", "A1", "-q")
    assert ran.returncode == 0, ran.stderr
    assert (elsewhere / "logs" / "A1-sp.mcap").stat().st_size > 0
    assert replicate("--help").returncode == 0
