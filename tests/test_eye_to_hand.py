"""Eye-to-hand: the camera fixed in the world, the target carried by the tool
(``[hand_eye] mount = "world"``, replicate.platforms.mounts): the velocity map against
finite differences, the cell's file, the image's discs unoccluded, and B1-B5 on the shipped
cell experiments/cells/viper850_eye_to_hand.toml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_arm import translational_speeds

from replicate.analysis.load import read_messages, read_metadata
from replicate.bullet import p
from replicate.config import ExperimentError
from replicate.experiments import resolve
from replicate.geometry import inverse, pose, transform_points
from replicate.platforms.arm_config import CELLS_DIR, load_cell
from replicate.platforms.mounts import WorldMount
from replicate.rendering import DISC_CENTRES_O
from replicate.robots import ROBOTS
from replicate.robots.base import twist_transform
from replicate.runner import build, run
from replicate.variants import VARIANTS

CELL = "viper850_eye_to_hand"
VIPER = ROBOTS["viper850"]


def interaction_matrix(cP: np.ndarray) -> np.ndarray:
    """The image-point interaction matrix (x = X/Z, y = Y/Z; Chaumette and Hutchinson 2006)
    of each point, stacked (2n, 6)."""
    rows = []
    for X, Y, Z in cP:
        x, y = X / Z, Y / Z
        rows += [
            [-1 / Z, 0, x / Z, x * y, -(1 + x * x), y],
            [0, -1 / Z, y / Z, 1 + y * y, -x * y, -x],
        ]
    return np.array(rows)


def image_points(fMc: np.ndarray, fMo: np.ndarray, oP: np.ndarray) -> np.ndarray:
    cP = transform_points(inverse(fMc) @ fMo, oP)
    return (cP[:, :2] / cP[:, 2:]).reshape(-1)


@pytest.mark.parametrize("error", [False, True])
def test_the_image_moves_by_L_of_the_camera_velocity_seen_through_the_placement(error):
    """The joint velocities of v_c for a fixed camera move the image points (central
    differences of the forward kinematics) by L v_c; with a believed placement
    fMc_hat = fMc cMc_hat, by L cVc^ v_c, the camera on the hand's law (the claim's
    prediction)."""
    cell = load_cell(CELL)
    exp = resolve("B1", CELL)
    fMc, eMo = cell.true_eMc.M, cell.eMo.M
    cMc_hat = pose([0.003, -0.002, 0.004], [0.02, -0.03, 0.01]) if error else np.eye(4)
    mount = WorldMount(fMc, fMc @ cMc_hat, eMo, exp.cdMo.M)
    q = VIPER.inverse_kinematics(mount.fMe_showing(exp.cdMc.M), cell.q_seed)
    v_c = np.array([0.02, -0.01, 0.03, 0.1, -0.2, 0.3])
    dq = VIPER.joint_velocities(q, mount.tool_twist(VIPER.fMe(q), v_c))
    h = 1e-6
    xs = [image_points(fMc, VIPER.fMe(q + s * h * dq) @ eMo, exp.points) for s in (1, -1)]
    measured = (xs[0] - xs[1]) / (2 * h)
    cP = transform_points(inverse(fMc) @ VIPER.fMe(q) @ eMo, exp.points)
    L = interaction_matrix(cP)
    expected = L @ twist_transform(cMc_hat) @ v_c
    assert np.allclose(measured, expected, rtol=0, atol=1e-7 * np.abs(expected).max())


def cell_file(tmp_path: Path, old: str, new: str) -> Path:
    text = (CELLS_DIR / f"{CELL}.toml").read_text()
    assert old in text
    path = tmp_path / "cell.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("[arm.eMo]", "[arm.fMo]", "mount 'world' places the target at [arm.eMo] alone"),
        ('mount = "world"', 'mount = "hand"', "mount 'hand' places the target at [arm.fMo]"),
        ('mount = "world"', 'mount = "ceiling"', "hand_eye.mount"),
    ],
)
def test_a_cell_places_the_target_as_its_mount_needs(tmp_path, old, new, message):
    with pytest.raises(ExperimentError, match=r"cell file .*: ") as caught:
        load_cell(str(cell_file(tmp_path, old, new)))
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_only_a_fixed_camera_names_its_mount_in_the_log():
    """The new keys at their defaults are not logged: a hand-held camera's log keeps its
    bytes."""
    assert '"mount"' not in resolve("B1").to_json()
    assert '"eMo"' not in resolve("B1").to_json()
    assert '"mount": "world"' in resolve("B1", CELL).to_json()


@pytest.mark.parametrize("name", ["B1", "B2", "B3", "B4", "B5"])
def test_no_part_of_the_arm_hides_a_disc(name):
    """At the start and at the desired pose, the image around each of the four discs is
    the image of the target alone (the robot removed from the scene)."""
    exp = resolve(name, CELL)
    setup = build(exp, "sp")
    arm = setup.platform
    try:
        for q in (arm.qd, arm.q0):
            arm._set_joints(q)
            fMe = arm.fMe()
            fMc, fMo = arm.mount.fMc(fMe), arm.mount.fMo(fMe)
            with_arm = arm._observation(fMc, fMo, arm.mount.fMcd(fMe), {}).image
            pixels = exp.camera.project(transform_points(inverse(fMc) @ fMo, DISC_CENTRES_O))
            p.removeBody(arm.robot, physicsClientId=arm.client)
            alone = arm.renderer.render(arm.client, fMc)
            arm.robot = p.loadURDF(str(arm.model.urdf_path), useFixedBase=True,
                                   physicsClientId=arm.client)  # fmt: skip
            for u, v in np.round(pixels).astype(int):
                window = np.s_[max(v - 20, 0) : v + 21, max(u - 20, 0) : u + 21]
                assert np.array_equal(with_arm[window], alone[window]), (name, u, v)
    finally:
        arm.close()


def test_B1_converges_with_a_fixed_camera_and_logs_its_frames(tmp_path):
    summary = run(resolve("B1", CELL), "sp", tmp_path / "B1.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
    log = tmp_path / "B1.mcap"
    assert read_metadata(log)["experiment"]["platform_config"]["mount"] == "world"
    tf = {
        (t["parent_frame_id"], t["child_frame_id"])
        for t in read_messages(log, "/tf")[0]["transforms"]
    }
    assert {("base", "e"), ("base", "camera"), ("e", "target"), ("base", "desired_target")} <= tf


@pytest.mark.slow
@pytest.mark.parametrize("name", ["B2", "B3", "B4", "B5"])
def test_the_other_robot_experiments_converge_with_a_fixed_camera(tmp_path, name):
    summary = run(resolve(name, CELL), "sp", tmp_path / f"{name}.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="held joint velocities translate a fixed camera's view: the exact placement's "
    "B1 run moves at 0.84 mm/s (0.63 kinematic), the error's at 0.65 (docs/results.md)",
)
def test_the_placement_error_causes_B1s_translational_velocities(tmp_path):
    """B1's paired runs (test_arm's on the hand): the camera placement error's smooth
    translational velocity at least 3 times that of the exact placement. It does not carry
    over: joint velocities held over a period move the target along a chord of its arc
    about the camera (1 m away), a translation the controller corrects, larger than the
    placement error's."""
    exp = resolve("B1", CELL)
    exact = VARIANTS["exact_eMc"](exp)
    assert exact.platform_config.believed_eMc == load_cell(CELL).true_eMc
    logs = [tmp_path / "error.mcap", tmp_path / "exact.mcap"]
    for e, log in zip((exp, exact), logs, strict=True):
        assert run(e, "sp", log).status == "converged"
    with_error, without = (translational_speeds(log, 10).max() for log in logs)
    print(f"B1 eye-to-hand smooth max |v|: {with_error * 1e3:.3f} against {without * 1e3:.3f} mm/s")
    assert with_error >= 3 * without


def test_a_fixed_camera_the_arm_cannot_serve_is_refused_naming_both(tmp_path):
    far = cell_file(tmp_path, "translation = [1.34, 0.3, 0.5]", "translation = [3.0, 0.3, 0.5]")
    with pytest.raises(ExperimentError) as caught:
        build(resolve("B1", str(far)), "sp")
    assert f"B1-cell on the cell {far}: initial pose unreachable" in str(caught.value)
