"""Rigid-body geometry: poses as 4x4 homogeneous matrices, rotations as theta-u vectors.

Conventions (SPEC 1): ``aMb`` is the pose of frame b in frame a, so ``P_a = aMb @ P_b``;
a camera velocity ``v_c = (v, w)`` is expressed in the camera frame. Rotations go through
``scipy.spatial.transform``; every function accepts leading batch dimensions where the
shapes allow it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import RigidTransform, Rotation

Array = NDArray[np.float64]


def skew(a: ArrayLike) -> Array:
    """The skew matrix ``[a]x`` with ``[a]x b = a x b`` (SPEC 1); shape (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    S = np.zeros((*a.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


def theta_u(R: ArrayLike) -> Array:
    """The rotation vector theta*u of a rotation matrix (angle in [0, pi]), shape (..., 3)."""
    R = np.asarray(R, dtype=float)
    flat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec()
    return flat.reshape(*R.shape[:-2], 3)


def rotation(theta_u_vec: ArrayLike) -> Array:
    """The rotation matrix exp([theta u]x) of a rotation vector, shape (..., 3, 3)."""
    tu = np.asarray(theta_u_vec, dtype=float)
    flat = Rotation.from_rotvec(tu.reshape(-1, 3)).as_matrix()
    return flat.reshape(*tu.shape[:-1], 3, 3)


def pose(translation: ArrayLike, theta_u_vec: ArrayLike) -> Array:
    """The homogeneous matrix aMb from b's origin in a (m) and the rotation aRb as theta-u."""
    t = np.asarray(translation, dtype=float)
    M = np.zeros((*t.shape[:-1], 4, 4))
    M[..., :3, :3] = rotation(theta_u_vec)
    M[..., :3, 3] = t
    M[..., 3, 3] = 1.0
    return M


def inverse(aMb: ArrayLike) -> Array:
    """bMa from aMb, using R^T and -R^T t."""
    aMb = np.asarray(aMb, dtype=float)
    R_t = np.swapaxes(aMb[..., :3, :3], -1, -2)
    bMa = np.zeros_like(aMb)
    bMa[..., :3, :3] = R_t
    bMa[..., :3, 3] = -np.einsum("...ij,...j->...i", R_t, aMb[..., :3, 3])
    bMa[..., 3, 3] = 1.0
    return bMa


def transform_points(aMb: ArrayLike, P_b: ArrayLike) -> Array:
    """Points of frame b, shape (..., n, 3), expressed in frame a."""
    aMb = np.asarray(aMb, dtype=float)
    P_b = np.asarray(P_b, dtype=float)
    return np.einsum("...ij,...nj->...ni", aMb[..., :3, :3], P_b) + aMb[..., None, :3, 3]


def exp_twist(v_c: ArrayLike, dt: float) -> Array:
    """The SE(3) exponential of a constant camera velocity (v, w) held for dt seconds.

    This is the displacement ``cMc'`` of the camera over the step, so a free-flying camera
    updates as ``wMc <- wMc @ exp_twist(v_c, dt)`` (SPEC 1, as ViSP's vpExponentialMap::direct).
    """
    v_c = np.asarray(v_c, dtype=float) * dt
    coords = np.concatenate([v_c[..., 3:], v_c[..., :3]], axis=-1)  # scipy: rotation first
    flat = RigidTransform.from_exp_coords(coords.reshape(-1, 6)).as_matrix()
    return flat.reshape(*v_c.shape[:-1], 4, 4)


def pose_error(aMb: ArrayLike) -> tuple[Array, Array]:
    """The translation norm (m) and rotation angle (rad) of aMb: its distance from identity."""
    aMb = np.asarray(aMb, dtype=float)
    return (
        np.linalg.norm(aMb[..., :3, 3], axis=-1),
        np.linalg.norm(theta_u(aMb[..., :3, :3]), axis=-1),
    )
