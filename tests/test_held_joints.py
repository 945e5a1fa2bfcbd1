"""The joints the servo does not drive (replicate.platforms.held_joints): the Panda's fingers
held at mid-range, off their stops, where the arm's velocity motors then meet their targets
in every physics step; closed on their stops under velocity motors at target 0, as they
were held before, they do not (the reason for holding them)."""

from __future__ import annotations

import numpy as np
import pytest

from replicate.bullet import p
from replicate.experiments import resolve
from replicate.platforms import PLATFORMS
from replicate.platforms.held_joints import held_joints


def arm_at_desired_pose(cell: str):
    """B5's arm on ``cell``, its joints at the inverse kinematics of the desired pose."""
    exp = resolve("B5", cell)
    arm = PLATFORMS[exp.platform].build(exp).platform
    arm._set_joints(arm._initial_configuration(np.eye(4), arm.q0, "desired"))
    return arm


def worst_misses(arm, steps: int = 400, speed: float = 1e-4) -> list[float]:
    """|dq - dq_target| (rad/s) after each physics step but the first of each period, the
    targets drawn anew every 20 steps at most ``speed``."""
    rng = np.random.default_rng(0)
    misses = []
    for k in range(steps):
        if k % 20 == 0:
            dq = rng.normal(size=len(arm.joint_ids))
            dq *= speed / np.abs(dq).max()
            p.setJointMotorControlArray(
                arm.robot, arm.joint_ids, p.VELOCITY_CONTROL, targetVelocities=dq.tolist(),
                forces=arm.efforts, physicsClientId=arm.client,
            )  # fmt: skip
        p.stepSimulation(physicsClientId=arm.client)
        if k % 20:
            _, v = arm.joints()
            misses.append(float(np.abs(v - dq).max()))
    return misses


def test_only_the_pandas_fingers_are_held_at_mid_range():
    for cell, expected in [("panda", {9: 0.02, 10: 0.02}), ("viper850", {}), ("iiwa", {})]:
        arm = arm_at_desired_pose(cell)
        held = held_joints(arm.client, arm.robot, arm.model.joint_indices, arm.model.ee_link)
        assert held == pytest.approx(expected)
        arm.close()


def test_the_pandas_motors_meet_their_targets_with_its_fingers_held():
    arm = arm_at_desired_pose("panda")
    assert max(worst_misses(arm)) < 1e-9
    fingers = [9, 10]  # closed on their stops, under velocity motors at target 0
    for j in fingers:
        p.resetJointState(arm.robot, j, 0.0, 0.0, physicsClientId=arm.client)
    p.setJointMotorControlArray(
        arm.robot, fingers, p.VELOCITY_CONTROL, targetVelocities=[0.0, 0.0],
        forces=[20.0, 20.0], physicsClientId=arm.client,
    )  # fmt: skip
    misses = worst_misses(arm)
    print(f"fingers on their stops: {sum(m > 1e-9 for m in misses)} of {len(misses)} steps "
          f"miss, by up to {max(misses):.1e} rad/s")  # fmt: skip
    assert max(misses) > 1e-5
    arm.close()
