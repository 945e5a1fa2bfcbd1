"""README's commands run as written: every cheap command of its bash blocks (listing,
simulations, analysis; not the robot runs, sweeps and reports, which take minutes) runs in
a fresh directory, in the order README gives them, and exits 0."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"
CHEAP = re.compile(
    r"^(python -m replicate --help"
    r"|replicate list"
    r"|replicate run (A\d )+(--features \w+ )?(-o \S+ )?"
    r"|replicate analyze [^|]*)\s*$"
)


def commands() -> list[str]:
    """The commands of README's bash blocks, comments cut, that CHEAP accepts."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    lines = [line.split("  #")[0].strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if CHEAP.match(line + " ")]


def test_readme_names_cheap_commands():
    found = commands()
    assert len(found) >= 8, found
    assert any(c.startswith("replicate run A2") for c in found)


def test_readme_cheap_commands_run_as_written(tmp_path):
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    for command in commands():
        result = subprocess.run(command.replace("python ", f"{sys.executable} ", 1), shell=True,
                                cwd=tmp_path, env=env, capture_output=True, text=True,
                                timeout=300)  # fmt: skip
        assert result.returncode == 0, f"{command}: {result.stderr}"
