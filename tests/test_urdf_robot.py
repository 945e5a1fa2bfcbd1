"""A robot from its URDF alone (replicate.robots.urdf): the same poses and Jacobians as the
hand-written Viper 850 and Panda on random configurations, its Jacobian against finite
differences, a small arm of the test's own (a prismatic joint among revolute ones) against
an independent composition of its joint transforms (scipy) and against pybullet, its inverse
kinematics and velocity resolution, the arms of pybullet's data package, and bad files and
specs refused in one line."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from replicate.config import ExperimentError, Table
from replicate.geometry import Array, inverse, pose_error, theta_u
from replicate.robots.base import Robot, eJe
from replicate.robots.panda import PANDA
from replicate.robots.spec import UrdfRobotSpec, read_spec
from replicate.robots.urdf import SIGMA_DAMPED, UrdfRobot
from replicate.robots.viper850 import VIPER850

VIPER_SPEC = UrdfRobotSpec("viper850.urdf", "base_link", "ee")
PANDA_SPEC = UrdfRobotSpec("franka_panda/panda.urdf", "panda_link0", "panda_link8")

# The small arm: (name, type, parent, child, xyz, rpy, axis, lower, upper); links l0..l7,
# a fixed joint inside the chain, the tool "tool" fixed to l6 and a side branch "sensor".
JOINTS = [
    ("j1", "revolute", "l0", "l1", (0, 0, 0.2), (0, 0, 0), (0, 0, 1), -2.5, 2.5),
    ("j2", "revolute", "l1", "l2", (0, 0.05, 0.15), (0.1, 0, 0), (0, 1, 0), -1.5, 1.5),
    ("j3", "revolute", "l2", "l3", (0.3, 0, 0), (0, 0.2, -0.3), (0, 1, 1), -2.0, 2.0),
    ("j4", "prismatic", "l3", "l4", (0.1, 0, 0), (0, 0, 0), (1, 0, 0), 0.0, 0.2),
    ("fix", "fixed", "l4", "l5", (0.02, 0, 0.01), (0, 0, 1.5708), (1, 0, 0), 0, 0),
    ("j5", "revolute", "l5", "l6", (0.15, 0, 0), (1.5708, 0, 0), (0, 0, 1), -2.0, 2.0),
    ("j6", "continuous", "l6", "l7", (0, 0, 0.08), (-1.5707, 0.3, 0), (1, 0, 0), 0, 0),
    ("tool_joint", "fixed", "l7", "tool", (0, 0, 0.05), (0, 0, 0.4), (1, 0, 0), 0, 0),
    ("sensor_joint", "fixed", "l2", "sensor", (0, 0.1, 0), (0, 0, 0), (1, 0, 0), 0, 0),
]
INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)


def _joint_xml(joint: tuple) -> str:
    name, kind, parent, child, xyz, rpy, axis, lower, upper = joint
    limit = f'<limit lower="{lower}" upper="{upper}" effort="10" velocity="1.5"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
        f'<axis xyz="{" ".join(map(str, axis))}"/>{limit if kind != "fixed" else ""}</joint>'
    )


def write_urdf(path: Path, joints: list[tuple] = JOINTS) -> Path:
    links = sorted({name for j in joints for name in j[2:4]})
    body = "".join(f'<link name="{link}">{INERTIAL}</link>' for link in links)
    path.write_text(f'<robot name="small">{body}{"".join(_joint_xml(j) for j in joints)}</robot>')
    return path


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> UrdfRobot:
    path = write_urdf(tmp_path_factory.mktemp("urdf") / "small.urdf")
    return UrdfRobot.load(UrdfRobotSpec(str(path), "l0", "tool"))


def random_q(limits: Array, rng: np.random.Generator, n: int, margin: float = 0.0) -> Array:
    """n configurations drawn uniformly inside the limits, each range shrunk by the fraction
    ``margin`` at either end."""
    lower, upper = limits.T
    inset = margin * (upper - lower)
    return rng.uniform(lower + inset, upper - inset, (n, len(limits)))


def pose_errors(aMb: Array, aMb_ref: Array) -> tuple[float, float]:
    t, r = pose_error(inverse(aMb_ref) @ aMb)
    return float(np.linalg.norm(t)), float(np.linalg.norm(r))


@pytest.mark.parametrize(
    ("spec", "hand"), [(VIPER_SPEC, VIPER850), (PANDA_SPEC, PANDA)], ids=["viper850", "panda"]
)
def test_equals_the_hand_written(spec: UrdfRobotSpec, hand: Robot) -> None:
    """On 1,000 random configurations within the limits: poses to 1e-9 m and 1e-9 rad, the
    Jacobians to 1e-9 (the Panda's URDF rounds pi/2 to 1.57079632679, 5e-12 rad per joint),
    the velocity resolution to 1e-9 of the joint rates (the Viper's where the URDF route
    is undamped, s_min > SIGMA_DAMPED: its hand-written inverse is never damped); the same
    joints, pybullet indices and flange link, and the hand-written limits (the Panda's: the
    URDF's soft limits)."""
    robot = UrdfRobot.load(spec)
    assert robot.joint_names == hand.joint_names
    assert robot.joint_indices == hand.joint_indices and robot.ee_link == hand.ee_link
    np.testing.assert_allclose(robot.joint_limits, hand.joint_limits, atol=1e-8)
    rng = np.random.default_rng(20)
    for q in random_q(hand.joint_limits, rng, 1000):
        t_err, r_err = pose_errors(robot.fMe(q), hand.fMe(q))
        assert t_err < 1e-9 and r_err < 1e-9, (q, t_err, r_err)
        assert np.abs(robot.fJe(q) - hand.fJe(q)).max() < 1e-9, q
        v_e = rng.normal(size=6)
        if hand is VIPER850 and np.linalg.svd(eJe(hand, q), compute_uv=False)[-1] <= SIGMA_DAMPED:
            continue
        dq, dq_hand = robot.joint_velocities(q, v_e), hand.joint_velocities(q, v_e)
        assert np.abs(dq - dq_hand).max() < 1e-9 * max(1.0, np.abs(dq_hand).max()), q


def finite_difference_jacobian(robot: UrdfRobot, q: Array, h: float = 1e-6) -> Array:
    """fJe by central differences of fMe: ``dp/dq_i`` and ``theta_u(R(q+h) R(q-h)^T) / 2h``."""
    columns = []
    for i in range(len(q)):
        step = np.zeros(len(q))
        step[i] = h
        plus, minus = robot.fMe(q + step), robot.fMe(q - step)
        w = theta_u(plus[:3, :3] @ minus[:3, :3].T) / (2 * h)
        columns.append(np.concatenate([(plus[:3, 3] - minus[:3, 3]) / (2 * h), w]))
    return np.array(columns).T


@pytest.mark.parametrize("spec", [VIPER_SPEC, PANDA_SPEC, None], ids=["viper850", "panda", "small"])
def test_jacobian_against_finite_differences(spec: UrdfRobotSpec | None, small: UrdfRobot) -> None:
    """Central differences, h = 1e-6: truncation h^2 |d3 fMe| ~ 1e-12, round-off
    1e-16 / h ~ 1e-10; 1e-8 leaves a hundredfold room (the prismatic column included)."""
    robot = small if spec is None else UrdfRobot.load(spec)
    for q in random_q(robot.joint_limits, np.random.default_rng(21), 50, margin=1e-4):
        assert np.abs(robot.fJe(q) - finite_difference_jacobian(robot, q)).max() < 1e-8


def composed(q: Array) -> dict[str, Array]:
    """The small arm's links in l0 by scipy's own rotations: each joint's origin (extrinsic
    x-y-z roll, pitch, yaw), then its motion (a rotation vector about the unit axis, or a
    translation along it); the fixed and continuous ones as JOINTS says."""
    frames, values = {"l0": np.eye(4)}, iter(q)
    for _, kind, parent, child, xyz, rpy, axis, *_ in JOINTS:
        origin = np.eye(4)
        origin[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
        origin[:3, 3] = xyz
        motion, unit = np.eye(4), np.array(axis) / np.linalg.norm(axis)
        if kind in ("revolute", "continuous"):
            motion[:3, :3] = Rotation.from_rotvec(unit * next(values)).as_matrix()
        elif kind == "prismatic":
            motion[:3, 3] = unit * next(values)
        frames[child] = frames[parent] @ origin @ motion
    return frames


def bullet_link_pose(client: int, body: int, link: int) -> Array:
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    M = np.eye(4)
    M[:3, :3] = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
    M[:3, 3] = state[4]
    return M


def test_small_arm_forward_kinematics(small: UrdfRobot) -> None:
    """Its joints, limits (the soft ones absent, the continuous joint +-2 pi), velocity
    limits; fMe equal to the independent composition to 1e-12, and pybullet, moved through
    the robot's joint indices, puts its tool link (ee_link) there too (to pybullet's 1e-6)."""
    assert small.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    np.testing.assert_array_equal(small.joint_limits[3], [0.0, 0.2])
    np.testing.assert_array_equal(small.joint_limits[5], [-2 * np.pi, 2 * np.pi])
    np.testing.assert_array_equal(small.velocity_limits, np.full(6, 1.5))
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(small.urdf_path), useFixedBase=True, physicsClientId=client)
    for q in random_q(small.joint_limits, np.random.default_rng(22), 200):
        t_err, r_err = pose_errors(small.fMe(q), composed(q)["tool"])
        assert t_err < 1e-12 and r_err < 1e-12, (t_err, r_err)
        for j, q_j in zip(small.joint_indices, q, strict=True):
            p.resetJointState(body, j, q_j, physicsClientId=client)
        t_err, r_err = pose_errors(bullet_link_pose(client, body, small.ee_link), small.fMe(q))
        assert t_err < 1e-6 and r_err < 1e-6, (t_err, r_err)
    p.disconnect(client)


def test_small_arm_inverse_kinematics(small: UrdfRobot) -> None:
    """fMe(q) reached again from a seed 0.2 rad (0.02 m) away, to the IK's 1e-9."""
    rng = np.random.default_rng(23)
    solved = 0
    for q in random_q(small.joint_limits, rng, 40, margin=0.1):
        if small.manipulability(q) < 10 * small.manipulability_min:
            continue
        seed = q + rng.uniform(-0.2, 0.2, 6) * np.where(small.chain.prismatic, 0.1, 1.0)
        q_ik = small.inverse_kinematics(small.fMe(q), seed)
        t_err, r_err = pose_errors(small.fMe(q_ik), small.fMe(q))
        assert t_err < 1e-9 and r_err < 1e-9
        solved += 1
    assert solved >= 20


def test_joint_velocities_achieve_the_twist(small: UrdfRobot) -> None:
    """``eJe dq = v_e`` to 1e-9 wherever the resolution is undamped (s_min > SIGMA_DAMPED)."""
    rng = np.random.default_rng(24)
    checked = 0
    for q in random_q(small.joint_limits, rng, 200):
        J = eJe(small, q)
        if np.linalg.svd(J, compute_uv=False)[-1] <= SIGMA_DAMPED:
            continue
        v_e = rng.normal(size=6)
        assert np.abs(J @ small.joint_velocities(q, v_e) - v_e).max() < 1e-9
        checked += 1
    assert checked > 50


@pytest.mark.parametrize(
    ("urdf", "base", "tool", "n"),
    [
        ("kuka_iiwa/model.urdf", "lbr_iiwa_link_0", "lbr_iiwa_link_7", 7),
        ("xarm/xarm6_robot.urdf", "link_base", "link6", 6),
    ],
)
def test_pybullet_data_arms(urdf: str, base: str, tool: str, n: int) -> None:
    """The iiwa and the xArm6 load; pybullet moved through the robot's indices puts the
    tool where fMe does; with n = 7 the null space leaves e still: ``eJe dq = v_e``."""
    robot = UrdfRobot.load(UrdfRobotSpec(urdf, base, tool))
    assert len(robot.joint_names) == n and np.all(robot.velocity_limits > 0)
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=client)
    rng = np.random.default_rng(25)
    for q in random_q(robot.joint_limits, rng, 100):
        for j, q_j in zip(robot.joint_indices, q, strict=True):
            p.resetJointState(body, j, q_j, physicsClientId=client)
        t_err, r_err = pose_errors(bullet_link_pose(client, body, robot.ee_link), robot.fMe(q))
        assert t_err < 1e-6 and r_err < 1e-6
        J, v_e = eJe(robot, q), rng.normal(size=6)
        if np.linalg.svd(J, compute_uv=False)[-1] > SIGMA_DAMPED:
            assert np.abs(J @ robot.joint_velocities(q, v_e) - v_e).max() < 1e-9
    p.disconnect(client)


def test_read_spec() -> None:
    table = {"urdf": "viper850.urdf", "base_link": "base_link", "tool_link": "ee"}
    spec = read_spec(Table({**table, "joints": ["joint1", "joint2"]}, "arm.robot"))
    assert spec == UrdfRobotSpec("viper850.urdf", "base_link", "ee", ("joint1", "joint2"))
    assert read_spec(Table(table, "arm.robot")).joints is None
    for bad, message in [
        ({**table, "joint": ["joint1"]}, "unknown key 'joint'"),
        ({**table, "joints": "joint1"}, "arm.robot.joints: expected list"),
        ({**table, "joints": [1]}, "arm.robot.joints: expected a list of 1 to"),
        ({**table, "q_seed": [1.0, float("nan")]}, "arm.robot.q_seed: expected finite"),
        ({"urdf": "viper850.urdf", "base_link": "base_link"}, "missing key 'tool_link'"),
    ]:
        with pytest.raises(ExperimentError, match=message):
            read_spec(Table(bad, "arm.robot"))


def test_joints_chosen_and_held() -> None:
    """``joints`` names q's joints; the chain's others stay at 0."""
    robot = UrdfRobot.load(replace(VIPER_SPEC, joints=("joint2", "joint3", "joint5")))
    assert robot.joint_indices == (1, 2, 4) and robot.jacobian(robot.frames(np.zeros(3))).shape == (
        6,
        3,
    )
    q = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(robot.fMe(q), VIPER850.fMe([0, 0.3, -0.2, 0, 0.5, 0]), atol=1e-12)


def refusal(tmp_path: Path, spec: UrdfRobotSpec) -> str:
    with pytest.raises(ExperimentError) as caught:
        UrdfRobot.load(spec)
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_bad_urdf_refused(tmp_path: Path) -> None:
    """One line naming the problem: a missing file, an unknown link, no chain between the
    links, no movable joint, a bad joint list, invalid XML, a joint without limits."""
    path = str(write_urdf(tmp_path / "small.urdf"))
    assert "no such file" in refusal(tmp_path, UrdfRobotSpec("nowhere.urdf", "l0", "tool"))
    assert "no link 'hand'" in refusal(tmp_path, UrdfRobotSpec(path, "l0", "hand"))
    assert "no chain from 'tool' down to 'l0'" in refusal(
        tmp_path, UrdfRobotSpec(path, "tool", "l0")
    )
    assert "no chain from 'sensor'" in refusal(tmp_path, UrdfRobotSpec(path, "sensor", "tool"))
    assert "no movable joint between 'l7'" in refusal(tmp_path, UrdfRobotSpec(path, "l7", "tool"))
    assert "no movable joint" in refusal(tmp_path, UrdfRobotSpec(path, "l0", "l0"))
    assert "'fix' is not a movable joint" in refusal(
        tmp_path, UrdfRobotSpec(path, "l0", "tool", ("j1", "fix"))
    )
    for order in [("j2", "j1"), ("j1", "j1")]:
        assert "once each, in their order" in refusal(
            tmp_path, UrdfRobotSpec(path, "l0", "tool", order)
        )
    assert "q_seed: expected 6 numbers" in refusal(
        tmp_path, UrdfRobotSpec(path, "l0", "tool", q_seed=np.zeros(5))
    )
    (tmp_path / "bad.urdf").write_text("<robot><link name='a'/>")
    assert "not valid XML" in refusal(tmp_path, UrdfRobotSpec(str(tmp_path / "bad.urdf"), "a", "a"))
    text = Path(path).read_text()
    (tmp_path / "nolimit.urdf").write_text(
        text.replace('<limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/>', "")
    )
    assert "joint 'j1': a revolute joint needs a <limit>" in refusal(
        tmp_path, UrdfRobotSpec(str(tmp_path / "nolimit.urdf"), "l0", "tool")
    )
    (tmp_path / "nan.urdf").write_text(text.replace('xyz="0 0 0.2"', 'xyz="0 0 nan"'))
    assert "must be finite" in refusal(
        tmp_path, UrdfRobotSpec(str(tmp_path / "nan.urdf"), "l0", "tool")
    )


def test_only_the_chain_needs_limits(tmp_path: Path) -> None:
    """A joint off the chain without limits (a wheel) is no concern of the robot's; a chain
    joint of a type it cannot move is refused."""
    text = write_urdf(tmp_path / "small.urdf").read_text()
    wheel = (
        '<link name="wheel"/><joint name="wheel_joint" type="continuous">'
        '<parent link="l0"/><child link="wheel"/></joint></robot>'
    )
    (tmp_path / "wheel.urdf").write_text(text.replace("</robot>", wheel))
    robot = UrdfRobot.load(UrdfRobotSpec(str(tmp_path / "wheel.urdf"), "l0", "tool"))
    assert "wheel_joint" not in robot.joint_names and len(robot.joint_names) == 6
    (tmp_path / "planar.urdf").write_text(
        text.replace('name="j2" type="revolute"', 'name="j2" type="planar"')
    )
    assert "joint 'j2' is planar" in refusal(
        tmp_path, UrdfRobotSpec(str(tmp_path / "planar.urdf"), "l0", "tool")
    )
