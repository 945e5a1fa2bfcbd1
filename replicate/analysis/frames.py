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
- ``/image`` and ``/desired_image``: t, frame_id, format, bytes (the size of the encoded
  image; pixels not decoded: ``replicate.analysis.plots.camera_images`` reads them);
- ``/robot_description``: t, data (the URDF, at most ``MAX_URDF`` characters);
- any other channel, and any field a later version adds to these: its JSON flattened,
  nested keys joined by ``_``, list items numbered (at most ``MAX_COLUMNS`` columns).

``t`` is the message's own ``t`` where it has one, otherwise its log time (simulated, s).

Every field these read is checked before it is kept: a message that is not a JSON object,
a field missing, of another type (a string for a number, a number for a list), or of
another length than the description says is a ``Foreign`` error naming the field. A
``Table`` puts a channel's rows into its columns every ``PIECE_ROWS`` rows as they come: it
keeps the frame, never the decoded messages.
"""

from __future__ import annotations

import json
import math
from array import array
from collections.abc import Callable, Iterable, Sequence
from functools import cache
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
MAX_COLUMNS = 4096
"""The most columns a channel's frame may have (a log of the paper's runs has at most 50)."""
PIECE_ROWS = 1024
"""Rows gathered before they go into the columns: what a Table holds as Python objects at
any time."""
FIRST_CAPACITY = 32768
"""A column's first array (rows): 256 KiB of floats, above malloc's threshold for mapping
memory of its own, so that the arrays a column outgrows go back to the system, never
resident; the rows not written are never resident either."""
MAX_TEXT = 4096
"""The longest string a message field may hold (characters); an image's data and the
robot description excepted."""
MAX_URDF = 2**20
"""The longest /robot_description (characters): a URDF's visuals and joints (the xArm6's
are 7,083)."""
_NUMBER = {float, int}
_FLOAT = {float}
_NUMBER_OR_NULL = {float, int, type(None)}
_DECODE = json.JSONDecoder().decode
_MAX_INT = 2**63  # a larger integer is no number replicate writes


class Foreign(ValueError):
    """A message or metadata value that is not what replicate writes: the field, and what
    is wrong with it."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"field {field!r} {problem}" if field else problem)


def kind(value: Any) -> str:
    """What a JSON value is, in words."""
    names = {type(None): "null", bool: "a boolean", str: "a string", list: "a list"}
    return names.get(type(value), "an object" if isinstance(value, dict) else "a number")


def take(m: Row, key: str) -> Any:
    """``m[key]``, removed from ``m`` (``Foreign`` when missing)."""
    if key not in m:
        raise Foreign(key, "is missing")
    return m.pop(key)


def number(value: Any, field: str, nullable: bool = False) -> float:
    """``value`` as a float (NaN for a null where ``nullable``)."""
    if value is None and nullable:
        return math.nan
    if type(value) not in _NUMBER:
        raise Foreign(field, f"is {kind(value)}, not a number")
    return float(_bounded(value, field))


def _bounded(value: float, field: str) -> float:
    if type(value) is int and abs(value) >= _MAX_INT:
        raise Foreign(field, "holds an integer beyond 2**63, which replicate never writes")
    return value


def integer(value: Any, field: str) -> int:
    """``value``, an integer (a JSON number without a fraction)."""
    if type(value) is not int:
        raise Foreign(field, f"is {kind(value)}, not an integer")
    return _bounded(value, field)


def text(value: Any, field: str, nullable: bool = False, longest: int = MAX_TEXT) -> str | None:
    """``value``, a string of at most ``longest`` characters (or null where ``nullable``)."""
    if not (isinstance(value, str) or (value is None and nullable)):
        raise Foreign(field, f"is {kind(value)}, not a string")
    if value is not None and len(value) > longest:
        raise Foreign(field, f"is a string of {len(value)} characters, more than {longest}")
    return value


def numbers(value: Any, field: str, length: int | None = None) -> list[float]:
    """``value``, a list of ``length`` numbers (any length for None), nulls as NaN."""
    if type(value) is not list:
        raise Foreign(field, f"is {kind(value)}, not a list of numbers")
    if length is not None and len(value) != length:
        raise Foreign(field, f"has {len(value)} items where the log's description says {length}")
    types = set(map(type, value))
    if types <= _FLOAT:
        return value
    if not types <= _NUMBER_OR_NULL:
        bad = next(v for v in value if type(v) not in _NUMBER_OR_NULL)
        raise Foreign(field, f"holds {kind(bad)}, not a number")
    return [number(v, field, nullable=True) for v in value]


def matrix(value: Any, field: str, rows: int, width: int) -> list[float]:
    """``value``, a list of ``rows`` lists of ``width`` numbers each, row after row."""
    if type(value) is not list:
        raise Foreign(field, f"is {kind(value)}, not a list of {rows} lists")
    if len(value) != rows:
        raise Foreign(field, f"has {len(value)} items where the log's description says {rows}")
    for row in value:
        if type(row) is not list:
            raise Foreign(field, f"holds {kind(row)}, not a list of {width} numbers")
        if len(row) != width:
            raise Foreign(field, f"holds a list of {len(row)} numbers, not {width}")
    return numbers([x for row in value for x in row], field)


def named(field: str, names: Iterable[str]) -> list[str]:
    """The columns of a per-feature or per-joint ``field``: ``<field>_<name>`` each."""
    return [f"{field}_{name}" for name in names]


def of_point(pattern: Sequence[str], i: int) -> list[str]:
    """The columns of point i in one of POSITION, PIXEL, UNIT."""
    return [p.format(i=i) for p in pattern]


@cache
def _named(field: str, names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(named(field, names))


@cache
def _point_columns(pattern: tuple[str, ...], n_points: int) -> tuple[str, ...]:
    return tuple(c for i in range(n_points) for c in of_point(pattern, i))


def _columns(m: Row, key: str, names: tuple[str, ...], nullable: bool = False) -> Row:
    """The list of numbers ``m[key]`` under ``names`` (all NaN for a null where
    ``nullable``)."""
    value = take(m, key)
    if value is None and nullable:
        return dict.fromkeys(names, math.nan)
    return dict(zip(names, numbers(value, key, len(names)), strict=True))


def _per_point(m: Row, key: str, pattern: tuple[str, ...], n_points: int) -> Row:
    values = matrix(take(m, key), key, n_points, len(pattern))
    return dict(zip(_point_columns(pattern, n_points), values, strict=True))


def _step(m: Row) -> Row:
    return {"t": number(take(m, "t"), "t"), "k": integer(take(m, "k"), "k")}


# Each flattener takes the fields it names from the message, checked; what is left (fields
# a later version adds) is flattened generically.


def _servo(m: Row, d: RunDescription) -> Row:
    return {
        **_step(m),
        **_columns(m, "s", _named("s", d.labels), nullable=True),
        **_columns(m, "s_star", _named("s_star", d.labels)),
        **_columns(m, "e", _named("e", d.labels), nullable=True),
        **_columns(m, "v", VELOCITY),
        "cond_Lv": number(take(m, "cond_Lv"), "cond_Lv", nullable=True),
        "status": text(take(m, "status"), "status", nullable=True),
    }


def _camera_pose(m: Row, d: RunDescription) -> Row:
    return {
        **_step(m),
        **_columns(m, "translation", POSE[:3]),
        **_columns(m, "theta_u", POSE[3:]),
        **_per_point(m, "points", POSITION, d.n_points),
    }


def _held(m: Row, n_points: int) -> Row:
    held = m.pop("held", [])
    if type(held) is not list or not all(type(i) is int for i in held):
        raise Foreign("held", f"is {kind(held)}, not a list of point indices")
    return {f"held{i}": i in held for i in range(n_points)}


def _points(m: Row, d: RunDescription) -> Row:
    return {
        **_step(m),
        **_per_point(m, "pixels", PIXEL, d.n_points),
        **_per_point(m, "p_s", UNIT, d.n_points),
        **_held(m, d.n_points),
    }


def _joints(m: Row, d: RunDescription) -> Row:
    return {
        **_step(m),
        **_columns(m, "q", _named("q", d.joint_names)),
        **_columns(m, "dq_commanded", _named("dq_cmd", d.joint_names)),
        **_columns(m, "dq_measured", _named("dq", d.joint_names)),
    }


def _vector(value: Any, field: str, axes: str) -> list[float]:
    """A Foxglove vector or quaternion, {"x": ..., ...} with the keys ``axes``."""
    if not isinstance(value, dict) or set(value) != set(axes):
        raise Foreign(field, f"is {kind(value)}, not an object of {', '.join(axes)}")
    return [number(value[a], f"{field}.{a}") for a in axes]


def _tf(m: Row, _: RunDescription) -> Row:
    transforms = take(m, "transforms")
    if type(transforms) is not list or not all(isinstance(tf, dict) for tf in transforms):
        raise Foreign("transforms", f"is {kind(transforms)}, not a list of transforms")
    out: Row = {}
    for tf in transforms:
        child = text(tf.get("child_frame_id"), "transforms.child_frame_id")
        p = _vector(tf.get("translation"), "transforms.translation", "xyz")
        q = _vector(tf.get("rotation"), "transforms.rotation", "xyzw")
        out.update(zip((f"{child}_t{a}" for a in "xyz"), p, strict=True))
        out.update(zip((f"{child}_q{a}" for a in "xyzw"), q, strict=True))
    return out


def _camera_calibration(m: Row, _: RunDescription) -> Row:
    K = numbers(take(m, "K"), "K", 9)
    for key in ("timestamp", "frame_id", "D", "R", "P"):  # fixed, or restated by K
        take(m, key)
    return {
        "width": number(take(m, "width"), "width"),
        "height": number(take(m, "height"), "height"),
        "fx": K[0],
        "fy": K[4],
        "cx": K[2],
        "cy": K[5],
        "distortion_model": text(take(m, "distortion_model"), "distortion_model"),
    }


def _image(m: Row, _: RunDescription) -> Row:
    data = text(take(m, "data"), "data", longest=2**62)  # its length kept, not the data
    take(m, "timestamp")  # the log time
    return {
        "frame_id": text(take(m, "frame_id"), "frame_id"),
        "format": text(take(m, "format"), "format"),
        "bytes": len(data) * 3 // 4 - data[-2:].count("="),  # base64 -> bytes
    }


def _robot_description(m: Row, _: RunDescription) -> Row:
    return {"data": text(take(m, "data"), "data", longest=MAX_URDF)}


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
        if len(out) > MAX_COLUMNS:
            raise Foreign(prefix or key, f"flattens to more than {MAX_COLUMNS} columns")
    return out


FLATTENERS: dict[str, Callable[[Row, RunDescription], Row]] = {
    "/servo": _servo,
    "/camera_pose": _camera_pose,
    "/points": _points,
    "/joints": _joints,
    "/tf": _tf,
    "/camera_calibration": _camera_calibration,
    "/image": _image,
    "/desired_image": _image,
    "/robot_description": _robot_description,
}


def decoded(data: bytes) -> Row:
    """A message's JSON object (NaN and Infinity tokens, which older logs hold, read as
    floats)."""
    try:
        m = _DECODE(data.decode())
    except RecursionError:
        raise Foreign("", "is JSON nested deeper than any log of replicate") from None
    except ValueError as exc:  # UnicodeDecodeError, JSONDecodeError, too many digits
        raise Foreign("", f"is not JSON ({str(exc)[:60]})") from None
    if not isinstance(m, dict):
        raise Foreign("", f"is {kind(m)}, not a JSON object")
    return m


def _promoted(a: np.dtype, b: np.dtype) -> np.dtype:
    """The type of a column holding values of types ``a`` and ``b``, as pandas promotes
    them: numbers to float, booleans or strings among others to objects."""
    if a == b:
        return a
    return np.dtype(float) if {a.kind, b.kind} <= {"i", "f"} else np.dtype(object)


class _Column:
    """One column as its values come, in an array that doubles when full: untouched
    capacity is never resident, so the column costs its own size (twice, only while it
    is copied into a larger array)."""

    def __init__(self, dtype: np.dtype) -> None:
        self._data = np.empty(FIRST_CAPACITY, dtype)
        self.rows = 0

    def append(self, values: np.ndarray) -> None:
        if not len(values):
            return
        dtype = _promoted(self._data.dtype, values.dtype)
        if dtype != self._data.dtype:  # rare: a field of another type than before
            self._data = self._data.astype(dtype)
        end = self.rows + len(values)
        if end > len(self._data):
            larger = np.empty(2 * end, dtype)
            larger[: self.rows] = self._data[: self.rows]
            self._data = larger
        self._data[self.rows : end] = values
        self.rows = end

    def values(self) -> np.ndarray:
        return self._data[: self.rows]


class Table:
    """A channel's frame as its messages come: each checked and flattened into a row, the
    rows turned into column arrays every ``PIECE_ROWS``."""

    def __init__(self, topic: str, description: RunDescription) -> None:
        self.messages = 0
        self._flattener = FLATTENERS.get(topic)
        self._description = description
        self._rows: list[Row] = []
        self._columns: dict[str, _Column] = {}
        self._log_times = array("q")
        self._known: set[str] = set()

    def add(self, log_time: int, data: bytes) -> None:
        """The message ``data`` logged at ``log_time`` (ns); ``Foreign`` for one that is not
        what replicate writes."""
        self.messages += 1
        m = decoded(data)
        row = {"t": log_time * 1e-9}
        if self._flattener is not None:
            row.update(self._flattener(m, self._description))
        if "t" in m:  # a channel's own time, where its flattener does not read it
            row["t"] = number(m.pop("t"), "t")
        if m:  # fields a later version adds
            row.update(self._extras(m, row))
        if not row.keys() <= self._known:
            self._new_columns(row)
        self._rows.append(row)
        self._log_times.append(log_time)
        if len(self._rows) == PIECE_ROWS:
            self._flush()

    def _extras(self, m: Row, row: Row) -> Row:
        extra = flatten(m)
        clash = next((c for c in extra if c in row), None)
        if clash is not None:
            raise Foreign(clash, "repeats a column the channel's own fields fill")
        for column, value in extra.items():
            if isinstance(value, str):
                text(value, column)
        return extra

    def _new_columns(self, row: Row) -> None:
        """Count the columns ``row`` adds (field names and /tf's frames come from the log)."""
        new = row.keys() - self._known
        self._known |= new
        if len(self._known) > MAX_COLUMNS:
            raise Foreign(min(new), f"makes the channel more than {MAX_COLUMNS} columns")

    def _flush(self) -> None:
        """The rows gathered so far into the columns (NaN where a row lacks a column)."""
        if not self._rows:
            return
        df = pd.DataFrame(self._rows)  # pandas infers each column's type
        before, self._rows = len(self._log_times) - len(df), []
        for c in df.columns:
            values = df[c].to_numpy()
            if c not in self._columns:  # a field that appears now
                self._columns[c] = _Column(values.dtype)
                self._columns[c].append(np.full(before, np.nan))
            self._columns[c].append(values)
        for c in self._columns.keys() - set(df.columns):  # a field no longer there
            self._columns[c].append(np.full(len(df), np.nan))

    def frame(self) -> pd.DataFrame:
        """The channel's DataFrame, in log-time order."""
        self._flush()
        df = pd.DataFrame({c: col.values() for c, col in self._columns.items()}, copy=False)
        log_times = np.frombuffer(self._log_times, dtype=np.int64)
        if (np.diff(log_times) < 0).any():
            df = df.iloc[np.argsort(log_times, kind="stable")].reset_index(drop=True)
        return df
