"""Control steps per second of the free-flying camera, both feature sets, on the scene of
the A-series (experiment A1): the one-run loop (``servo``, with its MCAP log as
``replicate run`` writes it, and without), and the batched simulator (``replicate.batch``)
on initial poses drawn as ``replicate sweep`` draws them, with its numpy reference step
and, where numba is installed, its compiled step. One process, one core: seconds are the
process's processor time (time.process_time), so that other work on a shared machine does
not count; on an idle machine they are its wall-clock time.

A batch of N runs counts N control steps per step it takes; runs leave the batch when they
stop, and a run stopped at its first step (target lost) counts none.

Where ViSP is installed (Debian: libvisp-dev) and cmake finds it, ViSP's classical
three-point servo (benchmarks/visp/three_points.cpp, built in a temporary folder) runs the
first set of batch poses over and over for ``--visp-seconds`` of processor time, one core,
and the batched rates are given against its rate, all measured in this one run (the
measurements take turns, best of ``--repeat`` each).

    python benchmarks/free_camera.py [--runs 2000] [--repeat 3] [--visp-seconds 3]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from replicate.batch import NumpyStep, simulate, step_for
from replicate.experiments import resolve
from replicate.geometry import Array, pose
from replicate.runner import build, run
from replicate.servo import servo
from replicate.sweep import Sweep, sample_poses

# (max angle deg, max translation m): every run sees the target and converges; the bounds
# of the sweep in docs/sweep.md (a third of the runs lose the target at their first step)
POSES = {"60 deg, 0.5 m": (60.0, 0.5), "180 deg, 1 m": (180.0, 1.0)}
SETS = ("sp", "pp")
VISP_SOURCE = Path(__file__).resolve().parent / "visp"


class NoLog:
    """A recorder that keeps nothing: the loop without its logging."""

    def write(self, *args: Any) -> None:
        pass


def best(fn: Any, repeat: int) -> tuple[float, Any]:
    """The shortest processor time of ``repeat`` calls, and the last result."""
    times, result = [], None
    for _ in range(repeat):
        start = time.process_time()
        result = fn()
        times.append(time.process_time() - start)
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


def batched(features: str, cdMc: Array, reference: bool) -> float:
    """Steps per second of one batch from poses cdMc (numpy's step with ``reference``)."""
    start = time.process_time()
    result = simulate(resolve("A1"), features, cdMc, reference=reference)
    return int(result.steps.sum()) / (time.process_time() - start)


def compiled_available() -> bool:
    """Whether the batch runs s_sp and s_pp in the compiled step (numba installed)."""
    setup = build(resolve("A1"), "sp")
    return not isinstance(step_for(setup.law, setup.platform.oP, 0.01, None), NumpyStep)


def build_visp(folder: Path) -> tuple[Path | None, str]:
    """ViSP's three-point servo built in ``folder``, or None and why not."""
    if shutil.which("cmake") is None:
        return None, "cmake not found"
    configure = ["cmake", "-S", str(VISP_SOURCE), "-B", str(folder), "-DCMAKE_BUILD_TYPE=Release"]
    if subprocess.run(configure, capture_output=True).returncode != 0:
        return None, "cmake finds no ViSP"
    built = subprocess.run(["cmake", "--build", str(folder)], capture_output=True, text=True)
    if built.returncode != 0:
        return None, "its build failed: " + (built.stdout + built.stderr).strip()[-300:]
    return folder / "three_points", ""


@dataclass
class Visp:
    """ViSP's three-point servo, built: each call, its steps per processor second over
    ``seconds`` of it, from the poses of the file ``poses``."""

    binary: Path
    poses: Path
    seconds: float
    version: str = "?"

    def __call__(self) -> float:
        env = dict(os.environ, OMP_NUM_THREADS="1")
        command = [str(self.binary), str(self.seconds), str(self.poses)]
        out = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
        words = out.stdout.split()
        fields = dict(zip(words[::2], words[1::2], strict=True))
        self.version = fields["visp"]
        return float(fields["steps_per_cpu_second"])


def take_turns(measures: dict[str, Callable[[], float]], repeat: int) -> dict[str, float]:
    """The best of ``repeat`` values of each measure, the measures taking turns."""
    values: dict[str, list[float]] = {label: [] for label in measures}
    for _ in range(repeat):
        for label, measure in measures.items():
            values[label].append(measure())
    return {label: max(v) for label, v in values.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2000, help="runs per batch")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many")
    parser.add_argument("--visp-seconds", type=float, default=3.0, help="per ViSP measure")
    args = parser.parse_args()
    machine = platform.processor() or platform.machine()
    compiled = compiled_available()
    numba = f"numba {importlib.metadata.version('numba')}" if compiled else "no numba"
    python = platform.python_version()
    print(f"machine: {machine}, Python {python}, numpy {np.__version__}, {numba}")
    print(f"{'loop':52s} {'s_sp':>12s} {'s_pp':>12s}   (control steps per CPU second)")
    for label, log in (("one run, servo + MCAP log (replicate run)", True),
                       ("one run, servo without log", False)):  # fmt: skip
        rates = [one_run(f, log, args.repeat) for f in SETS]
        print(f"{label:52s} " + " ".join(f"{r:12,.0f}" for r in rates))

    steps = {"numpy": True, "compiled": False} if compiled else {"numpy": True}  # reference?
    if not compiled:
        print("numba not installed: the batch's compiled step is not measured")
    draws = {label: sample_poses(Sweep(args.runs, 0, *b)) for label, b in POSES.items()}
    measures: dict[str, Callable[[], float]] = {}
    for label, (t, tu) in draws.items():
        cdMc = pose(t, tu)
        for name, reference in steps.items():
            for f in SETS:
                for few in (1, 2):  # numba loads (or compiles) its kernels, both layouts
                    batched(f, cdMc[:few], reference)
                measures[f"{label}|{name}|{f}"] = partial(batched, f, cdMc, reference)
    with tempfile.TemporaryDirectory() as tmp:
        binary, why = build_visp(Path(tmp) / "build")
        if binary is None:
            print(f"ViSP not measured: {why} (Debian: apt-get install libvisp-dev)")
        else:
            pose_file = Path(tmp) / "poses.txt"  # the first poses, c*tc and thetau(c*Rc)
            np.savetxt(pose_file, np.hstack(next(iter(draws.values()))), fmt="%.17g")
            visp = Visp(binary, pose_file, args.visp_seconds)
            measures["visp"] = visp
        rates = take_turns(measures, args.repeat)
    for label in draws:
        for name in steps:
            row = [rates[f"{label}|{name}|{f}"] for f in SETS]
            print(f"{f'batch of {args.runs}, poses up to {label}, {name}':52s} "
                  + " ".join(f"{r:12,.0f}" for r in row))  # fmt: skip
    if "visp" not in rates:
        return
    first = next(iter(POSES))
    print(f"ViSP {visp.version}, classical three-point loop (C++, the poses up to {first}): "
          f"{rates['visp']:,.0f} steps/s")  # fmt: skip
    print(f"{'per core, against ViSP':52s} {'s_sp':>12s} {'s_pp':>12s}")
    for label in draws:
        for name in steps:
            ratios = [rates[f"{label}|{name}|{f}"] / rates["visp"] for f in SETS]
            print(f"{f'batch, poses up to {label}, {name}':52s} "
                  + " ".join(f"{r:11.1f}x" for r in ratios))  # fmt: skip


if __name__ == "__main__":
    main()
