"""The arm platform's own sections of an experiment file ([arm], [hand_eye], [vision]),
read without importing pybullet (``replicate.platforms.arm_kind`` registers the kind), and
its variant with the exact hand-eye calibration."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from replicate.config import (
    ExperimentError,
    Pose,
    Table,
    choice,
    custom,
    flag,
    integer,
    positive,
    section,
)  # fmt: skip
from replicate.geometry import Array
from replicate.renderers import RENDERERS
from replicate.robots import ROBOTS

if TYPE_CHECKING:
    from replicate.experiment import Experiment

ARM_MODES = ("dynamic", "kinematic")
DEFAULT_ROBOT = "viper850"  # the paper's: the Adept Viper 850, a 6-DOF arm
MAX_SUPERSAMPLING = 8
MAX_RENDERED_PX = 8192  # the supersampled image's width and height
MAX_SUBSTEPS = 1000  # physics steps per control period
MAX_COMMAND_DELAY_STEPS = 1000  # control periods a command can be late
MAX_JOINT_ACCELERATION = 1e4  # rad/s^2; Franka documents 7.5-20 for the Panda's joints
MAX_VELOCITY_TIME_CONSTANT_S = 10.0  # ten times the servo's own 1 s


def _q_seed(t: Table, key: str, default: Any) -> Array | None:
    """The IK seed: as many angles as the robot (read before it) has joints."""
    n_joints = len(ROBOTS[t.data.get("robot", DEFAULT_ROBOT)].joint_names)
    return t.vector(key, n_joints, default, high=4 * np.pi)


@dataclass(frozen=True, kw_only=True)
class ArmConfig:
    """The arm, its camera mounting and the image processing of a robot experiment: the
    [arm], [hand_eye] and [vision] tables of its file."""

    robot: str = choice(ROBOTS.names, DEFAULT_ROBOT, table="arm")  # in replicate.robots
    fMo: Pose = section(Pose, table="arm")  # the target in the robot base frame f
    mode: str = choice(ARM_MODES, table="arm")  # dynamic: motors, physics; kinematic: exact
    physics_dt: float = positive(1.0, table="arm")  # the control period: whole physics steps
    q_seed: Array | None = custom(  # the seed (rad) of the IK of the initial pose
        "list of n_joints numbers", f"[{-4 * np.pi:g}, {4 * np.pi:g}]", _q_seed, None,
        table="arm",
    )  # fmt: skip
    true_eMc: Pose = section(Pose, name="true", table="hand_eye")  # as mounted
    believed_eMc: Pose = section(Pose, name="believed", table="hand_eye")  # as believed
    renderer: str = choice(RENDERERS, "auto", table="vision")
    supersampling: int = integer(high=MAX_SUPERSAMPLING, table="vision")  # k x, averaged
    image_every: int = integer(0, table="vision")  # log every n-th image on /image (0: none)
    gate_px: float = positive(1e4, table="vision")  # the tracker's search radius
    min_area_px: float = positive(1e8, table="vision")  # the dot detector's blob areas
    max_area_px: float = positive(1e8, table="vision")
    max_missing_frames: int = integer(0, default=0, table="vision")  # held unseen frames
    joint_margin_deg: float = positive(90.0, 2.0, table="arm")  # nearer a limit: stop
    command_delay_steps: int = integer(0, MAX_COMMAND_DELAY_STEPS, 0, table="arm")
    """The joint velocities applied at step k are those commanded at step k - d (zero
    before): the arm controller's and the link's delay, in control periods."""
    joint_velocity_limits: bool = flag(False, table="arm")
    """The URDF's joint velocity limits enforced: a command beyond them is scaled down as a
    whole (replicate.platforms.actuation; off by default: runs of a shipped study exceed
    them)."""
    max_joint_acceleration: float | None = positive(MAX_JOINT_ACCELERATION, None, table="arm")
    """rad/s^2: each joint's velocity ramps towards the command by at most this times dt per
    control period (none: at once, the paper's setting)."""
    velocity_time_constant_s: float | None = positive(
        MAX_VELOCITY_TIME_CONSTANT_S, None, table="arm"
    )
    """tau (s): the joints track the (ramped) command as a first-order lag (none: at once)."""
    logged_when_set: ClassVar[tuple[str, ...]] = (
        "command_delay_steps",
        "joint_velocity_limits",
        "max_joint_acceleration",
        "velocity_time_constant_s",
    )


def exact_hand_eye(exp: Experiment) -> Experiment:
    """The experiment with the controller believing the true camera mounting (the variant
    ``exact_eMc``). It logs no images: the claims read its velocities, poses and points,
    and an image that is not logged is drawn only around the dots
    (``replicate.rendering``'s ``dots_only``)."""
    config = exp.platform_config
    if not isinstance(config, ArmConfig):
        raise ExperimentError(f"{exp.name}: the exact_eMc variant needs a robot experiment")
    exact = replace(config, believed_eMc=config.true_eMc, image_every=0)
    return replace(exp, platform_config=exact)
