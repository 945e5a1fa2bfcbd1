"""What the arm platform needs of a robot: its URDF, kinematics and how it turns an
end-effector twist into joint velocities.

Frames follow ViSP's names: f the robot base, e the end effector (the flange the camera is
mounted on). Twists are ``(v, w)`` 6-vectors (SPEC 1); ``fJe`` gives the end-effector twist
in f, ``eJe`` the same twist in e, both with ``v`` the velocity of e's origin. A robot with
``n`` joints has 6 x n Jacobians; n > 6 is redundant.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from replicate.geometry import Array, skew


class Robot(Protocol):
    """A serial arm with revolute joints, fixed at its base frame f."""

    name: str
    urdf_path: Path
    joint_names: tuple[str, ...]  # the actuated joints, in the order of q
    joint_indices: tuple[int, ...]  # their pybullet joint indices
    ee_link: int  # the pybullet link index of frame e
    joint_limits: Array  # (n, 2), rad
    q_seed: Array  # a default seed of the inverse kinematics (n,), rad

    def fMe(self, q: ArrayLike) -> Array:
        """Forward kinematics: the pose of e in f, (4, 4)."""
        ...

    def fJe(self, q: ArrayLike) -> Array:
        """The 6 x n Jacobian, ``(v, w) = fJe(q) dq/dt`` in f."""
        ...

    def inverse_kinematics(self, fMe_target: ArrayLike, q_seed: ArrayLike) -> Array:
        """Joint angles inside the limits with ``fMe(q) = fMe_target``, from ``q_seed``;
        ValueError (a one-line reason) when out of reach, at a limit or near a singularity."""
        ...

    def joint_velocities(self, q: ArrayLike, v_e: ArrayLike) -> Array:
        """dq/dt (n,) that moves e with the twist ``v_e`` (in e) at configuration q."""
        ...

    def manipulability(self, q: ArrayLike) -> float:
        """Yoshikawa's measure ``sqrt(det(fJe fJe^T))``, 0 at a singularity (any n >= 6)."""
        ...


def eJe(robot: Robot, q: ArrayLike) -> Array:
    """The Jacobian with ``(v, w) = eJe(q) dq/dt`` in frame e (vpRobot::get_eJe):
    ``eJe = [[eRf, 0], [0, eRf]] fJe``, a change of axes only (both give the velocity of e's
    origin)."""
    return np.kron(np.eye(2), robot.fMe(q)[:3, :3].T) @ robot.fJe(q)


def yoshikawa(J: Array) -> float:
    """``sqrt(det(J J^T))`` of a 6 x n Jacobian: ``|det J|`` when n = 6."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def twist_transform(aMb: ArrayLike) -> Array:
    """The velocity twist matrix ``aVb = [[aRb, [atb]x aRb], [0, aRb]]`` (vpVelocityTwistMatrix).

    It maps a twist ``(v, w)`` expressed in frame b (v: velocity of b's origin) to the same
    rigid motion expressed in frame a (v: velocity of the point at a's origin).
    """
    aMb = np.asarray(aMb, dtype=float)
    R, t = aMb[:3, :3], aMb[:3, 3]
    aVb = np.zeros((6, 6))
    aVb[:3, :3] = aVb[3:, 3:] = R
    aVb[:3, 3:] = skew(t) @ R
    return aVb
