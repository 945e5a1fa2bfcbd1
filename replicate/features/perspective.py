"""The classical set s_pp: perspective coordinates of three points (paper eq. 21)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replicate.features.base import FeatureSet
from replicate.geometry import Array, matrix


@dataclass(frozen=True)
class ImagePoint:
    """Normalised perspective coordinates (x, y) = (X/Z, Y/Z) of point ``i``, like ViSP's
    vpFeaturePoint, with the interaction matrix of eq. (21):

        [ -1/Z   0    x/Z   x y      -(1+x^2)   y ]
        [  0   -1/Z   y/Z   1+y^2    -x y      -x ]
    """

    i: int
    dim: int = 2

    def value(self, p_s: Array) -> Array:
        p = p_s[..., self.i, :]
        return p[..., :2] / p[..., 2:3]

    def interaction(self, p_s: Array, ranges: Array, value: Array | None = None) -> Array:
        p = p_s[..., self.i, :]
        xy = self.value(p_s) if value is None else value
        x, y = xy[..., 0], xy[..., 1]
        inv_Z = 1.0 / (ranges[..., self.i] * p[..., 2])
        row_x = [-inv_Z, 0.0, x * inv_Z, x * y, -(1 + x * x), y]
        row_y = [0.0, -inv_Z, y * inv_Z, 1 + y * y, -x * y, -x]
        return matrix([row_x, row_y])


def perspective_set(p_star: Array, pair: tuple[int, int] = (0, 1)) -> FeatureSet:
    """s_pp = (x0, y0, x1, y1, ...) of every point, with its desired value at the unit
    vectors p_star (n, 3); ``pair`` is unused (the set has no point pair)."""
    features = tuple(ImagePoint(i) for i in range(len(p_star)))
    s_star = np.concatenate([f.value(p_star) for f in features], axis=-1)
    labels = tuple(f"{axis}{f.i}" for f in features for axis in "xy")
    return FeatureSet("pp", features, s_star, labels)
