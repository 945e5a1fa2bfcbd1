"""Perspective images of a pybullet scene, rendered through a pinhole ``CameraModel``.

The view matrix is OpenGL's camera-from-world: the camera frame of docs/conventions.md §1 (x right,
y down,
z forward) turned to OpenGL's (x right, y up, z backward), ``V = diag(1, -1, -1, 1) cMf``.
The projection matrix maps the pinhole model onto normalised device coordinates:
with window coordinates ``x_w = (x_ndc + 1) W / 2`` and OpenGL's pixel centres at half
integers, the centre of pixel (i, j) (OpenCV) is ``x_w = i + 1/2``, ``y_w = H - j - 1/2``, so

    x_ndc = 2 fu X / (W Z) + 2 (u0 + 1/2) / W - 1
    y_ndc = -2 fv Y / (H Z) - 2 (v0 + 1/2) / H + 1

(cf. K. Simek, "Calibrated cameras in OpenGL without glFrustum", 2013). pybullet's
TinyRenderer samples pixel (i, j) at window coordinates (i, H - 1 - j), half a pixel from
OpenGL's centres: with the matrix above the image of a point lands at (u + 1/2, v - 1/2)
(measured, docs/rendering.md), so the principal point handed to the renderer is shifted by
``TINY_RENDERER_OFFSET`` to cancel it.

Supersampling renders at k times the size with the intrinsics of the finer pixel grid,
``f_k = k f``, ``u0_k = k (u0 + 1/2) - 1/2`` (each coarse pixel is a block of k x k fine
ones), then averages the blocks (cv2.INTER_AREA).

Only what the camera sees is rendered: every visual shape of the scene
(``replicate.rendering.scene``) is bounded by the 8 corners of its box in its visual frame;
a shape is out of sight when all its corners are outside one plane of the frustum (its four
sides, its near and far planes), and otherwise covers the rectangle that bounds its
corners' pixels (the image of a convex body in front of the camera lies inside that of its
bounding box), or the whole image when its box crosses the near plane. The renderers draw
the rectangles that bound what they see (``seen_windows``: the shapes' rectangles, those
that overlap merged), each a window of the image; the rest of the image is empty space,
``BACKGROUND``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from replicate.bullet import p
from replicate.cameras import CameraModel
from replicate.geometry import Array, inverse, transform_points
from replicate.rendering.scene import scene_of

GL_FROM_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenGL's camera frame (y up, z backward) from the camera frame of docs/conventions.md §1."""

TINY_RENDERER_OFFSET = (-0.5, 0.5)
"""Shift (px) of the principal point that makes TinyRenderer's pixel centres OpenCV's."""

LIGHT_DIRECTION = (0.3, 0.2, 1.0)
"""Fixed direction towards the light, world frame: the plate's shade does not vary over it."""
LIGHT_AMBIENT, LIGHT_DIFFUSE, LIGHT_SPECULAR = 0.8, 0.2, 0.0
BACKGROUND = 255
"""The grey of empty space (TinyRenderer's, measured; the OpenGL renderer's)."""

Window = tuple[int, int, int, int]
"""A part of an image: the pixel (x, y) of its top-left corner, its width and its height."""

SEEN_MARGIN = 1
"""Pixels added around the rectangle that bounds the shapes a camera sees."""
DOT_MARGIN = 6
"""Pixels added around a dark shape's rectangle when only the dots are drawn
(``dots_only``): the dot detector reads a region 2 px and a background ring 2 px more
around each blob (``replicate.vision.detect_dots``), the blob reaches a pixel beyond the
shape's rectangle where the edge is anti-aliased, and one more for rounding."""


class WindowRenderer(Protocol):
    """A perspective renderer of its whole image or a window of it (PerspectiveRenderer,
    GLRenderer), between its planes ``near`` and ``far`` (m)."""

    camera: CameraModel
    near: float
    far: float

    def render(
        self, client: int, fMc: ArrayLike, window: Window | None = None, dots_only: bool = False
    ) -> NDArray[np.uint8]: ...


def view_matrix(fMc: ArrayLike) -> list[float]:
    """OpenGL's view matrix ``diag(1, -1, -1, 1) cMf``, column-major as pybullet takes it."""
    V = GL_FROM_CAMERA @ inverse(fMc)
    return V.T.ravel().tolist()


def projection_matrix(
    camera: CameraModel, near: float, far: float, offset: tuple[float, float] = (0.0, 0.0)
) -> list[float]:
    """OpenGL's projection matrix of a pinhole camera (module docstring), column-major.

    ``offset`` (px) shifts the principal point seen by the renderer to match its own
    pixel-centre convention; (0, 0) is OpenGL's."""
    if not camera.perspective:
        raise ValueError("projection_matrix: the camera must be a pinhole (perspective)")
    W, H = camera.width, camera.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * camera.fu / W
    P[0, 2] = 1.0 - 2.0 * (camera.u0 + 0.5 + offset[0]) / W
    P[1, 1] = 2.0 * camera.fv / H
    P[1, 2] = 2.0 * (camera.v0 + 0.5 + offset[1]) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P.T.ravel().tolist()


def supersampled(camera: CameraModel, k: int) -> CameraModel:
    """The camera of a k times finer pixel grid: ``f_k = k f``, ``u0_k = k (u0 + 1/2) - 1/2``."""
    return replace(
        camera,
        fu=k * camera.fu,
        fv=k * camera.fv,
        u0=k * (camera.u0 + 0.5) - 0.5,
        v0=k * (camera.v0 + 0.5) - 0.5,
        width=k * camera.width,
        height=k * camera.height,
    )


def cropped(camera: CameraModel, window: Window) -> CameraModel:
    """The camera whose image is ``window`` of ``camera``'s: ``u0 - x``, ``v0 - y``, w x h."""
    x, y, w, h = window
    return replace(camera, u0=camera.u0 - x, v0=camera.v0 - y, width=w, height=h)


def in_frustum(camera: CameraModel, corners: Array, near: float, far: float) -> Array:
    """Whether each box, its corners (n, 8, 3) in the camera's frame, may reach the frustum
    of the pixels [-1/2, W - 1/2] x [-1/2, H - 1/2] between ``near`` and ``far``: False
    only where all its corners lie outside one of the frustum's planes (it has no pixel)."""
    X, Y, Z = corners[..., 0], corners[..., 1], corners[..., 2]
    inside = [  # >= 0 inside each plane of the frustum
        camera.fu * X + (camera.u0 + 0.5) * Z,
        (camera.width - 0.5 - camera.u0) * Z - camera.fu * X,
        camera.fv * Y + (camera.v0 + 0.5) * Z,
        (camera.height - 0.5 - camera.v0) * Z - camera.fv * Y,
        Z - near,
        far - Z,
    ]
    return ~np.any([np.all(d < 0, axis=-1) for d in inside], axis=0)


def seen_windows(
    camera: CameraModel, corners: Array, near: float, far: float, margin: int = SEEN_MARGIN
) -> list[Window]:
    """The rectangles of ``camera``'s image that bound the boxes whose corners (n, 8, 3) are
    given in its frame (module docstring), each grown by ``margin`` pixels, those that
    overlap merged into the rectangle that bounds them; none when it sees no box."""
    seen = in_frustum(camera, corners, near, far)
    if np.any(corners[seen][..., 2] <= near):
        return [(0, 0, camera.width, camera.height)]
    size = np.array([camera.width, camera.height])
    boxes = []
    for box in corners[seen]:
        uv = camera.project(box)
        lo = np.maximum(np.floor(uv.min(axis=0) + 0.5) - margin, 0)
        hi = np.minimum(np.floor(uv.max(axis=0) + 0.5) + margin + 1, size)
        boxes.append((*lo.astype(int).tolist(), *hi.astype(int).tolist()))
    return [(x0, y0, x1 - x0, y1 - y0) for x0, y0, x1, y1 in merged_boxes(boxes)]


def merged_boxes(boxes: list[tuple[int, ...]]) -> list[tuple[int, ...]]:
    """Boxes (x0, y0, x1, y1), those that overlap replaced by the box that bounds them, until
    none overlap."""
    boxes = list(boxes)
    i = 0
    while i < len(boxes):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                boxes[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                del boxes[j]
                i = -1  # the grown box may overlap one already passed
                break
        i += 1
    return boxes


def seen_part(
    renderer: WindowRenderer, client: int, fMc: ArrayLike, dots_only: bool = False
) -> NDArray[np.uint8]:
    """The whole image of a renderer, rendered over its ``seen_windows`` alone, the rest
    empty space; with ``dots_only``, over the windows of the dark shapes alone (the dots,
    ``Scene.dark``), each grown by ``DOT_MARGIN``: every shape is drawn in them, so that what
    the dot detector reads is the whole image's, and the rest (the plate's white beyond the
    dots) is left empty. For the images that are not logged."""
    camera = renderer.camera
    scene = scene_of(client)
    corners_w = scene.corners_w(client)
    if dots_only:
        corners_w = corners_w[scene.dark]
    corners_c = transform_points(inverse(fMc), corners_w)
    image = np.full((camera.height, camera.width), BACKGROUND, dtype=np.uint8)
    margin = DOT_MARGIN if dots_only else SEEN_MARGIN
    for window in seen_windows(camera, corners_c, renderer.near, renderer.far, margin):
        x, y, w, h = window
        image[y : y + h, x : x + w] = renderer.render(client, fMc, window)
    return image


class PerspectiveRenderer:
    """Grayscale images of a pybullet scene through a pinhole camera, with TinyRenderer (CPU),
    no shadows and a fixed light, supersampled ``k`` times per axis."""

    def __init__(
        self, camera: CameraModel, supersampling: int = 2, near: float = 0.05, far: float = 5.0
    ) -> None:
        if not camera.perspective:
            raise ValueError("PerspectiveRenderer: the camera must be a pinhole (perspective)")
        if supersampling < 1:
            raise ValueError("PerspectiveRenderer: supersampling must be a positive integer")
        if not 0 < near < far:
            raise ValueError("PerspectiveRenderer: need 0 < near < far")
        self.camera = camera
        self.supersampling = supersampling
        self.near, self.far = near, far

    def render(
        self, client: int, fMc: ArrayLike, window: Window | None = None, dots_only: bool = False
    ) -> NDArray[np.uint8]:
        """The image (height x width, uint8) seen from the camera pose ``fMc`` (world frame f);
        with ``window``, only that part of it; with ``dots_only``, only around the dots
        (``seen_part``)."""
        if window is None:
            return seen_part(self, client, fMc, dots_only)
        camera = cropped(self.camera, window)
        fine = supersampled(camera, self.supersampling)
        projection = projection_matrix(fine, self.near, self.far, TINY_RENDERER_OFFSET)
        _, _, rgba, _, _ = p.getCameraImage(
            fine.width,
            fine.height,
            viewMatrix=view_matrix(fMc),
            projectionMatrix=projection,
            shadow=0,
            lightDirection=LIGHT_DIRECTION,
            lightAmbientCoeff=LIGHT_AMBIENT,
            lightDiffuseCoeff=LIGHT_DIFFUSE,
            lightSpecularCoeff=LIGHT_SPECULAR,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(fine.height, fine.width, 4)
        gray = cv2.cvtColor(rgba, cv2.COLOR_RGBA2GRAY)
        if self.supersampling == 1:
            return gray
        size = (camera.width, camera.height)
        return cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
