"""The joints of an arm's URDF that the servo does not drive, and where they are held.

A joint on the chain from the base to the tool frame e that is not actuated is held at 0:
the robot's kinematics fold it in there (``replicate.robots.urdf``). A joint off that chain
(a gripper's fingers) is held at the middle of its range, off its limit stops: with a joint
resting on a stop beside the arm's velocity motors, pybullet's exact solver misses the
motors' targets now and then. Measured (`tests/test_held_joints.py`): the Panda at B5's
desired pose, its fingers closed on their stops under velocity motors at target 0, misses
joint 6's velocity target in 44 of 380 physics steps, by up to 6.1e-4 rad/s, whatever the
commanded speed; its fingers held at mid-range, in none (within 1e-9 rad/s). A slip of that
size kept the image error near 1e-4 once the commanded velocities were that small: B5 on
the Panda stopped at max_steps; with the fingers held it converges in 282 steps, as in the
kinematic mode.

Each is held by a position motor at its URDF effort limit (``HOLDING_FORCE`` where the URDF
gives none).
"""

from __future__ import annotations

from replicate.bullet import p

HOLDING_FORCE = 100.0
"""The holding motor's force (N or N m) of a joint whose URDF gives no effort limit."""


def chain_joints(client: int, robot: int, link: int) -> set[int]:
    """The pybullet joints from the base to ``link`` (a link's index is its parent joint's)."""
    joints = set()
    while link >= 0:
        joints.add(link)
        link = p.getJointInfo(robot, link, physicsClientId=client)[16]
    return joints


def held_joints(
    client: int, robot: int, actuated: tuple[int, ...], ee_link: int
) -> dict[int, float]:
    """Each movable joint not in ``actuated``, by pybullet index, with the position it is
    held at (module docstring)."""
    on_chain = chain_joints(client, robot, ee_link)
    held = {}
    for j in range(p.getNumJoints(robot, physicsClientId=client)):
        info = p.getJointInfo(robot, j, physicsClientId=client)
        if info[2] == p.JOINT_FIXED or j in actuated:
            continue
        lower, upper = info[8], info[9]
        held[j] = 0.0 if j in on_chain or lower >= upper else 0.5 * (lower + upper)
    return held


def hold(client: int, robot: int, held: dict[int, float]) -> None:
    """Puts the held joints where they are held and holds them there."""
    for j, q in held.items():
        p.resetJointState(robot, j, q, 0.0, physicsClientId=client)
        effort = p.getJointInfo(robot, j, physicsClientId=client)[10]
        p.setJointMotorControl2(
            robot, j, p.POSITION_CONTROL, targetPosition=q,
            force=effort if effort > 0 else HOLDING_FORCE, physicsClientId=client,
        )  # fmt: skip
