"""The unified central camera model (SPEC 6), with the perspective camera as xi_m = 0.

Geyer and Daniilidis' unified model projects a point first onto the unit sphere, then
perspectively from a centre at distance ``xi_m`` behind the sphere's centre:

    x = X / (Z + xi_m |P|),  y = Y / (Z + xi_m |P|),  u = fu x + u0,  v = fv y + v0.

With ``xi_m = 0`` this is the pinhole model, and lifting a pixel gives ``m / |m|`` with
``m = (x, y, 1)`` (SPEC 2). Pixel coordinates follow OpenCV: the centre of the top-left
pixel is (0, 0).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import ArrayLike

from replicate.config import Table
from replicate.geometry import Array

MAX_PIXELS = 4096  # image width and height (px): a 16-megapixel image at most
MIN_FOCAL_PX = 1.0  # focal lengths (px): below a pixel per unit of x every point is one pixel
MAX_FOCAL_PX = 1e5  # focal lengths and principal point (px)
MAX_XI = 10.0  # the unified model's mirror parameter (the paper's fish-eye: 1.71)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a central camera: focal lengths and principal point (px), image size,
    and the mirror parameter ``xi_m`` of the unified model (0 for a perspective camera)."""

    fu: float
    fv: float
    u0: float
    v0: float
    width: int
    height: int
    xi_m: float = 0.0

    def __post_init__(self) -> None:
        if self.fu <= 0 or self.fv <= 0:
            raise ValueError("camera: focal lengths fu and fv must be positive")
        if self.width <= 0 or self.height <= 0:
            raise ValueError("camera: width and height must be positive pixel counts")
        if self.xi_m < 0:
            raise ValueError("camera: xi_m must be >= 0 (0 is a perspective camera)")

    @property
    def kind(self) -> str:
        """'perspective' or 'unified'."""
        return "perspective" if self.xi_m == 0 else "unified"

    @property
    def K(self) -> Array:
        """The 3x3 matrix of the linear part, pixels from normalised coordinates."""
        return np.array([[self.fu, 0, self.u0], [0, self.fv, self.v0], [0, 0, 1.0]])

    def projectable(self, P_c: ArrayLike) -> Array:
        """Whether points (..., 3) in the camera frame have an image: Z + xi_m |P| > 0."""
        return self._denominator(np.asarray(P_c, dtype=float)) > 0

    def _denominator(self, P_c: Array) -> Array:
        """Z + xi_m |P| of points (..., 3): Z itself for a perspective camera."""
        if self.xi_m == 0:
            return P_c[..., 2]
        return P_c[..., 2] + self.xi_m * np.linalg.norm(P_c, axis=-1)

    def project(self, P_c: ArrayLike) -> Array:
        """Pixels (..., 2) of points (..., 3) in the camera frame (SPEC 6). Points with no
        image (see ``projectable``) give non-finite or meaningless pixels."""
        P_c = np.asarray(P_c, dtype=float)
        denom = self._denominator(P_c)
        x = P_c[..., 0] / denom
        y = P_c[..., 1] / denom
        return np.stack([self.fu * x + self.u0, self.fv * y + self.v0], axis=-1)

    def lift(self, uv: ArrayLike) -> Array:
        """Unit vectors p_s (..., 3) on the sphere of pixels (..., 2) (SPEC 6):

        eta = (xi_m + sqrt(1 + (1 - xi_m^2) r2)) / (1 + r2),  p_s = (eta x, eta y, eta - xi_m).
        """
        uv = np.asarray(uv, dtype=float)
        x = (uv[..., 0] - self.u0) / self.fu
        y = (uv[..., 1] - self.v0) / self.fv
        r2 = x * x + y * y
        eta = (self.xi_m + np.sqrt(1.0 + (1.0 - self.xi_m**2) * r2)) / (1.0 + r2)
        return np.stack([eta * x, eta * y, eta - self.xi_m], axis=-1)

    def liftable(self, uv: ArrayLike) -> Array:
        """Whether pixels lie in the domain of ``lift``: r2 <= 1 / (xi_m^2 - 1) when xi_m > 1."""
        uv = np.asarray(uv, dtype=float)
        r2 = ((uv[..., 0] - self.u0) / self.fu) ** 2 + ((uv[..., 1] - self.v0) / self.fv) ** 2
        if self.xi_m <= 1.0:
            return np.ones(r2.shape, dtype=bool)
        return r2 <= 1.0 / (self.xi_m**2 - 1.0)

    def project_lift_runs(
        self, P_c: Array, require_in_image: bool
    ) -> tuple[Array, Array, Array, Array]:
        """The compiled batch path (numba): for points P_c (runs, n, 3), ``project``'s
        pixels, ``lift``'s unit vectors of them, ``projectable`` and, with
        ``require_in_image``, ``in_image`` (else True), the same bits as those four, the
        arrays stored with the run axis innermost (``replicate.batch``)."""
        m, n = P_c.shape[:2]
        pixels, p_s = np.empty((m, n, 2), order="F"), np.empty((m, n, 3), order="F")
        projectable, inside = np.empty((m, n), dtype=bool, order="F"), np.empty((m, n), bool, "F")
        bounds = np.array([-0.5, self.width - 0.5, -0.5, self.height - 0.5])
        intrinsics = np.array([self.fu, self.fv, self.u0, self.v0, self.xi_m, 1.0 - self.xi_m**2])
        _compiled_project_lift()(P_c, intrinsics, bounds, require_in_image, pixels, p_s,
                                 projectable, inside)  # fmt: skip
        return pixels, p_s, projectable, inside if require_in_image else np.asarray(True)

    def in_image(self, uv: ArrayLike, margin: float = 0.0) -> Array:
        """Whether pixels (..., 2) lie inside the image, at least ``margin`` px from its border
        (the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5])."""
        uv = np.asarray(uv, dtype=float)
        return (
            (uv[..., 0] >= margin - 0.5)
            & (uv[..., 0] <= self.width - 0.5 - margin)
            & (uv[..., 1] >= margin - 0.5)
            & (uv[..., 1] <= self.height - 0.5 - margin)
        )


def _project_lift(
    P_c: Array, intrinsics: Array, bounds: Array, require_in_image: bool, pixels: Array,
    p_s: Array, projectable: Array, inside: Array,
) -> None:  # fmt: skip
    """``CameraModel.project_lift_runs``'s loop: per point, the operations of
    ``_denominator``, ``projectable``, ``project``, ``in_image`` (margin 0: ``bounds`` are its
    -0.5, width - 0.5, -0.5, height - 0.5) and ``lift`` in their order; ``intrinsics`` fu,
    fv, u0, v0, xi_m and 1 - xi_m^2.

    benchmark: 30 us a step of 2000 runs of three points (A1, vectorised over the runs);
    ExactSensor.project's numpy path 85 us."""
    fu, fv, u0, v0 = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3]
    xi_m, one_minus_xi2 = intrinsics[4], intrinsics[5]
    for p in range(P_c.shape[1]):
        for r in range(P_c.shape[0]):
            X, Y, Z = P_c[r, p, 0], P_c[r, p, 1], P_c[r, p, 2]
            denom = Z if xi_m == 0 else Z + xi_m * np.sqrt(X * X + Y * Y + Z * Z)
            projectable[r, p] = denom > 0
            u, v = fu * (X / denom) + u0, fv * (Y / denom) + v0
            pixels[r, p, 0], pixels[r, p, 1] = u, v
            if require_in_image:
                inside[r, p] = (
                    (u >= bounds[0]) & (u <= bounds[1]) & (v >= bounds[2]) & (v <= bounds[3])
                )
            x, y = (u - u0) / fu, (v - v0) / fv
            r2 = x * x + y * y
            eta = (xi_m + np.sqrt(1.0 + one_minus_xi2 * r2)) / (1.0 + r2)
            p_s[r, p, 0], p_s[r, p, 1], p_s[r, p, 2] = eta * x, eta * y, eta - xi_m


@cache
def _compiled_project_lift() -> Callable[..., None]:
    """``_project_lift`` compiled by numba (imported on first use: it takes a while)."""
    from numba import njit

    kernel = {"cache": True, "nogil": True, "error_model": "numpy", "boundscheck": False}
    return njit(**kernel)(_project_lift)


def intrinsics(c: Table, xi_m: float) -> CameraModel:
    """The camera of a [camera] table's fu, fv, u0, v0, width, height, with ``xi_m``."""
    width, height = c.count("width", maximum=MAX_PIXELS), c.count("height", maximum=MAX_PIXELS)
    return CameraModel(
        c.number("fu", MIN_FOCAL_PX, MAX_FOCAL_PX), c.number("fv", MIN_FOCAL_PX, MAX_FOCAL_PX),
        c.number("u0", -MAX_FOCAL_PX, MAX_FOCAL_PX), c.number("v0", -MAX_FOCAL_PX, MAX_FOCAL_PX),
        width, height, xi_m,
    )  # fmt: skip


def read(c: Table) -> CameraModel:
    """``model = "unified"``: the intrinsics and the mirror parameter ``xi_m`` > 0."""
    xi_m = c.positive("xi_m", MAX_XI)
    return intrinsics(c, xi_m)
