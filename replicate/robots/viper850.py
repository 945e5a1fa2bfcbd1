"""The Adept Viper 850 as ViSP models it (vpViper, vpViper850).

Classic Denavit-Hartenberg: frame i is frame i-1 moved by
``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i + offset_i``, and
``fMe(q) = T1 T2 T3 T4 T5 T6 Tz(d6)`` (ViSP's vpViper::get_fMe, with vpViper850's
constants). Joint i turns about z of frame i-1. Twists are ``(v, w)`` 6-vectors
(docs/conventions.md §1);
ViSP's naming: ``fJe`` gives the end-effector twist in the base frame f, ``eJe`` the same
twist in e, both with ``v`` the velocity of e's origin. ``urdf/viper850.urdf`` is the same
arm for pybullet, its URDF joint angles equal to ``q``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from replicate.geometry import Array
from replicate.robots import urdf
from replicate.robots.base import (
    damped_inverse_kinematics,
    eJe,
    yoshikawa,
)
from replicate.shipped import URDF_DIR

# Rows (a_i [m], d_i [m], alpha_i [rad], offset_i [rad]), theta_i = q_i + offset_i.
DH: Array = np.array(
    [
        [0.075, 0.335, -np.pi / 2, 0.0],
        [0.365, 0.0, 0.0, 0.0],
        [0.090, 0.0, -np.pi / 2, -np.pi],
        [0.0, 0.405, np.pi / 2, 0.0],
        [0.0, 0.0, -np.pi / 2, 0.0],
        [0.0, 0.0, 0.0, -np.pi],
    ]
)
D6 = 0.1816  # m, frame 6 to the end-effector frame e along z (vpViper850)
JOINT_LIMITS: Array = np.deg2rad(
    [[-170, 170], [-190, 45], [-29, 256], [-190, 190], [-120, 120], [-360, 360]]
).astype(float)
URDF_PATH = URDF_DIR / "viper850.urdf"
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
EE_LINK = 6  # the pybullet link after the fixed joint ee_joint: frame e

# |det J| (m^3) below which a configuration counts as near-singular. For this arm
# |det fJe| = |det J_wrist| |sin q5|, J_wrist the 3x3 position Jacobian of the wrist centre
# by q1..q3. Over the joint ranges its median is about 0.02 m^3 and 5 % of uniform draws
# fall below 1e-3 m^3; with a typical |det J_wrist| of 0.04 m^3 the threshold is met at
# |q5| < 1.4 degrees (the wrist singularity q5 = 0).
MANIPULABILITY_MIN = 1e-3


def _dh_transform(a: float, d: float, alpha: float, theta: float) -> Array:
    """``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (classic DH), shape (4, 4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _frames(q: ArrayLike) -> Array:
    """The poses ``fM0 .. fM5, fMe``: the frames holding joint axes 1..6, then e; (7, 4, 4)."""
    q = np.asarray(q, dtype=float)
    fMi = [np.eye(4)]
    for (a, d, alpha, offset), q_i in zip(DH, q, strict=True):
        fMi.append(fMi[-1] @ _dh_transform(a, d, alpha, q_i + offset))
    fMi[-1] = fMi[-1] @ _dh_transform(0.0, D6, 0.0, 0.0)
    return np.array(fMi)


def fMe(q: ArrayLike) -> Array:
    """Forward kinematics ``fMe(q) = T1 ... T6 Tz(D6)`` (classic DH; vpViper::get_fMe)."""
    return _frames(q)[-1]


def fJe(q: ArrayLike) -> Array:
    """The Jacobian with ``(v, w) = fJe(q) dq/dt`` in the base frame f (vpViper::get_fJe).

    Column i, from the axis ``z_{i-1}`` and origin ``p_{i-1}`` of DH frame i-1 in f and
    e's origin ``p_e``: ``[z_{i-1} x (p_e - p_{i-1}); z_{i-1}]`` (revolute joint).
    """
    fMi = _frames(q)
    z, p = fMi[:-1, :3, 2], fMi[:-1, :3, 3]
    return np.vstack([np.cross(z, fMi[-1, :3, 3] - p).T, z.T])


def manipulability(q: ArrayLike) -> float:
    """Yoshikawa's measure ``sqrt(det(J J^T)) = |det fJe(q)|`` (m^3), 0 at a singularity."""
    return yoshikawa(fJe(q))


@dataclass(frozen=True)
class Viper850:
    """The Viper 850 as a ``replicate.robots.base.Robot``: six joints, so an end-effector
    twist has exactly one joint velocity, ``dq/dt = eJe(q)^-1 v_e`` (vpRobotViper850)."""

    name: str = "viper850"
    urdf_path: Path = URDF_PATH
    joint_names: tuple[str, ...] = JOINT_NAMES
    joint_indices: tuple[int, ...] = tuple(range(6))
    ee_link: int = EE_LINK
    joint_limits: Array = field(default_factory=lambda: JOINT_LIMITS)
    velocity_limits: Array = field(
        default_factory=lambda: urdf.velocity_limits(URDF_PATH, JOINT_NAMES)
    )
    q_seed: Array = field(default_factory=lambda: np.array([0.0, -1.25, 2.9, 0.0, 1.5, np.pi]))

    def fMe(self, q: ArrayLike) -> Array:
        return fMe(q)

    def fJe(self, q: ArrayLike) -> Array:
        return fJe(q)

    def inverse_kinematics(self, fMe_target: ArrayLike, q_seed: ArrayLike) -> Array:
        """``base.damped_inverse_kinematics``, at most 200 iterations."""
        return damped_inverse_kinematics(self, fMe_target, q_seed, MANIPULABILITY_MIN, 200)

    def joint_velocities(self, q: ArrayLike, v_e: ArrayLike) -> Array:
        return np.linalg.solve(eJe(self, q), np.asarray(v_e, dtype=float))

    def manipulability(self, q: ArrayLike) -> float:
        return manipulability(q)


VIPER850 = Viper850()
