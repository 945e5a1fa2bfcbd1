"""Wall time per control step of the robot experiments, split into render, detection,
control, physics and logging, for the perspective and the fish-eye camera, with each
renderer side by side (OpenGL, TinyRenderer), and the loop's rate.

The real servo loop runs; its parts are timed through thin wrappers around the renderer,
the sensor, the control law, the platform's apply and the recorder. Figures are per
step of the loop; its first step reuses the image the start-up check rendered, so the
render column is (steps - 1) / steps of a render.

    python benchmarks/robot_step.py [--steps 100] [--renderers gl,tiny] [EXPERIMENT ...]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from replicate.experiments import resolve
from replicate.log import Recorder
from replicate.rendering import RENDERERS
from replicate.runner import build
from replicate.servo import servo

PARTS = ("render", "detection", "control", "physics", "logging")

Timings = dict[str, list[float]]


def timed(timings: Timings, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            timings[part].append(time.perf_counter() - start)

    return wrapper


def measure(name: str, steps: int, renderer: str) -> tuple[Timings, float, int, str]:
    """The timings of each part, the loop's wall time, its step count and its status, over
    at most ``steps`` steps of experiment ``name`` rendered by ``renderer``."""
    exp = resolve(name)
    exp = replace(
        exp,
        stop=replace(exp.stop, max_steps=steps),
        platform_config=replace(exp.platform_config, renderer=renderer),
    )
    features = exp.features[0]
    setup = build(exp, features)
    timings: Timings = defaultdict(list)
    renderer = setup.platform.renderer  # timed from outside: its own calls stay untimed
    setup.platform.renderer = SimpleNamespace(
        camera=renderer.camera, render=timed(timings, "render", renderer.render)
    )
    setup.sensor.measure = timed(timings, "detection", setup.sensor.measure)
    law = setup.law
    object.__setattr__(law, "Lhat", timed(timings, "control", law.Lhat))
    object.__setattr__(law, "velocity", timed(timings, "control", law.velocity))
    setup.platform.apply = timed(timings, "physics", setup.platform.apply)
    with (
        tempfile.TemporaryDirectory() as tmp,
        Recorder(Path(tmp) / "b.mcap", exp.to_json(), setup.description(3)) as rec,
    ):
        rec.write = timed(timings, "logging", rec.write)
        start = time.perf_counter()
        summary = servo(setup.platform, setup.sensor, law, exp.stop, exp.control, rec)
        total = time.perf_counter() - start
    setup.platform.close()
    return timings, total, summary.steps + 1, summary.status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiments", nargs="*", default=["B4", "B5"])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--renderers", default="gl,tiny", help="comma-separated: gl, tiny, auto")
    args = parser.parse_args()
    renderers = args.renderers.split(",")
    if not set(renderers) <= set(RENDERERS):
        parser.error(f"--renderers: each one of {', '.join(RENDERERS)}")
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}")
    print(
        f"{'experiment':10s} {'camera':12s} {'renderer':8s} "
        + " ".join(f"{p:>9s}" for p in (*PARTS, "total"))
        + f" {'loop Hz':>8s}   (ms per step)"
    )
    for name in args.experiments:
        camera = resolve(name).camera.kind
        for renderer in renderers:
            timings, total, steps, status = measure(name, args.steps, renderer)
            parts = [1e3 * float(np.sum(timings[p])) / steps for p in PARTS]
            ms = 1e3 * total / steps
            print(
                f"{name:10s} {camera:12s} {renderer:8s} "
                + " ".join(f"{x:9.2f}" for x in [*parts, ms])
                + f" {1e3 / ms:8.1f}   {steps} steps, {status}"
            )


if __name__ == "__main__":
    main()
