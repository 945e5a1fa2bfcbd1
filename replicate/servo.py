"""The one servo loop that serves every experiment:

    platform.observe() -> sensor.measure() (pixels, unit vectors p_s) -> features s, e
      -> Lhat -> v_c = -lambda Lhat^+ e -> platform.apply(v_c) -> log every step

Each step goes to every log channel (replicate.channels) before the velocity is applied;
the last /servo message carries the run's status. The stopping rules are
replicate.stopping's, the statuses replicate.status's. The controller sees the
measurement only, and the simulator's truth in one place, said so: the true ranges
|P_i| go to the depth model exactly when it is one that uses them (the paper's
simulations, ``DepthModel.uses_truth``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from replicate.channels import CHANNELS, Step
from replicate.control import Control, ControlLaw, saturate
from replicate.geometry import Array, pose_error
from replicate.log import Recorder
from replicate.platforms.base import Observation, Platform, logs_image
from replicate.sensing import LostFeature, Measurement, Sensor
from replicate.status import Status, final_status
from replicate.stopping import CODES, RUNNING, Stop, reason, stopping_rule


@dataclass
class RunSummary:
    """The outcome of a run and the figures the end-of-run screen shows."""

    status: Status
    reason: str
    steps: int
    final_error: float
    final_translation_m: float
    final_rotation_deg: float
    max_v: float  # max |v| (m/s)
    max_w: float  # max |w| (rad/s)
    max_cond_Lv: float | None


def true_ranges(law: ControlLaw, obs: Observation) -> Array | None:
    """The truth the simulation hands the controller: |P_i| where the depth model uses it."""
    return np.linalg.norm(obs.points_c, axis=-1) if law.depths.uses_truth else None


@dataclass
class _Measured:
    """The controller's view of one measured step."""

    s: Array
    e: Array
    e_norm: float
    Lhat: Array
    cond_Lv: float | None


def _measured(law: ControlLaw, meas: Measurement, obs: Observation) -> _Measured:
    fs = law.features
    s = fs.value(meas.p_s)
    e = fs.error(s)
    Lhat = law.Lhat(meas.p_s, true_ranges(law, obs), s)
    cond_Lv = fs.cond_Lv(Lhat) if np.isfinite(Lhat).all() else None
    return _Measured(
        s, e, float(np.linalg.norm(e)), Lhat, None if cond_Lv is None else float(cond_Lv)
    )


def _rule(stop: Stop, m: _Measured, e0_norm: float) -> tuple[Status | None, str]:
    """replicate.stopping's rule on one run: (status, reason), status None to go on."""
    cond = float(np.linalg.cond(m.Lhat)) if np.isfinite(m.Lhat).all() else np.inf
    code = stopping_rule(
        stop, m.e_norm, e0_norm,
        None if m.cond_Lv is None else (lambda rows, bound: rows & (m.cond_Lv > bound)),
        lambda rows, bound: rows & (cond > bound),
    )  # fmt: skip
    if code == RUNNING:
        return None, ""
    status = CODES[int(code)]
    return status, reason(stop, status, m.e_norm, m.cond_Lv, cond)


def servo(
    platform: Platform,
    sensor: Sensor,
    law: ControlLaw,
    stop: Stop,
    control: Control,
    recorder: Recorder,
    on_step: Callable[[int, float], None] | None = None,
    interrupted: Callable[[], str | None] | None = None,
) -> RunSummary:
    """Run the control loop until ``stop`` says so, or ``interrupted()`` returns a reason;
    every step goes to every registered log channel, and every ``platform.image_every``-th
    rendered image with its calibration (0: none)."""
    channels = [CHANNELS[name] for name in CHANNELS]
    e0_norm: float | None = None
    max_v = max_w = 0.0
    conds: list[float] = []
    k, e_norm, why = 0, float("nan"), ""
    obs = platform.observe()
    while True:
        status: Status | None = None
        v, saturated, meas, m = np.zeros(6), False, None, None
        if not np.isfinite(obs.cdMc).all():  # the simulation itself broke down
            status, why = Status.DIVERGED, "the camera pose is not finite"
        else:
            try:
                meas = sensor.measure(obs)
            except LostFeature as exc:
                status, why = Status.LOST_FEATURE, str(exc)
        if meas is not None:
            m = _measured(law, meas, obs)
            e_norm = m.e_norm
            e0_norm = e_norm if e0_norm is None else e0_norm
            if m.cond_Lv is not None:
                conds.append(m.cond_Lv)
            status, why = _rule(stop, m, e0_norm)
        if status is None and obs.stop is not None:
            status, why = Status(obs.stop[0]), obs.stop[1]
        if status is None and interrupted is not None and (cause := interrupted()):
            status, why = Status.INTERRUPTED, cause
        if status is None:
            v, saturated = saturate(law.velocity(m.Lhat, m.e), control.max_v, control.max_w)
            if not np.isfinite(v).all():
                status, why, v = (
                    Status.DIVERGED,
                    "the commanded velocity is not finite",
                    np.zeros(6),
                )
            elif k >= stop.max_steps:
                status, why = Status.MAX_STEPS, f"{stop.max_steps} steps without converging"
                v = np.zeros(6)
        if status is not None:
            translation, rotation = pose_error(obs.cdMc)
            status = final_status(status, translation, np.degrees(rotation))
        max_v = max(max_v, float(np.linalg.norm(v[:3])))
        max_w = max(max_w, float(np.linalg.norm(v[3:])))
        step = Step(
            t=k * control.dt, k=k, obs=obs, meas=meas, features=law.features,
            camera=sensor.camera, s=None if m is None else m.s, e=None if m is None else m.e,
            v=v, cond_Lv=None if m is None else m.cond_Lv, saturated=saturated, status=status,
            image=obs.image if logs_image(platform.image_every, k) else None,
        )  # fmt: skip
        _log(recorder, channels, step)
        if on_step is not None:
            on_step(k, e_norm)
        if status is not None:
            break
        platform.apply(v)
        obs = platform.observe()
        k += 1
    return RunSummary(
        status=status,
        reason=why,
        steps=k,
        final_error=e_norm,
        final_translation_m=float(translation),
        final_rotation_deg=float(np.degrees(rotation)),
        max_v=max_v,
        max_w=max_w,
        max_cond_Lv=max(conds) if conds else None,
    )


def _log(recorder: Recorder, channels: list, step: Step) -> None:
    """One step on every channel that has something to say, then the platform's own."""
    for channel in channels:
        payload = channel.payload(step)
        if payload is not None:
            recorder.write(channel.topic, step.t, payload, channel.schema)
    for topic, (schema, payload) in step.obs.telemetry.items():
        recorder.write(topic, step.t, payload, schema)
