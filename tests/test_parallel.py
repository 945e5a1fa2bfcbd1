"""Several runs at once (``replicate run A B ... --workers N``): the logs are byte-identical
to those of a sequential run, whatever the worker count, and an interrupt ends every run
as interrupted with its log closed."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from helpers import assert_usage_error, replicate

from replicate.analysis.load import read_messages
from replicate.experiments import EXPERIMENTS_DIR


def short_robot_run(folder: Path, steps: int = 15) -> Path:
    """B4 cut to ``steps`` steps, as a file."""
    text = (
        (EXPERIMENTS_DIR / "B4.toml").read_text().replace("max_steps = 750", f"max_steps = {steps}")
    )
    path = folder / "B4short.toml"
    path.write_text(text.replace('name = "B4"', 'name = "B4short"'))
    return path


def test_parallel_logs_equal_sequential_ones(tmp_path):
    robot = short_robot_run(tmp_path)
    logs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        result = replicate("run", "A4", str(robot), "-q", "-w", workers, "-o", f"{out}/",
                           cwd=tmp_path)  # fmt: skip
        assert result.returncode == 0, result.stderr
        logs[workers] = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    assert sorted(logs["1"]) == ["A4-pp.mcap", "A4-sp.mcap", "B4short-sp.mcap"]
    assert logs["1"] == logs["2"]


def test_an_interrupt_ends_every_parallel_run_as_interrupted(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "replicate.cli", "run", "A7", "A3", "-q", "-w", "2", "-o",
         f"{tmp_path}/"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("*.partial"))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    for name in ("A7-sp.mcap", "A3-sp.mcap"):
        assert read_messages(tmp_path / name, "/servo")[-1]["status"] == "interrupted"
    assert not list(tmp_path.glob("*.partial"))


def test_bad_worker_counts_and_clashing_logs_are_refused(tmp_path):
    assert_usage_error(replicate("run", "A1", "-w", "0", cwd=tmp_path), "--workers")
    assert_usage_error(replicate("run", "A1", "-w", "100000", cwd=tmp_path), "--workers")
    assert_usage_error(replicate("run", "A1", "A1", cwd=tmp_path), "same log")
