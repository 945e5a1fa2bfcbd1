"""Logs that open in Foxglove: the schemas of the Foxglove channels carry the names and
properties of Foxglove's published JSON schemas (github.com/foxglove/foxglove-sdk,
schemas/jsonschema), every message validates against its logged schema, /image_annotations
against the published ImageAnnotations schema restated here, the annotations, joint states,
robot description and camera path say what they should, the fish-eye's kannala_brandt
calibration projects as the unified model does, and the layout in docs/ names channels and
fields that the logs have."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from replicate import foxglove
from replicate.annotations import MAX_VERTICES
from replicate.channels import CHANNELS
from replicate.experiments import resolve
from replicate.log import SERVO_SCHEMA
from replicate.platforms.arm import CAMERA_PATH_POSES

LAYOUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json"
_TIME = {"sec", "nsec"}
FOXGLOVE = {  # schema name -> its properties, as Foxglove publishes them
    "foxglove.CompressedImage": {"timestamp", "frame_id", "data", "format"},
    "foxglove.CameraCalibration": {
        "timestamp", "frame_id", "width", "height", "distortion_model", "D", "K", "R", "P",
    },
    "foxglove.FrameTransforms": {"transforms"},
    "foxglove.ImageAnnotations": {"circles", "points", "texts"},
    "foxglove.JointStates": {"timestamp", "joints"},
    "foxglove.PosesInFrame": {"timestamp", "frame_id", "poses"},
    "std_msgs/String": {"data"},
}  # fmt: skip


def _strict(properties: dict, required: list[str] | None = None) -> dict:
    """An object of exactly these properties (Foxglove's schema allows others; ours write
    none), all required unless said."""
    return {
        "type": "object",
        "properties": properties,
        "required": list(properties) if required is None else required,
        "additionalProperties": False,
    }


_N = {"type": "number"}
_STAMP = _strict(
    {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    }
)
_COLOR = _strict({c: {"type": "number", "minimum": 0, "maximum": 1} for c in "rgba"})
_POINT2 = _strict({"x": _N, "y": _N})
PUBLISHED_IMAGE_ANNOTATIONS = _strict({  # Foxglove's ImageAnnotations.json, restated
    "timestamp": _STAMP,
    "circles": {"type": "array", "items": _strict({
        "timestamp": _STAMP, "position": _POINT2, "diameter": _N, "thickness": _N,
        "fill_color": _COLOR, "outline_color": _COLOR,
    })},
    "points": {"type": "array", "items": _strict({
        "timestamp": _STAMP, "type": {"enum": [0, 1, 2, 3, 4]},
        "points": {"type": "array", "items": _POINT2},
        "outline_color": _COLOR, "outline_colors": {"type": "array", "items": _COLOR},
        "fill_color": _COLOR, "thickness": _N,
    })},
    "texts": {"type": "array", "items": _strict({
        "timestamp": _STAMP, "position": _POINT2, "text": {"type": "string"}, "font_size": _N,
        "text_color": _COLOR, "background_color": _COLOR,
    })},
}, required=["circles", "points", "texts"])  # fmt: skip
FRAME_TRANSFORM = {"timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"}


@pytest.fixture(scope="module")
def robot_log(shipped_runs) -> tuple[dict, dict]:
    """{topic: schema} and {topic: [messages]} of run B1."""
    _, log = shipped_runs("B1", "sp")
    schemas, messages = {}, {}
    with log.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            schemas[channel.topic] = (schema.name, json.loads(schema.data))
            messages.setdefault(channel.topic, []).append(json.loads(message.data))
    return schemas, messages


def test_foxglove_channels_use_foxglove_schemas(robot_log):
    schemas, _ = robot_log
    by_topic = {
        "/image": "foxglove.CompressedImage",
        "/camera_calibration": "foxglove.CameraCalibration",
        "/tf": "foxglove.FrameTransforms",
        "/image_annotations": "foxglove.ImageAnnotations",
        "/joint_states": "foxglove.JointStates",
        "/camera_path": "foxglove.PosesInFrame",
        "/robot_description": "std_msgs/String",
    }
    for topic, name in by_topic.items():
        logged_name, schema = schemas[topic]
        assert logged_name == schema["title"] == name
        assert set(schema["properties"]) == FOXGLOVE[name]
        if "timestamp" in schema["properties"]:
            assert set(schema["properties"]["timestamp"]["properties"]) == _TIME
    item = schemas["/tf"][1]["properties"]["transforms"]["items"]
    assert item["title"] == "foxglove.FrameTransform" and set(item["properties"]) == FRAME_TRANSFORM
    assert set(item["properties"]["rotation"]["properties"]) == {"x", "y", "z", "w"}
    assert schemas["/image"][1]["properties"]["data"]["contentEncoding"] == "base64"


def test_every_message_validates_against_its_logged_schema(robot_log):
    schemas, messages = robot_log
    for topic, (_, schema) in schemas.items():
        validator = jsonschema.Draft202012Validator(schema)
        for m in messages[topic]:
            validator.validate(m)
    assert {m["format"] for m in messages["/image"]} == {"png"}


def test_layout_shows_image_scene_and_servo_plots(robot_log):
    schemas, messages = robot_log
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]

    def leaves(node) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    image = next(c for k, c in panels.items() if k.startswith("Image!"))["imageMode"]
    assert (image["imageTopic"], image["calibrationTopic"]) == ("/image", "/camera_calibration")
    assert set(image["annotations"]) == {"/image_annotations"} <= set(schemas)
    scene = next(c for k, c in panels.items() if k.startswith("3D!"))
    assert all(scene["topics"][topic]["visible"] for topic in ("/tf", "/camera_path"))
    assert set(scene["topics"]) <= set(schemas)
    (urdf,) = (layer for layer in scene["layers"].values() if layer["layerId"] == "foxglove.Urdf")
    assert (urdf["sourceType"], urdf["controlMode"]) == ("topic", "jointStates")
    assert {urdf["topic"], urdf["jointStatesTopic"]} <= set(schemas)
    frames = {t["child_frame_id"] for t in messages["/tf"][0]["transforms"]}
    assert scene["followTf"] in frames
    paths = [p["value"] for k, c in panels.items() if k.startswith("Plot!") for p in c["paths"]]
    assert {f"/servo.e[{i}]" for i in range(6)} | {f"/servo.v[{i}]" for i in range(6)} <= set(paths)
    for path in paths:  # every plotted path exists in the log's /servo messages
        topic, field, index = re.fullmatch(r"(/\w+)\.(\w+)(?:\[(\d)\])?", path).groups()
        assert topic in schemas and field in SERVO_SCHEMA["properties"]
        value = messages[topic][0][field]
        assert isinstance(value[int(index)] if index else value, float)


def _plus_half(pixels) -> list[dict]:
    """Pixels as Foxglove's image coordinates (origin at the top-left pixel's corner)."""
    return [{"x": round(u + 0.5, 2), "y": round(v + 0.5, 2)} for u, v in pixels]


def test_image_annotations_are_a_registered_channel():
    assert CHANNELS["image_annotations"].topic == "/image_annotations"
    assert CHANNELS["image_annotations"].schema is foxglove.IMAGE_ANNOTATIONS


def test_image_annotations_validate_against_foxglove_published_schema(robot_log):
    _, messages = robot_log
    validator = jsonschema.Draft202012Validator(PUBLISHED_IMAGE_ANNOTATIONS)
    for m in messages["/image_annotations"]:
        validator.validate(m)
    assert len(messages["/image_annotations"]) == len(messages["/image"])


def test_image_annotations_show_dots_desired_dots_gates_and_trajectories(robot_log):
    _, messages = robot_log
    exp = resolve("B1")
    pixels = [m["pixels"] for m in messages["/points"]]
    desired = exp.camera.project((exp.cdMo.M[:3, :3] @ exp.points.T).T + exp.cdMo.M[:3, 3])
    for k, m in enumerate(messages["/image_annotations"]):
        *strips, aimed, detected = m["points"]
        assert [s["type"] for s in strips] == [foxglove.LINE_STRIP] * 3
        assert (aimed["type"], detected["type"]) == (foxglove.POINTS, foxglove.POINTS)
        assert detected["points"] == _plus_half(pixels[k])
        uv = np.array([[p["x"] - 0.5, p["y"] - 0.5] for p in aimed["points"]])
        assert np.abs(uv - desired).max() < 0.5  # the desired image's dots, as detected
        gates = m["circles"]
        assert [c["diameter"] for c in gates] == [2 * exp.platform_config.gate_px] * 3
        assert [c["position"] for c in gates] == _plus_half(pixels[max(k - 1, 0)])
        for i, strip in enumerate(strips):
            assert 1 <= len(strip["points"]) <= MAX_VERTICES + 1
            assert strip["points"][0] == _plus_half(pixels[0])[i]
            assert strip["points"][-1] == _plus_half(pixels[k])[i]


def test_thinned_history_stays_short_and_ends_at_the_last_value():
    history = foxglove.Thinned(8)
    for k in range(1000):
        history.add(k, k)
        kept = history.items()
        assert len(kept) <= 9 and kept[0] == 0 and kept[-1] == k
        assert len(set(np.diff(kept[:-1]))) <= 1  # evenly spaced


def test_joint_states_robot_description_and_camera_path(robot_log):
    _, messages = robot_log
    (description,) = messages["/robot_description"]
    urdf = ET.fromstring(description["data"])
    assert not urdf.findall(".//inertial") and not urdf.findall(".//collision")
    movable = [j.get("name") for j in urdf.iter("joint") if j.get("type") != "fixed"]
    for states, joints in zip(messages["/joint_states"], messages["/joints"], strict=True):
        assert [j["name"] for j in states["joints"]] == movable
        assert [j["position"] for j in states["joints"]] == joints["q"]
    tf = {(t["parent_frame_id"], t["child_frame_id"]): t for t in messages["/tf"][-1]["transforms"]}
    assert ("base", "base_link") in tf  # the URDF's root link, where the model hangs
    path = messages["/camera_path"][-1]
    assert path["frame_id"] == "base" and 2 <= len(path["poses"]) <= CAMERA_PATH_POSES + 1
    fMe, eMc = (_matrix(tf[key]) for key in [("base", "e"), ("e", "camera")])
    position = path["poses"][-1]["position"]
    assert np.allclose([position[a] for a in "xyz"], (fMe @ eMc)[:3, 3], atol=1e-4)


def _matrix(transform: dict) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    M = np.eye(4)
    M[:3, :3] = Rotation.from_quat([transform["rotation"][a] for a in "xyzw"]).as_matrix()
    M[:3, 3] = [transform["translation"][a] for a in "xyz"]
    return M


def test_fisheye_calibration_is_kannala_brandt_projecting_as_the_unified_model():
    camera = resolve("B5").camera
    calibration = foxglove.camera_calibration(0.0, "camera", camera)
    assert calibration["distortion_model"] == "kannala_brandt" and len(calibration["D"]) == 4
    P = np.random.default_rng(0).normal(size=(4000, 3))
    P[:, 2] = np.abs(P[:, 2])
    uv = camera.project(P)
    seen = camera.in_image(uv)
    K = np.reshape(calibration["K"], (3, 3))
    kb, _ = cv2.fisheye.projectPoints(
        P[seen].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(calibration["D"])
    )
    assert seen.sum() > 500 and np.abs(kb.reshape(-1, 2) - uv[seen]).max() < 0.01  # px
    assert foxglove.camera_calibration(0.0, "camera", resolve("B1").camera)["D"] == [0.0] * 5
