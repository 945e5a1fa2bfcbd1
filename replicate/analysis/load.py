"""Reading a run's MCAP log back.

``read_messages`` and ``read_metadata`` read an intact log through the mcap library's
indexed reader. ``load_log`` reads any log, a cut one included, by a linear scan
(``replicate.analysis.scan``) into one DataFrame per channel (``replicate.analysis.frames``),
each sized by the run's description (``replicate.log.RunDescription``) that the metadata
holds, or, in an older log without it, that is derived from the log's first messages
(``described``). It keeps the frames, never the decoded messages, and checks what it reads:
metadata or a message field that is not what replicate writes is a ``LogError`` naming the
channel and the field.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.reader import make_reader

from replicate.analysis.frames import (
    MAX_COLUMNS,
    Foreign,
    Row,
    Table,
    decoded,
    kind,
    matrix,
    named,
    number,
    numbers,
)
from replicate.analysis.scan import EXPERIMENT, FIX, MAX_CHUNK_BYTES, LogError, Scan
from replicate.cameras import CAMERA_MODELS, camera_class
from replicate.experiment import NAME
from replicate.features import FEATURE_SETS, make_feature_set
from replicate.log import RunDescription
from replicate.status import final_status

NOT_OURS = f"not a log replicate writes (a foreign or damaged one); {FIX}"


def read_messages(path: Path, topic: str) -> list[dict[str, Any]]:
    """The decoded JSON messages of ``topic``, in log-time order."""
    with path.open("rb") as f:
        return [
            json.loads(message.data)
            for _, _, message in make_reader(f).iter_messages(topics=[topic], log_time_order=True)
        ]


def read_metadata(path: Path) -> dict[str, Any]:
    """The ``experiment`` metadata record: the resolved experiment (a dict), the package
    version and the run's description as written (``RunDescription.metadata``)."""
    with path.open("rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == EXPERIMENT:
                meta = dict(record.metadata)
                return {**meta, "experiment": json.loads(meta["experiment"])}
    raise ValueError(f"{path}: no 'experiment' metadata record")


First = dict[str, Row]
"""The first message of each channel (of /servo, the first with features), from which an
older log's description is derived."""
DERIVED_FROM = ("/servo", "/points", "/camera_pose", "/joints")
MAX_POINTS = MAX_COLUMNS // 8  # /points has 6 columns per point


@dataclass
class Log:
    """A run's log: ``frames`` maps each channel to its DataFrame, ``metadata`` holds the
    resolved ``experiment`` (a dict), the ``version`` that wrote it and the run's description
    as written (empty when a cut log lost it too), ``description`` that description read
    (``described``), ``truncated`` says the file ended before its footer, and ``messages``
    counts the messages recovered, all channels together."""

    path: Path
    metadata: dict[str, Any]
    description: RunDescription
    frames: dict[str, pd.DataFrame]
    truncated: bool
    messages: int

    @property
    def experiment(self) -> dict[str, Any]:
        return self.metadata.get("experiment", {})

    @property
    def name(self) -> str:
        return self.experiment.get("name", self.path.stem)

    @property
    def features(self) -> str:
        """The feature set the run servoed ('sp', 'pp', ...; 'unknown' where an older log
        does not tell)."""
        return self.description.features

    @property
    def camera(self) -> str:
        """The camera model's registered name ('perspective', 'unified', ...; ``CAMERA_MODELS``);
        'unknown' without metadata."""
        return self.description.camera.get("model", "unknown")

    def feature_columns(self, field: str) -> list[str]:
        """The /servo columns of ``field`` ('s', 's_star' or 'e'), one per feature label."""
        return named(field, self.description.labels)

    @property
    def outcome(self) -> str:
        """How the run ended: 'truncated' for a cut log, else the status of its last /servo
        message ('other_minimum' for an older log's convergence elsewhere, ``load_log``),
        'unknown' without one."""
        servo = self.frames.get("/servo")
        if self.truncated:
            return "truncated"
        if servo is None or pd.isna(servo["status"].iloc[-1]):
            return "unknown"
        return str(servo["status"].iloc[-1])


# --- the metadata ---------------------------------------------------------------------


def _json(meta: dict[str, str], key: str, kind_: type, what: str) -> Any:
    """The metadata value ``key``, JSON of type ``kind_``."""
    if key not in meta:
        raise Foreign(key, f"is missing; it should be {what}")
    try:
        value = json.loads(meta[key])
    except (ValueError, RecursionError):
        raise Foreign(key, f"is not JSON; it should be {what}") from None
    if not isinstance(value, kind_) or isinstance(value, bool):
        raise Foreign(key, f"is {kind(value)}; it should be {what}")
    return value


def _experiment(meta: dict[str, str]) -> dict[str, Any]:
    """The resolved experiment of the metadata, its name and title checked."""
    experiment = _json(meta, EXPERIMENT, dict, "the resolved experiment, a JSON object")
    name, title = experiment.get("name", "run"), experiment.get("title", "")
    if not isinstance(name, str) or not NAME.fullmatch(name) or ".." in name:
        raise Foreign("experiment.name", f"is {str(name)[:40]!r}, not an experiment's name")
    if not isinstance(title, str):
        raise Foreign("experiment.title", f"is {kind(title)}, not a string")
    return experiment


def _names(value: list[Any], key: str) -> tuple[str, ...]:
    """A list of distinct names (feature labels, joint names), at most MAX_COLUMNS."""
    if not all(isinstance(v, str) for v in value) or len(set(value)) != len(value):
        raise Foreign(key, "should be a list of distinct strings")
    if len(value) > MAX_COLUMNS:
        raise Foreign(key, f"has {len(value)} names, more than {MAX_COLUMNS}")
    return tuple(value)


def _n_points(value: str) -> int:
    """The metadata's number of points, a decimal of 1 or more."""
    if not (value.isascii() and value.isdigit() and 1 <= int(value[:6]) <= MAX_POINTS):
        raise Foreign("n_points", f"is {value[:20]!r}, not a number of points (1 to {MAX_POINTS})")
    return int(value)


def _camera(camera: dict[str, Any], key: str) -> dict[str, Any]:
    """A camera description: ``model``, a registered name (``CAMERA_MODELS``; an older log
    names none), and the parameters of its class, checked (those of its ``logged_when_set``
    may be absent: at their defaults)."""
    name = camera.get("model")
    if "model" in camera and not (isinstance(name, str) and name in CAMERA_MODELS):
        names = ", ".join(CAMERA_MODELS)
        raise Foreign(f"{key}.model", f"is {str(name)[:20]!r}, not a camera model ({names})")
    model_class = camera_class(name)
    parameters = {f.name for f in fields(model_class)}
    missing = sorted(parameters - set(camera) - set(model_class.logged_when_set))
    if missing or set(camera) - parameters - {"model"}:
        problem = f"lacks {missing[0]!r}" if missing else "has keys a camera does not have"
        raise Foreign(key, problem)
    values = {p: number(camera[p], f"{key}.{p}") for p in parameters & set(camera)}
    if not all(np.isfinite(list(values.values()))):
        raise Foreign(key, "has a parameter that is not finite")
    try:
        model = model_class(**values)
    except ValueError as exc:
        raise Foreign(key, str(exc).removeprefix("camera: ")) from None
    if name not in (None, model.kind):
        raise Foreign(f"{key}.model", f"is {name[:20]!r}, not {model.kind!r}")
    return {"model": model.kind, **camera}


# --- an older log's description, derived from its first messages -------------------


def _unit_vectors(points: Row) -> np.ndarray:
    """The unit vectors p_s (n, 3) of a /points message."""
    p_s = points.get("p_s")
    rows = len(p_s) if isinstance(p_s, list) else 0
    return np.asarray(matrix(p_s, "p_s", rows, 3), float).reshape(rows, 3)


def _recognised(first: First) -> str:
    """The feature set of an older log, whose metadata does not name it, recognised from its
    first /servo message with features and its first /points message, at the same step: s_pp
    is the perspective coordinates (x, y) = (p_x / p_z, p_y / p_z) of the logged unit vectors
    p_s, and s_sp starts with their distances d01 = |p_0 - p_1|, d02, d12."""
    servo, points = first.get("/servo", {}), first.get("/points", {})
    if servo.get("s") is None or "k" not in servo or servo["k"] != points.get("k"):
        return "unknown"
    s, p = np.asarray(numbers(servo["s"], "s"), float), _unit_vectors(points)
    with np.errstate(all="ignore"):
        xy = (p[:, :2] / p[:, 2:]).ravel()
    if s.shape == xy.shape and np.allclose(s, xy, rtol=0, atol=1e-9):
        return "pp"
    if len(p) != 3 or s.shape != (6,):
        return "unknown"
    d = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    return "sp" if np.allclose(s[:3], d, rtol=0, atol=1e-9) else "unknown"


def _pair(experiment: dict[str, Any]) -> tuple[int, int]:
    """The experiment's point pair of xi (``control.pair``; (0, 1) where it has none)."""
    control = experiment.get("control", {})
    pair = control.get("pair", [0, 1]) if isinstance(control, dict) else None
    if type(pair) is not list or len(pair) != 2 or not all(type(i) is int for i in pair):
        raise Foreign("experiment.control.pair", "is not a pair of point indices")
    return pair[0], pair[1]


def _older_labels(features: str, experiment: dict[str, Any], first: First) -> list[str]:
    """An older log's feature labels: those of its registered set (built at the first logged
    unit vectors, the labels do not depend on them), else the features' numbers 1..n."""
    if features in FEATURE_SETS and "/points" in first:
        p_s = _unit_vectors(first["/points"])
        try:
            with np.errstate(all="ignore"):
                return list(make_feature_set(features, p_s, _pair(experiment)).labels)
        except (ValueError, IndexError):  # LinAlgError too
            raise Foreign("features", f"{features!r} does not fit the logged points") from None
    s_star = first.get("/servo", {}).get("s_star", [])
    return [str(i) for i in range(1, len(numbers(s_star, "s_star")) + 1)]


def _older_joint_names(first: First) -> list[str]:
    """An older arm log's joints, numbered as logged: joint1, joint2, ... (the names of the
    Viper 850, the one robot of those logs)."""
    q = numbers(first.get("/joints", {}).get("q", []), "q")
    return [f"joint{i}" for i in range(1, len(q) + 1)]


def _older_camera(experiment: dict[str, Any]) -> dict[str, Any]:
    """An older log's camera: the experiment's, of the one model older logs had, its kind
    told by its xi_m (``replicate.cameras.OLDER_LOGS``)."""
    camera = experiment.get("camera")
    if camera is None:
        return {}
    if not isinstance(camera, dict):
        raise Foreign("experiment.camera", f"is {kind(camera)}, not an object")
    return _camera(camera, "experiment.camera")


def _older_n_points(first: First) -> int:
    points = first.get("/camera_pose", {}).get("points", [])
    return len(points) if isinstance(points, list) else 0


def described(meta: dict[str, str], experiment: dict[str, Any], first: First) -> RunDescription:
    """The run's description from the ``experiment`` metadata record ``meta``
    (``RunDescription.metadata``), checked; what an older log's record lacks is derived from
    the experiment and the first messages ``first``: the feature set recognised, its labels,
    the number of points and the joints as logged, the camera from the experiment."""
    features = meta.get("features") or _recognised(first)

    def read(key: str, type_: type, what: str, derive: Callable[[], Any]) -> Any:
        return _json(meta, key, type_, what) if key in meta else derive()

    labels = read(
        "labels", list, "a list of labels", lambda: _older_labels(features, experiment, first)
    )
    if "camera" in meta:
        camera = _camera(_json(meta, "camera", dict, "the camera, a JSON object"), "camera")
    else:
        camera = _older_camera(experiment)
    return RunDescription(
        features=features,
        labels=_names(labels, "labels"),
        n_points=_n_points(meta["n_points"]) if "n_points" in meta else _older_n_points(first),
        joint_names=_names(
            read("joint_names", list, "a list of joint names", lambda: _older_joint_names(first)),
            "joint_names",
        ),
        camera=camera,
    )


def _wanted(first: First, topic: str) -> bool:
    """Whether an older log's description still needs the message of ``topic``: the first
    of each channel, of /servo the first with features."""
    if topic == "/servo":
        return first.get(topic, {}).get("s") is None
    return topic in DERIVED_FROM and topic not in first


def _first_messages(path: Path, max_chunk_bytes: int) -> First:
    """The first messages an older log's description is derived from, read by a second scan
    that stops once it has them all."""
    first: First = {}
    for batch in Scan(path, max_chunk_bytes).chunks():
        for topic, _, data in batch:
            if _wanted(first, topic):
                first[topic] = decoded(data)
        if not any(_wanted(first, topic) for topic in DERIVED_FROM):
            break
    return first


# --- the log --------------------------------------------------------------------------


def _metadata(path: Path, scan: Scan) -> tuple[dict[str, Any], RunDescription]:
    """The log's metadata (``experiment`` decoded) and its description, checked."""
    meta = scan.metadata.get(EXPERIMENT)
    if meta is None:
        return {}, described({}, {}, {})
    where = f"its {EXPERIMENT!r} metadata"
    try:
        experiment = _experiment(meta)
        first = {}
        if not {"labels", "n_points", "joint_names", "camera"} <= meta.keys():
            where = "the first messages of this older log"
            first = _first_messages(path, scan.max_chunk_bytes)
        description = described(meta, experiment, first)
    except Foreign as exc:
        raise LogError(f"{path}: {where}: {exc}; {NOT_OURS}") from None
    return {**meta, EXPERIMENT: experiment}, description


def with_final_status(servo: pd.DataFrame, pose: pd.DataFrame) -> np.ndarray:
    """The /servo statuses as ``replicate.status.final_status`` reads them at each step's
    pose: an older log's last status says ``converged`` where the camera reached another
    global minimum, which a newer log writes as ``other_minimum``."""
    status = servo["status"].to_numpy(object, copy=True)
    stated = np.flatnonzero(pd.notna(status))
    end = servo[["k"]].iloc[stated].merge(pose, on="k", how="left")
    translation = np.linalg.norm(end[["tx", "ty", "tz"]].to_numpy(float), axis=1)
    rotation = np.degrees(np.linalg.norm(end[["tux", "tuy", "tuz"]].to_numpy(float), axis=1))
    status[stated] = final_status(status[stated], translation, rotation)
    return status


def load_log(path: Path | str, max_chunk_bytes: int = MAX_CHUNK_BYTES) -> Log:
    """The log at ``path``, read by a linear scan; a log cut short (its process killed)
    gives back its intact chunks with ``truncated`` set. Raises ``LogError`` for a file
    that is missing, is not MCAP, is a complete MCAP file without ``experiment`` metadata,
    holds a record or a chunk above ``max_chunk_bytes``, or metadata or messages that are
    not what replicate writes."""
    path = Path(path)
    scan = Scan(path, max_chunk_bytes)
    tables: dict[str, Table] = {}
    described_: tuple[dict[str, Any], RunDescription] | None = None
    for batch in scan.chunks():
        described_ = described_ or _metadata(path, scan)
        for topic, log_time, data in batch:
            table = tables.get(topic) or tables.setdefault(topic, Table(topic, described_[1]))
            try:
                table.add(log_time, data)
            except Foreign as exc:
                raise LogError(
                    f"{path}: {topic} message {table.messages}: {exc}; {NOT_OURS}"
                ) from None
    if EXPERIMENT not in scan.metadata and not scan.truncated:
        raise LogError(f"{path}: an MCAP file, but not a log of replicate run (no metadata)")
    metadata, description = described_ or _metadata(path, scan)
    frames = {topic: table.frame() for topic, table in tables.items()}
    if "/servo" in frames and "/camera_pose" in frames:
        frames["/servo"]["status"] = with_final_status(frames["/servo"], frames["/camera_pose"])
    messages = sum(table.messages for table in tables.values())
    return Log(path, metadata, description, frames, scan.truncated, messages)


def load_logs(paths: Iterable[Path | str], max_chunk_bytes: int = MAX_CHUNK_BYTES) -> list[Log]:
    """Several logs, in the order given."""
    return [load_log(p, max_chunk_bytes) for p in paths]
