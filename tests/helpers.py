"""What several test files share: the command line in a subprocess, and its error contract."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def replicate(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``replicate ARGS`` in a fresh interpreter, output captured."""
    return subprocess.run(
        [sys.executable, "-m", "replicate.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def assert_usage_error(result: subprocess.CompletedProcess, message: str) -> None:
    """Bad input: exit code 2, one line on stderr containing ``message``, no traceback."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert message in result.stderr
