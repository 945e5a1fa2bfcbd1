"""The one servo loop that serves every experiment:

    platform.observe() -> sensor.measure() (pixels, unit vectors p_s) -> features s, e
      -> Lhat -> v_c = -lambda Lhat^-1 e -> platform.apply(v_c) -> log every step

Each step is logged before the velocity is applied; the last /servo message carries the
run's outcome in ``status``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from replicate import foxglove
from replicate.cameras import CameraModel
from replicate.control import ControlLaw, saturate
from replicate.experiments import Control, Stop
from replicate.geometry import Array, pose_error, theta_u
from replicate.log import Recorder
from replicate.platforms.base import Observation, Platform
from replicate.sensing import LostFeature, Measurement

STATUSES = (
    "converged", "max_steps", "diverged", "singular", "lost_feature", "joint_limit",
    "interrupted",
)  # fmt: skip
# A run whose image error converged with the camera farther than this from the desired
# pose has reached another global minimum (the paper's A2 and A6 with s_pp).
OTHER_MINIMUM_M = 0.01
# A run has reached the desired pose when it ends within 1 mm and 0.1 degree of it.
REACHED_M = 1e-3
REACHED_DEG = 0.1


class Sensor(Protocol):
    """What the loop needs of a sensor (exact projection or images plus detection)."""

    camera: CameraModel

    def measure(self, obs: Observation) -> Measurement: ...


@dataclass
class RunSummary:
    """The outcome of a run and the figures the end-of-run screen shows."""

    status: str
    reason: str
    steps: int
    final_error: float
    final_translation_m: float
    final_rotation_deg: float
    max_v: float  # max |v| (m/s)
    max_w: float  # max |w| (rad/s)
    max_cond_Lv: float | None


def _pose_payload(t: float, k: int, obs: Observation) -> dict:
    return {
        "t": t,
        "k": k,
        "translation": obs.cdMc[:3, 3].tolist(),
        "theta_u": theta_u(obs.cdMc[:3, :3]).tolist(),
        "points": obs.points_c.tolist(),
    }


def _outcome(
    stop: Stop, e_norm: float, e0_norm: float, Lhat: Array, cond_Lv: float | None
) -> tuple[str | None, str]:
    """The stopping rule on one measured step: (status, reason), status None to go on."""
    if not np.isfinite(e_norm) or e_norm > stop.divergence * e0_norm:
        return "diverged", f"|e| = {e_norm:.3g} > {stop.divergence:g} |e0|"
    if e_norm < stop.tolerance:
        return "converged", f"|e| = {e_norm:.6g} < {stop.tolerance:g}"
    if stop.max_cond_Lv is not None and cond_Lv is not None and cond_Lv > stop.max_cond_Lv:
        return "singular", f"cond(L_v) = {cond_Lv:.3g} > {stop.max_cond_Lv:g}"
    if (cond := float(np.linalg.cond(Lhat))) > stop.singular_cond:
        return "singular", f"cond(Lhat) = {cond:.3g} > {stop.singular_cond:g}"
    return None, ""


def servo(
    platform: Platform,
    sensor: Sensor,
    law: ControlLaw,
    stop: Stop,
    control: Control,
    recorder: Recorder,
    on_step: Callable[[int, float], None] | None = None,
    image_every: int = 1,
    interrupted: Callable[[], str | None] | None = None,
) -> RunSummary:
    """Run the control loop until ``stop`` says so, or ``interrupted()`` returns a reason;
    every step goes to ``recorder``, and every ``image_every``-th image the platform
    rendered (0: none) with its calibration."""
    features = law.features
    e0_norm: float | None = None
    max_v = max_w = 0.0
    conds: list[float] = []
    k, e_norm, reason = 0, float("nan"), ""
    obs = platform.observe()
    while True:
        t = k * control.dt
        status: str | None = None
        v, saturated, meas, cond_Lv = np.zeros(6), False, None, None
        try:
            meas = sensor.measure(obs)
        except LostFeature as exc:
            status, reason = "lost_feature", str(exc)
        if meas is not None:
            s = features.value(meas.p_s)
            e = features.error(s)
            e_norm = float(np.linalg.norm(e))
            e0_norm = e_norm if e0_norm is None else e0_norm
            Lhat = law.Lhat(meas.p_s, np.linalg.norm(obs.points_c, axis=-1))
            cond_Lv = features.cond_Lv(Lhat)
            if cond_Lv is not None:
                conds.append(float(cond_Lv))
            status, reason = _outcome(stop, e_norm, e0_norm, Lhat, cond_Lv)
        if status is None and obs.stop is not None:
            status, reason = obs.stop
        if status is None and interrupted is not None and (why := interrupted()):
            status, reason = "interrupted", why
        if status is None:
            v, saturated = saturate(law.velocity(Lhat, e), control.max_v, control.max_w)
            if k >= stop.max_steps:
                status, reason = "max_steps", f"{stop.max_steps} steps without converging"
                v = np.zeros(6)
        max_v = max(max_v, float(np.linalg.norm(v[:3])))
        max_w = max(max_w, float(np.linalg.norm(v[3:])))
        recorder.write(
            "/servo",
            t,
            {
                "t": t,
                "k": k,
                "s": None if meas is None else s.tolist(),
                "s_star": features.s_star.tolist(),
                "e": None if meas is None else e.tolist(),
                "v": v.tolist(),
                "cond_Lv": None if cond_Lv is None else float(cond_Lv),
                "saturated": saturated,
                "status": status,
            },
        )
        recorder.write("/camera_pose", t, _pose_payload(t, k, obs))
        if meas is not None:
            points = {"t": t, "k": k, "pixels": meas.pixels.tolist(), "p_s": meas.p_s.tolist()}
            recorder.write("/points", t, {**points, "held": list(meas.held)})
        for topic, (schema, payload) in obs.telemetry.items():
            recorder.write(topic, t, payload, schema)
        if obs.image is not None and image_every and k % image_every == 0:
            recorder.write_image("/image", t, "camera", obs.image)
            calibration = foxglove.camera_calibration(t, "camera", sensor.camera)
            recorder.write("/camera_calibration", t, calibration, foxglove.CAMERA_CALIBRATION)
        if on_step is not None:
            on_step(k, e_norm)
        if status is not None:
            break
        platform.apply(v)
        obs = platform.observe()
        k += 1
    translation, rotation = pose_error(obs.cdMc)
    return RunSummary(
        status=status,
        reason=reason,
        steps=k,
        final_error=e_norm,
        final_translation_m=float(translation),
        final_rotation_deg=float(np.degrees(rotation)),
        max_v=max_v,
        max_w=max_w,
        max_cond_Lv=max(conds) if conds else None,
    )


def outcome(status: str, final_translation_m: float) -> str:
    """The run's status, naming a convergence farther than OTHER_MINIMUM_M from the desired
    pose as one to another global minimum (the image matches, the pose does not)."""
    if status == "converged" and final_translation_m > OTHER_MINIMUM_M:
        return "converged to another global minimum"
    return status


def summary_lines(name: str, features: str, summary: RunSummary) -> list[str]:
    """The end-of-run screen."""
    cond = "n/a" if summary.max_cond_Lv is None else f"{summary.max_cond_Lv:.4g}"
    return [
        f"{name} s_{features}: {outcome(summary.status, summary.final_translation_m)}",
        f"  reason            {summary.reason}",
        f"  steps             {summary.steps}",
        f"  final |e|         {summary.final_error:.3e}",
        f"  final pose error  {summary.final_translation_m * 1e3:.4f} mm, "
        f"{summary.final_rotation_deg:.4f} deg",
        f"  max |v|, |w|      {summary.max_v:.4g} m/s, {summary.max_w:.4g} rad/s",
        f"  max cond(L_v)     {cond}",
    ]
