"""Lens distortion of the perspective camera (issue 19, item 2): OpenCV's Brown-Conrady
model projected in closed form (checked against cv2.projectPoints), lifted by
cv2.undistortPoints to a stated residual, rendered through the cube map's remap
(centroids within the fish-eye render's bounds of the analytic distorted image), logged
only where set, published to Foxglove as plumb_bob, and servoed on."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace

import cv2
import numpy as np
import pybullet as p
import pytest
from helpers import PERSPECTIVE
from test_batch import assert_same_run
from test_error_sources import SOURCE, experiment, logged
from test_gl import needs_gl
from test_rendering import image_centroid, looking_at_target

from replicate.analysis.load import load_log, read_messages, read_metadata
from replicate.cameras import described_camera
from replicate.config import ExperimentError
from replicate.experiments import EXPERIMENTS_DIR, parse
from replicate.geometry import inverse, pose
from replicate.rendering import DISC_CENTRES_O, FisheyeRenderer, load_target, renderer_for
from replicate.rendering.perspective import supersampled
from replicate.vision import detect_dots

BARREL = replace(PERSPECTIVE, k1=-0.05)  # the realistic cell, about 15 px at the corners
STRONG = replace(PERSPECTIVE, k1=-0.3, k2=0.1, p1=0.002, p2=-0.001, k3=-0.02)
PINCUSHION = replace(PERSPECTIVE, k1=0.2, k2=-0.05)
DISTORTED = [BARREL, STRONG, PINCUSHION]
RESIDUAL_PX = 1e-6  # lift's pixel residual over the image (the brief's bound)
FISHEYE_WORST_PX = {"tiny": 0.25, "gl": 0.07}  # the remapped render's bounds, worst and RMS
FISHEYE_RMS_PX = {"tiny": np.inf, "gl": 0.03}  # (test_rendering.py's and test_gl.py's fish-eye)
FISHEYE_DOT_PX = 0.15  # one face-on disc (test_fisheye_dot_lands_where_predicted)
K1_BARREL = "\nk1 = -0.05"
PINHOLE_BELIEF = "[camera.believed]\nk1 = 0.0\n"  # the lens uncorrected
ZEROS = "\nk1 = 0.0\nk2 = 0.0\np1 = 0.0\np2 = 0.0\nk3 = 0.0"
fMo = pose([0.4, -0.2, 0.1], [0.0, 0.0, 0.35])


def distorted(name: str, lens: str = K1_BARREL, believed: str = "", **stop: float):
    """The shipped experiment ``name`` whose [camera] gains the keys ``lens``, with
    ``believed`` TOML appended and its [stop] changed."""
    text = (EXPERIMENTS_DIR / f"{name}.toml").read_text()
    assert text.count("\nheight = 480\n") == 1  # the [camera]'s last key
    text = text.replace("\nheight = 480\n", f"\nheight = 480{lens}\n") + "\n" + believed
    exp = parse(tomllib.loads(text), SOURCE)
    return replace(exp, stop=replace(exp.stop, **stop))


def image_grid(camera, step: int = 8) -> np.ndarray:
    """Pixels every ``step`` px over the image, its four extreme corners included."""
    u, v = np.meshgrid(np.arange(-0.5, camera.width, step), np.arange(-0.5, camera.height, step))
    corners = [[-0.5, -0.5], [camera.width - 0.5, -0.5], [-0.5, camera.height - 0.5],
               [camera.width - 0.5, camera.height - 0.5]]  # fmt: skip
    return np.concatenate([np.stack([u.ravel(), v.ravel()], axis=-1), corners])


@pytest.fixture(scope="module")
def client():
    cid = p.connect(p.DIRECT)
    load_target(cid, fMo)
    yield cid
    p.disconnect(cid)


@pytest.mark.parametrize("camera", DISTORTED)
def test_the_closed_form_is_opencvs_projection(camera):
    rng = np.random.default_rng(0)
    cP = np.column_stack([rng.uniform(-0.6, 0.6, (200, 2)), np.ones(200)]) * rng.uniform(
        0.2, 3.0, (200, 1)
    )
    uv, _ = cv2.projectPoints(cP, np.zeros(3), np.zeros(3), camera.K, np.array(camera.D))
    np.testing.assert_allclose(camera.project(cP), uv[:, 0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("camera", DISTORTED)
def test_lift_undoes_the_projection_over_the_image(camera):
    uv = image_grid(camera)
    rays = camera.lift(uv)
    residual = np.linalg.norm(camera.project(rays) - uv, axis=-1).max()
    print(f"{camera.D}: lift's residual {residual:.2e} px")
    assert residual < RESIDUAL_PX
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-15)
    cP = rays * np.linspace(0.3, 3.0, len(rays))[:, None]
    np.testing.assert_allclose(camera.lift(camera.project(cP)), rays, rtol=0, atol=1e-9)


def test_supersampling_a_distorted_camera_is_exact():
    """A k times finer grid of the same lens: each pixel at k (u + 1/2) - 1/2."""
    cP = np.array([[0.3, -0.2, 1.0], [-0.4, 0.25, 0.9], [0.0, 0.0, 2.0]])
    for k in (2, 3):
        fine = supersampled(STRONG, k).project(cP)
        np.testing.assert_allclose(fine, k * (STRONG.project(cP) + 0.5) - 0.5, atol=1e-9)


def test_a_lens_that_folds_the_image_is_refused_and_its_edge_is_not_projectable():
    with pytest.raises(ExperimentError, match="folds the image over itself"):
        replace(PERSPECTIVE, k1=-1.0)  # the radial map peaks at r = 0.577 < the corner's 0.667
    r, _ = PINCUSHION.radial_limit  # 1 + 0.6 s - 0.25 s^2 = 0 at s = (0.6 + sqrt 1.36) / 0.5
    np.testing.assert_allclose(r, np.sqrt((0.6 + np.sqrt(1.36)) / 0.5))
    assert PINCUSHION.projectable([[0.99 * r, 0.0, 1.0], [0.0, 0.0, 1.0]]).all()
    assert not PINCUSHION.projectable([[1.01 * r, 0.0, 1.0]]).any()
    assert BARREL.radial_limit[0] == pytest.approx(np.sqrt(1 / 0.15))


def test_a_lens_without_distortion_is_todays_pinhole():
    camera = replace(BARREL, k1=0.0)
    assert camera == PERSPECTIVE and camera.perspective and not BARREL.perspective
    assert "k1" not in PERSPECTIVE.description()
    assert PERSPECTIVE.calibration().D == [0.0] * 5
    assert described_camera(BARREL.description()) == BARREL
    assert BARREL.calibration()[:2] == ("plumb_bob", [-0.05, 0.0, 0.0, 0.0, 0.0])


def test_a_distorted_camera_renders_through_the_front_face_alone():
    renderer = renderer_for(BARREL, kind="tiny")
    assert isinstance(renderer, FisheyeRenderer) and len(renderer.face_cameras) == 1


@pytest.mark.parametrize("uv", [(330.0, 250.0), (560.0, 80.0), (90.0, 420.0), (600.0, 400.0)])
def test_a_distorted_dot_lands_where_predicted(client, uv):
    """One disc seen face-on, its centre's image at ``uv`` through the lens: the detected
    centroid is the area centroid of its analytic distorted image."""
    ray = STRONG.lift(np.array(uv))
    disc = DISC_CENTRES_O[0]
    oMc = pose(disc + 0.5 * ray * [-1, 1, 1] / ray[2], [np.pi, 0, 0])  # 0.5 m above, face-on
    expected = image_centroid(STRONG, inverse(oMc), disc)
    dots = detect_dots(FisheyeRenderer(STRONG).render(client, fMo @ oMc), 4, 5000)
    error = np.linalg.norm(dots.centroids - expected, axis=1).min()
    print(f"distorted dot at {uv}: {error:.3f} px")
    assert error < FISHEYE_DOT_PX


@pytest.mark.parametrize("camera", [BARREL, STRONG])
@pytest.mark.parametrize("kind", ["tiny", pytest.param("gl", marks=needs_gl)])
def test_distorted_centroids_over_random_poses(client, camera, kind):
    """The poses of test_rendering's random draw; the truth is each disc's area centroid
    through the lens (the lens moves a disc's centroid off its centre's image); the bounds
    the fish-eye's, which goes through the same remap (worst; with OpenGL, RMS too)."""
    renderer = renderer_for(camera, kind=kind)
    rng = np.random.default_rng(2)
    errors = []
    for _ in range(50):
        oMc = looking_at_target(rng)
        dots = detect_dots(renderer.render(client, fMo @ oMc), min_area=4, max_area=5000)
        truth = np.array([image_centroid(camera, inverse(oMc), c) for c in DISC_CENTRES_O])
        assert len(dots.centroids) == 4
        gaps = np.linalg.norm(truth[:, None] - dots.centroids[None], axis=-1)
        errors.append(gaps.min(axis=1))
    errors = np.concatenate(errors)
    rms, worst = np.sqrt(np.mean(errors**2)), errors.max()
    print(f"{kind} {camera.D}: worst {worst:.3f} px, RMS {rms:.3f} px")
    assert worst < FISHEYE_WORST_PX[kind] and rms <= FISHEYE_RMS_PX[kind]


@pytest.mark.parametrize("name, stop", [("A1", {}), ("B4", {"max_steps": 3})])
def test_a_lens_without_distortion_writes_the_same_bytes(tmp_path, name, stop):
    _, plain = logged(experiment(name, **stop), "sp", tmp_path / "plain.mcap")
    _, zero = logged(distorted(name, ZEROS, **stop), "sp", tmp_path / "zero.mcap")
    assert plain.read_bytes() == zero.read_bytes()


def test_the_robot_publishes_the_true_distortion(tmp_path):
    exp = distorted("B4", believed=PINHOLE_BELIEF, max_steps=2)
    _, log = logged(exp, "sp", tmp_path / "k1.mcap")
    calibration = read_messages(log, "/camera_calibration")[0]
    assert calibration["distortion_model"] == "plumb_bob"
    assert calibration["D"] == [-0.05, 0.0, 0.0, 0.0, 0.0]
    assert calibration["K"] == PERSPECTIVE.K.ravel().tolist()
    metadata = read_metadata(log)
    assert metadata["experiment"]["camera"]["k1"] == -0.05
    assert described_camera(json.loads(metadata["believed_camera"])) == PERSPECTIVE
    assert described_camera(load_log(log).description.camera) == BARREL  # read back


@pytest.mark.parametrize("believed", ["", PINHOLE_BELIEF])
def test_the_free_camera_reaches_the_desired_pose_through_a_lens(tmp_path, believed):
    """Corrected (the true coefficients believed) or not (a pinhole believed), the image
    error vanishes only where the image is the desired one (teach by showing)."""
    exp = distorted("A4", believed=believed, tolerance=1e-12)
    summary, _ = logged(exp, "sp", tmp_path / "lens.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-9
    assert np.radians(summary.final_rotation_deg) < 1e-9


def test_an_uncorrected_lens_changes_the_path_not_the_goal(tmp_path):
    corrected = read_messages(logged(distorted("A4"), "sp", tmp_path / "a.mcap")[1], "/servo")
    pinhole = distorted("A4", believed=PINHOLE_BELIEF)
    uncorrected = read_messages(logged(pinhole, "sp", tmp_path / "b.mcap")[1], "/servo")
    assert corrected[0]["s_star"] != uncorrected[0]["s_star"]  # lifted by the belief
    assert corrected[5]["v"] != uncorrected[5]["v"]


@pytest.mark.parametrize("believed", ["", PINHOLE_BELIEF])
def test_the_batch_follows_the_one_run_loop_through_a_lens(tmp_path, believed):
    """The batch simulator (sweeps, studies) senses through the lens as one run does."""
    assert_same_run(distorted("A1", believed=believed), "sp", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("believed", ["", PINHOLE_BELIEF])
def test_b4_through_a_lens_reaches_the_desired_pose(tmp_path, believed):
    summary, _ = logged(distorted("B4", believed=believed), "sp", tmp_path / "lens.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
