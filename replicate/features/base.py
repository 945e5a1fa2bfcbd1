"""Visual features and feature sets.

A feature maps the unit vectors ``p_s`` (..., n_points, 3) of the points on the sphere to
a value (..., dim) and, given the ranges ``|P_i|`` (..., n_points), to an interaction
matrix (..., dim, 6) with ``ds/dt = L v_c`` for ``v_c = (v, w)`` in the camera frame.
A feature set stacks features, as ViSP's vpServo stacks vpBasicFeatures; the servo loop
sees only feature sets, so a new one drops in without touching the loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from replicate.geometry import Array, dot


class Feature(Protocol):
    """One visual feature: a value and its interaction matrix, both from unit vectors."""

    dim: int

    def value(self, p_s: Array) -> Array: ...

    def interaction(self, p_s: Array, ranges: Array, value: Array | None = None) -> Array: ...


@dataclass(frozen=True)
class FeatureSet:
    """Features stacked into one vector ``s`` and one matrix ``L``.

    ``name`` is the set's short name in logs and on the command line; ``s_star`` the value
    at the desired pose; ``translational_block`` the rows and columns of L whose condition
    number is reported as cond(L_v) (None where the set has no such block); ``p_star`` the
    desired unit vectors it was built at.
    """

    name: str
    features: Sequence[Feature]
    s_star: Array
    labels: tuple[str, ...]
    translational_block: slice | None = None
    p_star: Array | None = None
    """The desired unit vectors s_star was computed at (``make_feature_set``)."""

    def value(self, p_s: Array) -> Array:
        """s, shape (..., dim)."""
        return np.concatenate([f.value(p_s) for f in self.features], axis=-1)

    def error(self, s: Array) -> Array:
        """e = s - s* (every feature here has a vector-space error)."""
        return s - self.s_star

    def interaction(self, p_s: Array, ranges: Array, s: Array | None = None) -> Array:
        """L, shape (..., dim, 6), at unit vectors p_s and ranges |P_i|; ``s``, the value
        at p_s where the caller has it, spares the features computing it again."""
        ends = np.cumsum([f.dim for f in self.features])
        values = [
            None if s is None else s[..., end - f.dim : end]
            for f, end in zip(self.features, ends, strict=True)
        ]
        return np.concatenate(
            [f.interaction(p_s, ranges, v) for f, v in zip(self.features, values, strict=True)],
            axis=-2,
        )

    def cond_Lv(self, L: Array) -> Array | None:
        """The 2-norm condition number of the translational block of L, or None."""
        if self.translational_block is None:
            return None
        b = self.translational_block
        return np.linalg.cond(L[..., b, b])


def pair_dot(p_s: Array, i: int, j: int) -> Array:
    """p_is . p_js, shape (...)."""
    return dot(p_s[..., i, :], p_s[..., j, :])
