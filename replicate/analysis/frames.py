"""One pandas DataFrame per channel, one row per message, flat named columns
(docs/log-format.md lists the fields they come from):

- ``/servo``: t, k, s1..s6, s_star1..s_star6, e1..e6, vx vy vz (m/s), wx wy wz (rad/s),
  cond_Lv, saturated, status (null s, e and cond_Lv become NaN);
- ``/camera_pose``: t, k, tx ty tz (c*tc, m), tux tuy tuz (thetau(c*Rc), rad), and the
  points in the current camera frame X0 Y0 Z0 X1 Y1 Z1 X2 Y2 Z2 (m);
- ``/points``: t, k, u0 v0 u1 v1 u2 v2 (px), ps0x ps0y ps0z ... ps2z (unit vectors),
  held0 held1 held2 (the point was not seen and is held at its last position);
- ``/joints``: t, k, q1..q6 (rad), dq_cmd1..dq_cmd6 and dq1..dq6 (measured, rad/s);
- ``/tf``: t, and for each child frame ``<child>_tx _ty _tz`` (m) ``_qx _qy _qz _qw``;
- ``/camera_calibration``: t, width, height, fx fy cx cy (px), distortion_model;
- ``/image``: t, frame_id, format, bytes (the size of the encoded image; pixels not decoded);
- any other channel, and any field a later version adds to these: its JSON flattened,
  nested keys joined by ``_``, list items numbered.

``t`` is the message's own ``t`` where it has one, otherwise its log time (simulated, s).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pandas as pd

Row = dict[str, Any]
VELOCITY = ("vx", "vy", "vz", "wx", "wy", "wz")
POSE = ("tx", "ty", "tz", "tux", "tuy", "tuz")


def _numbers(names: Iterable[str], values: list[Any] | None) -> Row:
    names = list(names)
    if values is None:
        return dict.fromkeys(names, np.nan)
    return {n: np.nan if v is None else float(v) for n, v in zip(names, values, strict=True)}


def _numbered(prefix: str, values: list[Any] | None, n: int = 6) -> Row:
    return _numbers((f"{prefix}{i}" for i in range(1, n + 1)), values)


def _nested(names: Callable[[int], Iterable[str]], rows: list[list[float]]) -> Row:
    out: Row = {}
    for i, row in enumerate(rows):
        out.update(_numbers(names(i), row))
    return out


# Each flattener pops the fields it names from the message; what is left (fields a later
# version adds) is flattened generically.


def _servo(m: Row) -> Row:
    cond = m.pop("cond_Lv")
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbered("s", m.pop("s")),
        **_numbered("s_star", m.pop("s_star")),
        **_numbered("e", m.pop("e")),
        **_numbers(VELOCITY, m.pop("v")),
        "cond_Lv": np.nan if cond is None else cond,
        "status": m.pop("status"),
    }


def _camera_pose(m: Row) -> Row:
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbers(POSE, [*m.pop("translation"), *m.pop("theta_u")]),
        **_nested(lambda i: (f"X{i}", f"Y{i}", f"Z{i}"), m.pop("points")),
    }


def _points(m: Row) -> Row:
    pixels = m.pop("pixels")
    held = set(m.pop("held", ()))
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_nested(lambda i: (f"u{i}", f"v{i}"), pixels),
        **_nested(lambda i: (f"ps{i}x", f"ps{i}y", f"ps{i}z"), m.pop("p_s")),
        **{f"held{i}": i in held for i in range(len(pixels))},
    }


def _joints(m: Row) -> Row:
    return {
        "t": m.pop("t"),
        "k": m.pop("k"),
        **_numbered("q", m.pop("q")),
        **_numbered("dq_cmd", m.pop("dq_commanded")),
        **_numbered("dq", m.pop("dq_measured")),
    }


def _tf(m: Row) -> Row:
    out: Row = {}
    for tf in m.pop("transforms"):
        child, p, q = tf["child_frame_id"], tf["translation"], tf["rotation"]
        out.update({f"{child}_t{a}": p[a] for a in "xyz"})
        out.update({f"{child}_q{a}": q[a] for a in "xyzw"})
    return out


def _camera_calibration(m: Row) -> Row:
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


def _image(m: Row) -> Row:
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


FLATTENERS: dict[str, Callable[[Row], Row]] = {
    "/servo": _servo,
    "/camera_pose": _camera_pose,
    "/points": _points,
    "/joints": _joints,
    "/tf": _tf,
    "/camera_calibration": _camera_calibration,
    "/image": _image,
}


def frame(topic: str, messages: list[tuple[float, Row]]) -> pd.DataFrame:
    """The DataFrame of ``topic`` from its (log time in s, decoded message) pairs."""
    named = FLATTENERS.get(topic)
    rows = []
    for t, m in messages:
        rest = dict(m)
        row = named(rest) if named is not None else {}
        rows.append({"t": t, **row, **flatten(rest)})
    return pd.DataFrame(rows)
