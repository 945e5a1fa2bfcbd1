"""The Franka Emika Panda: Franka's limits in the URDF, the manipulability, inverse
kinematics, the redundancy resolution, and the five robot experiments (its DH model and
Jacobian against the URDF and finite differences: tests/test_kinematics.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import yourdfpy
from test_kinematics import assert_same_pose, random_q, set_q

from replicate.analysis.load import read_messages
from replicate.experiments import Experiment, resolve
from replicate.geometry import Array, inverse, transform_points
from replicate.rendering import DISC_CENTRES_O, DISC_RADIUS, load_target, renderer_for
from replicate.robots import ROBOTS
from replicate.robots.base import eJe
from replicate.robots.panda import (
    ACTIVATION,
    DAMPING_MAX,
    JOINT_LIMITS,
    JOINT_NAMES,
    MANIPULABILITY_MIN,
    PANDA,
    SIGMA_DAMPED,
    URDF_PATH,
    fJe,
    fMe,
    joint_limit_gradient,
    joint_velocities,
    manipulability,
)
from replicate.runner import run
from replicate.servo import RunSummary

PANDA_EXPERIMENTS = [f"B{n}" for n in range(1, 6)]
RIM_O = DISC_RADIUS * np.array(  # points on a disc's rim, about its centre (target frame)
    [[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0.0, 2 * np.pi, 16, endpoint=False)]
)
SINGULAR_Q = np.array([0.3, 0.0, -np.pi / 2, -2.0, 0.0, 1.8, 0.4])  # q2 = 0, q3 = -pi/2, q5 = 0


def experiment(name: str) -> Experiment:
    """A robot experiment on the Panda's cell (experiments/cells/panda.toml)."""
    return resolve(name, cell="panda")


def smallest_singular_value(q: Array) -> float:
    return float(np.linalg.svd(eJe(PANDA, q), compute_uv=False)[-1])


def test_registered() -> None:
    assert ROBOTS["panda"] is PANDA


def test_urdf_soft_limits_are_frankas() -> None:
    """Franka's documented limits are the URDF's soft ones, inside its hard ones."""
    robot = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    joints = [robot.joint_map[name] for name in JOINT_NAMES]
    soft = [(j.safety_controller.soft_lower_limit, j.safety_controller.soft_upper_limit)
            for j in joints]  # fmt: skip
    np.testing.assert_array_equal(soft, JOINT_LIMITS)
    hard = np.array([(j.limit.lower, j.limit.upper) for j in joints])
    assert np.all(hard[:, 0] < JOINT_LIMITS[:, 0]) and np.all(JOINT_LIMITS[:, 1] < hard[:, 1])


def test_manipulability_is_yoshikawas_measure() -> None:
    """sqrt(det(J J^T)), the product of the six singular values of the 6 x 7 Jacobian, the
    same in f and in e (a rotation of the rows), and 0 at a singular configuration."""
    for q in random_q(PANDA, np.random.default_rng(4), 50):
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
    for q in random_q(PANDA, rng, 200, margin=0.3):
        if manipulability(q) < 5 * MANIPULABILITY_MIN:
            continue
        seed = q + rng.uniform(-0.2, 0.2, 7)
        q_ik = PANDA.inverse_kinematics(fMe(q), seed)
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
    left = PANDA.inverse_kinematics(fMe(q), q + 0.3 * elbow)
    right = PANDA.inverse_kinematics(fMe(q), q - 0.3 * elbow)
    assert_same_pose(fMe(left), fMe(q), 1e-8)
    assert_same_pose(fMe(right), fMe(q), 1e-8)
    assert np.linalg.norm(left - right) > 0.3


def test_inverse_kinematics_refuses() -> None:
    q = PANDA.q_seed
    far = fMe(q)
    far[:3, 3] += [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="out of reach"):
        PANDA.inverse_kinematics(far, q)
    with pytest.raises(ValueError, match="singularity"):
        PANDA.inverse_kinematics(fMe(SINGULAR_Q), SINGULAR_Q)


def test_joint_velocities_reproduce_the_twist() -> None:
    """Away from singularities (no damping) ``eJe dq/dt = v_e`` to round-off, and the task
    part is the Moore-Penrose solution ``eJe^+ v_e``."""
    rng = np.random.default_rng(6)
    tested = 0
    for q in random_q(PANDA, rng, 200, margin=0.1):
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
    q = random_q(PANDA, rng, n, margin=0.0)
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
    inside = random_q(PANDA, np.random.default_rng(8), 100, margin=0.0)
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
                cP = transform_points(cMe @ eMl @ lMv, obj_vertices(mesh))
                assert cP[:, 2].max() < -0.005, (link, cP[:, 2].max())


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
            set_q(client, robot, PANDA, q)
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
