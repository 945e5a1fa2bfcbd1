"""Reading a run's MCAP log back.

``read_messages`` and ``read_metadata`` read an intact log through the mcap library's
indexed reader. ``load_log`` reads any log, a cut one included, by a linear scan
(``replicate.analysis.scan``) into one DataFrame per channel (``replicate.analysis.frames``).
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.reader import make_reader

from replicate.analysis.frames import frame
from replicate.analysis.scan import LogError, scan


def read_messages(path: Path, topic: str) -> list[dict[str, Any]]:
    """The decoded JSON messages of ``topic``, in log-time order."""
    with path.open("rb") as f:
        return [
            json.loads(message.data)
            for _, _, message in make_reader(f).iter_messages(topics=[topic], log_time_order=True)
        ]


def read_metadata(path: Path) -> dict[str, Any]:
    """The ``experiment`` metadata record: the resolved experiment, the run's feature set
    and the package version."""
    with path.open("rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "experiment":
                meta = dict(record.metadata)
                return {**meta, "experiment": json.loads(meta["experiment"])}
    raise ValueError(f"{path}: no 'experiment' metadata record")


@dataclass
class Log:
    """A run's log: ``frames`` maps each channel to its DataFrame, ``metadata`` holds the
    resolved ``experiment`` (a dict) and the ``version`` that wrote it (empty when a cut
    log lost it too), ``truncated`` says the file ended before its footer, and
    ``messages`` counts the messages recovered, all channels together."""

    path: Path
    metadata: dict[str, Any]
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
    def camera(self) -> str:
        """'perspective' or 'unified' (camera.xi_m > 0), 'unknown' without metadata."""
        camera = self.experiment.get("camera")
        if camera is None:
            return "unknown"
        return "unified" if camera["xi_m"] > 0 else "perspective"

    @cached_property
    def features(self) -> str:
        """The feature set the run servoed, 'sp' or 'pp': the metadata's ``features``, or, in
        an older log without it or one cut before its metadata, recognised from the log
        itself: at a common step, s_pp is the perspective coordinates (x, y) =
        (p_x / p_z, p_y / p_z) of the logged unit vectors p_s, and s_sp starts with their
        distances d01 = |p_0 - p_1|, d02, d12."""
        if "features" in self.metadata:
            return self.metadata["features"]
        servo, points = self.frames.get("/servo"), self.frames.get("/points")
        if servo is None or points is None:
            return "unknown"
        both = servo.dropna(subset=["s1"]).merge(points, on="k")
        if both.empty:
            return "unknown"
        row = both.iloc[0]
        s = row[[f"s{i}" for i in range(1, 7)]].to_numpy(float)
        p = np.array([[row[f"ps{i}{a}"] for a in "xyz"] for i in range(3)])
        if np.allclose(s, (p[:, :2] / p[:, 2:]).ravel(), rtol=0, atol=1e-9):
            return "pp"
        d = [np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
        return "sp" if np.allclose(s[:3], d, rtol=0, atol=1e-9) else "unknown"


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
    by_topic: dict[str, list[tuple[float, dict[str, Any]]]] = defaultdict(list)
    try:
        metadata = {} if meta is None else {**meta, "experiment": json.loads(meta["experiment"])}
        for topic, log_time, data in sorted(result.messages, key=lambda m: m[1]):
            by_topic[topic].append((log_time * 1e-9, json.loads(data)))
        frames = {topic: frame(topic, messages) for topic, messages in by_topic.items()}
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise LogError(
            f"{path}: damaged, its metadata or messages are not what replicate writes "
            f"({type(exc).__name__})"
        ) from None
    return Log(path, metadata, frames, result.truncated, len(result.messages))


def load_logs(paths: Iterable[Path | str]) -> list[Log]:
    """Several logs, in the order given."""
    return [load_log(p) for p in paths]
