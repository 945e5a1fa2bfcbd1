"""The Franka Emika Panda: Franka's DH model against the URDF (pybullet, yourdfpy), the
Jacobian, inverse kinematics, the redundancy resolution, and the five robot experiments."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import yourdfpy
from scipy.spatial.transform import RigidTransform

from replicate.analysis.load import read_messages
from replicate.experiments import EXPERIMENTS_DIR, Experiment, load
from replicate.geometry import Array, inverse, pose, pose_error, theta_u, transform_points
from replicate.rendering import DISC_CENTRES_O, DISC_RADIUS, load_target, renderer_for
from replicate.robots import ROBOTS
from replicate.robots.base import eJe
from replicate.robots.panda import (
    ACTIVATION,
    DAMPING_MAX,
    EE_LINK,
    JOINT_LIMITS,
    JOINT_NAMES,
    MANIPULABILITY_MIN,
    PANDA,
    SIGMA_DAMPED,
    URDF_PATH,
    _frames,
    fJe,
    fMe,
    inverse_kinematics,
    joint_limit_gradient,
    joint_velocities,
    manipulability,
)
from replicate.runner import run
from replicate.servo import RunSummary

PANDA_EXPERIMENTS = [f"B{n}" for n in range(1, 6)]
HAND = pose([0.0, 0.0, 0.0], [0.0, 0.0, -np.pi / 4])  # flange to panda_hand (URDF)
RIM_O = DISC_RADIUS * np.array(  # points on a disc's rim, about its centre (target frame)
    [[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0.0, 2 * np.pi, 16, endpoint=False)]
)
SINGULAR_Q = np.array([0.3, 0.0, -np.pi / 2, -2.0, 0.0, 1.8, 0.4])  # q2 = 0, q3 = -pi/2, q5 = 0


def experiment(name: str) -> Experiment:
    return load(EXPERIMENTS_DIR / "panda" / f"{name}.toml")


def random_q(rng: np.random.Generator, n: int, margin: float = 0.0) -> Array:
    """n joint vectors drawn uniformly inside JOINT_LIMITS shrunk by margin (rad)."""
    return rng.uniform(JOINT_LIMITS[:, 0] + margin, JOINT_LIMITS[:, 1] - margin, (n, 7))


def smallest_singular_value(q: Array) -> float:
    return float(np.linalg.svd(eJe(PANDA, q), compute_uv=False)[-1])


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
    for j, q_j in zip(PANDA.joint_indices, q, strict=True):
        p.resetJointState(robot, j, q_j, physicsClientId=client)


def test_registered() -> None:
    assert ROBOTS["panda"] is PANDA


def test_pybullet_joints_and_limits(bullet: tuple[int, int, dict[str, int]]) -> None:
    """The seven revolute joints of q at PANDA.joint_indices, the flange at EE_LINK, and
    Franka's documented limits inside the URDF's (which pybullet enforces)."""
    client, robot, links = bullet
    info = [p.getJointInfo(robot, j, physicsClientId=client) for j in PANDA.joint_indices]
    assert tuple(i[1].decode() for i in info) == JOINT_NAMES
    assert all(i[2] == p.JOINT_REVOLUTE for i in info)
    assert links["panda_link8"] == EE_LINK
    urdf_limits = np.array([i[8:10] for i in info])
    assert np.all(urdf_limits[:, 0] < JOINT_LIMITS[:, 0])
    assert np.all(JOINT_LIMITS[:, 1] < urdf_limits[:, 1])


def test_pybullet_forward_kinematics(bullet: tuple[int, int, dict[str, int]]) -> None:
    """Every DH frame 1..7 is the URDF's panda_link1..7, the flange panda_link8."""
    client, robot, links = bullet
    for q in random_q(np.random.default_rng(0), 200):
        set_q(client, robot, q)
        frames = _frames(q)
        for i in range(1, 9):
            assert_same_pose(
                bullet_pose(client, robot, links[f"panda_link{i}"]), frames[i - 1], 1e-6
            )
        assert_same_pose(bullet_pose(client, robot, links["panda_hand"]), fMe(q) @ HAND, 1e-6)


def test_yourdfpy_forward_kinematics() -> None:
    robot = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    assert robot.actuated_joint_names == [*JOINT_NAMES, "panda_finger_joint1"]
    soft = [
        (joint.safety_controller.soft_lower_limit, joint.safety_controller.soft_upper_limit)
        for joint in (robot.joint_map[name] for name in JOINT_NAMES)
    ]
    np.testing.assert_array_equal(soft, JOINT_LIMITS)  # Franka's limits, as the URDF's soft ones
    for q in random_q(np.random.default_rng(1), 200):
        robot.update_cfg([*q, 0.0])
        assert_same_pose(robot.get_transform("panda_link8", "panda_link0"), fMe(q), 1e-9)
        assert_same_pose(robot.get_transform("panda_hand", "panda_link0"), fMe(q) @ HAND, 1e-9)


def test_jacobians_match_finite_differences() -> None:
    h = 1e-5
    for q in random_q(np.random.default_rng(2), 100):
        fMe_q = fMe(q)
        eJe_fd, fJe_fd = np.zeros((6, 7)), np.zeros((6, 7))
        for i in range(7):
            dq = h * np.eye(7)[i]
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
        assert np.linalg.norm(eJe(PANDA, q) - eJe_fd) < 1e-6 * np.linalg.norm(eJe_fd)
        assert np.linalg.norm(fJe(q) - fJe_fd) < 1e-6 * np.linalg.norm(fJe_fd)


def test_pybullet_jacobian(bullet: tuple[int, int, dict[str, int]]) -> None:
    """pybullet's Jacobian of the flange origin, over its nine movable joints (the two
    fingers last, at 0: their columns are zero)."""
    client, robot, _ = bullet
    for q in random_q(np.random.default_rng(3), 50):
        set_q(client, robot, q)
        J_v, J_w = p.calculateJacobian(
            robot, EE_LINK, [0.0] * 3, [*q, 0.0, 0.0], [0.0] * 9, [0.0] * 9,
            physicsClientId=client,
        )  # fmt: skip
        J = np.vstack([J_v, J_w])
        np.testing.assert_allclose(J[:, :7], fJe(q), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(J[:, 7:], 0.0)


def test_manipulability_is_yoshikawas_measure() -> None:
    """sqrt(det(J J^T)), the product of the six singular values of the 6 x 7 Jacobian, the
    same in f and in e (a rotation of the rows), and 0 at a singular configuration."""
    for q in random_q(np.random.default_rng(4), 50):
        J = fJe(q)
        w = manipulability(q)
        assert w == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)
        assert w == pytest.approx(np.prod(np.linalg.svd(J, compute_uv=False)), rel=1e-9)
        assert w == pytest.approx(np.prod(np.linalg.svd(eJe(PANDA, q), compute_uv=False)), rel=1e-9)
    assert manipulability(SINGULAR_Q) < 1e-8
    assert np.linalg.matrix_rank(fJe(SINGULAR_Q), tol=1e-8) == 5


def test_inverse_kinematics_round_trip() -> None:
    """From a seed near q, a solution inside the limits with the same pose, and near the seed
    (the self-motion stays the seed's: no larger a change than the seed's offset allows)."""
    rng = np.random.default_rng(5)
    tested = 0
    for q in random_q(rng, 200, margin=0.3):
        if manipulability(q) < 5 * MANIPULABILITY_MIN:
            continue
        seed = q + rng.uniform(-0.2, 0.2, 7)
        q_ik = inverse_kinematics(fMe(q), seed)
        assert np.all((q_ik >= JOINT_LIMITS[:, 0]) & (q_ik <= JOINT_LIMITS[:, 1]))
        assert_same_pose(fMe(q_ik), fMe(q), 1e-8)
        assert np.linalg.norm(q_ik - seed) < 2 * np.linalg.norm(q - seed)
        tested += 1
        if tested == 50:
            break
    assert tested == 50


def test_inverse_kinematics_keeps_the_seeds_self_motion() -> None:
    """Two seeds on either side of the elbow's self-motion give two solutions of one pose."""
    q = PANDA.q_seed
    elbow = np.linalg.svd(fJe(q))[2][6]  # the self-motion direction at q
    left = inverse_kinematics(fMe(q), q + 0.3 * elbow)
    right = inverse_kinematics(fMe(q), q - 0.3 * elbow)
    assert_same_pose(fMe(left), fMe(q), 1e-8)
    assert_same_pose(fMe(right), fMe(q), 1e-8)
    assert np.linalg.norm(left - right) > 0.3


def test_inverse_kinematics_refuses() -> None:
    q = PANDA.q_seed
    far = fMe(q)
    far[:3, 3] += [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="out of reach"):
        inverse_kinematics(far, q)
    with pytest.raises(ValueError, match="singularity"):
        inverse_kinematics(fMe(SINGULAR_Q), SINGULAR_Q)


def test_joint_velocities_reproduce_the_twist() -> None:
    """Away from singularities (no damping) ``eJe dq/dt = v_e`` to round-off, and the task
    part is the Moore-Penrose solution ``eJe^+ v_e``."""
    rng = np.random.default_rng(6)
    tested = 0
    for q in random_q(rng, 200, margin=0.1):
        if smallest_singular_value(q) < SIGMA_DAMPED:
            continue
        v_e = rng.normal(size=6)
        dq = joint_velocities(q, v_e)
        J = eJe(PANDA, q)
        np.testing.assert_allclose(J @ dq, v_e, rtol=0, atol=1e-10 * np.linalg.norm(v_e))
        task = dq - joint_velocities(q, np.zeros(6))
        np.testing.assert_allclose(task, np.linalg.pinv(J) @ v_e, rtol=0, atol=1e-10)
        tested += 1
    assert tested > 100


def near_limits(rng: np.random.Generator, n: int) -> Array:
    """n joint vectors with one to three joints inside the activation zone of a limit."""
    lower, upper = JOINT_LIMITS.T
    span = upper - lower
    q = random_q(rng, n, margin=0.0)
    for q_k in q:
        joints = rng.choice(7, size=rng.integers(1, 4), replace=False)
        depth = rng.uniform(0.01, ACTIVATION, joints.size) * span[joints]
        q_k[joints] = np.where(
            rng.random(joints.size) < 0.5, lower[joints] + depth, upper[joints] - depth
        )
    return q


def test_null_space_term_moves_the_joints_not_e() -> None:
    """With ``v_e = 0`` a joint within the activation zone of a limit still moves, down the
    joint-limit cost, and e does not (``eJe dq/dt = 0``); between the zones nothing moves."""
    for q in near_limits(np.random.default_rng(7), 100):
        dq = joint_velocities(q, np.zeros(6))
        assert np.linalg.norm(dq) > 0
        np.testing.assert_allclose(eJe(PANDA, q) @ dq, 0.0, rtol=0, atol=1e-14)
        assert joint_limit_gradient(q) @ dq <= 0
    lower, upper = JOINT_LIMITS.T
    inside = random_q(np.random.default_rng(8), 100, margin=0.0)
    inside = lower + ACTIVATION * (upper - lower) + (1 - 2 * ACTIVATION) * (inside - lower)
    for q in inside:
        np.testing.assert_array_equal(joint_velocities(q, np.zeros(6)), 0.0)


def test_null_space_motion_draws_a_joint_back_from_its_limit() -> None:
    """From joint 1 a degree from its upper limit, 5 s of null-space motion alone take it
    more than 10 degrees from it, e staying put (to the Euler steps' second order)."""
    q = np.array([2.88, -0.5, 0.3, -2.0, 0.3, 1.8, 0.4])
    fMe_0, dt = fMe(q), 1e-3
    for _ in range(5000):
        q = q + joint_velocities(q, np.zeros(6)) * dt
    assert JOINT_LIMITS[0, 1] - q[0] > np.radians(10)
    assert_same_pose(fMe(q), fMe_0, 1e-5)


def test_damping_bounds_the_joint_rates_near_a_singularity() -> None:
    """Towards a singular configuration the damped pseudo-inverse keeps
    ``|dq/dt| <= |v_e| / SIGMA_DAMPED`` (plus the null-space term), and
    ``|v_e| / (2 DAMPING_MAX)`` at it, where the plain inverse's grow without bound."""
    rng = np.random.default_rng(8)
    direction = rng.normal(size=7)
    for t in (0.0, 1e-4, 1e-3, 1e-2, 3e-2, 0.1):
        q = SINGULAR_Q + t * direction
        bound = 1 / (2 * DAMPING_MAX) if t == 0 else 1 / SIGMA_DAMPED
        null = joint_velocities(q, np.zeros(6))
        for v_e in rng.normal(size=(20, 6)):
            task = joint_velocities(q, v_e) - null
            assert np.linalg.norm(task) <= bound * np.linalg.norm(v_e) * (1 + 1e-9)
    assert smallest_singular_value(SINGULAR_Q + 1e-4 * direction) < 1e-3  # undamped: 1000 x


def obj_vertices(path: Path) -> Array:
    """The vertices (n, 3) of an OBJ mesh."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, dtype=float)


@pytest.mark.parametrize("name", PANDA_EXPERIMENTS)
def test_hand_and_fingers_are_behind_the_camera(name: str) -> None:
    """Every vertex of the hand's and the fingers' visual meshes, fingers closed or open, lies
    behind the mounted camera's image plane (z_c < 0): no camera model sees them."""
    robot = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    cMe = inverse(experiment(name).platform_config.true_eMc.M)
    for opening in (0.0, 0.04):
        robot.update_cfg([*PANDA.q_seed, opening])
        for link in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
            eMl = robot.get_transform(link, "panda_link8")
            for visual in robot.link_map[link].visuals:
                mesh = URDF_PATH.parent / visual.geometry.mesh.filename.removeprefix("package://")
                lMv = np.eye(4) if visual.origin is None else visual.origin
                P_c = transform_points(cMe @ eMl @ lMv, obj_vertices(mesh))
                assert P_c[:, 2].max() < -0.005, (link, P_c[:, 2].max())


@pytest.mark.parametrize("name", PANDA_EXPERIMENTS)
def test_the_arm_hides_no_disc(name: str) -> None:
    """In the initial and the desired image, the pixels the arm changes (the image with the
    arm against the image without it) are all more than three disc radii from every disc."""
    exp = experiment(name)
    config = exp.platform_config
    fMcd = config.fMo.M @ inverse(exp.cdMo.M)
    q0 = PANDA.inverse_kinematics(fMcd @ exp.cdMc.M @ inverse(config.true_eMc.M), config.q_seed)
    qd = PANDA.inverse_kinematics(fMcd @ inverse(config.true_eMc.M), q0)
    renderer = renderer_for(exp.camera, 1)
    client = p.connect(p.DIRECT)
    try:
        robot = p.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=client)
        load_target(client, config.fMo.M)
        for q in (q0, qd):
            set_q(client, robot, q)
            fMc = fMe(q) @ config.true_eMc.M
            with_arm = renderer.render(client, fMc)
            p.resetBasePositionAndOrientation(
                robot, [0.0, 0.0, -100.0], [0.0, 0.0, 0.0, 1.0], physicsClientId=client
            )
            without = renderer.render(client, fMc)
            p.resetBasePositionAndOrientation(
                robot, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], physicsClientId=client
            )
            arm_v, arm_u = np.nonzero(np.abs(with_arm.astype(int) - without) > 2)
            cMo = inverse(fMc) @ config.fMo.M
            discs = exp.camera.project(transform_points(cMo, DISC_CENTRES_O))
            for centre_o, (u, v) in zip(DISC_CENTRES_O, discs, strict=True):
                rim = exp.camera.project(transform_points(cMo, centre_o + RIM_O))
                radius_px = np.hypot(*(rim - (u, v)).T).max()
                distance = np.hypot(arm_u - u, arm_v - v)
                assert distance.size == 0 or distance.min() > 3 * radius_px, (u, v)
    finally:
        p.disconnect(client)


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory: pytest.TempPathFactory):
    """A Panda experiment, run once when first asked for: (summary, log)."""
    out = tmp_path_factory.mktemp("panda")
    cache: dict[str, tuple[RunSummary, Path]] = {}

    def get(name: str) -> tuple[RunSummary, Path]:
        if name not in cache:
            log = out / f"{name}.mcap"
            cache[name] = (run(experiment(name), "sp", log), log)
        return cache[name]

    return get


@pytest.mark.parametrize(
    "name",
    # in the slow set (pytest -m slow, about 50 s): CI's 8 minutes hold the Viper's five
    # runs, and the Panda's kinematics, limits, mounting and views are tested here in CI
    [pytest.param(name, marks=pytest.mark.slow) for name in PANDA_EXPERIMENTS],
)
def test_panda_experiment_converges(panda_run, name: str) -> None:
    """Within 1 mm and 0.1 deg, hand-eye error included, every joint outside the activation
    zones of its limits (the minimum-norm solution alone moved the arm)."""
    summary, log = panda_run(name)
    q = np.array([m["q"] for m in read_messages(log, "/joints")])
    lower, upper = JOINT_LIMITS.T
    margin = np.minimum(q - lower, upper - q) / (upper - lower)
    print(
        f"{name} panda: {summary.status}, {summary.steps} steps, "
        f"{summary.final_translation_m * 1e3:.4f} mm, {summary.final_rotation_deg:.4f} deg, "
        f"max |v| {summary.max_v:.4g} m/s, max |w| {summary.max_w:.4g} rad/s, "
        f"max cond(L_v) {summary.max_cond_Lv:.4g}, "
        f"closest to a limit {np.degrees(np.minimum(q - lower, upper - q)).min():.1f} deg"
    )
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
    assert margin.min() > ACTIVATION
