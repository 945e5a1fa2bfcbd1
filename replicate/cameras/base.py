"""What a camera model is (``CameraModel``): its fields are the keys of its [camera]
section (``replicate.config``), the first six those every model shares.

A camera model is a central camera, a frozen dataclass whose fields are its parameters,
numbers all, the first six those every model has: focal lengths and principal point fu,
fv, u0, v0 (px) and the image's width and height. Its pixels are affine in its own
normalised coordinates (x, y) (a lens's distorted ones), ``u = fu x + u0``,
``v = fv y + v0``, so that a k times finer pixel grid or a window of the image is the same
model with other values of those six (``supersampled`` and ``cropped`` of
``replicate.rendering.perspective``). Pixel coordinates follow OpenCV: the centre of the
top-left pixel is (0, 0).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from replicate.config import integer, number
from replicate.geometry import Array

MAX_PIXELS = 4096  # image width and height (px): a 16-megapixel image at most
MIN_FOCAL_PX = 1.0  # focal lengths (px): below a pixel per unit of x every point is one pixel
MAX_FOCAL_PX = 1e5  # focal lengths and principal point (px)


class Calibration(NamedTuple):
    """A camera as ROS and Foxglove state it (sensor_msgs/CameraInfo, foxglove.CameraCalibration):
    the distortion model's name (``plumb_bob``, ``kannala_brandt``, ...), its coefficients D
    and the 3x3 matrix K of the linear part."""

    distortion_model: str
    D: list[float]
    K: Array


@dataclass(frozen=True)
class CameraModel(ABC):
    """A central camera (module docstring): it projects points of its frame to pixels and
    lifts pixels to unit vectors on the sphere. A model defines ``kind``, ``project``,
    ``projectable``, ``lift``, ``liftable`` and ``calibration``, and ``perspective`` where
    it is a pinhole; the rest holds for every model."""

    fu: float = number(MIN_FOCAL_PX, MAX_FOCAL_PX)
    fv: float = number(MIN_FOCAL_PX, MAX_FOCAL_PX)
    u0: float = number(-MAX_FOCAL_PX, MAX_FOCAL_PX)
    v0: float = number(-MAX_FOCAL_PX, MAX_FOCAL_PX)
    width: int = integer(1, MAX_PIXELS)
    height: int = integer(1, MAX_PIXELS)
    logged_when_set: ClassVar[tuple[str, ...]] = ()
    """Fields left out of ``description`` (and of an experiment's JSON) at their default."""

    def __post_init__(self) -> None:
        if self.fu <= 0 or self.fv <= 0:
            raise ValueError("camera: focal lengths fu and fv must be positive")
        if self.width <= 0 or self.height <= 0:
            raise ValueError("camera: width and height must be positive pixel counts")

    @property
    @abstractmethod
    def kind(self) -> str:
        """The name its model is registered under (``CAMERA_MODELS``), as logs name it."""

    @property
    def perspective(self) -> bool:
        """Whether it is a pinhole, ``project`` being ``K`` applied to (X/Z, Y/Z): the renderer
        then draws it directly; any other model is drawn through a cube map of pinhole renders
        sampled along each pixel's ray, ``lift`` (``replicate.rendering.fisheye``)."""
        return False

    @abstractmethod
    def project(self, cP: ArrayLike) -> Array:
        """Pixels (..., 2) of points (..., 3) in the camera frame. Points with no image (see
        ``projectable``) give non-finite or meaningless pixels."""

    @abstractmethod
    def projectable(self, cP: ArrayLike) -> Array:
        """Whether points (..., 3) in the camera frame have an image."""

    @abstractmethod
    def lift(self, uv: ArrayLike) -> Array:
        """Unit vectors p_s (..., 3) on the sphere: the rays of pixels (..., 2)."""

    @abstractmethod
    def liftable(self, uv: ArrayLike) -> Array:
        """Whether pixels (..., 2) lie in the domain of ``lift``."""

    @abstractmethod
    def calibration(self) -> Calibration:
        """The camera as Foxglove's CameraCalibration states it (``replicate.foxglove``)."""

    @property
    def K(self) -> Array:
        """The 3x3 matrix of the linear part, pixels from normalised coordinates."""
        return np.array([[self.fu, 0, self.u0], [0, self.fv, self.v0], [0, 0, 1.0]])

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

    def project_lift(
        self, cP: Array, require_in_image: bool, compiled: bool = False
    ) -> tuple[Array, Array, Array, Array]:
        """The exact sensor's pass over points cP (..., n, 3): their pixels, the unit
        vectors lifted from those, whether each has an image and, with ``require_in_image``,
        whether its pixel lies inside the image (else True). ``compiled`` asks for the batch
        simulator's compiled path over cP (runs, n, 3), the same bits; a model without one
        (any but the unified model) computes it so."""
        projectable = self.projectable(cP)
        pixels = self.project(cP)
        inside = self.in_image(pixels) if require_in_image else True
        return pixels, self.lift(pixels), projectable, np.asarray(inside)

    def description(self) -> dict[str, Any]:
        """What a log says of the camera (``replicate.log.RunDescription.camera``): its
        model's name and its parameters, ``{"model": kind, **fields}``; read back by
        ``replicate.cameras.described_camera``. A field of its ``logged_when_set`` (keys
        added since the first logs) is left out at its default, so that a camera without
        them writes the bytes it always wrote."""
        quiet = [f.name for f in fields(self) if f.name in self.logged_when_set
                 and getattr(self, f.name) == f.default]  # fmt: skip
        return {"model": self.kind, **{k: v for k, v in asdict(self).items() if k not in quiet}}
