"""The Viper 850 model: URDF (pybullet, yourdfpy) against the DH kinematics, Jacobians, IK."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest
import yourdfpy
from scipy.spatial.transform import RigidTransform

from replicate.geometry import (
    Array,
    exp_twist,
    inverse,
    pose,
    pose_error,
    theta_u,
    transform_points,
)
from replicate.robots.base import eJe, twist_transform
from replicate.robots.viper850 import (
    JOINT_LIMITS,
    MANIPULABILITY_MIN,
    URDF_PATH,
    VIPER850,
    fJe,
    fMe,
    inverse_kinematics,
    manipulability,
)

eMc = pose([0.0, 0.0, 0.06], [0.0, 0.0, 0.0])


def random_q(rng: np.random.Generator, n: int, margin: float = 0.0) -> Array:
    """n joint vectors drawn uniformly inside JOINT_LIMITS shrunk by margin (rad)."""
    return rng.uniform(JOINT_LIMITS[:, 0] + margin, JOINT_LIMITS[:, 1] - margin, (n, 6))


def assert_same_pose(aMb: Array, aMb_ref: Array, tol: float) -> None:
    t_err, r_err = pose_error(inverse(aMb_ref) @ aMb)
    assert t_err < tol and r_err < tol, (t_err, r_err)


@pytest.fixture(scope="module")
def bullet() -> Iterator[tuple[int, int, dict[str, int]]]:
    """(client, robot, link index by name) for the URDF loaded in a DIRECT pybullet."""
    client = p.connect(p.DIRECT)
    robot = p.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=client)
    links = {
        p.getJointInfo(robot, j, physicsClientId=client)[12].decode(): j
        for j in range(p.getNumJoints(robot, physicsClientId=client))
    }
    yield client, robot, links
    p.disconnect(client)


def bullet_pose(client: int, robot: int, link: int) -> Array:
    """The pose of the link's URDF frame in the world (state indices 4, 5, not the COM's 0, 1)."""
    state = p.getLinkState(robot, link, computeForwardKinematics=True, physicsClientId=client)
    M = np.eye(4)
    M[:3, :3] = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
    M[:3, 3] = state[4]
    return M


def set_q(client: int, robot: int, q: Array) -> None:
    for j, q_j in enumerate(q):
        p.resetJointState(robot, j, q_j, physicsClientId=client)


def test_pybullet_forward_kinematics(bullet: tuple[int, int, dict[str, int]]) -> None:
    client, robot, links = bullet
    assert [links[f"link{i}"] for i in range(1, 7)] == list(range(6))
    for q in random_q(np.random.default_rng(0), 200):
        set_q(client, robot, q)
        assert_same_pose(bullet_pose(client, robot, links["ee"]), fMe(q), 1e-6)
        assert_same_pose(bullet_pose(client, robot, links["camera"]), fMe(q) @ eMc, 1e-6)


def test_pybullet_limits(bullet: tuple[int, int, dict[str, int]]) -> None:
    client, robot, _ = bullet
    info = [p.getJointInfo(robot, j, physicsClientId=client) for j in range(6)]
    np.testing.assert_allclose([i[8:10] for i in info], JOINT_LIMITS, atol=1e-12)


def primitive_inertia(mass: float, geometry: yourdfpy.Geometry) -> Array:
    """The principal inertia of a solid box or cylinder (axis z) about its centre."""
    if geometry.box is not None:
        x, y, z = np.square(geometry.box.size)
        return mass / 12 * np.array([y + z, x + z, x + y])
    r, h = geometry.cylinder.radius, geometry.cylinder.length
    return mass * np.array([(3 * r**2 + h**2) / 12, (3 * r**2 + h**2) / 12, r**2 / 2])


def test_urdf_masses_and_inertias() -> None:
    robot = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    names = ["base_link", *(f"link{i}" for i in range(1, 7)), "ee", "camera"]
    links = [robot.link_map[name] for name in names]
    masses = [link.inertial.mass for link in links]
    assert 28.0 < sum(masses) < 32.0
    assert all(np.diff(masses) < 0)  # lighter toward the wrist
    for link in links:
        (visual,) = link.visuals
        (collision,) = link.collisions
        np.testing.assert_array_equal(link.inertial.origin, visual.origin)  # at the centre
        np.testing.assert_array_equal(collision.origin, visual.origin)
        I_expected = np.diag(primitive_inertia(link.inertial.mass, visual.geometry))
        np.testing.assert_allclose(link.inertial.inertia, I_expected, rtol=1e-5)


def test_yourdfpy_forward_kinematics() -> None:
    robot = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    assert robot.actuated_joint_names == [f"joint{i}" for i in range(1, 7)]
    for q in random_q(np.random.default_rng(1), 200):
        robot.update_cfg(q)
        assert_same_pose(robot.get_transform("ee", "base_link"), fMe(q), 1e-6)
        assert_same_pose(robot.get_transform("camera", "base_link"), fMe(q) @ eMc, 1e-6)


def test_jacobians_match_finite_differences() -> None:
    h = 1e-5
    for q in random_q(np.random.default_rng(2), 100):
        fMe_q = fMe(q)
        eJe_fd, fJe_fd = np.zeros((6, 6)), np.zeros((6, 6))
        for i in range(6):
            dq = h * np.eye(6)[i]
            fMe_plus, fMe_minus = fMe(q + dq), fMe(q - dq)
            # eJe: body twist from the SE(3) log of e(q) -> e(q +- h); scipy orders (w, v).
            logs = RigidTransform.from_matrix(
                np.stack([inverse(fMe_q) @ fMe_plus, inverse(fMe_q) @ fMe_minus])
            ).as_exp_coords()
            xi = (logs[0] - logs[1]) / (2 * h)
            eJe_fd[:, i] = np.concatenate([xi[3:], xi[:3]])
            # fJe: velocity of e's origin and angular velocity, both in f.
            fJe_fd[:3, i] = (fMe_plus[:3, 3] - fMe_minus[:3, 3]) / (2 * h)
            fJe_fd[3:, i] = theta_u(fMe_plus[:3, :3] @ fMe_minus[:3, :3].T) / (2 * h)
        assert np.linalg.norm(eJe(VIPER850, q) - eJe_fd) < 1e-6 * np.linalg.norm(eJe_fd)
        assert np.linalg.norm(fJe(q) - fJe_fd) < 1e-6 * np.linalg.norm(fJe_fd)


def test_pybullet_jacobian(bullet: tuple[int, int, dict[str, int]]) -> None:
    client, robot, links = bullet
    # calculateJacobian's localPosition is taken in the link's URDF frame here (measured:
    # [0, 0, 0] is e's origin, not the link's centre of mass as pybullet's guide says).
    for q in random_q(np.random.default_rng(3), 50):
        set_q(client, robot, q)
        J_v, J_w = p.calculateJacobian(
            robot,
            links["ee"],
            [0.0] * 3,
            q.tolist(),
            [0.0] * 6,
            [0.0] * 6,
            physicsClientId=client,
        )
        np.testing.assert_allclose(np.vstack([J_v, J_w]), fJe(q), rtol=0, atol=1e-9)


def test_inverse_kinematics_round_trip() -> None:
    rng = np.random.default_rng(4)
    tested = 0
    for q in random_q(rng, 200, margin=0.3):
        if manipulability(q) < 5 * MANIPULABILITY_MIN:
            continue
        q_ik = inverse_kinematics(fMe(q), q + rng.uniform(-0.2, 0.2, 6))
        assert np.all((q_ik >= JOINT_LIMITS[:, 0]) & (q_ik <= JOINT_LIMITS[:, 1]))
        assert_same_pose(fMe(q_ik), fMe(q), 1e-8)
        tested += 1
        if tested == 50:
            break
    assert tested == 50


def test_inverse_kinematics_refuses() -> None:
    q = np.array([0.3, -1.0, 2.0, 0.4, 0.8, 0.1])
    far = fMe(q)
    far[:3, 3] += [2.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics(far, q)
    beyond = q.copy()
    beyond[4] = JOINT_LIMITS[4, 1] + 0.3  # only reachable past joint 5's upper limit
    with pytest.raises(ValueError, match="limit"):
        inverse_kinematics(fMe(beyond), q)
    wrist_flip = q.copy()
    wrist_flip[4] = 1e-4  # q5 = 0: wrist singularity
    with pytest.raises(ValueError, match="singularity"):
        inverse_kinematics(fMe(wrist_flip), wrist_flip)


def test_twist_transform_moves_points_rigidly() -> None:
    rng = np.random.default_rng(5)
    dt = 1e-5
    for _ in range(20):
        aMb = pose(rng.normal(size=3), rng.normal(size=3))
        v_b = rng.normal(size=6)  # twist of the body, in b
        P_b = rng.normal(size=(5, 3))  # points fixed to the body
        # Central difference of the points under aMb(t) = aMb exp(v_b t) ...
        P_a = transform_points(aMb, P_b)
        dP_a = (
            transform_points(aMb @ exp_twist(v_b, dt), P_b)
            - transform_points(aMb @ exp_twist(v_b, -dt), P_b)
        ) / (2 * dt)
        # ... against the rigid velocity field of v_a = aVb v_b: dP/dt = v + w x P (in a).
        v_a = twist_transform(aMb) @ v_b
        np.testing.assert_allclose(dP_a, v_a[:3] + np.cross(v_a[3:], P_a), atol=1e-8)
