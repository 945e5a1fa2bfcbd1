"""Feature sets by name (``features`` in an experiment file, ``--features``): each is one
module with a factory ``(p_star, pair) -> FeatureSet``, registered here with one line.

- ``sp``: the paper's s_sp = (d01, d02, d12, xi) (eq. 18);
- ``pp``: the classical perspective coordinates s_pp (eq. 21);
- ``us``: the unit vectors p_is themselves, 9 features controlled through the
  pseudo-inverse of their 9x6 matrix.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from replicate.features.base import Feature, FeatureSet
from replicate.geometry import Array
from replicate.registry import Registry

FeatureSetFactory = Callable[[Array, tuple[int, int]], FeatureSet]
"""A feature set with its desired value at the unit vectors p_star (n, 3); ``pair`` is the
point pair (i, j) of a set that uses one (s_sp's xi)."""

FEATURE_SETS: Registry[FeatureSetFactory] = Registry("feature set")
FEATURE_SETS.add("sp", "replicate.features.spherical:spherical_set")
FEATURE_SETS.add("pp", "replicate.features.perspective:perspective_set")
FEATURE_SETS.add("us", "replicate.features.unit_sphere:unit_sphere_set")


def make_feature_set(name: str, p_star: Array, pair: tuple[int, int] = (0, 1)) -> FeatureSet:
    """The feature set ``name`` with its desired value at the unit vectors p_star."""
    return replace(FEATURE_SETS[name](p_star, pair), p_star=np.array(p_star, dtype=float))


__all__ = ["FEATURE_SETS", "Feature", "FeatureSet", "FeatureSetFactory", "make_feature_set"]
