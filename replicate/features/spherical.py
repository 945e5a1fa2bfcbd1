"""The paper's set s_sp = (d01, d02, d12, xi): three distances and a theta-u (eq. 1-18)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from replicate.features.base import FeatureSet, pair_dot
from replicate.geometry import Array, cross, matmul, matrix, norm, stack, theta_u


@dataclass(frozen=True)
class Distance:
    """d_ij = |p_is - p_js|, invariant to camera rotation (eq. 1), with (eq. 4-5)

    L_dij = [ (1/d_ij) (p_is^T G(p_js) / |P_j| + p_js^T G(p_is) / |P_i|),  0 0 0 ].
    """

    i: int
    j: int
    dim: int = 1

    def value(self, p_s: Array) -> Array:
        return norm(p_s[..., self.i, :] - p_s[..., self.j, :])[..., None]

    def interaction(self, p_s: Array, ranges: Array, value: Array | None = None) -> Array:
        p_i, p_j = p_s[..., self.i, :], p_s[..., self.j, :]
        c = pair_dot(p_s, self.i, self.j)[..., None]
        d = self.value(p_s) if value is None else value
        R_i, R_j = ranges[..., self.i, None], ranges[..., self.j, None]
        # (p_i - c p_j) / R_j + (p_j - c p_i) / R_i, as p_i and p_j times scalars
        L_v = p_i * ((1 / R_j - c / R_i) / d) + p_j * ((1 / R_i - c / R_j) / d)
        return np.concatenate([L_v, np.zeros_like(L_v)], axis=-1)[..., None, :]


def pair_frame(p_s: Array, i: int, j: int) -> Array:
    """cR_pis = [v1 v2 v3] (eq. 7): v1 = p_is, v2 = G(p_is)(p_js - p_is) normalised,
    v3 = v1 x v2. Undefined when C, P_i and P_j are aligned."""
    return _pair_frame(p_s, i, j)[0]


def _pair_frame(p_s: Array, i: int, j: int) -> tuple[Array, Array, Array]:
    """cR_pis, |G(p_is)(p_js - p_is)| and p_is . p_js."""
    v1 = p_s[..., i, :]
    c = pair_dot(p_s, i, j)
    u = p_s[..., j, :] - c[..., None] * v1  # G(p_is)(p_js - p_is)
    u_norm = norm(u)
    v2 = u / u_norm[..., None]
    return stack([v1, v2, cross(v1, v2)]), u_norm, c


def L_w(xi: Array) -> Array:
    """L_w(theta, u) = -I + (theta/2)[u]x - (1 - sinc(theta)/sinc^2(theta/2)) [u]x^2 (eq. 15),
    written entry by entry with [xi]x, [xi]x^2 = xi xi^T - theta^2 I and
    (1 - sinc(theta)/sinc^2(theta/2)) / theta^2 = (1 - (theta/2) cot(theta/2)) / theta^2, its
    series 1/12 + theta^2/720 below theta = 1e-3; -I at xi = 0."""
    theta = norm(xi)
    small = theta < 1e-3
    half = np.where(small, 1.0, theta) / 2
    coef = np.where(
        small, 1.0 / 12.0 + theta**2 / 720.0, (1.0 - half / np.tan(half)) / (4 * half**2)
    )
    a, b, c = xi[..., 0], xi[..., 1], xi[..., 2]
    ka, kb, kc = coef * a, coef * b, coef * c
    diagonal = coef * theta**2 - 1.0
    rows = [
        [diagonal - ka * a, -0.5 * c - ka * b, 0.5 * b - ka * c],
        [0.5 * c - kb * a, diagonal - kb * b, -0.5 * a - kb * c],
        [-0.5 * b - kc * a, 0.5 * a - kc * b, diagonal - kc * c],
    ]
    return matrix(rows)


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
        return self._xi(pair_frame(p_s, self.i, self.j))

    def _xi(self, frame: Array) -> Array:
        """thetau(frame c*R_p*is^T)."""
        return theta_u(matmul(frame, self.cdR_pis.T))

    def L_wv(self, p_s: Array, ranges: Array) -> Array:
        """L_wv of eq. (11), shape (..., 3, 3)."""
        return self._L_wv(_pair_frame(p_s, self.i, self.j), ranges)

    def _L_wv(self, pair: tuple[Array, Array, Array], ranges: Array) -> Array:
        frame, u_norm, c = pair
        R_i, R_j = ranges[..., self.i], ranges[..., self.j]
        delta = (c * R_j - R_i) / (R_j * u_norm)
        v1, v2, v3 = frame[..., 0], frame[..., 1], frame[..., 2]

        def outer(a: Array, b: Array) -> Array:
            return a[..., :, None] * b[..., None, :]

        M = delta[..., None, None] * outer(v1, v3) + outer(v2, v3) - outer(v3, v2)
        return M / R_i[..., None, None]

    def interaction(self, p_s: Array, ranges: Array, value: Array | None = None) -> Array:
        """L_xi = [-L_w L_wv, L_w]; ``value``, xi at p_s where the caller has it, saves
        computing it again."""
        pair = _pair_frame(p_s, self.i, self.j)
        Lw = L_w(self._xi(pair[0]) if value is None else value)
        return np.concatenate([-matmul(Lw, self._L_wv(pair, ranges)), Lw], axis=-1)


def spherical_set(p_star: Array, pair: tuple[int, int] = (0, 1)) -> FeatureSet:
    """s_sp = (d01, d02, d12, xi) with xi on the point pair (i, j) and the desired value at
    the unit vectors p_star (xi* = 0 exactly). L_ssp is lower block-triangular (eq. 18)."""
    if len(p_star) != 3:
        raise ValueError(f"s_sp is built on exactly three points, got {len(p_star)}")
    i, j = pair
    xi = OrientationXi(i, j, pair_frame(p_star, i, j))
    features = (Distance(0, 1), Distance(0, 2), Distance(1, 2), xi)
    d_star = np.concatenate([f.value(p_star) for f in features[:3]], axis=-1)
    s_star = np.concatenate([d_star, np.zeros(3)])
    labels = ("d01", "d02", "d12", "xi_x", "xi_y", "xi_z")
    return FeatureSet("sp", features, s_star, labels, translational_block=slice(0, 3))
