"""Rendered images of the target for the simulated eye-in-hand camera.

The target (``urdf/target.urdf``): a white 0.7 x 0.7 x 0.005 m plate whose top face is the
plane z = 0 of the target frame o, with four black discs of radius ``DISC_RADIUS`` centred
at ``DISC_CENTRES_O`` (frame o): the corners of a 0.5 m square centred on o, 0.2 mm above
the plate (the centres of cylinders 0.2 mm thick floating 0.1 mm above it).
"""

from __future__ import annotations

import sys
from functools import cache
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from replicate.bullet import p
from replicate.cameras import CameraModel
from replicate.geometry import Array
from replicate.renderers import RENDERERS
from replicate.rendering.fisheye import FisheyeRenderer
from replicate.rendering.perspective import PerspectiveRenderer
from replicate.shipped import URDF_DIR

TARGET_URDF = str(URDF_DIR / "target.urdf")
DISC_RADIUS = 0.01
DISC_CENTRES_O: Array = np.array(
    [
        [0.25, 0.25, 0.0002],
        [-0.25, 0.25, 0.0002],
        [-0.25, -0.25, 0.0002],
        [0.25, -0.25, 0.0002],
    ]
)


class Renderer(Protocol):
    """What a platform holds: a camera model, and the images of a scene seen from a pose."""

    camera: CameraModel

    def render(self, client: int, fMc: ArrayLike, dots_only: bool = False) -> NDArray[np.uint8]:
        """The image seen from ``fMc``; ``dots_only``: an image in which only what the dot
        detector reads is drawn (for an image that is not logged)."""
        ...


def renderer_for(camera: CameraModel, supersampling: int = 2, kind: str = "auto") -> Renderer:
    """The renderer of a camera: perspective for a pinhole (``CameraModel.perspective``), else
    (a fish-eye, or a perspective camera with lens distortion) the cube map remapped through
    the model's ``lift`` (its faces drawn by the same renderer), drawn by the renderer
    ``kind`` (``RENDERERS``).
    ``auto`` without OpenGL says why on stderr, in one line, once per process; ``gl`` without
    it raises RuntimeError, with the reason and the packages that enable it."""
    if kind not in RENDERERS:
        raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}, not {kind!r}")
    if kind == "auto":
        kind = "tiny" if _no_gl() else "gl"
    if kind == "gl":
        from replicate.rendering.gl import GLRenderer, gl_faces

        if camera.perspective:
            return GLRenderer(camera, supersampling)
        return FisheyeRenderer(camera, supersampling, face_renderer=gl_faces)
    if camera.perspective:
        return PerspectiveRenderer(camera, supersampling)
    return FisheyeRenderer(camera, supersampling)


def _no_gl() -> bool:
    """Whether OpenGL is out of reach (``gl.unavailable``), said on stderr once per reason."""
    from replicate.rendering.gl import unavailable

    reason = unavailable()
    if reason is not None:
        _notice(reason)
    return reason is not None


@cache
def _notice(reason: str) -> None:
    from replicate.rendering.gl import ENABLE

    print(f"replicate: rendering with TinyRenderer (slower): {reason}; {ENABLE}", file=sys.stderr)


def load_target(client: int, fMo: ArrayLike | None = None) -> int:
    """Loads the target, fixed, with frame o at pose ``fMo`` (default identity); its body id."""
    fMo = np.eye(4) if fMo is None else np.asarray(fMo, dtype=float)
    return p.loadURDF(
        TARGET_URDF,
        basePosition=fMo[:3, 3].tolist(),
        baseOrientation=Rotation.from_matrix(fMo[:3, :3]).as_quat().tolist(),  # (x, y, z, w)
        useFixedBase=True,
        physicsClientId=client,
    )


__all__ = [
    "DISC_CENTRES_O",
    "DISC_RADIUS",
    "RENDERERS",
    "TARGET_URDF",
    "FisheyeRenderer",
    "PerspectiveRenderer",
    "Renderer",
    "load_target",
    "renderer_for",
]
