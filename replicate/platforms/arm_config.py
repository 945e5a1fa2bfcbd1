"""The robot experiments' own sections of an experiment file: [arm], [hand_eye], [vision].

Parsed here, without importing pybullet, so that every experiment file is checked the same
way before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from replicate.geometry import Array

if TYPE_CHECKING:
    from replicate.experiments import Pose, Table

ARM_SECTIONS = ("arm", "hand_eye", "vision")
ARM_MODES = ("dynamic", "kinematic")


@dataclass(frozen=True)
class ArmConfig:
    """The arm, its camera mounting and the image processing of a robot experiment."""

    robot: str  # a name in replicate.robots.ROBOTS
    fMo: Pose  # the target in the robot base frame f
    mode: str  # "dynamic": pybullet velocity motors and physics; "kinematic": exact q += dq dt
    physics_dt: float  # the physics step (s); the control period is a whole number of them
    q_seed: Array | None  # the seed (rad) of the IK of the initial pose; None: the robot's
    true_eMc: Pose  # the camera on the end effector, as mounted
    believed_eMc: Pose  # the camera on the end effector, as the controller believes
    supersampling: int  # render at k times the resolution, then area-average
    image_every: int  # log every n-th image on /image (0: none)
    gate_px: float  # the tracker's search radius around a point's last position
    min_area_px: float  # the dot detector's blob-area bounds
    max_area_px: float
    max_missing_frames: int = 0  # frames a point may go unseen, held at its last position
    joint_margin_deg: float = 2.0  # a joint closer than this to its limit stops the run


def parse_arm(t: Table) -> ArmConfig:
    """ArmConfig from the [arm], [hand_eye] and [vision] tables of an experiment file."""
    from replicate.experiments import ExperimentError, Pose

    arm = t.table("arm")
    hand_eye = t.table("hand_eye")
    vision = t.table("vision")
    physics_dt = arm.positive("physics_dt")
    supersampling = vision.get("supersampling", int)
    image_every = vision.get("image_every", int)
    if supersampling < 1:
        raise ExperimentError("vision.supersampling must be an integer >= 1")
    if image_every < 0:
        raise ExperimentError("vision.image_every must be >= 0 (0 logs no image)")
    from replicate.robots import ROBOTS

    robot = arm.choice("robot", ROBOTS.names(), "viper850")
    n_joints = len(ROBOTS[robot].joint_names)
    config = ArmConfig(
        robot=robot,
        fMo=Pose.read(arm, "fMo"),
        mode=arm.choice("mode", ARM_MODES),
        physics_dt=physics_dt,
        q_seed=arm.vector("q_seed", n_joints, None),
        true_eMc=Pose.read(hand_eye, "true"),
        believed_eMc=Pose.read(hand_eye, "believed"),
        supersampling=supersampling,
        image_every=image_every,
        gate_px=vision.positive("gate_px"),
        min_area_px=vision.positive("min_area_px"),
        max_area_px=vision.positive("max_area_px"),
        max_missing_frames=vision.get("max_missing_frames", int, 0),
        joint_margin_deg=arm.positive("joint_margin_deg", 2.0),
    )
    if config.max_missing_frames < 0:
        raise ExperimentError("vision.max_missing_frames must be >= 0")
    for table in (arm, hand_eye, vision):
        table.done()
    return config
