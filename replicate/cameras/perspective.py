"""The perspective (pinhole) camera: the unified model with xi_m = 0 (docs/conventions.md §2),
and OpenCV's lens distortion (Brown-Conrady: radial k1, k2, k3, tangential p1, p2).

With distortion the normalised coordinates ``(x, y) = (X / Z, Y / Z)`` are distorted before
the linear part ``K`` (OpenCV's ``projectPoints``), with ``r2 = x^2 + y^2`` and
``radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3``:

    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2),  y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y,

and lifting undoes it iteratively (``cv2.undistortPoints``, until the residual of the
reprojected pixel is below ``UNDISTORT_EPS_PX``). The radial map
``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` is increasing up to ``radial_limit``; a camera whose
image reaches beyond it is refused (its calibration would fold the image over itself), and
points beyond it have no image (``projectable``). A distorted camera is no pinhole: the
renderer draws it through the cube map of pinhole renders remapped by ``lift``
(``replicate.rendering.fisheye``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import cv2
import numpy as np
from numpy.typing import ArrayLike

from replicate.cameras.base import Calibration
from replicate.cameras.unified import UnifiedCamera
from replicate.config import ExperimentError, number
from replicate.geometry import Array

MAX_RADIAL = 1.0  # |k1|, |k2|, |k3|: a strong wide-angle lens's first terms are about 0.3
MAX_TANGENTIAL = 0.1  # |p1|, |p2|: decentring, typically below 1e-3
DISTORTION = ("k1", "k2", "p1", "p2", "k3")
"""The distortion coefficients in OpenCV's order (plumb_bob's D)."""
UNDISTORT_ITERATIONS = 100
UNDISTORT_EPS_PX = 1e-9
"""``lift``'s stopping rule: the residual of the reprojected pixel (px), or the iterations."""


@dataclass(frozen=True)
class PerspectiveCamera(UnifiedCamera):
    """``model = "perspective"``: fu, fv, u0, v0 (px), width, height and the distortion
    k1, k2, p1, p2, k3 (0: none); xi_m is 0, not a key."""

    xi_m: float = field(default=0.0)
    k1: float = number(-MAX_RADIAL, MAX_RADIAL, 0.0)
    k2: float = number(-MAX_RADIAL, MAX_RADIAL, 0.0)
    p1: float = number(-MAX_TANGENTIAL, MAX_TANGENTIAL, 0.0)
    p2: float = number(-MAX_TANGENTIAL, MAX_TANGENTIAL, 0.0)
    k3: float = number(-MAX_RADIAL, MAX_RADIAL, 0.0)
    logged_when_set: ClassVar[tuple[str, ...]] = DISTORTION

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.xi_m != 0:
            raise ValueError("camera: a perspective camera has xi_m = 0")
        if self.distorted and self.corner_radius() >= self.radial_limit[1]:
            raise ExperimentError(
                "camera: the distortion k1, k2, k3 folds the image over itself (its radial "
                f"map peaks at r = {self.radial_limit[1]:.3g}, inside the image's corners at "
                f"{self.corner_radius():.3g}); use coefficients of smaller magnitude"
            )

    @property
    def D(self) -> list[float]:
        """The distortion coefficients, OpenCV's order (``DISTORTION``)."""
        return [getattr(self, name) for name in DISTORTION]

    @property
    def distorted(self) -> bool:
        """Whether any distortion coefficient is set."""
        return any(self.D)

    @property
    def perspective(self) -> bool:
        """A pinhole when undistorted."""
        return not self.distorted

    @cached_property
    def radial_limit(self) -> tuple[float, float]:
        """The undistorted radius r where the radial map ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)``
        stops increasing (its derivative's smallest positive root; inf: never) and the
        distorted radius it reaches there."""
        derivative = [7 * self.k3, 5 * self.k2, 3 * self.k1, 1.0]  # in s = r^2
        roots = [s.real for s in np.roots(derivative) if abs(s.imag) < 1e-12 and s.real > 0]
        if not roots:
            return np.inf, np.inf
        r = float(np.sqrt(min(roots)))
        return r, r * (1 + self.k1 * r**2 + self.k2 * r**4 + self.k3 * r**6)

    def corner_radius(self) -> float:
        """The largest distorted normalised radius of the image's corners."""
        u = np.array([-0.5, self.width - 0.5])
        v = np.array([-0.5, self.height - 0.5])
        x, y = np.abs(u - self.u0).max() / self.fu, np.abs(v - self.v0).max() / self.fv
        return float(np.hypot(x, y))

    def projectable(self, cP: ArrayLike) -> Array:
        """Z > 0 and, with distortion, within ``radial_limit``."""
        cP = np.asarray(cP, dtype=float)
        in_front = super().projectable(cP)
        if not self.distorted:
            return in_front
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.hypot(cP[..., 0], cP[..., 1]) / cP[..., 2]
        return in_front & (r < self.radial_limit[0])

    def project(self, cP: ArrayLike) -> Array:
        """Pixels (..., 2) of points (..., 3): the pinhole's, distorted (module docstring)."""
        if not self.distorted:
            return super().project(cP)
        cP = np.asarray(cP, dtype=float)
        x, y = cP[..., 0] / cP[..., 2], cP[..., 1] / cP[..., 2]
        r2 = x * x + y * y
        radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return np.stack([self.fu * xd + self.u0, self.fv * yd + self.v0], axis=-1)

    def lift(self, uv: ArrayLike) -> Array:
        """Unit vectors (..., 3) of pixels (..., 2): ``m / |m|``, ``m = (x, y, 1)``, the
        normalised coordinates undistorted by ``cv2.undistortPoints``."""
        if not self.distorted:
            return super().lift(uv)
        uv = np.asarray(uv, dtype=float)
        criteria = (
            cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
            UNDISTORT_ITERATIONS,
            UNDISTORT_EPS_PX,
        )
        xy = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), self.K, np.array(self.D), criteria=criteria
        ).reshape(*uv.shape[:-1], 2)
        m = np.concatenate([xy, np.ones((*uv.shape[:-1], 1))], axis=-1)
        return m / np.linalg.norm(m, axis=-1, keepdims=True)

    def calibration(self) -> Calibration:
        """``plumb_bob`` with D = [k1, k2, p1, p2, k3]."""
        return Calibration("plumb_bob", self.D, self.K)

    def project_lift(
        self, cP: Array, require_in_image: bool, compiled: bool = False
    ) -> tuple[Array, Array, Array, Array]:
        """``UnifiedCamera.project_lift``; the compiled path only without distortion."""
        return super().project_lift(cP, require_in_image, compiled and not self.distorted)
