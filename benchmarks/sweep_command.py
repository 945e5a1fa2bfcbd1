"""Control steps per second of the whole ``replicate sweep`` command, start-up included:
the wall time of a fresh ``python -m replicate.cli sweep A1`` process (imports, sampling,
simulation, the Parquet table, the PNG plot and the summary) against the control steps its
table records, for one and for two local workers, at the sweep's default bounds and at
180 deg, 1 m.

    python benchmarks/sweep_command.py [--n 2000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

import pandas as pd
from free_camera import best  # benchmarks/ is on sys.path when a script here runs

# --max-angle and --max-translation: none (the defaults, 90 deg and 0.5 m) and the widest
BOUNDS = {"default bounds (90 deg, 0.5 m)": [], "180 deg, 1 m": ["180", "1"]}


def sweep(n: int, workers: int, bounds: list[str], out: Path) -> None:
    """One ``replicate sweep`` process, its table written to ``out``."""
    args = [sys.executable, "-m", "replicate.cli", "sweep", "A1", "--n", str(n)]
    args += ["--workers", str(workers), "--quiet", "--out", str(out)]
    if bounds:
        args += ["--max-angle", bounds[0], "--max-translation", bounds[1]]
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="initial poses per sweep")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many")
    args = parser.parse_args()
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(f"{'sweep A1 --n ' + str(args.n):36s} {'workers':>7s} {'steps':>11s} "
          f"{'wall s':>7s} {'steps/s':>11s}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep.parquet"
        for label, bounds in BOUNDS.items():
            for workers in (1, 2):
                wall, _ = best(partial(sweep, args.n, workers, bounds, out), args.repeat)
                steps = int(pd.read_parquet(out, columns=["steps"])["steps"].sum())
                print(f"{label:36s} {workers:7d} {steps:11,d} {wall:7.2f} {steps / wall:11,.0f}")


if __name__ == "__main__":
    main()
