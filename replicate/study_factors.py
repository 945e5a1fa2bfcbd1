"""The factors a study draws (docs/studies.md), each one ``FactorKind`` entry of ``FACTORS``:
its bounds, what it changes in a run's experiment, its value in an experiment as it is,
and why a base experiment cannot take it.

- ``hand_eye_translation_mm``, ``hand_eye_rotation_deg``: the hand-eye calibration error.
  The controller believes ``eMc_hat = eMc E``, with ``E`` (``cMc_hat``, the believed camera
  in the true camera's frame) a translation of the drawn length along a uniform direction
  and a rotation of the drawn angle about a uniform axis; a study that draws either
  replaces the base's believed mounting (the other magnitude then 0 unless drawn too);
- ``pixel_noise_px``: Gaussian noise of that sigma on every measured pixel coordinate
  (``faults.pixel_noise_px``);
- ``initial_rotation_deg``, ``initial_translation_mm``: the initial pose perturbed,
  ``c*Mc' = c*Mc P``, ``P`` a rotation of the drawn angle about a uniform axis and a
  translation of the drawn length along a uniform direction (in the initial camera frame);
- ``depth_scale``: the desired depth of the controller's matrix multiplied by the drawn
  factor (``control.depth_scale``, the same for every point; 1: the base's estimate);
- ``focal_error``, ``principal_point_px``, ``xi_m_error``: the camera the controller
  believes ([camera.believed]; the true camera renders, unchanged): believed fu, fv = true
  fu, fv times (1 + e); believed (u0, v0) = true (u0, v0) + the drawn length along a
  uniform direction of the image plane; believed xi_m = true xi_m + e (a unified camera
  only). Each replaces the base's belief of its own keys and keeps its belief of the others;
- ``k1``: the radial distortion of the TRUE camera's lens (a perspective camera), left
  uncorrected: the true k1 is the base's plus e, the controller keeps its belief (the
  base's camera, its k1 included, where it believes the true one);
- ``latency_steps``: the measurements' latency in control steps ([sensing], an integer);
- ``gain``: the gain lambda of the control law (``control.gain``, 1/s).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from replicate.config import ExperimentError, Pose
from replicate.control import MAX_GAIN
from replicate.geometry import Array, inverse, pose, theta_u
from replicate.sensing import MAX_LATENCY_STEPS

if TYPE_CHECKING:
    from replicate.cameras import CameraModel
    from replicate.experiments import Experiment


Apply = Callable[["Experiment", "Draw", str], "Experiment"]
"""A factor's change of an experiment: (the base, the run's draw, the factor's name)."""


@dataclass(frozen=True)
class Draw:
    """One run's factors: each magnitude, and the unit direction of a directed one."""

    values: dict[str, float]
    directions: dict[str, Array]
    noise_seed: int


def _fits(exp: Experiment, low: float, high: float) -> str | None:
    return None


@dataclass(frozen=True)
class FactorKind:
    """A factor a study can draw: the largest range it takes, what it is (with its unit),
    ``apply`` (its change of an experiment; a pair drawn as one pose shares one), ``base``
    (its value in an experiment as it is: the reference row), ``directions`` (0: a scalar;
    2 or 3: a magnitude along a uniform direction of the image plane or of space),
    ``integer`` (drawn uniform among the integers of its range), ``above`` (its range
    excludes ``low``), and ``refuse`` (why a base experiment cannot take the range [low,
    high], or None)."""

    low: float
    high: float
    what: str
    apply: Apply
    base: Callable[[Experiment], float]
    directions: int = 0
    integer: bool = False
    above: bool = False
    refuse: Callable[[Experiment, float, float], str | None] = _fits

    def bounds(self) -> str:
        """The bounds of a range as the docs and the refusals state them."""
        return f"{self.low:g} {'<' if self.above else '<='} low <= high <= {self.high:g}"

    def range_kind(self) -> str:
        """What a range is, as the docs state it."""
        return f"list of 2 {'integers' if self.integer else 'numbers'}"


def _vector(d: Draw, name: str, unit: float) -> Array:
    return d.directions[name] * d.values[name] * unit if name in d.values else np.zeros(3)


def _pose_of(M: Array) -> Pose:
    return Pose(M[:3, 3].copy(), theta_u(M[:3, :3]))


def _hand_eye(exp: Experiment, d: Draw, name: str) -> Experiment:
    cMc_hat = pose(
        _vector(d, "hand_eye_translation_mm", 1e-3),
        _vector(d, "hand_eye_rotation_deg", math.radians(1.0)),
    )
    config = exp.platform_config
    believed = _pose_of(config.true_eMc.M @ cMc_hat)
    return replace(exp, platform_config=replace(config, believed_eMc=believed))


def _cMc_hat(exp: Experiment) -> Array:
    config = exp.platform_config
    return inverse(config.true_eMc.M) @ config.believed_eMc.M


def _initial(exp: Experiment, d: Draw, name: str) -> Experiment:
    P = pose(
        _vector(d, "initial_translation_mm", 1e-3),
        _vector(d, "initial_rotation_deg", math.radians(1.0)),
    )
    return replace(exp, cdMc=_pose_of(exp.cdMc.M @ P))


def _noise(exp: Experiment, d: Draw, name: str) -> Experiment:
    return replace(exp, faults=replace(exp.faults, pixel_noise_px=d.values[name]))


def _depth_scale(exp: Experiment, d: Draw, name: str) -> Experiment:
    scale = np.full(len(exp.points), d.values[name])
    return replace(exp, control=replace(exp.control, depth_scale=scale))


def _mean_depth_scale(exp: Experiment) -> float:
    scale = exp.control.depth_scale
    return 1.0 if scale is None else float(np.mean(scale))


def _latency(exp: Experiment, d: Draw, name: str) -> Experiment:
    steps = int(d.values[name])
    return replace(exp, sensing=replace(exp.sensing, latency_steps=steps))


def _gain(exp: Experiment, d: Draw, name: str) -> Experiment:
    return replace(exp, control=replace(exp.control, gain=d.values[name]))


def _believed(exp: Experiment) -> CameraModel:
    return exp.believed_camera or exp.camera


def believing(keys: Callable[[CameraModel, float, Array | None], dict[str, float]]) -> Apply:
    """The ``apply`` of a factor of the believed camera: the keys ``keys(true camera, drawn
    value, drawn direction)`` set on the camera the controller believes (the base's belief
    of the other keys kept; None where it comes to the true camera)."""

    def apply(exp: Experiment, d: Draw, name: str) -> Experiment:
        keyed = keys(exp.camera, d.values[name], d.directions.get(name))
        believed = replace(_believed(exp), **keyed)
        return replace(exp, believed_camera=None if believed == exp.camera else believed)

    return apply


def _focal(c: CameraModel, e: float, u: Array | None) -> dict[str, float]:
    return {"fu": c.fu * (1.0 + e), "fv": c.fv * (1.0 + e)}


def _principal_point(c: CameraModel, e: float, u: Array) -> dict[str, float]:
    return {"u0": c.u0 + e * u[0], "v0": c.v0 + e * u[1]}


def _offset(exp: Experiment) -> float:
    believed = _believed(exp)
    return math.hypot(believed.u0 - exp.camera.u0, believed.v0 - exp.camera.v0)


def _xi_m(c: CameraModel, e: float, u: Array | None) -> dict[str, float]:
    return {"xi_m": c.xi_m + e}


def _lens(exp: Experiment, d: Draw, name: str) -> Experiment:
    camera = replace(exp.camera, k1=exp.camera.k1 + d.values[name])
    return replace(exp, camera=camera, believed_camera=_believed(exp))


def _lens_fits(exp: Experiment, low: float, high: float) -> str | None:
    """Why a true k1 of the base's plus [low, high] cannot apply: a camera with no lens
    model (the unified one), or a lens that folds the image (PerspectiveCamera's check)."""
    if exp.camera.kind != "perspective":
        return (
            f"{exp.name} has a {exp.camera.kind} camera, which has no k1; draw k1 on a "
            "perspective experiment such as 4, or drop it"
        )
    for e in (low, high):
        try:
            replace(exp.camera, k1=exp.camera.k1 + e)
        except (ValueError, ExperimentError) as exc:
            return f"a true k1 of {exp.camera.k1 + e:g}: {exc}"
    return None


def _unified_only(exp: Experiment, low: float, high: float) -> str | None:
    """Why the xi_m error cannot apply to ``exp``'s camera: a perspective one, or a believed
    xi_m that would not be positive."""
    xi_m = exp.camera.xi_m
    if exp.camera.kind != "unified":
        return (
            f"{exp.name} has a {exp.camera.kind} camera, which has no xi_m; draw xi_m_error "
            "on a unified (fish-eye) experiment such as 5, or drop it"
        )
    if xi_m + low <= 0:
        return f"believed xi_m = {xi_m:g} + low must be positive; raise low above {-xi_m:g}"
    return None


FACTORS: dict[str, FactorKind] = {
    "hand_eye_translation_mm": FactorKind(
        0.0, 100.0, "hand-eye translation error (mm)", _hand_eye,
        lambda exp: float(np.linalg.norm(_cMc_hat(exp)[:3, 3]) * 1e3), directions=3,
    ),
    "hand_eye_rotation_deg": FactorKind(
        0.0, 30.0, "hand-eye rotation error (deg)", _hand_eye,
        lambda exp: float(np.degrees(np.linalg.norm(theta_u(_cMc_hat(exp)[:3, :3])))),
        directions=3,
    ),
    "pixel_noise_px": FactorKind(
        0.0, 10.0, "pixel noise sigma (px)", _noise, lambda exp: float(exp.faults.pixel_noise_px)
    ),
    "initial_rotation_deg": FactorKind(
        0.0, 90.0, "initial-pose rotation (deg)", _initial, lambda exp: 0.0, directions=3
    ),
    "initial_translation_mm": FactorKind(
        0.0, 500.0, "initial-pose translation (mm)", _initial, lambda exp: 0.0, directions=3
    ),
    "depth_scale": FactorKind(
        0.1, 10.0, "desired-depth factor of Lhat", _depth_scale, _mean_depth_scale
    ),
    "focal_error": FactorKind(
        -0.5, 0.5, "believed focal length error e (fu, fv x (1 + e))",
        believing(_focal), lambda exp: _believed(exp).fu / exp.camera.fu - 1.0,
    ),
    "principal_point_px": FactorKind(
        0.0, 200.0, "believed principal point offset (px)",
        believing(_principal_point), _offset, directions=2,
    ),
    "xi_m_error": FactorKind(
        -1.0, 1.0, "believed xi_m error", believing(_xi_m),
        lambda exp: _believed(exp).xi_m - exp.camera.xi_m, refuse=_unified_only,
    ),
    "latency_steps": FactorKind(
        0, MAX_LATENCY_STEPS, "measurement latency (control steps)", _latency,
        lambda exp: float(exp.sensing.latency_steps), integer=True,
    ),
    "gain": FactorKind(
        0.0, MAX_GAIN, "gain lambda (1/s)", _gain, lambda exp: exp.control.gain, above=True
    ),
    "k1": FactorKind(
        -1.0, 1.0, "true lens distortion k1, uncorrected", _lens,
        lambda exp: exp.camera.k1 - _believed(exp).k1, refuse=_lens_fits,
    ),
}  # fmt: skip
"""The factors, in the order of their generators' indices (never reorder: append)."""


def unit(rng: np.random.Generator, dimensions: int) -> Array:
    """A direction uniform on the unit circle (2) or sphere (3)."""
    v = rng.normal(size=dimensions)
    return v / np.linalg.norm(v)
