"""Control steps per second of the free-flying camera, both feature sets, on the scene of
the A-series (experiment A1): the one-run loop (``servo``, with its MCAP log as
``replicate run`` writes it, and without), and the batched simulator (``replicate.batch``)
on initial poses drawn as ``replicate sweep`` draws them. One process, one core.

A batch of N runs counts N control steps per step it takes; runs leave the batch when they
stop, and a run stopped at its first step (target lost) counts none.

    python benchmarks/free_camera.py [--runs 2000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from replicate.batch import simulate
from replicate.experiments import resolve
from replicate.geometry import pose
from replicate.runner import build, run
from replicate.servo import servo
from replicate.sweep import Sweep, sample_poses

# (max angle deg, max translation m): every run sees the target and converges; the bounds
# of the sweep in docs/sweep.md (a third of the runs lose the target at their first step)
POSES = {"60 deg, 0.5 m": (60.0, 0.5), "180 deg, 1 m": (180.0, 1.0)}


class NoLog:
    """A recorder that keeps nothing: the loop without its logging."""

    def write(self, *args: Any) -> None:
        pass


def best(fn: Any, repeat: int) -> tuple[float, Any]:
    """The shortest wall time of ``repeat`` calls, and the last result."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def one_run(features: str, log: bool, repeat: int) -> float:
    exp = resolve("A1")
    if log:
        with tempfile.TemporaryDirectory() as tmp:
            seconds, summary = best(lambda: run(exp, features, Path(tmp) / "a1.mcap"), repeat)
    else:

        def loop():
            setup = build(exp, features)
            return servo(setup.platform, setup.sensor, setup.law, exp.stop, exp.control, NoLog())

        seconds, summary = best(loop, repeat)
    return summary.steps / seconds


def batched(features: str, runs: int, bounds: tuple[float, float], repeat: int) -> float:
    t, tu = sample_poses(Sweep(runs, 0, *bounds))
    seconds, result = best(lambda: simulate(resolve("A1"), features, pose(t, tu)), repeat)
    return int(result.steps.sum()) / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2000, help="runs per batch")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many")
    args = parser.parse_args()
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, Python {platform.python_version()}, numpy {np.__version__}")
    print(f"{'loop':44s} {'s_sp':>12s} {'s_pp':>12s}   (control steps/s)")
    rows = {
        "one run, servo + MCAP log (replicate run)": lambda f: one_run(f, True, args.repeat),
        "one run, servo without log": lambda f: one_run(f, False, args.repeat),
    }
    for label, bounds in POSES.items():
        rows[f"batch of {args.runs}, poses up to {label}"] = lambda f, bounds=bounds: batched(
            f, args.runs, bounds, args.repeat
        )
    for label, measure in rows.items():
        print(f"{label:44s} " + " ".join(f"{measure(f):12,.0f}" for f in ("sp", "pp")))


if __name__ == "__main__":
    main()
