"""What names a robot by its URDF (an ``[arm.robot]`` table), read without pybullet: the
spec (``UrdfRobotSpec``, read by ``read_spec``) and where its file lies (``urdf_path``).
``replicate.robots.urdf`` turns a spec into a robot."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pybullet_data

from replicate.config import (
    ExperimentError,
    Table,
    custom,
    number,
    read_fields,
    text,
    vector,
)  # fmt: skip
from replicate.geometry import Array
from replicate.shipped import URDF_DIR

MAX_NAMES = 100  # joints listed in a spec


def _names(t: Table, key: str, default: Any) -> tuple[str, ...] | None:
    value = t.get(key, list, default)
    if value is None:
        return None
    if not 0 < len(value) <= MAX_NAMES or not all(
        isinstance(x, str) and 0 < len(x) <= 200 for x in value
    ):
        raise ExperimentError(
            f"{t.where}.{key}: expected a list of 1 to {MAX_NAMES} joint names (strings)"
        )
    return tuple(value)


@dataclass(frozen=True)
class UrdfRobotSpec:
    """A robot from a URDF: the keys of an ``[arm.robot]`` table (``read_fields``)."""

    urdf: str = text(max_length=1000)  # a path, a shipped URDF or one in pybullet_data
    base_link: str = text()  # frame f
    tool_link: str = text()  # frame e
    joints: tuple[str, ...] | None = custom(
        "list of strings", "joints of the chain, in order", _names, None
    )  # None: every non-fixed joint between base_link and tool_link
    q_seed: Array | None = vector(None, high=100.0, default=None)  # None: mid-range
    manipulability_min: float = number(0.0, 10.0, 1e-3)  # IK refuses below (m^3 for n = 6)

    def __str__(self) -> str:
        return f"{self.urdf} ({self.base_link} -> {self.tool_link})"


def urdf_path(name: str, folder: Path | None = None) -> Path:
    """The file ``name`` names: a path (relative to ``folder`` where given, a cell file's),
    else one of the package's shipped URDFs, else one in pybullet's data package."""
    given = Path(name) if folder is None else folder / name
    for path in (given, URDF_DIR / name, Path(pybullet_data.getDataPath()) / name):
        if path.is_file():
            return path.resolve()
    where = "as a path" if folder is None else f"in {folder}"
    raise ExperimentError(
        f"urdf '{name}': no such file {where}, among the shipped URDFs or in pybullet's "
        "data package (pybullet_data.getDataPath()); give an existing file"
    )


def read_spec(t: Table) -> UrdfRobotSpec:
    """The spec of an ``[arm.robot]`` table, every key checked (unknown ones refused)."""
    spec = read_fields(UrdfRobotSpec, t)
    t.done()
    return spec
