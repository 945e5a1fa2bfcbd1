"""Logs made up for the analysis tests, independent of the feature sets, robots and servo
loop: a few steps of a run written through ``replicate.log.Recorder`` with any
``RunDescription`` (camera images too, as a robot run logs them), and an older log made
from any log by dropping the metadata keys that older versions did not write."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from replicate import foxglove
from replicate.cameras import CameraModel, described_camera
from replicate.geometry import Array, inverse, pose, transform_points
from replicate.log import CAMERA_POSE_SCHEMA, POINTS_SCHEMA, SERVO_SCHEMA, Recorder, RunDescription

JOINTS_SCHEMA = {"title": "replicate.Joints", "type": "object"}
CAMERA = {"model": "perspective", "fu": 600.0, "fv": 600.0, "u0": 320.0, "v0": 240.0,
          "width": 640, "height": 480, "xi_m": 0.0}  # fmt: skip
DESIRED = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.0, 0.1, 0.5], [0.1, 0.12, 0.55]])
"""The points in the desired camera frame, the first n_points of them."""
DESCRIPTION_KEYS = ("features", "labels", "n_points", "joint_names", "camera")


def unit_vectors(p_s: Array) -> Array:
    """Features that are the unit vectors themselves (ps0x, ps0y, ps0z, ps1x, ...)."""
    return p_s.ravel()


def perspective(p_s: Array) -> Array:
    """Features that are the points' perspective coordinates (x0, y0, x1, y1, ...)."""
    return (p_s[:, :2] / p_s[:, 2:]).ravel()


def synthetic_log(
    path: Path,
    description: RunDescription,
    value: Callable[[Array], Array],
    end: Iterable[float] = (0.0, 0.0, 0.0),
    steps: int = 12,
    cond_Lv: bool = False,
    images: tuple[str, ...] = (),
    name: str = "S",
) -> Path:
    """A run of ``steps`` control steps of the experiment ``name``: the camera goes in a
    straight line, turning, from (0.05, -0.03, -0.2) m in the desired camera frame to
    ``end``; s = value(p_s) and status ``converged`` on the last /servo message (wherever
    ``end`` is, as older logs wrote it); /joints where the description names joints,
    cond(L_v) where asked, and on each of ``images`` ("/image": every step,
    "/desired_image": step 0) a grey image of the camera's size, a black dot at each
    point's pixel (the desired pixels on /desired_image)."""
    camera = described_camera(description.camera)
    P_star = DESIRED[: description.n_points]
    s_star = value(P_star / np.linalg.norm(P_star, axis=1, keepdims=True))
    dt, n_joints = 0.1, len(description.joint_names)
    translations = np.linspace([0.05, -0.03, -0.2], list(end), steps)
    rotations = np.linspace([0.0, 0.0, 0.3], [0.0, 0.0, 0.0], steps)
    parameters = {k: v for k, v in camera.description().items() if k != "model"}
    experiment = {"name": name, "title": "synthetic", "camera": parameters}  # as logged
    with Recorder(path, json.dumps(experiment), description) as rec:
        for k, (translation, theta_u) in enumerate(zip(translations, rotations, strict=True)):
            t, last = k * dt, k == steps - 1
            cP = transform_points(inverse(pose(translation, theta_u)), P_star)
            p_s = cP / np.linalg.norm(cP, axis=1, keepdims=True)
            s = value(p_s)
            v = np.zeros(6) if last else np.r_[translations[k + 1] - translation, 0, 0, -0.3] / dt
            rec.write("/servo", t, {
                "t": t, "k": k, "s": s.tolist(), "s_star": s_star.tolist(),
                "e": (s - s_star).tolist(), "v": v.tolist(),
                "cond_Lv": 2.0 + 0.1 * k if cond_Lv else None, "saturated": False,
                "status": "converged" if last else None,
            }, SERVO_SCHEMA)  # fmt: skip
            rec.write("/camera_pose", t, {
                "t": t, "k": k, "translation": translation.tolist(),
                "theta_u": theta_u.tolist(), "points": cP.tolist(),
            }, CAMERA_POSE_SCHEMA)  # fmt: skip
            rec.write("/points", t, {
                "t": t, "k": k, "pixels": camera.project(cP).tolist(), "p_s": p_s.tolist(),
                "held": [],
            }, POINTS_SCHEMA)  # fmt: skip
            for topic in images:
                if topic == "/image" or k == 0:
                    image = dots(camera, P_star if topic == "/desired_image" else cP)
                    payload = foxglove.compressed_image(t, "camera", image)
                    rec.write(topic, t, payload, foxglove.COMPRESSED_IMAGE)
            if n_joints:
                q = np.linspace(-0.5, 0.5, n_joints) + 0.01 * k
                rec.write("/joints", t, {
                    "t": t, "k": k, "q": q.tolist(), "dq_commanded": [0.1] * n_joints,
                    "dq_measured": [0.1] * n_joints,
                }, JOINTS_SCHEMA)  # fmt: skip
    return path


def dots(camera: CameraModel, cP: Array) -> Array:
    """A light grey image of the camera's size, a black dot (3 px) where each point is."""
    image = np.full((camera.height, camera.width), 230, np.uint8)
    for u, v in np.rint(camera.project(cP)).astype(int):
        image[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] = 0
    return image


Edit = Callable[[str, dict], dict]


def rewritten(
    log: Path,
    out: Path,
    metadata: Callable[[dict[str, str]], dict[str, str]] = dict,
    message: Edit = lambda topic, m: m,
) -> Path:
    """``log`` copied to ``out`` through the mcap Writer (compressed chunks, a summary), its
    ``experiment`` metadata through ``metadata`` and each decoded message through
    ``message(topic, m)``, re-encoded as Python's json writes it (NaN and Infinity tokens
    included, as older logs hold them)."""
    with log.open("rb") as f, out.open("wb") as g:
        reader, writer = make_reader(f), Writer(g)
        writer.start()
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, metadata(dict(record.metadata)))
        channels: dict[int, int] = {}
        for schema, channel, m in reader.iter_messages(log_time_order=True):
            if channel.id not in channels:
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id
                )
            data = json.dumps(message(channel.topic, json.loads(m.data))).encode()
            writer.add_message(channels[channel.id], m.log_time, data, m.publish_time)
        writer.finish()
    return out


def older(log: Path, out: Path, drop: Iterable[str] = DESCRIPTION_KEYS) -> Path:
    """``log`` as an older version wrote it: its metadata without the keys ``drop``, and
    ``converged`` where the last status says ``other_minimum``; the same messages."""
    drop = set(drop)

    def status(topic: str, m: dict) -> dict:
        return m | {"status": "converged"} if m.get("status") == "other_minimum" else m

    return rewritten(
        log, out, lambda meta: {k: v for k, v in meta.items() if k not in drop}, status
    )
