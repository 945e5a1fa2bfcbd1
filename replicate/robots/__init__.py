"""Robots by name (``arm.robot`` in an experiment file): each is one module implementing
``replicate.robots.base.Robot``, registered here with one line."""

from __future__ import annotations

from replicate.registry import Registry
from replicate.robots.base import Robot

ROBOTS: Registry[Robot] = Registry("robot")
ROBOTS.add("viper850", "replicate.robots.viper850:VIPER850")
ROBOTS.add("panda", "replicate.robots.panda:PANDA")

__all__ = ["ROBOTS", "Robot"]
