"""Wall time of the whole ``replicate report`` command: a fresh ``python -m replicate.cli
report`` process timed from start to exit (every shipped experiment by default: 17 runs),
with its phases as the command prints them (the runs on local workers, then reading the
logs, the figures and the page; start-up is the rest), and the load average beside it.

    python benchmarks/report.py [--repeat 1] [--workers N] [EXPERIMENT ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = {
    "runs": re.compile(r"ran (\d+) runs in ([\d.]+) s on (\d+ workers?)"),
    "logs": re.compile(r"read the logs in ([\d.]+) s"),
    "page": re.compile(r"figures and page written in ([\d.]+) s"),
}


def report(experiments: list[str], workers: int, folder: Path) -> tuple[float, str]:
    """One ``replicate report`` process: its wall time and its stderr."""
    args = [sys.executable, "-m", "replicate.cli", "report", *experiments, "-w", str(workers)]
    args += ["--log-dir", str(folder / "logs"), "-o", str(folder / "report.html")]
    start = time.perf_counter()
    result = subprocess.run(args, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"replicate report failed ({result.returncode}):\n{result.stderr}")
    return wall, result.stderr


def phases(wall: float, stderr: str) -> str:
    """The phases ``report`` printed, and start-up as what remains of ``wall``."""
    runs, logs, page = (pattern.search(stderr) for pattern in PHASES.values())
    if runs is None or logs is None or page is None:
        return "phases not printed"
    ran, read, drawn = float(runs.group(2)), float(logs.group(1)), float(page.group(1))
    return (
        f"{runs.group(1)} runs {ran:.1f} s on {runs.group(3)}, reading the logs {read:.1f} s, "
        f"figures and page {drawn:.1f} s, start-up and the rest {wall - ran - read - drawn:.1f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiments", nargs="*", help="default: every shipped one")
    parser.add_argument("--repeat", type=int, default=1, help="best of this many (default 1)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    results = []
    for i in range(args.repeat):
        before = os.getloadavg()[0]
        with tempfile.TemporaryDirectory() as tmp:
            wall, stderr = report(args.experiments, args.workers, Path(tmp))
        load = f"load average {before:.2f} before, {os.getloadavg()[0]:.2f} after (1 min)"
        print(f"run {i + 1}: {wall:.1f} s wall ({phases(wall, stderr)}); {load}")
        results.append(wall)
    print(f"best of {args.repeat}: {min(results):.1f} s wall")


if __name__ == "__main__":
    main()
