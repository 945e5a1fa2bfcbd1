"""Camera models by name (``camera.model`` in an experiment file).

A camera model is one module with a ``read(table) -> camera`` function for its [camera]
section, registered here with one line; the camera it returns projects points of its
frame to pixels and lifts pixels to unit vectors on the sphere (``CameraModel``'s methods:
``project``, ``projectable``, ``lift``, ``liftable``, ``in_image``; ``kind`` names it in
logs, and the renderer draws a "perspective" camera directly, any other through a cube
map and its ``lift``).
"""

from __future__ import annotations

from collections.abc import Callable

from replicate.cameras.unified import CameraModel
from replicate.config import Table
from replicate.registry import Registry

CAMERA_MODELS: Registry[Callable[[Table], CameraModel]] = Registry("camera model")
CAMERA_MODELS.add("perspective", "replicate.cameras.perspective:read")
CAMERA_MODELS.add("unified", "replicate.cameras.unified:read")


def read_camera(t: Table) -> CameraModel:
    """The camera of an experiment's [camera] table, read by its model's own reader."""
    c = t.table("camera")
    camera = CAMERA_MODELS[c.choice("model", CAMERA_MODELS.names())](c)
    c.done()
    return camera


__all__ = ["CAMERA_MODELS", "CameraModel", "read_camera"]
