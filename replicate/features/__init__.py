"""Feature sets by name: ``sp`` (the paper's, eq. 18) and ``pp`` (classical, eq. 21)."""

from __future__ import annotations

from replicate.features.base import Feature, FeatureSet
from replicate.features.perspective import ImagePoint, perspective_set
from replicate.features.spherical import Distance, OrientationXi, spherical_set
from replicate.geometry import Array

FEATURE_SETS = ("sp", "pp")


def make_feature_set(name: str, p_star: Array, pair: tuple[int, int] = (0, 1)) -> FeatureSet:
    """The feature set ``name`` with its desired value at the unit vectors p_star."""
    if name == "sp":
        return spherical_set(p_star, pair)
    if name == "pp":
        return perspective_set(p_star)
    raise ValueError(f"unknown feature set {name!r}: choose one of {', '.join(FEATURE_SETS)}")


__all__ = [
    "FEATURE_SETS",
    "Distance",
    "Feature",
    "FeatureSet",
    "ImagePoint",
    "OrientationXi",
    "make_feature_set",
    "perspective_set",
    "spherical_set",
]
