"""Logs that open in Foxglove: the schemas of /image, /camera_calibration and /tf carry the
names and properties of Foxglove's published JSON schemas (github.com/foxglove/schemas,
schemas/jsonschema), every message validates against its logged schema, and the layout in
docs/ names channels and fields that the logs have."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from replicate.log import SERVO_SCHEMA

LAYOUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json"
_TIME = {"sec", "nsec"}
FOXGLOVE = {  # schema name -> its properties, as Foxglove publishes them
    "foxglove.CompressedImage": {"timestamp", "frame_id", "data", "format"},
    "foxglove.CameraCalibration": {
        "timestamp", "frame_id", "width", "height", "distortion_model", "D", "K", "R", "P",
    },
    "foxglove.FrameTransforms": {"transforms"},
}  # fmt: skip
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
    scene = next(c for k, c in panels.items() if k.startswith("3D!"))
    assert scene["topics"]["/tf"]["visible"]
    frames = {t["child_frame_id"] for t in messages["/tf"][0]["transforms"]}
    assert scene["followTf"] in frames
    paths = [p["value"] for k, c in panels.items() if k.startswith("Plot!") for p in c["paths"]]
    assert {f"/servo.e[{i}]" for i in range(6)} | {f"/servo.v[{i}]" for i in range(6)} <= set(paths)
    for path in paths:  # every plotted path exists in the log's /servo messages
        topic, field, index = re.fullmatch(r"(/\w+)\.(\w+)(?:\[(\d)\])?", path).groups()
        assert topic in schemas and field in SERVO_SCHEMA["properties"]
        value = messages[topic][0][field]
        assert isinstance(value[int(index)] if index else value, float)
