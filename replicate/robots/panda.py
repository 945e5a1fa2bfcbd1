"""The Franka Emika Panda: seven revolute joints, so one degree of redundancy for a 6-DOF task.

Kinematics from Franka's published Denavit-Hartenberg table (Franka Control Interface
documentation, "Robot and interface specifications",
https://frankaemika.github.io/docs/control_parameters.html), in the modified (Craig)
convention (J. J. Craig, "Introduction to Robotics", chapter 3): frame i is frame i-1
moved by

    T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i),

with the table's row i giving ``(a_{i-1}, d_i, alpha_{i-1})``, and the flange F, the
end-effector frame e here, ``Tz(0.107)`` from frame 7: ``fMe(q) = T1 ... T7 Tz(0.107)``.
Joint i turns about z of frame i.

The URDF is the one in pybullet's data package (``pybullet_data/franka_panda/panda.urdf``),
referenced where pybullet installs it, with the meshes it names: nothing in it needs
changing. Its link frames ``panda_link1 .. panda_link7`` are DH frames 1..7 and
``panda_link8`` the flange, its joint angles equal to ``q``. The hand (``panda_hand``,
turned -45 degrees about the flange axis) is fixed to the flange; its two prismatic finger
joints are not joints of q: the arm holds them half open, off their stops
(``replicate.platforms.held_joints`` says why).

The joint limits are Franka's documented ones (they are the URDF's ``safety_controller``
soft limits; the URDF's ``limit`` tags, which pybullet enforces, are wider).

Redundancy is resolved twice: the inverse kinematics keeps the self-motion of its seed (each
damped least-squares step is the smallest joint motion that reduces the pose residual), and
the velocity resolution is the minimum-norm one, plus, for a joint near a limit, a motion in
the null space of the Jacobian that draws it back (``joint_velocities``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet_data
from numpy.typing import ArrayLike

from replicate.geometry import Array
from replicate.robots import urdf
from replicate.robots.base import (
    damped_inverse_kinematics,
    eJe,
    yoshikawa,
)

# the velocity resolution's numbers, shared with every redundant robot, named here too
from replicate.robots.urdf import ACTIVATION as ACTIVATION
from replicate.robots.urdf import DAMPING_MAX as DAMPING_MAX
from replicate.robots.urdf import SIGMA_DAMPED as SIGMA_DAMPED

# Franka's DH table, rows (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) for joints 1..7; theta_i = q_i.
DH: Array = np.array(
    [
        [0.0, 0.333, 0.0],
        [0.0, 0.0, -np.pi / 2],
        [0.0, 0.316, np.pi / 2],
        [0.0825, 0.0, np.pi / 2],
        [-0.0825, 0.384, -np.pi / 2],
        [0.0, 0.0, np.pi / 2],
        [0.088, 0.0, np.pi / 2],
    ]
)
D_FLANGE = 0.107  # m, frame 7 to the flange F = e along z
JOINT_LIMITS: Array = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
URDF_PATH = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
EE_LINK = 7  # pybullet's link after the fixed joint panda_joint8: panda_link8, the flange

# sqrt(det(J J^T)) (m^3) below which a configuration counts as near-singular. Over uniform
# draws inside JOINT_LIMITS the median is 0.03 m^3 and 1.8 % fall below 1e-3 m^3; along the
# five robot experiments it stays above 0.065 m^3.
MANIPULABILITY_MIN = 1e-3


def _modified_dh(a: float, d: float, alpha: float, theta: float) -> Array:
    """``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` (modified DH, Craig), shape (4, 4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -d * sa],
            [st * sa, ct * sa, ca, d * ca],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _frames(q: ArrayLike) -> Array:
    """The poses ``fM1 .. fM7, fMe``: the frames holding joint axes 1..7, then e; (8, 4, 4)."""
    q = np.asarray(q, dtype=float)
    fMi = [np.eye(4)]
    for (a, d, alpha), q_i in zip(DH, q, strict=True):
        fMi.append(fMi[-1] @ _modified_dh(a, d, alpha, q_i))
    fMi.append(fMi[-1] @ _modified_dh(0.0, D_FLANGE, 0.0, 0.0))
    return np.array(fMi[1:])


def fMe(q: ArrayLike) -> Array:
    """Forward kinematics ``fMe(q) = T1 ... T7 Tz(0.107)`` (modified DH, Franka's table)."""
    return _frames(q)[-1]


def fJe(q: ArrayLike) -> Array:
    """The 6 x 7 Jacobian with ``(v, w) = fJe(q) dq/dt`` in the base frame f.

    Column i, from the axis ``z_i`` and origin ``p_i`` of DH frame i in f (modified DH: joint
    i turns about z of its own frame) and e's origin ``p_e``: ``[z_i x (p_e - p_i); z_i]``.
    """
    fMi = _frames(q)
    z, p = fMi[:-1, :3, 2], fMi[:-1, :3, 3]
    return np.vstack([np.cross(z, fMi[-1, :3, 3] - p).T, z.T])


def manipulability(q: ArrayLike) -> float:
    """Yoshikawa's measure ``sqrt(det(fJe fJe^T))`` (m^3) of the 6 x 7 Jacobian (T. Yoshikawa,
    "Manipulability of robotic mechanisms", IJRR 4(2), 1985): the product of its singular
    values, 0 at a singularity."""
    return yoshikawa(fJe(q))


def joint_limit_gradient(q: ArrayLike) -> Array:
    """``urdf.joint_limit_gradient`` within JOINT_LIMITS: zero but within ACTIVATION of a
    joint's range from either limit."""
    return urdf.joint_limit_gradient(q, JOINT_LIMITS)


def joint_velocities(q: ArrayLike, v_e: ArrayLike) -> Array:
    """dq/dt for the end-effector twist ``v_e`` (in e), ``urdf.redundant_joint_velocities``
    (the definition every redundant robot shares): a damped pseudo-inverse of
    ``J = eJe(q)`` plus the joint-limit gradient projected on J's null space (Liegeois' gradient
    projection: A. Liegeois, "Automatic supervisory control of the configuration
    and behavior of multibody mechanisms", IEEE T-SMC 7(12), 1977),

        dq/dt = J# v_e - N k0 grad H(q),    J# = sum_i s_i / (s_i^2 + mu^2) v_i u_i^T,
        N = v_7 v_7^T,

    from the SVD ``J = sum_i s_i u_i v_i^T`` (s_1 >= ... >= s_6), ``v_7`` the right singular
    vector J maps to 0 (J has six rows), so that ``J N = 0``: the null-space term moves the
    elbow, never e. Damping (S. Chiaverini, "Singularity-robust task-priority redundancy
    resolution for real-time kinematic control of robot manipulators", IEEE T-RA 13(3),
    1997): ``mu^2 = DAMPING_MAX^2 (1 - (s_6 / SIGMA_DAMPED)^2)`` when the smallest singular
    value s_6 is below SIGMA_DAMPED, else 0, so that ``J J# = I`` (the twist exactly as
    commanded) away from singularities. With DAMPING_MAX = SIGMA_DAMPED = epsilon,
    ``s_6^2 + mu^2 = epsilon^2`` whenever damped, so that every gain ``s_i / (s_i^2 + mu^2)``
    is at most ``1 / epsilon``: ``|J# v_e| <= |v_e| / epsilon`` everywhere (undamped:
    ``|v_e| / s_6``, unbounded), ``|v_e| / (2 epsilon)`` at a singularity.

    The numbers. epsilon = 0.05, half the smallest s_6 met along the five robot experiments
    as first placed (0.107, B2, the camera 0.05-0.5 m above the base), so that they ran
    undamped, with the twist as commanded; the joint rates are then at most 20 times the
    twist anywhere. In the geometry shipped now (the camera 0.4-0.6 m above the base for
    B1-B4) B2's and B4's starts come to s_6 = 0.046 and 0.047, lightly damped for their
    first steps (the twist 15 % short along the least-conditioned direction there).
    NULL_SPACE_GAIN k0 = 6 rad^2/s: at a limit a joint is drawn back at
    ``k0 rho / (q_max - q_min)`` before projection, 0.2 rad/s for joint 4 (the narrowest
    range, 3.0 rad) to 0.1 rad/s for joint 1 (5.8 rad), a tenth of the joint speed limits
    (2.175 rad/s for joints 1-4), with the time constant
    ``(q_max - q_min)^2 / k0`` of a joint alone, 1.5 s to 5.6 s, no faster than the servo's
    1 s. The term acts only within rho of a limit (17 deg for joint 4, 33 deg for joint 1):
    a null-space motion that never stops (the gradient of a cost centred mid-range, as
    Liegeois') moves the camera by micrometres, second-order effects of each period's joint
    step, which re-samples the rendering's noise after the camera has converged (measured:
    with such a term, k0 = 10, and TinyRenderer, B5's image error wandered near 1e-4, ten
    times the stopping tolerance, for 350 periods). The five robot
    experiments stay 42 deg or more from every limit: they run with the minimum-norm
    solution alone, as a 6-joint arm would."""
    return urdf.redundant_joint_velocities(eJe(PANDA, q), q, v_e, JOINT_LIMITS)


@dataclass(frozen=True)
class Panda:
    """The Panda as a ``replicate.robots.base.Robot``: seven joints; the flange is e."""

    name: str = "panda"
    urdf_path: Path = URDF_PATH
    joint_names: tuple[str, ...] = JOINT_NAMES
    joint_indices: tuple[int, ...] = tuple(range(7))
    ee_link: int = EE_LINK
    joint_limits: Array = field(default_factory=lambda: JOINT_LIMITS)
    velocity_limits: Array = field(
        default_factory=lambda: urdf.velocity_limits(URDF_PATH, JOINT_NAMES)
    )
    # Franka's "ready" configuration: flange pointing down, elbow up, in front of the base.
    q_seed: Array = field(
        default_factory=lambda: np.array(
            [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]
        )
    )

    def fMe(self, q: ArrayLike) -> Array:
        return fMe(q)

    def fJe(self, q: ArrayLike) -> Array:
        return fJe(q)

    def inverse_kinematics(self, fMe_target: ArrayLike, q_seed: ArrayLike) -> Array:
        """``base.damped_inverse_kinematics``, at most 300 iterations."""
        return damped_inverse_kinematics(self, fMe_target, q_seed, MANIPULABILITY_MIN, 300)

    def joint_velocities(self, q: ArrayLike, v_e: ArrayLike) -> Array:
        return joint_velocities(q, v_e)

    def manipulability(self, q: ArrayLike) -> float:
        return manipulability(q)


PANDA = Panda()
