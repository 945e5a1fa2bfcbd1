"""Reading a run's MCAP log back.

``read_messages`` and ``read_metadata`` read an intact log through the mcap library's
indexed reader. ``load_log`` reads any log, a cut one included, by a linear scan
(``replicate.analysis.scan``) into one DataFrame per channel (``replicate.analysis.frames``),
each sized by the run's description (``replicate.log.RunDescription``) that the metadata
holds, or, in an older log without it, that is derived from the log (``described``).
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.reader import make_reader

from replicate.analysis.frames import frame, named
from replicate.analysis.scan import LogError, scan
from replicate.cameras import CameraModel
from replicate.features import FEATURE_SETS, make_feature_set
from replicate.log import RunDescription
from replicate.status import final_status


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
            if record.name == "experiment":
                meta = dict(record.metadata)
                return {**meta, "experiment": json.loads(meta["experiment"])}
    raise ValueError(f"{path}: no 'experiment' metadata record")


Messages = dict[str, list[tuple[float, dict[str, Any]]]]
"""A log's decoded messages by topic: (log time in s, message) pairs in log-time order."""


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
        """The camera model, 'perspective' or 'unified'; 'unknown' without metadata."""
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


def _recognised(messages: Messages) -> str:
    """The feature set of an older log, whose metadata does not name it, recognised from the
    log itself: at a common step, s_pp is the perspective coordinates (x, y) =
    (p_x / p_z, p_y / p_z) of the logged unit vectors p_s, and s_sp starts with their
    distances d01 = |p_0 - p_1|, d02, d12."""
    p_s = {m["k"]: m["p_s"] for _, m in messages.get("/points", [])}
    servo = (m for _, m in messages.get("/servo", []) if m["s"] is not None and m["k"] in p_s)
    common = next(servo, None)
    if common is None:
        return "unknown"
    s, p = np.asarray(common["s"], float), np.asarray(p_s[common["k"]], float)
    xy = (p[:, :2] / p[:, 2:]).ravel()
    if s.shape == xy.shape and np.allclose(s, xy, rtol=0, atol=1e-9):
        return "pp"
    d = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    return "sp" if s.shape == (6,) and np.allclose(s[:3], d, rtol=0, atol=1e-9) else "unknown"


def _older_labels(features: str, experiment: dict[str, Any], messages: Messages) -> list[str]:
    """An older log's feature labels: those of its registered set (built at the first logged
    unit vectors, the labels do not depend on them), else the features' numbers 1..n."""
    p_s = _first(messages, "/points", "p_s")
    if features in FEATURE_SETS and p_s:
        pair = tuple(experiment.get("control", {}).get("pair", (0, 1)))
        return list(make_feature_set(features, np.asarray(p_s), pair).labels)
    return [str(i) for i in range(1, len(_first(messages, "/servo", "s_star")) + 1)]


def _older_joint_names(messages: Messages) -> list[str]:
    """An older arm log's joints, numbered as logged: joint1, joint2, ... (the names of the
    Viper 850, the one robot of those logs)."""
    return [f"joint{i}" for i in range(1, len(_first(messages, "/joints", "q")) + 1)]


def _older_camera(experiment: dict[str, Any]) -> dict[str, Any]:
    """An older log's camera: the experiment's, its model told by its xi_m."""
    camera = experiment.get("camera")
    return {} if camera is None else {"model": CameraModel(**camera).kind, **camera}


def described(
    meta: dict[str, str], experiment: dict[str, Any], messages: Messages
) -> RunDescription:
    """The run's description from the ``experiment`` metadata record ``meta``
    (``RunDescription.metadata``); what an older log's record lacks is derived from the
    experiment and the messages: the feature set recognised, its labels, the number of
    points and the joints as logged, the camera from the experiment."""
    features = meta.get("features") or _recognised(messages)

    def read(key: str, derive: Callable[[], Any]) -> Any:
        return json.loads(meta[key]) if key in meta else derive()

    return RunDescription(
        features=features,
        labels=tuple(read("labels", lambda: _older_labels(features, experiment, messages))),
        n_points=int(read("n_points", lambda: len(_first(messages, "/camera_pose", "points")))),
        joint_names=tuple(read("joint_names", lambda: _older_joint_names(messages))),
        camera=dict(read("camera", lambda: _older_camera(experiment))),
    )


def _first(messages: Messages, topic: str, field: str) -> list[Any]:
    """``field`` of the first message on ``topic``; empty without one."""
    return messages[topic][0][1][field] if messages.get(topic) else []


def with_final_status(servo: pd.DataFrame, pose: pd.DataFrame) -> np.ndarray:
    """The /servo statuses as ``replicate.status.final_status`` reads them at each step's
    pose: an older log's last status says ``converged`` where the camera reached another
    global minimum, which a newer log writes as ``other_minimum``."""
    end = servo[["k"]].merge(pose, on="k", how="left")
    translation = np.linalg.norm(end[["tx", "ty", "tz"]].to_numpy(float), axis=1)
    rotation = np.degrees(np.linalg.norm(end[["tux", "tuy", "tuz"]].to_numpy(float), axis=1))
    return final_status(servo["status"].to_numpy(object), translation, rotation)


def load_log(path: Path | str) -> Log:
    """The log at ``path``, read by a linear scan; a log cut short (its process killed)
    gives back its intact chunks with ``truncated`` set. Raises ``LogError`` for a file
    that is missing, is not MCAP, or is a complete MCAP file without ``experiment``
    metadata."""
    path = Path(path)
    result = scan(path)
    meta = result.metadata.get("experiment")
    if meta is None and not result.truncated:
        raise LogError(f"{path}: an MCAP file, but not a log of replicate run (no metadata)")
    by_topic: Messages = defaultdict(list)
    try:
        metadata = {} if meta is None else {**meta, "experiment": json.loads(meta["experiment"])}
        for topic, log_time, data in sorted(result.messages, key=lambda m: m[1]):
            by_topic[topic].append((log_time * 1e-9, json.loads(data)))
        description = described(meta or {}, metadata.get("experiment", {}), by_topic)
        frames = {
            topic: frame(topic, messages, description) for topic, messages in by_topic.items()
        }
        if "/servo" in frames and "/camera_pose" in frames:
            frames["/servo"]["status"] = with_final_status(frames["/servo"], frames["/camera_pose"])
    except (ValueError, LookupError, TypeError, AttributeError) as exc:
        raise LogError(
            f"{path}: damaged, its metadata or messages are not what replicate writes "
            f"({type(exc).__name__})"
        ) from None
    return Log(path, metadata, description, frames, result.truncated, len(result.messages))


def load_logs(paths: Iterable[Path | str]) -> list[Log]:
    """Several logs, in the order given."""
    return [load_log(p) for p in paths]
