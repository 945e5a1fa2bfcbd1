"""Camera models by name (``camera.model`` in an experiment file and in a log).

A camera model is one module: a ``replicate.cameras.base.CameraModel``, a frozen dataclass
of its parameters whose fields are the keys of its [camera] section, that projects, lifts,
says whether it is a pinhole and how Foxglove states it; one line here registers it. Its
name is its ``kind``: a log names its camera's model (``CameraModel.description``) and
is read back by that name (``described_camera``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import Field, fields, replace
from typing import Any

from replicate.cameras.base import CameraModel
from replicate.config import ExperimentError, Table, key_of, read_fields
from replicate.registry import Registry

CAMERA_MODELS: Registry[type[CameraModel]] = Registry("camera model")
CAMERA_MODELS.add("perspective", "replicate.cameras.perspective:PerspectiveCamera")
CAMERA_MODELS.add("unified", "replicate.cameras.unified:UnifiedCamera")

OLDER_LOGS = "unified"
"""The model of a logged camera that names none (logs older than the name): the one model
they had, its kind told by its xi_m."""


IMAGE_KEYS = ("width", "height")
"""The keys of a camera that are its image's, not its calibration's: a believed camera
has the true one's."""


def calibration_fields(model: type[CameraModel] | CameraModel) -> list[Field]:
    """The fields of a camera model that a believed camera may set: its keys but its
    image's."""
    return [f for f in fields(model) if key_of(f) is not None and f.name not in IMAGE_KEYS]


def read_camera(t: Table) -> tuple[CameraModel, CameraModel | None]:
    """The camera of an experiment's [camera] table, read by its model's fields, and the
    camera the controller believes ([camera.believed], ``read_believed``)."""
    c = t.table("camera")
    camera = read_fields(CAMERA_MODELS[c.choice("model", CAMERA_MODELS.names())], c)
    believed = read_believed(c, camera)
    c.done()
    return camera, believed


def read_believed(c: Table, camera: CameraModel) -> CameraModel | None:
    """The [camera.believed] sub-table: any of the camera's own keys but its image's
    (``IMAGE_KEYS``), each bounded by its field's key, the true camera's value where
    absent; None where it is absent or believes the true camera (exact calibration)."""
    if "believed" not in c.data:
        return None
    b = c.table("believed")
    for key, row in believed_keys(type(camera)).items():  # what the docs list, not 600.0
        b.ranges.setdefault(key, row)
    values = {f.name: key_of(f).read(b, f.name, getattr(camera, f.name))
              for f in calibration_fields(camera)}  # fmt: skip
    try:
        believed = replace(camera, **values)
    except ExperimentError as exc:  # a lens that folds the image: say which camera's
        raise ExperimentError(f"camera.believed{str(exc).removeprefix('camera')}") from None
    b.done()
    return None if believed == camera else believed


def believed_keys(model: type[CameraModel]) -> dict[str, tuple[str, str, str]]:
    """The keys of [camera.believed] for ``model`` as docs/experiment-format.md lists them,
    each defaulting to the true camera's value."""
    return {
        f"camera.believed.{f.name}": (key_of(f).kind, str(key_of(f).bounds), "the camera's")
        for f in calibration_fields(model)
    }


def camera_class(name: str | None) -> type[CameraModel]:
    """The class of a logged camera whose model is ``name`` (None: ``OLDER_LOGS``)."""
    return CAMERA_MODELS[OLDER_LOGS if name is None else name]


def described_camera(description: Mapping[str, Any]) -> CameraModel:
    """The camera of a logged description, ``{"model": name, **parameters}``
    (``CameraModel.description``), made by its model's class."""
    parameters = {k: v for k, v in description.items() if k != "model"}
    return camera_class(description.get("model"))(**parameters)


__all__ = [
    "CAMERA_MODELS",
    "CameraModel",
    "believed_keys",
    "camera_class",
    "described_camera",
    "read_camera",
]
