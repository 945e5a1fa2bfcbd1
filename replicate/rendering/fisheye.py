"""Unified-model (fish-eye) images of a pybullet scene, through a cube map of perspective renders.

The paper's fish-eye (SPEC 6, xi_m = 1.71) sees up to about 85 degrees off its axis, more
than one perspective render covers. Each fish-eye pixel centre is lifted to its ray on the
unit sphere, ``p_s = (eta x, eta y, eta - xi_m)`` (SPEC 6, ``CameraModel.lift``), which falls
on the cube face ``f`` whose axis is nearest (largest ``p_s . z_f``): the front face, or
one of the four side faces turned 90 degrees about the camera's y or x axis. The ray's
pixel on that face is the pinhole projection ``u_f = f_F X_f / Z_f + u0_f`` of
``fRc p_s``. Each face is rendered only over the bounding box of the pixels it serves
(a side face needs less than its half nearest the front), the faces are laid side by side
in one atlas, and one ``cv2.remap`` (bilinear) per frame samples the atlas. The faces'
focal length ``f_F`` is ``face_scale`` over the finest angle between neighbouring fish-eye
pixels, so that the faces are at least as fine as the fish-eye everywhere.

Supersampling: the remap fills a k times finer fish-eye image (the camera of
``supersampled(camera, k)``, exact for any model whose pixels are affine in ``(x, y)``),
whose k x k blocks are then averaged (cv2.INTER_AREA), as for the perspective renders.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from replicate.cameras import CameraModel
from replicate.geometry import Array, rotation
from replicate.rendering.perspective import PerspectiveRenderer, supersampled

FACE_ROTATIONS_C: dict[str, Array] = {
    "front": np.eye(3),
    "right": rotation([0.0, np.pi / 2, 0.0]),  # z_f = +x_c
    "left": rotation([0.0, -np.pi / 2, 0.0]),  # z_f = -x_c
    "down": rotation([-np.pi / 2, 0.0, 0.0]),  # z_f = +y_c
    "up": rotation([np.pi / 2, 0.0, 0.0]),  # z_f = -y_c
}
"""The rotations cRf of the cube faces in the fish-eye's camera frame."""

BORDER = 2
"""Pixels kept around each face's bounding box, for the bilinear interpolation."""


def finest_angle(rays: Array) -> float:
    """The smallest angle (rad) between the rays (H, W, 3) of adjacent pixels (NaN: none)."""
    dot_u = np.einsum("ijk,ijk->ij", rays[:, 1:], rays[:, :-1])
    dot_v = np.einsum("ijk,ijk->ij", rays[1:], rays[:-1])
    return float(np.arccos(min(np.nanmax(dot_u), np.nanmax(dot_v), 1.0)))


class FisheyeRenderer:
    """Grayscale images of a pybullet scene through a unified-model camera (module docstring).

    ``supersampling`` is the factor k of the fish-eye image (module docstring); ``face_scale``
    the faces' resolution over the fine fish-eye's finest. Pixels outside the model's
    domain are black."""

    def __init__(
        self,
        camera: CameraModel,
        supersampling: int = 2,
        face_scale: float = 1.0,
        near: float = 0.05,
        far: float = 5.0,
    ) -> None:
        if supersampling < 1:
            raise ValueError("FisheyeRenderer: supersampling must be a positive integer")
        self.camera = camera
        self.supersampling = supersampling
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
        self._faces: list[tuple[Array, PerspectiveRenderer, int]] = []
        offset = 0
        for index, cRf in enumerate(FACE_ROTATIONS_C.values()):
            serves = valid & (face_of == index)
            if not serves.any():
                continue
            P_f = rays[serves] @ cRf  # rows fRc p_s
            uv_f = focal * P_f[:, :2] / P_f[:, 2:]  # face pixels about the face axis
            lo = np.floor(uv_f.min(axis=0)) - BORDER
            hi = np.ceil(uv_f.max(axis=0)) + BORDER
            size = (hi - lo + 1).astype(int)
            face_camera = CameraModel(
                focal, focal, -lo[0], -lo[1], width=int(size[0]), height=int(size[1])
            )
            self.map_u[serves] = uv_f[:, 0] - lo[0] + offset
            self.map_v[serves] = uv_f[:, 1] - lo[1]
            cMf = np.eye(4)
            cMf[:3, :3] = cRf
            self._faces.append((cMf, PerspectiveRenderer(face_camera, 1, near, far), offset))
            offset += face_camera.width
        self._atlas_shape = (max(r.camera.height for _, r, _ in self._faces), offset)

    @property
    def face_cameras(self) -> list[CameraModel]:
        """The perspective cameras of the face renders, cropped to the pixels they serve."""
        return [renderer.camera for _, renderer, _ in self._faces]

    def render(self, client: int, wMc: ArrayLike) -> NDArray[np.uint8]:
        """The image (height x width, uint8) seen from the camera pose ``wMc`` (world frame)."""
        wMc = np.asarray(wMc, dtype=float)
        atlas = np.zeros(self._atlas_shape, dtype=np.uint8)
        for cMf, renderer, offset in self._faces:
            face = renderer.render(client, wMc @ cMf)
            atlas[: face.shape[0], offset : offset + face.shape[1]] = face
        image = cv2.remap(
            atlas,
            self.map_u,
            self.map_v,
            interpolation=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        if self.supersampling == 1:
            return image
        size = (self.camera.width, self.camera.height)
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)
