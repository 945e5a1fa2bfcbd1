"""README's commands run as written, in a fresh directory, in the order README gives them,
each exiting 0: its cheap commands (listing, simulations, analysis) in every test run, and
all of them (the robot runs, the report, the sweep and the study too, which take minutes)
in the slow set. The two set-up commands are CI's own (.ci/run runs the second; the
first's `replicate run A2` is a cheap command, and tests/test_packaging.py installs the
package). README's two experiment tables are checked against the experiment files, number
by number, so that they cannot drift from them."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from replicate.experiments import EXPERIMENTS_DIR, resolve

README = Path(__file__).resolve().parent.parent / "README.md"
CHEAP = re.compile(
    r"^(python -m replicate --help"
    r"|replicate list"
    r"|replicate run (A\d )+(--features \w+ )?(-o \S+ )?"
    r"|replicate analyze [^|]*)\s*$"
)


SET_UP = "python3 -m venv"


def every_command() -> list[str]:
    """The commands of README's bash blocks, comments cut, but the set-up ones."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    lines = [line.split("  #")[0].strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if line and not line.startswith(("#", SET_UP))]


def commands() -> list[str]:
    """README's commands that CHEAP accepts."""
    return [line for line in every_command() if CHEAP.match(line + " ")]


def run_as_written(command: str, cwd: Path) -> None:
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    result = subprocess.run(command.replace("python ", f"{sys.executable} ", 1), shell=True,
                            cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=1800)  # fmt: skip
    assert result.returncode == 0, f"{command}: {result.stderr}"


def test_readme_names_cheap_commands():
    found = commands()
    assert len(found) >= 8, found
    assert any(c.startswith("replicate run A2") for c in found)


def test_readme_cheap_commands_run_as_written(tmp_path):
    for command in commands():
        run_as_written(command, tmp_path)


@pytest.mark.slow
def test_readme_every_command_runs_as_written(tmp_path):
    """Every command, your own experiment file (``my.toml``) a copy of A1's, your own cell
    (``my_cell.toml``) a copy of the xArm6's (its URDF is pybullet's)."""
    shutil.copy(EXPERIMENTS_DIR / "A1.toml", tmp_path / "my.toml")
    shutil.copy(EXPERIMENTS_DIR / "cells" / "xarm6.toml", tmp_path / "my_cell.toml")
    found = every_command()
    assert len(found) > len(commands()) and "replicate run my.toml" in found
    for command in found:
        run_as_written(command, tmp_path)


# --- README's experiment tables against the experiment files, so that they cannot drift

NUMBER = r"-?\d+(?:\.\d+)?"
TRIPLE = rf"\(({NUMBER}), ({NUMBER}), ({NUMBER})\)"


def table_rows(first_header: str) -> list[list[str]]:
    """The cells of the README table whose header row starts with ``first_header``."""
    lines = README.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first_header} |"))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows


def figure_cell(cell: str) -> str:
    """The figure a table's paper cell names: "Fig. N", or "text only"."""
    return "text only" if cell.startswith("text") else re.match(r"Fig\. \d+", cell).group(0)


def initial_pose(cell: str) -> tuple[list[float], list[float]]:
    """c*tc (m) and theta-u (deg) as README writes the initial pose: "(x, y, z) m" and
    "(a, b, c)°", or "D m back along the optical axis, A° about it"; absent: zero."""
    t = re.search(rf"{TRIPLE} m", cell)
    r = re.search(rf"{TRIPLE}°", cell)
    back = re.search(rf"({NUMBER}) m back along the optical axis, ({NUMBER})° about it", cell)
    if back:
        return [0.0, 0.0, -float(back.group(1))], [0.0, 0.0, float(back.group(2))]
    return (
        [float(x) for x in t.groups()] if t else [0.0] * 3,
        [float(x) for x in r.groups()] if r else [0.0] * 3,
    )


def test_readme_simulation_table_is_the_files():
    """Every number README's simulation table takes from a file: the figure, the depth
    errors, which sets run; and the line above it: gain, period and stopping tolerance."""
    text = README.read_text(encoding="utf-8")
    line = re.search(rf"λ = ({NUMBER}) /s, dt = ({NUMBER}) s.*?\|e\| < ([\de.-]+)", text, re.S)
    rows = table_rows("id | paper | the paper reports")
    assert [row[0] for row in rows] == [f"A{k}" for k in range(1, 8)]
    for name, paper, _, _, pp in rows:
        exp = resolve(name)
        assert figure_cell(paper) == exp.paper.figure, name
        scale = re.search(rf"depths ((?:{NUMBER}, )*{NUMBER}) x true", paper)
        expected = exp.control.depth_scale
        if scale is None:
            assert expected is None, name
        else:
            written = [float(x) for x in scale.group(1).split(", ")]
            assert np.allclose(np.broadcast_to(written, 3), expected), name
        assert (pp != "–") == ("pp" in exp.features), name
        assert float(line.group(1)) == exp.control.gain, name
        assert float(line.group(2)) == exp.control.dt, name
        assert float(line.group(3)) == exp.stop.tolerance, name


def test_readme_robot_table_is_the_files():
    """README's robot table: figure, camera (and the fish-eye's xi) and the initial pose
    of each of B1-B5, to the digits it prints."""
    rows = table_rows("id | paper | camera")
    assert [row[0] for row in rows] == [f"{k} (B{k})" for k in range(1, 6)]
    for k, (_, paper, camera, pose, *_) in enumerate(rows, start=1):
        exp = resolve(f"B{k}")
        assert figure_cell(paper) == exp.paper.figure, k
        fish_eye = re.fullmatch(rf"fish-eye \(unified, xi ({NUMBER})\)", camera)
        assert (camera == "perspective") == (type(exp.camera).__name__ == "PerspectiveCamera")
        if fish_eye:
            assert float(fish_eye.group(1)) == exp.camera.xi_m, k
        t, r = initial_pose(pose)
        np.testing.assert_allclose(t, exp.cdMc.translation, atol=5e-3, err_msg=f"B{k}")
        np.testing.assert_allclose(r, np.degrees(exp.cdMc.theta_u), atol=0.5, err_msg=f"B{k}")
