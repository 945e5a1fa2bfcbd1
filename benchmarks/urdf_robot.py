"""The kinematics of a robot read from its URDF, by each route available, beside the
hand-written Viper 850 and Panda in one run: microseconds per call of fMe, fJe and
joint_velocities (and their sum, the per-step cost), and each route's largest difference
from the hand-written model over random configurations within the limits.

Routes: ``hand`` (replicate.robots.viper850, panda: Denavit-Hartenberg in numpy),
``urdf`` (replicate.robots.urdf: the URDF's joints composed in numpy), ``pybullet`` (a
DIRECT body, resetJointState per joint, getLinkState and calculateJacobian) and
``pinocchio`` where the ``pin`` package imports (the model reduced to the chain's joints,
framesForwardKinematics, computeFrameJacobian in LOCAL_WORLD_ALIGNED). Every route but the
hand-written one resolves velocities with ``urdf.redundant_joint_velocities``. Times are the
best of 7 repeats of 300 calls at the robot's seed (the machine is shared: the best is the
least disturbed).

    python benchmarks/urdf_robot.py [--samples 1000]
"""

from __future__ import annotations

import argparse
import platform
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from replicate.bullet import connect, p, silenced
from replicate.geometry import Array, inverse, pose_error
from replicate.robots.panda import PANDA
from replicate.robots.urdf import UrdfRobot, UrdfRobotSpec, redundant_joint_velocities
from replicate.robots.viper850 import VIPER850

ROBOTS = {
    "viper850": (VIPER850, UrdfRobotSpec("viper850.urdf", "base_link", "ee")),
    "panda": (PANDA, UrdfRobotSpec("franka_panda/panda.urdf", "panda_link0", "panda_link8")),
}


class Route:
    """fMe and fJe from a library; joint_velocities as the URDF robot resolves them."""

    def __init__(self, robot: UrdfRobot) -> None:
        self.joint_limits = robot.joint_limits

    def joint_velocities(self, q: Array, v_e: Array) -> Array:
        eRf, J = self.fMe(q)[:3, :3].T, self.fJe(q)
        return redundant_joint_velocities(
            np.vstack([eRf @ J[:3], eRf @ J[3:]]), q, v_e, self.joint_limits
        )


class Bullet(Route):
    def __init__(self, robot: UrdfRobot) -> None:
        super().__init__(robot)
        self.client, self.link = connect(), robot.ee_link
        with silenced():
            self.body = p.loadURDF(
                str(robot.urdf_path), useFixedBase=True, physicsClientId=self.client
            )
        movable = [
            j
            for j in range(p.getNumJoints(self.body, physicsClientId=self.client))
            if p.getJointInfo(self.body, j, physicsClientId=self.client)[2] != p.JOINT_FIXED
        ]
        self.joints = robot.joint_indices
        self.columns = [movable.index(j) for j in self.joints]
        self.q_all = np.zeros(len(movable))

    def _set(self, q: Array) -> None:
        for j, q_j in zip(self.joints, q, strict=True):
            p.resetJointState(self.body, j, q_j, physicsClientId=self.client)

    def fMe(self, q: Array) -> Array:
        self._set(q)
        state = p.getLinkState(
            self.body, self.link, computeForwardKinematics=True, physicsClientId=self.client
        )
        M = np.eye(4)
        M[:3, :3] = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
        M[:3, 3] = state[4]
        return M

    def fJe(self, q: Array) -> Array:
        self._set(q)
        self.q_all[self.columns] = q
        zero = [0.0] * len(self.q_all)
        J_v, J_w = p.calculateJacobian(
            self.body,
            self.link,
            [0.0] * 3,
            self.q_all.tolist(),
            zero,
            zero,
            physicsClientId=self.client,
        )
        return np.vstack([J_v, J_w])[:, self.columns]


class Pinocchio(Route):
    def __init__(self, robot: UrdfRobot, spec: UrdfRobotSpec, pin: Any) -> None:
        super().__init__(robot)
        full = pin.buildModelFromUrdf(str(robot.urdf_path))
        locked = [full.getJointId(n) for n in full.names[1:] if n not in robot.joint_names]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        assert tuple(self.model.names[1:]) == robot.joint_names
        self.data, self.frame, self.pin = (
            self.model.createData(),
            self.model.getFrameId(spec.tool_link),
            pin,
        )

    def fMe(self, q: Array) -> Array:
        self.pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame].homogeneous

    def fJe(self, q: Array) -> Array:
        return self.pin.computeFrameJacobian(
            self.model, self.data, q, self.frame, self.pin.LOCAL_WORLD_ALIGNED
        )


def routes(hand: Any, spec: UrdfRobotSpec) -> dict[str, Any]:
    robot = UrdfRobot.load(spec)
    found = {"hand": hand, "urdf": robot, "pybullet": Bullet(robot)}
    try:
        import pinocchio
    except ImportError:
        return found
    return found | {"pinocchio": Pinocchio(robot, spec, pinocchio)}


def microseconds(fn: Callable[[], Any], number: int = 300) -> float:
    return min(timeit.repeat(fn, number=number, repeat=7)) / number * 1e6


def errors(route: Any, hand: Any, samples: int) -> tuple[float, float, float]:
    """The largest position (m), rotation (rad) and Jacobian entry differences from hand."""
    rng, worst = np.random.default_rng(0), np.zeros(3)
    for q in rng.uniform(*hand.joint_limits.T, (samples, len(hand.joint_limits))):
        t, r = pose_error(inverse(hand.fMe(q)) @ route.fMe(q))
        J = np.abs(route.fJe(q) - hand.fJe(q)).max()
        worst = np.maximum(worst, [np.linalg.norm(t), np.linalg.norm(r), J])
    return tuple(worst)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    args = parser.parse_args()
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(
        "| robot | route | fMe us | fJe us | joint_velocities us | step us | vs hand "
        "| pose m | rotation rad | Jacobian |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    v_e = np.array([0.01, -0.02, 0.03, 0.1, -0.05, 0.02])
    for name, (hand, spec) in ROBOTS.items():
        base = None
        for label, route in routes(hand, spec).items():
            q = hand.q_seed
            times = [
                microseconds(lambda r=route, q=q: r.fMe(q)),
                microseconds(lambda r=route, q=q: r.fJe(q)),
                microseconds(lambda r=route, q=q: r.joint_velocities(q, v_e)),
            ]
            step = sum(times)
            base = base or step
            t, r, J = errors(route, hand, args.samples)
            print(
                f"| {name} | {label} | {times[0]:.1f} | {times[1]:.1f} | {times[2]:.1f} | "
                f"{step:.1f} | {step / base:.2f}x | {t:.1e} | {r:.1e} | {J:.1e} |"
            )


if __name__ == "__main__":
    main()
