"""From a resolved experiment to a run: platform, sensor, features and control law, then
the servo loop with its log."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from replicate.control import ControlLaw, DepthModel, control_law, thales_depth
from replicate.experiments import Experiment
from replicate.features import make_feature_set
from replicate.log import Recorder
from replicate.platforms.base import Platform
from replicate.platforms.free_camera import FreeCamera
from replicate.sensing import ExactSensor
from replicate.servo import RunSummary, Sensor, servo

# A run whose image error converged with the camera farther than this from the desired
# pose has reached another global minimum (the paper's A2 and A6 with s_pp).
OTHER_MINIMUM_M = 0.01


@dataclass
class Setup:
    platform: Platform
    sensor: Sensor
    law: ControlLaw


def build(exp: Experiment, features: str) -> Setup:
    """The platform, sensor and control law of one run of ``exp`` with feature set
    ``features``; the desired features come from the desired pose's measurement."""
    if exp.platform != "free_camera":
        raise NotImplementedError(f"platform {exp.platform!r} is not available yet")
    platform = FreeCamera(exp.points, exp.cdMo.M, exp.cdMc.M, exp.control.dt)
    sensor = ExactSensor(exp.camera, require_in_image=exp.stop.in_image)
    desired = platform.observe_desired()
    p_star = sensor.measure(desired).p_s
    fs = make_feature_set(features, p_star, exp.control.pair)
    side = float(np.linalg.norm(exp.points[1] - exp.points[0]))
    depths = DepthModel(exp.control.depths, exp.control.depth_scale, thales_depth(p_star, side))
    law = control_law(
        fs, p_star, np.linalg.norm(desired.points_c, axis=-1), exp.control.gain,
        exp.control.matrix, depths,
    )  # fmt: skip
    return Setup(platform, sensor, law)


def run(exp: Experiment, features: str, log_path: Path, progress: bool = False) -> RunSummary:
    """One run of ``exp`` with ``features``, logged to ``log_path``."""
    setup = build(exp, features)
    with (
        Recorder(log_path, exp.to_json()) as recorder,
        tqdm(
            total=exp.stop.max_steps, desc=f"{exp.name} s_{features}", unit="step",
            disable=not progress, leave=False,
        ) as bar,
    ):  # fmt: skip

        def on_step(k: int, e_norm: float) -> None:
            bar.update(1)
            if k % 50 == 0:
                bar.set_postfix_str(f"|e|={e_norm:.2e}")

        return servo(
            setup.platform, setup.sensor, setup.law, exp.stop, exp.control.dt, recorder, on_step
        )
