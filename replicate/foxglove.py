"""Foxglove's well-known message types in their JSON-Schema form, and their payloads, so that
logs open in Foxglove with images, calibration and transforms working.

The schemas restate those published by Foxglove (github.com/foxglove/schemas,
schemas/jsonschema); bytes travel as base64 strings, as JSON encoding requires.
"""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from replicate.cameras import CameraModel
from replicate.geometry import Array

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_NUMBERS = {"type": "array", "items": {"type": "number"}}
_XYZ = {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}

COMPRESSED_IMAGE = {
    "title": "foxglove.CompressedImage",
    "description": "A compressed image",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}
CAMERA_CALIBRATION = {
    "title": "foxglove.CameraCalibration",
    "description": "Camera calibration parameters",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "width": {"type": "integer", "minimum": 0},
        "height": {"type": "integer", "minimum": 0},
        "distortion_model": {"type": "string"},
        "D": _NUMBERS,
        "K": {**_NUMBERS, "minItems": 9, "maxItems": 9},
        "R": {**_NUMBERS, "minItems": 9, "maxItems": 9},
        "P": {**_NUMBERS, "minItems": 12, "maxItems": 12},
    },
}
FRAME_TRANSFORMS = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": {
                "title": "foxglove.FrameTransform",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": {"type": "object", "properties": _XYZ},
                    "rotation": {
                        "type": "object",
                        "properties": {**_XYZ, "w": {"type": "number"}},
                    },
                },
            },
        }
    },
}


def timestamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def compressed_image(t: float, frame_id: str, image: NDArray[np.uint8]) -> dict[str, Any]:
    """A PNG-encoded image, bytes as base64."""
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise ValueError("could not PNG-encode the image")
    return {
        "timestamp": timestamp(t),
        "frame_id": frame_id,
        "data": base64.b64encode(png.tobytes()).decode(),
        "format": "png",
    }


def camera_calibration(t: float, frame_id: str, camera: CameraModel) -> dict[str, Any]:
    """The linear part of the camera model (K, P); the unified model's xi_m has no Foxglove
    field and is stated in the experiment metadata (camera.xi_m)."""
    K = camera.K
    return {
        "timestamp": timestamp(t),
        "frame_id": frame_id,
        "width": camera.width,
        "height": camera.height,
        "distortion_model": "plumb_bob",
        "D": [0.0] * 5,
        "K": K.ravel().tolist(),
        "R": np.eye(3).ravel().tolist(),
        "P": np.hstack([K, np.zeros((3, 1))]).ravel().tolist(),
    }


def frame_transforms(t: float, transforms: dict[tuple[str, str], Array]) -> dict[str, Any]:
    """foxglove.FrameTransforms from {(parent, child): parentMchild}."""
    from scipy.spatial.transform import Rotation  # on first use: scipy is 0.2 s of start-up

    stamp = timestamp(t)
    items = []
    for (parent, child), M in transforms.items():
        qx, qy, qz, qw = Rotation.from_matrix(M[:3, :3]).as_quat()
        x, y, z = M[:3, 3]
        items.append(
            {
                "timestamp": stamp,
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": float(x), "y": float(y), "z": float(z)},
                "rotation": {"x": float(qx), "y": float(qy), "z": float(qz), "w": float(qw)},
            }
        )
    return {"transforms": items}
