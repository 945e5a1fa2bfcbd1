"""The OpenGL renderer (replicate.rendering.gl): accuracy against the analytic projection,
pixel convention, pybullet's scene drawn as TinyRenderer draws it, determinism, the
fish-eye's face culling, and the choice of renderer with its fallback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import FISHEYE, PERSPECTIVE, TARGET_SCALE
from test_rendering import centroid_errors, fMo

from replicate.bullet import connect, p
from replicate.geometry import pose
from replicate.rendering import (
    DISC_CENTRES_O,
    RENDERERS,
    FisheyeRenderer,
    PerspectiveRenderer,
    load_target,
    renderer_for,
)
from replicate.rendering import gl as gl_module
from replicate.robots.viper850 import URDF_PATH
from replicate.vision import detect_dots

TESTS = Path(__file__).resolve().parent

needs_gl = pytest.mark.skipif(
    gl_module.unavailable() is not None, reason=f"no OpenGL: {gl_module.unavailable()}"
)


@pytest.fixture(scope="module")
def client():
    cid = connect()
    load_target(cid, fMo)
    yield cid
    p.disconnect(cid)


@pytest.fixture(scope="module")
def gl_fisheye() -> FisheyeRenderer:
    return FisheyeRenderer(FISHEYE, face_renderer=gl_module.gl_faces)


def rms_and_max(errors: np.ndarray) -> tuple[float, float]:
    distances = np.linalg.norm(errors, axis=1)
    return float(np.sqrt(np.mean(distances**2))), float(distances.max())


@needs_gl
def test_gl_perspective_centroids_over_random_poses(client):
    """The issue's bounds, fixed in advance: RMS <= 0.02 px, worst <= 0.05 px (2x, 4x MSAA)."""
    rms, worst = rms_and_max(centroid_errors(gl_module.GLRenderer(PERSPECTIVE), client, 50, 1))
    print(f"GL perspective: RMS {rms:.4f} px, worst {worst:.4f} px")
    assert rms <= 0.02
    assert worst <= 0.05


@needs_gl
def test_gl_fisheye_centroids_over_random_poses(client, gl_fisheye):
    """The issue's bounds, fixed in advance: RMS <= 0.03 px, worst <= 0.07 px."""
    rms, worst = rms_and_max(centroid_errors(gl_fisheye, client, 50, 2))
    print(f"GL fish-eye: RMS {rms:.4f} px, worst {worst:.4f} px")
    assert rms <= 0.03
    assert worst <= 0.07


@needs_gl
@pytest.mark.parametrize(("k", "samples"), [(1, 1), (1, 4), (2, 4)])
def test_gl_dot_lands_where_predicted(client, k, samples):
    """Pixel convention: a disc seen face-on at sub-pixel positions lands on the projection
    of its centre, with no half-pixel offset (OpenCV's pixel centres, no shift)."""
    renderer = gl_module.GLRenderer(PERSPECTIVE, k, samples)
    rng = np.random.default_rng(k + samples)
    disc = DISC_CENTRES_O[0]
    errors = []
    for uv in rng.uniform([420, 60], [600, 160], (6, 2)):
        o_c = disc + np.array([-(uv[0] - 320), uv[1] - 240, 0]) * (0.45 - disc[2]) / 600
        oMc = pose([o_c[0], o_c[1], 0.45], [np.pi, 0, 0])
        dots = detect_dots(renderer.render(client, fMo @ oMc), 4, 5000)
        errors.append(dots.centroids[np.linalg.norm(dots.centroids - uv, axis=1).argmin()] - uv)
    errors = np.array(errors)
    print(f"k = {k}, {samples} samples: worst {np.abs(errors).max():.3f}, mean {errors.mean(0)}")
    assert np.abs(errors).max() < 0.25 / (k * np.sqrt(samples))
    assert np.abs(errors.mean(axis=0)).max() < 0.05


def robot_scene() -> tuple[int, np.ndarray]:
    """The Viper, bent, and the target, seen from the side: boxes, cylinders and meshes."""
    cid = connect()
    load_target(cid, pose([0.6, 0.0, -0.2], [0, 0, 0]))
    robot = p.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=cid)
    for j, q in enumerate([0.3, -1.0, 2.0, 0.2, 1.0, 0.5]):
        p.resetJointState(robot, j, q, physicsClientId=cid)
    eye, aim = np.array([1.8, -1.2, 0.8]), np.array([0.2, 0.0, 0.1])
    z = (aim - eye) / np.linalg.norm(aim - eye)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    fMc = np.eye(4)
    fMc[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    fMc[:3, 3] = eye
    return cid, fMc


@needs_gl
def test_gl_draws_the_scene_tinyrenderer_draws():
    """pybullet's shapes at pybullet's poses (visual frames, link frames), the same shades:
    the two renderers' images differ by more than 20 grey levels on few pixels (edges and
    the cylinders, which TinyRenderer draws as hulls grown by a margin)."""
    cid, fMc = robot_scene()
    tiny = PerspectiveRenderer(PERSPECTIVE).render(cid, fMc).astype(int)
    image = gl_module.GLRenderer(PERSPECTIVE).render(cid, fMc).astype(int)
    p.disconnect(cid)
    differ = np.abs(tiny - image) > 20
    drawn = tiny < 250
    print(f"differ on {differ.sum()} px of {drawn.sum()} drawn")
    assert drawn.sum() > 10000
    assert differ.sum() < 0.03 * drawn.sum()
    assert image[0, 0] == tiny[0, 0] == 255  # empty space


@needs_gl
def test_gl_lighting_is_tinyrenderers(client):
    """The plate seen face-on: floor(255 (0.8 + 0.2 n.l)) = 251, as TinyRenderer's."""
    oMc = pose([0.0, 0.0, 0.5], [np.pi, 0, 0])
    image = gl_module.GLRenderer(PERSPECTIVE).render(client, fMo @ oMc)
    tiny = PerspectiveRenderer(PERSPECTIVE).render(client, fMo @ oMc)
    assert image[240, 320] == tiny[240, 320] == 251


TILTED = [0.3, 0.1, 0.0, 0.95]
ALONG_X = [0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)]  # a shape's z axis along x


def black_shapes(*shapes: tuple[int, dict, float, list[float]]) -> int:
    """A client with black shapes (type, createVisualShape's sizes, x of the position,
    orientation (x, y, z, w))."""
    cid = connect()
    for kind, sizes, x, orientation in shapes:
        shape = p.createVisualShape(kind, rgbaColor=[0, 0, 0, 1], physicsClientId=cid, **sizes)
        p.createMultiBody(0, -1, shape, [x, 0, 0], orientation, physicsClientId=cid)
    return cid


@needs_gl
def test_gl_boxes_and_cylinders_match_tinyrenderer():
    """A box and a cylinder, tilted: the silhouettes (dark pixels) of TinyRenderer's (which
    draws the cylinder as a hull grown by a margin)."""
    cid = black_shapes(
        (p.GEOM_BOX, {"halfExtents": [0.03, 0.05, 0.02]}, -0.1, TILTED),
        (p.GEOM_CYLINDER, {"radius": 0.04, "length": 0.1}, 0.1, TILTED),
    )
    fMc = pose([0.0, 0.0, 0.6], [np.pi, 0, 0])
    tiny = PerspectiveRenderer(PERSPECTIVE).render(cid, fMc) < 128
    image = gl_module.GLRenderer(PERSPECTIVE).render(cid, fMc) < 128
    p.disconnect(cid)
    for half in (slice(0, 320), slice(320, 640)):
        a, b = tiny[:, half], image[:, half]
        print(f"silhouettes: IoU {(a & b).sum() / (a | b).sum():.4f}")
        assert (a & b).sum() / (a | b).sum() > 0.97


@needs_gl
def test_gl_spheres_and_capsules_have_their_size():
    """Seen from d = 0.6 m on the optical axis, a sphere's image is a disc of radius
    f r / sqrt(d^2 - r^2); a capsule along x (its half length h between the centres of its
    hemispheres) spans u = f tan(atan(h / d) + asin(r / sqrt(d^2 + h^2))) either side and
    v = f r / sqrt(d^2 - r^2). (TinyRenderer draws both coarsely tessellated.)"""
    d, r, h, f = 0.6, 0.04, 0.05, PERSPECTIVE.fu
    fMc = pose([0.0, 0.0, d], [np.pi, 0, 0])
    cid = black_shapes((p.GEOM_SPHERE, {"radius": r}, 0.0, [0, 0, 0, 1]))
    sphere = gl_module.GLRenderer(PERSPECTIVE).render(cid, fMc)
    p.disconnect(cid)
    area = np.sum(255 - sphere.astype(float)) / 255
    np.testing.assert_allclose(area, np.pi * (f * r) ** 2 / (d**2 - r**2), rtol=0.005)
    cid = black_shapes((p.GEOM_CAPSULE, {"radius": r, "length": 2 * h}, 0.0, ALONG_X))
    capsule = gl_module.GLRenderer(PERSPECTIVE).render(cid, fMc) < 128
    p.disconnect(cid)
    columns, rows = np.flatnonzero(capsule.any(axis=0)), np.flatnonzero(capsule.any(axis=1))
    u_half = f * np.tan(np.arctan(h / d) + np.arcsin(r / np.hypot(d, h)))
    assert abs((columns[-1] - columns[0] + 1) / 2 - u_half) < 1.0
    assert abs((rows[-1] - rows[0] + 1) / 2 - f * r / np.sqrt(d**2 - r**2)) < 1.0


@needs_gl
def test_gl_images_are_deterministic(client):
    """The same pose gives the same bytes, from one renderer twice and from a new one, also
    with another OpenGL context current in between (each render makes its own current)."""
    import moderngl

    fMc = fMo @ pose([0.02, -0.03, 0.6], [np.pi, 0.1, 0.2])
    renderer = gl_module.GLRenderer(PERSPECTIVE)
    first = renderer.render(client, fMc)
    other = moderngl.create_context(standalone=True, backend="egl")
    other.__enter__()
    try:
        np.testing.assert_array_equal(renderer.render(client, fMc), first)
        np.testing.assert_array_equal(gl_module.GLRenderer(PERSPECTIVE).render(client, fMc), first)
    finally:
        other.__exit__(None, None, None)
        other.release()


@needs_gl
def test_gl_window_is_part_of_the_image(client):
    """A window of the image is that part of the whole image (but for a pixel or two where
    an edge runs along a row of samples, and the shifted projection rounds differently)."""
    fMc = fMo @ pose([0.02, -0.03, 0.6], [np.pi, 0.1, 0.2])
    renderer = gl_module.GLRenderer(PERSPECTIVE)
    whole = renderer.render(client, fMc).astype(int)
    part = renderer.render(client, fMc, (200, 150, 300, 180)).astype(int)
    assert part.shape == (180, 300)
    assert np.count_nonzero(part - whole[150:330, 200:500]) <= 2


@needs_gl
def test_fisheye_renders_only_the_faces_that_see_something(client, gl_fisheye):
    """Looking at the target from 0.6 m (times TARGET_SCALE), the front face alone sees it,
    over the target's part; the image is the one every face rendered whole gives."""
    oMc = pose(np.array([0.02, -0.03, 0.6]) * TARGET_SCALE, [np.pi, 0.1, 0.2])
    windows = gl_fisheye.windows(client, fMo @ oMc)
    front = gl_fisheye.face_cameras[0]
    assert windows[1:] == [[]] * 4
    ((_, _, w, h),) = windows[0]
    assert w * h < 0.3 * front.width * front.height
    culled = gl_fisheye.render(client, fMo @ oMc).astype(int)
    whole = [[(0, 0, c.width, c.height)] for c in gl_fisheye.face_cameras]
    gl_fisheye.windows = lambda *_: whole
    try:
        uncut = gl_fisheye.render(client, fMo @ oMc).astype(int)
    finally:
        del gl_fisheye.windows
    assert np.abs(culled - uncut).max() <= 1


def test_renderer_choice():
    assert RENDERERS == ("auto", "gl", "tiny")
    assert isinstance(renderer_for(PERSPECTIVE, 2, "tiny"), PerspectiveRenderer)
    with pytest.raises(ValueError, match="renderer must be one of auto, gl, tiny"):
        renderer_for(PERSPECTIVE, 2, "vulkan")
    if gl_module.unavailable() is None:
        assert isinstance(renderer_for(PERSPECTIVE, 2), gl_module.GLRenderer)
        fisheye = renderer_for(FISHEYE, 1, "gl")
        assert all(isinstance(r, gl_module.GLRenderer) for _, r, _ in fisheye._faces)


def test_forced_fallback_says_why_in_one_line():
    """REPLICATE_NO_GL=1: auto falls back to TinyRenderer, with one line on stderr that says
    why and names the packages of the fast path, once however many renderers are made."""
    code = (
        "from helpers import PERSPECTIVE, FISHEYE\n"
        "from replicate.rendering import renderer_for, PerspectiveRenderer, FisheyeRenderer\n"
        "assert isinstance(renderer_for(PERSPECTIVE, 2), PerspectiveRenderer)\n"
        "assert isinstance(renderer_for(PERSPECTIVE, 1, 'auto'), PerspectiveRenderer)\n"
    )
    env = {**os.environ, "REPLICATE_NO_GL": "1"}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=TESTS
    )
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "TinyRenderer" in lines[0] and "REPLICATE_NO_GL" in lines[0]
    assert all(package in lines[0] for package in gl_module.EGL_PACKAGES)


@needs_gl
def test_a_fork_falls_back_instead_of_hanging(client):
    """llvmpipe cannot start again in a fork of a process that started OpenGL: there auto
    chooses TinyRenderer, and a renderer made before the fork raises rather than hangs."""
    renderer = gl_module.GLRenderer(PERSPECTIVE)
    fMc = fMo @ pose([0.0, 0.0, 0.6], [np.pi, 0, 0])
    renderer.render(client, fMc)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child writes what it finds, and exits
        try:
            fallback = isinstance(renderer_for(PERSPECTIVE, 1), PerspectiveRenderer)
            try:
                renderer.render(client, fMc)
                raised = False
            except RuntimeError:
                raised = True
            os.write(write, f"{fallback} {raised}".encode())
        finally:
            os._exit(0)
    os.close(write)
    os.waitpid(pid, 0)
    assert os.read(read, 100).decode() == "True True"
    os.close(read)


def dots_only_gap(renderer, client) -> float:
    """The largest centroid difference (px) between the whole image and the ``dots_only``
    one over 20 random poses, asserting that both show the four dots and that the dots-only
    image is, beyond them, the image of empty space (seen from 10 m back, past the far
    plane)."""
    from test_rendering import looking_at_target

    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(20):
        fMc = fMo @ looking_at_target(rng)
        whole, dots = renderer.render(client, fMc), renderer.render(client, fMc, dots_only=True)
        a, b = detect_dots(whole, 4, 5000), detect_dots(dots, 4, 5000)
        assert len(a.centroids) == len(b.centroids) == 4
        worst = max(worst, float(np.abs(a.centroids - b.centroids).max()))
        empty = renderer.render(client, fMc @ pose([0.0, 0.0, -10.0], [0.0, 0.0, 0.0]))
        assert np.count_nonzero(dots == empty) > 0.9 * dots.size  # the plate is not drawn
    return worst


@needs_gl
@pytest.mark.parametrize("kind", ["gl", "tiny"])
def test_dots_only_draws_what_the_detector_reads(client, kind):
    """An image that is not logged is drawn around the dark shapes alone (``dots_only``):
    the dots come out where the whole image has them, the rest is empty space. Within
    0.01 px, not exactly: the dots' windows project through other cropped cameras than the
    plate's, and a coverage sample on a disc's rim may fall the other way. One of a pixel's
    16 samples (2x, 4x MSAA) on the rim of a disc of radius r = 6 px moves its centroid by
    about (1/16) r / (pi r^2) = 0.003 px: the bound is three such flips on one disc."""
    from replicate.rendering.perspective import PerspectiveRenderer

    renderer = (
        gl_module.GLRenderer(PERSPECTIVE) if kind == "gl" else PerspectiveRenderer(PERSPECTIVE)
    )
    worst = dots_only_gap(renderer, client)
    print(f"{kind}: dots_only against the whole image, largest centroid difference {worst:.2g} px")
    assert worst < 0.01


@pytest.mark.parametrize("lens", ["fisheye", "barrel"])
@pytest.mark.parametrize("kind", [pytest.param("gl", marks=needs_gl), "tiny"])
def test_dots_only_through_the_cube_map_draws_what_the_detector_reads(client, lens, kind):
    """The same through the cube map's remap (the fish-eye, a distorted perspective lens):
    the faces are drawn only over what the remap of the boxes around the dots reads
    (``FisheyeRenderer.dot_regions``); the dots come out where the whole image has them,
    within the bound above, and the rest is the image of empty space."""
    from dataclasses import replace

    camera = FISHEYE if lens == "fisheye" else replace(PERSPECTIVE, k1=-0.05)
    renderer = renderer_for(camera, kind=kind)
    assert isinstance(renderer, FisheyeRenderer)
    worst = dots_only_gap(renderer, client)
    print(f"{lens} {kind}: dots_only against the whole image, largest difference {worst:.2g} px")
    assert worst < 0.01
