"""Fish-eye images of a pybullet scene, through a cube map of perspective renders: the images
of any camera model that is not a pinhole (``CameraModel.perspective``), through its ``lift``:
the fish-eye, and the perspective camera with lens distortion (whose rays all fall on the
front face when its image spans less than 90 degrees).

The paper's fish-eye (docs/conventions.md §2.2, xi_m = 1.71) sees up to about 85 degrees off its
axis, more
than one perspective render covers. Each fish-eye pixel centre is lifted to its ray on the
unit sphere (``CameraModel.lift``; the unified model's ``p_s = (eta x, eta y, eta - xi_m)``,
docs/conventions.md §2.2), which falls on the cube face ``f`` whose axis is nearest (largest ``p_s
. z_f``):
the front face, or one of the four side faces turned 90 degrees about the camera's y or x
axis. The ray's pixel on that face is the pinhole projection ``u_f = f_F X_f / Z_f + u0_f``
of ``kRc p_s``. Each face is rendered only over the bounding box of the pixels it serves
(a side face needs less than its half nearest the front), the faces are laid side by side
in one atlas, and one ``cv2.remap`` (bilinear) per frame samples the atlas. The faces'
focal length ``f_F`` is ``face_scale`` over the finest angle between neighbouring fish-eye
pixels, so that the faces are at least as fine as the fish-eye everywhere.

Only the faces that see something are rendered, and only over the part that does
(``seen_windows`` of ``replicate.rendering.perspective``: the rectangles that bound the
boxes of the scene's shapes in the face's frustum); the rest of the atlas is empty space,
``BACKGROUND``, and the remap runs only over the fish-eye pixels that read a rendered part
(the box that bounds the fish-eye image of its outline). The faces are drawn by either
perspective renderer (``face_renderer``: TinyRenderer's by default, or the OpenGL one).

Supersampling: the remap fills a k times finer fish-eye image (the camera of
``supersampled(camera, k)``, exact for any model whose pixels are affine in ``(x, y)``),
whose k x k blocks are then averaged (cv2.INTER_AREA), as for the perspective renders.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from replicate.cameras import CameraModel
from replicate.cameras.perspective import PerspectiveCamera
from replicate.geometry import Array, inverse, rotation, transform_points
from replicate.rendering.perspective import (
    BACKGROUND,
    DOT_MARGIN,
    PerspectiveRenderer,
    Window,
    WindowRenderer,
    in_frustum,
    merged_boxes,
    seen_windows,
    supersampled,
)
from replicate.rendering.scene import scene_of

FACE_ROTATIONS_C: dict[str, Array] = {
    "front": np.eye(3),
    "right": rotation([0.0, np.pi / 2, 0.0]),  # z_k = +x_c
    "left": rotation([0.0, -np.pi / 2, 0.0]),  # z_k = -x_c
    "down": rotation([-np.pi / 2, 0.0, 0.0]),  # z_k = +y_c
    "up": rotation([np.pi / 2, 0.0, 0.0]),  # z_k = -y_c
}
"""The rotations cRk of the cube faces (frame k of a face) in the fish-eye's camera frame."""

BORDER = 2
"""Pixels kept around each face's bounding box, for the bilinear interpolation."""

MARGIN = 2
"""Pixels added around the part of the fish-eye image that reads a face's window."""

OUTLINE_POINTS = 33
"""Points on each side of a face's window (or edge of a shape's box) projected to bound the
fish-eye pixels it serves."""

EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])
"""The twelve edges of a box whose eight corners are indexed by their bits (x, y, z)."""


FaceFactory = Callable[[CameraModel, float, float], WindowRenderer]
"""A face renderer from its camera and its near and far planes (m)."""


def tiny_faces(camera: CameraModel, near: float, far: float) -> WindowRenderer:
    """TinyRenderer's faces, not supersampled (the fish-eye image is)."""
    return PerspectiveRenderer(camera, 1, near, far)


def finest_angle(rays: Array) -> float:
    """The smallest angle (rad) between the rays (H, W, 3) of adjacent pixels (NaN: none)."""
    dot_u = np.einsum("ijk,ijk->ij", rays[:, 1:], rays[:, :-1])
    dot_v = np.einsum("ijk,ijk->ij", rays[1:], rays[:-1])
    return float(np.arccos(min(np.nanmax(dot_u), np.nanmax(dot_v), 1.0)))


class FisheyeRenderer:
    """Grayscale images of a pybullet scene through any camera model (module docstring).

    ``supersampling`` is the factor k of the fish-eye image (module docstring); ``face_scale``
    the faces' resolution over the fine fish-eye's finest; ``face_renderer`` makes the
    renderer of each face. Pixels outside the model's domain are black."""

    def __init__(
        self,
        camera: CameraModel,
        supersampling: int = 2,
        face_scale: float = 1.0,
        near: float = 0.05,
        far: float = 5.0,
        face_renderer: FaceFactory = tiny_faces,
    ) -> None:
        if supersampling < 1:
            raise ValueError("FisheyeRenderer: supersampling must be a positive integer")
        self.camera = camera
        self.supersampling = supersampling
        self.near, self.far = near, far
        fine = supersampled(camera, supersampling)
        u, v = np.meshgrid(np.arange(fine.width), np.arange(fine.height))
        uv = np.stack([u, v], axis=-1).astype(float)
        with np.errstate(invalid="ignore"):  # pixels out of the model's domain
            rays = fine.lift(uv)
        valid = fine.liftable(uv) & np.all(np.isfinite(rays), axis=-1)
        rays = np.where(valid[..., None], rays, np.nan)
        focal = face_scale / finest_angle(rays)
        axes_c = np.stack([R[:, 2] for R in FACE_ROTATIONS_C.values()])
        face_of = np.argmax(np.nan_to_num(rays) @ axes_c.T, axis=-1)
        self.map_u = np.full(uv.shape[:2], -1.0, dtype=np.float32)
        self.map_v = np.full(uv.shape[:2], -1.0, dtype=np.float32)
        self._face_of = np.full(uv.shape[:2], -1, dtype=np.int8)  # the face serving a pixel
        self._faces: list[tuple[Array, WindowRenderer, int]] = []
        offset = 0
        for index, cRk in enumerate(FACE_ROTATIONS_C.values()):
            serves = valid & (face_of == index)
            if not serves.any():
                continue
            kP = rays[serves] @ cRk  # rows kRc p_s
            uv_f = focal * kP[:, :2] / kP[:, 2:]  # face pixels about the face axis
            lo = np.floor(uv_f.min(axis=0)) - BORDER
            hi = np.ceil(uv_f.max(axis=0)) + BORDER
            size = (hi - lo + 1).astype(int)
            face_camera = PerspectiveCamera(
                focal, focal, -lo[0], -lo[1], width=int(size[0]), height=int(size[1])
            )
            self._face_of[serves] = len(self._faces)
            self.map_u[serves] = uv_f[:, 0] - lo[0] + offset
            self.map_v[serves] = uv_f[:, 1] - lo[1]
            cMk = np.eye(4)
            cMk[:3, :3] = cRk
            self._faces.append((cMk, face_renderer(face_camera, near, far), offset))
            offset += face_camera.width
        height = max(r.camera.height for _, r, _ in self._faces)
        self._fine = fine
        self._atlas = np.full((height, offset), BACKGROUND, dtype=np.uint8)
        self._drawn: list[Window] = []  # the atlas's parts the last frame drew
        self._empty = self._remap(self.map_u, self.map_v)  # the image of empty space

    @property
    def face_cameras(self) -> list[CameraModel]:
        """The perspective cameras of the face renders, cropped to the pixels they serve."""
        return [renderer.camera for _, renderer, _ in self._faces]

    def windows(self, client: int, fMc: ArrayLike) -> list[list[Window]]:
        """The parts of each face that see the scene's shapes from ``fMc`` (``seen_windows``)."""
        corners_w = scene_of(client).corners_w(client)
        cMf = inverse(fMc)
        windows = []
        for cMk, renderer, _ in self._faces:
            corners_f = transform_points(inverse(cMk) @ cMf, corners_w)
            windows.append(seen_windows(renderer.camera, corners_f, self.near, self.far))
        return windows

    def render(self, client: int, fMc: ArrayLike, dots_only: bool = False) -> NDArray[np.uint8]:
        """The image (height x width, uint8) seen from the camera pose ``fMc`` (world frame f);
        with ``dots_only``, drawn only around the dots (``dot_regions``), the rest empty space,
        for the images that are not logged."""
        fMc = np.asarray(fMc, dtype=float)
        if dots_only:
            regions = self.dot_regions(client, fMc)
            windows = self._read_windows(regions)
        else:
            windows, regions = self.windows(client, fMc), []
        atlas = self._atlas
        for x, y, w, h in self._drawn:  # empty again what the last frame drew
            atlas[y : y + h, x : x + w] = BACKGROUND
        self._drawn = []
        for (cMk, renderer, offset), face_windows in zip(self._faces, windows, strict=True):
            for window in face_windows:
                x, y, w, h = window
                face = renderer.render(client, fMc @ cMk, window)
                atlas[y : y + h, offset + x : offset + x + w] = face
                self._drawn.append((offset + x, y, w, h))
                if dots_only:
                    continue
                x0, y0, x1, y1 = self._reading(cMk[:3, :3], renderer.camera, window)
                if x1 > x0 and y1 > y0:  # empty: the window lies outside the fish-eye's view
                    regions.append((x0, y0, x1, y1))
        image = self._empty.copy()
        for x0, y0, x1, y1 in merged_boxes(regions):
            image[y0:y1, x0:x1] = self._remap(self.map_u[y0:y1, x0:x1], self.map_v[y0:y1, x0:x1])
        if self.supersampling == 1:
            return image
        size = (self.camera.width, self.camera.height)
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)

    def dot_regions(self, client: int, fMc: Array) -> list[tuple[int, ...]]:
        """The boxes (x0, y0, x1, y1) of the fine fish-eye image around the dark shapes (the
        dots, ``Scene.dark``): each bounds the image of its shape's box (its twelve edges,
        ``OUTLINE_POINTS`` points each), grown by ``DOT_MARGIN`` pixels of the output image
        (what the dot detector reads, as ``seen_part``'s) and aligned to its pixels; the
        whole image where a box reaches outside the model's domain. A shape that no face
        sees (``in_frustum``) has none."""
        scene = scene_of(client)
        corners_c = transform_points(inverse(fMc), scene.corners_w(client)[scene.dark])
        faces = [(renderer.camera, inverse(cMk)) for cMk, renderer, _ in self._faces]
        seen = [
            in_frustum(f, transform_points(kMc, corners_c), self.near, self.far) for f, kMc in faces
        ]
        corners_c = corners_c[np.any(seen, axis=0)]
        t = np.linspace(0.0, 1.0, OUTLINE_POINTS)[:, None, None]
        ends = corners_c[:, EDGES]  # (n, 12, 2, 3)
        points = ends[:, None, :, 0] + t * (ends[:, None, :, 1] - ends[:, None, :, 0])
        camera, k = self.camera, self.supersampling
        size = np.array([camera.width, camera.height])
        if not np.all(camera.projectable(points)):
            return [(0, 0, k * camera.width, k * camera.height)]
        boxes = []
        for uv in camera.project(points).reshape(len(corners_c), -1, 2):
            lo = np.maximum(np.floor(uv.min(axis=0) + 0.5) - DOT_MARGIN, 0)
            hi = np.minimum(np.floor(uv.max(axis=0) + 0.5) + DOT_MARGIN + 1, size)
            boxes.append((*(k * lo).astype(int).tolist(), *(k * hi).astype(int).tolist()))
        return merged_boxes(boxes)

    def _read_windows(self, regions: list[tuple[int, ...]]) -> list[list[Window]]:
        """The windows of each face that the remap of the fine fish-eye boxes ``regions``
        reads: the pixels its bilinear interpolation samples, ``floor(map)`` and the next."""
        found: list[list[tuple[int, ...]]] = [[] for _ in self._faces]
        for x0, y0, x1, y1 in regions:
            served = self._face_of[y0:y1, x0:x1]
            map_u, map_v = self.map_u[y0:y1, x0:x1], self.map_v[y0:y1, x0:x1]
            for index in np.unique(served[served >= 0]):
                _, renderer, offset = self._faces[index]
                here = served == index
                u, v = np.floor(map_u[here]) - offset, np.floor(map_v[here])
                face = renderer.camera
                lo = np.maximum([u.min(), v.min()], 0).astype(int)
                hi = np.minimum([u.max() + 2, v.max() + 2], [face.width, face.height])
                found[index].append((*lo.tolist(), *hi.astype(int).tolist()))
        return [[(a, b, c - a, d - b) for a, b, c, d in merged_boxes(f)] for f in found]

    def _remap(self, map_u: Array, map_v: Array) -> NDArray[np.uint8]:
        """The atlas sampled (bilinearly) at the pixels ``(map_u, map_v)``; black outside."""
        return cv2.remap(
            self._atlas,
            map_u,
            map_v,
            interpolation=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )

    def _reading(self, cRk: Array, face: CameraModel, window: Window) -> tuple[int, ...]:
        """The box (x0, y0, x1, y1) of the fine fish-eye pixels that read ``window`` of a
        face: it bounds the image through the fish-eye of the window's outline, grown by the
        pixel the bilinear interpolation reads beyond it and ``MARGIN``."""
        x, y, w, h = window
        t = np.linspace(0.0, 1.0, OUTLINE_POINTS)
        u = np.concatenate(
            [
                x - 1 + (w + 1) * t,
                np.full_like(t, x + w),
                x + w - (w + 1) * t,
                np.full_like(t, x - 1),
            ]
        )
        v = np.concatenate(
            [
                np.full_like(t, y - 1),
                y - 1 + (h + 1) * t,
                np.full_like(t, y + h),
                y + h - (h + 1) * t,
            ]
        )
        kP = np.stack([(u - face.u0) / face.fu, (v - face.v0) / face.fv, np.ones_like(u)], axis=-1)
        cP = kP @ cRk.T
        fine = self._fine
        if not np.all(fine.projectable(cP)):
            return (0, 0, fine.width, fine.height)
        uv = fine.project(cP)
        lo = np.clip(np.floor(uv.min(axis=0)) - MARGIN, 0, [fine.width, fine.height])
        hi = np.clip(np.ceil(uv.max(axis=0)) + MARGIN + 1, 0, [fine.width, fine.height])
        return (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1]))
