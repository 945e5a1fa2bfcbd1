"""From a resolved experiment to a run: platform, sensor, features and control law, then
the servo loop with its log."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from replicate.control import ControlLaw, DepthModel, control_law, thales_depth
from replicate.experiments import Experiment, ExperimentError
from replicate.faults import FaultySensor
from replicate.features import make_feature_set
from replicate.geometry import inverse, transform_points
from replicate.log import Recorder, RunDescription
from replicate.platforms.base import Observation, Platform
from replicate.platforms.free_camera import FreeCamera
from replicate.sensing import ExactSensor, ImageSensor, LostFeature, Measurement
from replicate.servo import RunSummary, Sensor, servo
from replicate.vision import DotTracker


@dataclass
class Setup:
    platform: Platform
    sensor: Sensor
    law: ControlLaw

    def description(self, n_points: int) -> RunDescription:
        """What the log says of this run's components (replicate.log.RunDescription)."""
        fs, camera = self.law.features, self.sensor.camera
        return RunDescription(
            features=fs.name,
            labels=fs.labels,
            n_points=n_points,
            joint_names=getattr(getattr(self.platform, "model", None), "joint_names", ()),
            camera={"model": camera.kind, **asdict(camera)},
        )


def _initial_truth(exp: Experiment) -> Observation:
    """The points seen from the initial pose, from the experiment alone."""
    cMo = inverse(exp.cdMc.M) @ exp.cdMo.M
    return Observation(cdMc=exp.cdMc.M, points_c=transform_points(cMo, exp.points))


def _arm(exp: Experiment) -> tuple[Platform, Sensor, Measurement]:
    """The arm, its image sensor, and the desired measurement from the desired image."""
    from replicate.platforms.arm import Arm
    from replicate.rendering import renderer_for

    try:  # the initial image must show every point, as a real set-up would be checked
        ExactSensor(exp.camera, require_in_image=True).measure(_initial_truth(exp))
    except LostFeature as exc:
        raise ExperimentError(
            f"initial pose: {exc} of the initial image; choose a pose that sees all points"
        ) from None
    config = exp.platform_config
    platform = Arm(exp, renderer_for(exp.camera, config.supersampling))

    def sensor_from(obs: Observation) -> ImageSensor:
        expected = exp.camera.project(obs.points_c)  # the user's initial click
        return ImageSensor(
            exp.camera, DotTracker(expected, config.gate_px, config.max_missing_frames),
            config.min_area_px, config.max_area_px,
        )  # fmt: skip

    try:  # both images are checked before the run, as one would on the real robot
        desired = platform.observe_desired()
        desired_measurement = _measured(sensor_from(desired), desired, "desired image")
        sensor = sensor_from(_initial_truth(exp))
        _measured(sensor, platform.observe(), "initial image")
    except ExperimentError:
        platform.close()
        raise
    return platform, sensor, desired_measurement


def _measured(sensor: Sensor, obs: Observation, what: str) -> Measurement:
    try:
        return sensor.measure(obs)
    except LostFeature as exc:
        raise ExperimentError(f"{what}: {exc}; choose a pose that shows every point") from None


def build(exp: Experiment, features: str) -> Setup:
    """The platform, sensor and control law of one run of ``exp`` with feature set
    ``features``; the desired features come from the desired pose's measurement."""
    if exp.platform == "arm":
        platform, sensor, desired_measurement = _arm(exp)
    else:
        platform = FreeCamera(exp.points, exp.cdMo.M, exp.cdMc.M, exp.control.dt)
        sensor = ExactSensor(exp.camera, require_in_image=exp.stop.in_image)
        desired_measurement = sensor.measure(platform.observe_desired())
    if exp.faults.any:
        from replicate.rendering import DISC_RADIUS

        rng = np.random.default_rng(exp.seed)
        sensor = FaultySensor(sensor, exp.faults, rng, DISC_RADIUS if exp.platform == "arm" else 0)
    p_star = desired_measurement.p_s
    fs = make_feature_set(features, p_star, exp.control.pair)
    side = float(np.linalg.norm(exp.points[1] - exp.points[0]))
    depths = DepthModel(exp.control.depths, exp.control.depth_scale, thales_depth(p_star, side))
    true_ranges_star = np.linalg.norm(transform_points(exp.cdMo.M, exp.points), axis=-1)
    law = control_law(fs, p_star, true_ranges_star, exp.control.gain, exp.control.matrix, depths)
    return Setup(platform, sensor, law)


def image_every(exp: Experiment) -> int:
    """Every how many steps the run logs its image (robot runs: vision.image_every)."""
    return exp.platform_config.image_every if exp.platform == "arm" else 0


def run(
    exp: Experiment,
    features: str,
    log_path: Path,
    progress: bool = False,
    interrupted: Callable[[], str | None] | None = None,
) -> RunSummary:
    """One run of ``exp`` with ``features``, logged to ``log_path``; ``interrupted()``
    (polled every step) ends it with status interrupted and its reason."""
    setup = build(exp, features)
    try:
        with (
            Recorder(log_path, exp.to_json(), setup.description(len(exp.points))) as recorder,
            tqdm(
                total=exp.stop.max_steps, desc=f"{exp.name} s_{features}", unit="step",
                disable=None if progress else True, leave=False,
            ) as bar,
        ):  # fmt: skip

            def on_step(k: int, e_norm: float) -> None:
                bar.update(1)
                if k % 50 == 0:
                    bar.set_postfix_str(f"|e|={e_norm:.2e}")

            return servo(
                setup.platform, setup.sensor, setup.law, exp.stop, exp.control, recorder,
                on_step, image_every(exp), interrupted,
            )  # fmt: skip
    finally:
        setup.platform.close()
