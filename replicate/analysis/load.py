"""Reading a run's MCAP log back: its messages as dicts and its experiment metadata."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.reader import make_reader


def read_messages(path: Path, topic: str) -> list[dict[str, Any]]:
    """The decoded JSON messages of ``topic``, in log-time order."""
    with path.open("rb") as f:
        return [
            json.loads(message.data)
            for _, _, message in make_reader(f).iter_messages(topics=[topic], log_time_order=True)
        ]


def read_metadata(path: Path) -> dict[str, Any]:
    """The ``experiment`` metadata record: the resolved experiment and the package version."""
    with path.open("rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "experiment":
                return {
                    "experiment": json.loads(record.metadata["experiment"]),
                    "version": record.metadata["version"],
                }
    raise ValueError(f"{path}: no 'experiment' metadata record")
