"""Robots by name (``arm.robot`` in a cell file): each is one module implementing
``replicate.robots.base.Robot``, registered here with one line; or any arm from its URDF
(an ``[arm.robot]`` table, ``replicate.robots.spec``), read by ``replicate.robots.urdf``."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from replicate.registry import Registry
from replicate.robots.base import Robot
from replicate.robots.spec import UrdfRobotSpec

ROBOTS: Registry[Robot] = Registry("robot")
ROBOTS.add("viper850", "replicate.robots.viper850:VIPER850")
ROBOTS.add("panda", "replicate.robots.panda:PANDA")


def robot_model(robot: str | UrdfRobotSpec) -> Robot:
    """A registered robot by name, or the robot of a URDF spec (read once per spec: a cell
    is read before each of its runs)."""
    if isinstance(robot, str):
        return ROBOTS[robot]
    seed = None if robot.q_seed is None else tuple(robot.q_seed.tolist())
    return _loaded(
        robot.urdf, robot.base_link, robot.tool_link, robot.joints, seed, robot.manipulability_min
    )


@lru_cache(maxsize=16)
def _loaded(
    urdf: str,
    base_link: str,
    tool_link: str,
    joints: tuple[str, ...] | None,
    q_seed: tuple[float, ...] | None,
    manipulability_min: float,
) -> Robot:
    from replicate.robots.urdf import UrdfRobot  # pybullet, for a URDF's robot only

    seed = None if q_seed is None else np.array(q_seed)
    return UrdfRobot.load(
        UrdfRobotSpec(urdf, base_link, tool_link, joints, seed, manipulability_min)
    )


__all__ = ["ROBOTS", "Robot", "UrdfRobotSpec", "robot_model"]
