"""Foxglove's well-known message types in their JSON-Schema form, and their payloads, so that
logs open in Foxglove with images, calibration, annotations, transforms, joints and the
robot's model working.

The schemas restate those published by Foxglove (github.com/foxglove/foxglove-sdk,
schemas/jsonschema); bytes travel as base64 strings, as JSON encoding requires. The robot
description is a ``std_msgs/String``: the one schema the URDF layer of Foxglove's 3D panel
reads from a topic.
"""

from __future__ import annotations

import base64
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path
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
_NUMBER = {"type": "number"}
_COLOR = {
    "title": "foxglove.Color",
    "type": "object",
    "properties": {c: _NUMBER for c in "rgba"},
    "required": list("rgba"),
}
_POINT2 = {
    "title": "foxglove.Point2",
    "type": "object",
    "properties": {"x": _NUMBER, "y": _NUMBER},
    "required": ["x", "y"],
}
_POINTS_TYPE = {  # foxglove.PointsAnnotationType
    "title": "foxglove.PointsAnnotationType",
    "oneOf": [
        {"title": name, "const": value}
        for value, name in enumerate(["UNKNOWN", "POINTS", "LINE_LOOP", "LINE_STRIP", "LINE_LIST"])
    ],
}
POINTS, LINE_STRIP = 1, 3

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


IMAGE_ANNOTATIONS = {
    "title": "foxglove.ImageAnnotations",
    "description": "Array of annotations for a 2D image",
    "type": "object",
    "properties": {
        "circles": {
            "type": "array",
            "items": {
                "title": "foxglove.CircleAnnotation",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "position": _POINT2,
                    "diameter": _NUMBER,
                    "thickness": _NUMBER,
                    "fill_color": _COLOR,
                    "outline_color": _COLOR,
                },
                "required": [
                    "timestamp", "position", "diameter", "thickness", "fill_color", "outline_color"
                ],
            },
        },
        "points": {
            "type": "array",
            "items": {
                "title": "foxglove.PointsAnnotation",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "type": _POINTS_TYPE,
                    "points": {"type": "array", "items": _POINT2},
                    "outline_color": _COLOR,
                    "outline_colors": {"type": "array", "items": _COLOR},
                    "fill_color": _COLOR,
                    "thickness": _NUMBER,
                },
                "required": [
                    "timestamp", "type", "points", "outline_color", "outline_colors",
                    "fill_color", "thickness",
                ],
            },
        },
        "texts": {"type": "array", "items": {"title": "foxglove.TextAnnotation", "type": "object"}},
    },
    "required": ["circles", "points", "texts"],
}  # fmt: skip
JOINT_STATES = {
    "title": "foxglove.JointStates",
    "description": "The state of a set of joints at a given time.",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "joints": {
            "type": "array",
            "items": {
                "title": "foxglove.JointState",
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "position": _NUMBER,
                    "velocity": _NUMBER,
                },
                "required": ["name"],
            },
        },
    },
    "required": ["timestamp", "joints"],
}
POSES_IN_FRAME = {
    "title": "foxglove.PosesInFrame",
    "description": "An array of timestamped poses for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "poses": {
            "type": "array",
            "items": {
                "title": "foxglove.Pose",
                "type": "object",
                "properties": {
                    "position": {"type": "object", "properties": _XYZ},
                    "orientation": {"type": "object", "properties": {**_XYZ, "w": _NUMBER}},
                },
            },
        },
    },
}
STRING = {
    "title": "std_msgs/String",
    "description": "A string: the URDF text, which Foxglove's URDF layer reads from a topic",
    "type": "object",
    "properties": {"data": {"type": "string"}},
    "required": ["data"],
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
    """The camera as Foxglove models it: its model's distortion model, coefficients and K
    (``CameraModel.calibration``)."""
    model, D, K = camera.calibration()
    return {
        "timestamp": timestamp(t),
        "frame_id": frame_id,
        "width": camera.width,
        "height": camera.height,
        "distortion_model": model,
        "D": D,
        "K": K.ravel().tolist(),
        "R": np.eye(3).ravel().tolist(),
        "P": np.hstack([K, np.zeros((3, 1))]).ravel().tolist(),
    }


def quaternion(M: Array) -> dict[str, float]:
    """The rotation of the 4x4 transform M as Foxglove's {x, y, z, w}."""
    qx, qy, qz, qw = _quaternion(np.ascontiguousarray(M[:3, :3], dtype=float).tobytes())
    return {"x": qx, "y": qy, "z": qz, "w": qw}


@lru_cache(maxsize=4096)
def _quaternion(R: bytes) -> tuple[float, float, float, float]:
    """scipy's quaternion of a rotation matrix, by its bytes: the /camera_path message
    repeats up to 64 past poses every step (arm.CAMERA_PATH_POSES), each converted once."""
    from scipy.spatial.transform import Rotation  # on first use: scipy is 0.2 s of start-up

    qx, qy, qz, qw = Rotation.from_matrix(np.frombuffer(R).reshape(3, 3)).as_quat()
    return float(qx), float(qy), float(qz), float(qw)


def vector(p: Array) -> dict[str, float]:
    """A 3-vector as Foxglove's {x, y, z}."""
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def frame_transforms(t: float, transforms: dict[tuple[str, str], Array]) -> dict[str, Any]:
    """foxglove.FrameTransforms from {(parent, child): parentMchild}."""
    stamp = timestamp(t)
    items = [
        {
            "timestamp": stamp,
            "parent_frame_id": parent,
            "child_frame_id": child,
            "translation": vector(M[:3, 3]),
            "rotation": quaternion(M),
        }
        for (parent, child), M in transforms.items()
    ]
    return {"transforms": items}


def poses_in_frame(t: float, frame_id: str, poses: list[Array]) -> dict[str, Any]:
    """foxglove.PosesInFrame of 4x4 poses in ``frame_id``, to 1e-4 (0.1 mm, a quaternion's
    components), enough for a drawing."""

    def rounded(xyz: dict[str, float]) -> dict[str, float]:
        return {axis: round(value, 4) for axis, value in xyz.items()}

    return {
        "timestamp": timestamp(t),
        "frame_id": frame_id,
        "poses": [
            {"position": rounded(vector(M[:3, 3])), "orientation": rounded(quaternion(M))}
            for M in poses
        ],
    }


def joint_states(t: float, names: tuple[str, ...], q: Array, dq: Array) -> dict[str, Any]:
    """foxglove.JointStates: each joint's name, position (rad) and velocity (rad/s)."""
    return {
        "timestamp": timestamp(t),
        "joints": [
            {"name": name, "position": float(q_j), "velocity": float(dq_j)}
            for name, q_j, dq_j in zip(names, q, dq, strict=True)
        ],
    }


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    """A foxglove.Color, components from 0 to 1."""
    return {"r": r, "g": g, "b": b, "a": a}


CLEAR = color(0.0, 0.0, 0.0, 0.0)


def point2(uv: Array) -> dict[str, float]:
    """A pixel in Foxglove's image coordinates, whose origin is the top-left corner of the
    top-left pixel: OpenCV's (u, v), which puts that pixel's centre at (0, 0), plus 0.5;
    to 0.01 px, enough for a drawing."""
    return {"x": round(float(uv[0]) + 0.5, 2), "y": round(float(uv[1]) + 0.5, 2)}


def circle(t: float, uv: Array, radius: float, outline: dict[str, float]) -> dict[str, Any]:
    """A foxglove.CircleAnnotation of ``radius`` px about the pixel ``uv``, unfilled."""
    return {
        "timestamp": timestamp(t),
        "position": point2(uv),
        "diameter": 2.0 * radius,
        "thickness": 1.0,
        "fill_color": CLEAR,
        "outline_color": outline,
    }


def points(
    t: float, kind: int, uv: Array, outline: dict[str, float], thickness: float
) -> dict[str, Any]:
    """A foxglove.PointsAnnotation of ``kind`` (POINTS, LINE_STRIP) through the pixels uv."""
    return {
        "timestamp": timestamp(t),
        "type": kind,
        "points": [point2(p) for p in uv],
        "outline_color": outline,
        "outline_colors": [],
        "fill_color": outline,
        "thickness": thickness,
    }


def robot_description(urdf: Path) -> tuple[str, str]:
    """The URDF as Foxglove's URDF layer draws it from a topic, and its root link: the
    visuals and joints only (no inertia, no collision shapes), each mesh as the file:// URI
    of the file pybullet loads (``mesh_uri``), which a topic cannot resolve relative to the
    URDF."""
    root = ET.parse(urdf).getroot()
    for link in root.iter("link"):
        for element in [*link.findall("inertial"), *link.findall("collision")]:
            link.remove(element)
    for mesh in root.iterfind(".//visual/geometry/mesh"):
        mesh.set("filename", mesh_uri(urdf.parent, mesh.get("filename", "")))
    for element in root.iter():
        element.tail = None
        if element.text is not None and not element.text.strip():
            element.text = None
    children = {j.find("child").get("link") for j in root.findall("joint")}
    base = next(link.get("name") for link in root.iter("link") if link.get("name") not in children)
    return ET.tostring(root, encoding="unicode"), base


def mesh_uri(folder: Path, filename: str) -> str:
    """A URDF's mesh ``filename`` as a file:// URI where the file is found as pybullet finds
    it (a path relative to the URDF's ``folder``, package://NAME/... within that folder);
    else as written."""
    name = filename.removeprefix("file://").removeprefix("package://")
    path = folder / name
    return path.resolve().as_uri() if path.is_file() else filename


class Thinned:
    """A run's history of one value per step, at most ``limit`` entries kept: past that
    every other one is dropped and the step between entries doubles; ``items`` ends with
    the last value added, so a message that repeats the history stays small however long
    the run."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._kept: list[Any] = []
        self._stride = 1
        self._last: Any = None

    def add(self, k: int, value: Any) -> None:
        """The value of step k (steps in order from 0)."""
        self._last = value
        if k % self._stride:
            return
        self._kept.append(value)
        if len(self._kept) > self.limit:
            self._kept = self._kept[::2]
            self._stride *= 2

    def items(self) -> list[Any]:
        if not self._kept:
            return []
        return self._kept if self._kept[-1] is self._last else [*self._kept, self._last]
