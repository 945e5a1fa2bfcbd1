"""One pandas DataFrame per channel, one row per message, flat named columns sized by the
run's description (``replicate.log.RunDescription``: feature labels, number of points, joint
names; docs/log-format.md lists the fields they come from):

- ``/servo``: t, k, ``s_<label>``, ``s_star_<label>``, ``e_<label>`` for each feature label
  (s_d01 ... s_xi_z for s_sp, e_x0 ... e_y2 for s_pp), vx vy vz (m/s), wx wy wz (rad/s),
  cond_Lv, saturated, status (null s, e and cond_Lv become NaN);
- ``/camera_pose``: t, k, tx ty tz (c*tc, m), tux tuy tuz (thetau(c*Rc), rad), and for each
  point i the point in the current camera frame Xi Yi Zi (m);
- ``/points``: t, k, for each point i ui vi (px), psix psiy psiz (unit vector) and heldi
  (the point was not seen and is held at its last position);
- ``/joints``: t, k, ``q_<joint>`` (rad), ``dq_cmd_<joint>`` and ``dq_<joint>`` (measured,
  rad/s) for each joint name;
- ``/tf``: t, and for each child frame ``<child>_tx _ty _tz`` (m) ``_qx _qy _qz _qw``;
- ``/camera_calibration``: t, width, height, fx fy cx cy (px), distortion_model;
- ``/image``: t, frame_id, format, bytes (the size of the encoded image; pixels not decoded);
- any other channel, and any field a later version adds to these: its JSON flattened,
  nested keys joined by ``_``, list items numbered.

``t`` is the message's own ``t`` where it has one, otherwise its log time (simulated, s).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from replicate.log import RunDescription

Row = dict[str, Any]
VELOCITY = ("vx", "vy", "vz", "wx", "wy", "wz")
POSE = ("tx", "ty", "tz", "tux", "tuy", "tuz")
POSITION = ("X{i}", "Y{i}", "Z{i}")  # /camera_pose, point i in the camera frame
PIXEL = ("u{i}", "v{i}")  # /points
UNIT = ("ps{i}x", "ps{i}y", "ps{i}z")  # /points


def named(field: str, names: Iterable[str]) -> list[str]:
    """The columns of a per-feature or per-joint ``field``: ``<field>_<name>`` each."""
    return [f"{field}_{name}" for name in names]


def of_point(pattern: Sequence[str], i: int) -> list[str]:
    """The columns of point i in one of POSITION, PIXEL, UNIT."""
    return [p.format(i=i) for p in pattern]


def _numbers(names: Iterable[str], values: list[Any] | None) -> Row:
    names = list(names)
    if values is None:
        return dict.fromkeys(names, np.nan)
    return {n: np.nan if v is None else float(v) for n, v in zip(names, values, strict=True)}


def _per_point(pattern: Sequence[str], rows: list[list[float]], n_points: int) -> Row:
    out: Row = {}
    for i, row in zip(range(n_points), rows, strict=True):
        out.update(_numbers(of_point(pattern, i), row))
    return out


# Each flattener pops the fields it names from the message; what is left (fields a later
# version adds) is flattened generically.


def _servo(m: Row, d: RunDescription) -> Row:
    cond = m.pop("cond_Lv")
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbers(named("s", d.labels), m.pop("s")),
        **_numbers(named("s_star", d.labels), m.pop("s_star")),
        **_numbers(named("e", d.labels), m.pop("e")),
        **_numbers(VELOCITY, m.pop("v")),
        "cond_Lv": np.nan if cond is None else cond,
        "status": m.pop("status"),
    }


def _camera_pose(m: Row, d: RunDescription) -> Row:
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbers(POSE, [*m.pop("translation"), *m.pop("theta_u")]),
        **_per_point(POSITION, m.pop("points"), d.n_points),
    }


def _points(m: Row, d: RunDescription) -> Row:
    held = set(m.pop("held", ()))
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_per_point(PIXEL, m.pop("pixels"), d.n_points),
        **_per_point(UNIT, m.pop("p_s"), d.n_points),
        **{f"held{i}": i in held for i in range(d.n_points)},
    }


def _joints(m: Row, d: RunDescription) -> Row:
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbers(named("q", d.joint_names), m.pop("q")),
        **_numbers(named("dq_cmd", d.joint_names), m.pop("dq_commanded")),
        **_numbers(named("dq", d.joint_names), m.pop("dq_measured")),
    }


def _tf(m: Row, _: RunDescription) -> Row:
    out: Row = {}
    for tf in m.pop("transforms"):
        child, p, q = tf["child_frame_id"], tf["translation"], tf["rotation"]
        out.update({f"{child}_t{a}": p[a] for a in "xyz"})
        out.update({f"{child}_q{a}": q[a] for a in "xyzw"})
    return out


def _camera_calibration(m: Row, _: RunDescription) -> Row:
    K = m.pop("K")
    for key in ("timestamp", "frame_id", "D", "R", "P"):  # fixed, or restated by K
        m.pop(key)
    return {
        "width": m.pop("width"),
        "height": m.pop("height"),
        "fx": K[0],
        "fy": K[4],
        "cx": K[2],
        "cy": K[5],
        "distortion_model": m.pop("distortion_model"),
    }


def _image(m: Row, _: RunDescription) -> Row:
    data = m.pop("data")
    m.pop("timestamp")  # the log time
    return {
        "frame_id": m.pop("frame_id"),
        "format": m.pop("format"),
        "bytes": len(data) * 3 // 4 - data[-2:].count("="),  # base64 -> bytes
    }


def flatten(value: Any, prefix: str = "") -> Row:
    """Any JSON value as flat columns: dict keys and list indices joined by ``_``."""
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list):
        items = ((str(i), v) for i, v in enumerate(value))
    else:
        return {prefix: value}
    out: Row = {}
    for key, item in items:
        out.update(flatten(item, f"{prefix}_{key}" if prefix else key))
    return out


FLATTENERS: dict[str, Callable[[Row, RunDescription], Row]] = {
    "/servo": _servo,
    "/camera_pose": _camera_pose,
    "/points": _points,
    "/joints": _joints,
    "/tf": _tf,
    "/camera_calibration": _camera_calibration,
    "/image": _image,
}


def frame(
    topic: str, messages: list[tuple[float, Row]], description: RunDescription
) -> pd.DataFrame:
    """The DataFrame of ``topic`` from its (log time in s, decoded message) pairs, sized by
    the run's ``description``."""
    flattener = FLATTENERS.get(topic)
    rows = []
    for t, m in messages:
        rest = dict(m)
        row = flattener(rest, description) if flattener is not None else {}
        rows.append({"t": t, **row, **flatten(rest)})
    return pd.DataFrame(rows)
