"""The paper's set s_sp = (d01, d02, d12, xi): three distances and a theta-u (eq. 1-18)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from replicate.features.base import FeatureSet, pair_dot
from replicate.geometry import Array, skew, theta_u


@dataclass(frozen=True)
class Distance:
    """d_ij = |p_is - p_js|, invariant to camera rotation (eq. 1), with (eq. 4-5)

    L_dij = [ (1/d_ij) (p_is^T G(p_js) / |P_j| + p_js^T G(p_is) / |P_i|),  0 0 0 ].
    """

    i: int
    j: int
    dim: int = 1

    def value(self, p_s: Array) -> Array:
        return np.linalg.norm(p_s[..., self.i, :] - p_s[..., self.j, :], axis=-1)[..., None]

    def interaction(self, p_s: Array, ranges: Array) -> Array:
        p_i, p_j = p_s[..., self.i, :], p_s[..., self.j, :]
        c = pair_dot(p_s, self.i, self.j)[..., None]
        d = np.linalg.norm(p_i - p_j, axis=-1)[..., None]
        R_i, R_j = ranges[..., self.i, None], ranges[..., self.j, None]
        L_v = ((p_i - c * p_j) / R_j + (p_j - c * p_i) / R_i) / d
        return np.concatenate([L_v, np.zeros_like(L_v)], axis=-1)[..., None, :]


def pair_frame(p_s: Array, i: int, j: int) -> Array:
    """cR_pis = [v1 v2 v3] (eq. 7): v1 = p_is, v2 = G(p_is)(p_js - p_is) normalised,
    v3 = v1 x v2. Undefined when C, P_i and P_j are aligned."""
    v1 = p_s[..., i, :]
    u = p_s[..., j, :] - pair_dot(p_s, i, j)[..., None] * v1  # G(p_is)(p_js - p_is)
    v2 = u / np.linalg.norm(u, axis=-1, keepdims=True)
    return np.stack([v1, v2, np.cross(v1, v2)], axis=-1)


def L_w(xi: Array) -> Array:
    """L_w(theta, u) = -I + (theta/2)[u]x - (1 - sinc(theta)/sinc^2(theta/2)) [u]x^2 (eq. 15),
    written with [xi]x and a series for small theta; -I at xi = 0."""
    theta = np.linalg.norm(xi, axis=-1)
    small = theta < 1e-3
    t = np.where(small, 1.0, theta)
    coef = (1.0 - np.sinc(t / np.pi) / np.sinc(t / (2 * np.pi)) ** 2) / t**2
    coef = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, coef)
    S = skew(xi)
    return -np.eye(3) + 0.5 * S - coef[..., None, None] * (S @ S)


@dataclass(frozen=True)
class OrientationXi:
    """xi = thetau(cR_pis c*R_p*is^T) (eq. 7, 12), the rotation of the frame built on points
    i and j from its desired attitude; xi* = 0. Its interaction matrix (eq. 6, 11, 16):

        dxi/dt = -L_w L_wv v + L_w w,
        L_wv = (1/|P_i|) (delta v1 v3^T + v2 v3^T - v3 v2^T),
        delta = ((p_is . p_js) |P_j| - |P_i|) / (|P_j| |G(p_is)(p_js - p_is)|).
    """

    i: int
    j: int
    cdR_pis: Array = field(repr=False)  # cR_pis at the desired pose
    dim: int = 3

    def value(self, p_s: Array) -> Array:
        return theta_u(pair_frame(p_s, self.i, self.j) @ self.cdR_pis.T)

    def L_wv(self, p_s: Array, ranges: Array) -> Array:
        """L_wv of eq. (11), shape (..., 3, 3)."""
        i, j = self.i, self.j
        c = pair_dot(p_s, i, j)
        u_norm = np.linalg.norm(p_s[..., j, :] - c[..., None] * p_s[..., i, :], axis=-1)
        R_i, R_j = ranges[..., i], ranges[..., j]
        delta = (c * R_j - R_i) / (R_j * u_norm)
        frame = pair_frame(p_s, i, j)
        v1, v2, v3 = frame[..., 0], frame[..., 1], frame[..., 2]

        def outer(a: Array, b: Array) -> Array:
            return a[..., :, None] * b[..., None, :]

        M = delta[..., None, None] * outer(v1, v3) + outer(v2, v3) - outer(v3, v2)
        return M / R_i[..., None, None]

    def interaction(self, p_s: Array, ranges: Array) -> Array:
        Lw = L_w(self.value(p_s))
        return np.concatenate([-Lw @ self.L_wv(p_s, ranges), Lw], axis=-1)


def spherical_set(p_star: Array, pair: tuple[int, int] = (0, 1)) -> FeatureSet:
    """s_sp = (d01, d02, d12, xi) with xi on the point pair (i, j) and the desired value at
    the unit vectors p_star (xi* = 0 exactly). L_ssp is lower block-triangular (eq. 18)."""
    i, j = pair
    xi = OrientationXi(i, j, pair_frame(p_star, i, j))
    features = (Distance(0, 1), Distance(0, 2), Distance(1, 2), xi)
    d_star = np.concatenate([f.value(p_star) for f in features[:3]], axis=-1)
    s_star = np.concatenate([d_star, np.zeros(3)])
    labels = ("d01", "d02", "d12", "xi_x", "xi_y", "xi_z")
    return FeatureSet("sp", features, s_star, labels, translational_block=slice(0, 3))
