"""What the arm platform needs of a robot: its URDF, kinematics and how it turns an
end-effector twist into joint velocities.

Frames follow ViSP's names: f the robot base, e the end effector (the flange the camera is
mounted on). Twists are ``(v, w)`` 6-vectors (docs/conventions.md §1); ``fJe`` gives the
end-effector twist
in f, ``eJe`` the same twist in e, both with ``v`` the velocity of e's origin. A robot with
``n`` joints has 6 x n Jacobians; n > 6 is redundant.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from replicate.geometry import Array, skew, theta_u


class Robot(Protocol):
    """A serial arm with revolute joints, fixed at its base frame f."""

    name: str
    urdf_path: Path
    joint_names: tuple[str, ...]  # the actuated joints, in the order of q
    joint_indices: tuple[int, ...]  # their pybullet joint indices
    ee_link: int  # the pybullet link index of frame e
    joint_limits: Array  # (n, 2), rad
    velocity_limits: Array  # (n,), rad/s: the URDF's <limit velocity> (urdf.velocity_limits)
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


def pose_residual(fMe_target: Array, fMe_q: Array) -> Array:
    """``(p* - p, thetau(R* R^T))`` in f: the twist, to first order, that moves fMe_q to target."""
    return np.concatenate(
        [fMe_target[:3, 3] - fMe_q[:3, 3], theta_u(fMe_target[:3, :3] @ fMe_q[:3, :3].T)]
    )


def damped_inverse_kinematics(
    robot: Robot,
    fMe_target: ArrayLike,
    q_seed: ArrayLike,
    manipulability_min: float,
    max_iter: int,
    tol: float = 1e-9,
) -> Array:
    """Joint angles q, inside the robot's ``joint_limits``, with ``fMe(q) = fMe_target``,
    for any serial arm from its kinematics (``fMe``, ``fJe``, ``manipulability``).

    Damped least squares (Levenberg-Marquardt, after Sugihara, T-RO 2011) from ``q_seed``:
    ``q <- clip(q + J^T (J J^T + lambda^2 I)^-1 e)``, ``J = fJe(q)`` (6 x n), ``e`` the
    residual ``pose_residual`` in f, ``lambda^2 = |e|^2 + 1e-9``; each step is the
    minimum-norm joint motion for its residual (a redundant arm keeps its seed's
    self-motion). Stops once the position error is below ``tol`` m and the rotation error
    below ``tol`` rad. Raises ValueError when it does not converge (pose out of reach), or
    converges at a joint limit or where the manipulability is below ``manipulability_min``.
    """
    fMe_target = np.asarray(fMe_target, dtype=float)
    lower, upper = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    q = np.clip(np.asarray(q_seed, dtype=float), lower, upper)
    converged, e = False, np.zeros(6)
    for _ in range(max_iter):
        e = pose_residual(fMe_target, robot.fMe(q))
        converged = np.linalg.norm(e[:3]) < tol and np.linalg.norm(e[3:]) < tol
        if converged:
            break
        J = robot.fJe(q)
        damping = e @ e + 1e-9
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), e), lower, upper)
    at_limit = (np.flatnonzero((q - lower < 1e-6) | (upper - q < 1e-6)) + 1).tolist()
    if not converged:
        raise ValueError(
            f"inverse_kinematics: no convergence in {max_iter} iterations (residual "
            f"{np.linalg.norm(e[:3]):.3g} m, {np.linalg.norm(e[3:]):.3g} rad"
            + (f", stuck at the limit of joint(s) {at_limit}" if at_limit else "")
            + "): the pose is out of reach or beyond the joint limits; try another q_seed "
            "or a pose closer to the arm's workspace centre"
        )
    if at_limit:
        raise ValueError(
            f"inverse_kinematics: pose reached only at the limit of joint(s) {at_limit}; "
            "try another q_seed or a pose inside the joint limits"
        )
    if robot.manipulability(q) < manipulability_min:
        raise ValueError(
            f"inverse_kinematics: solution near a singularity (manipulability "
            f"{robot.manipulability(q):.2g} m^3 < {manipulability_min}); try a pose away from it"
        )
    return q
