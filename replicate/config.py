"""Reading experiment files strictly: the table reader every component's section uses.

Each component (camera model, platform, robot, fault set, control, stopping rule) owns a
frozen dataclass whose ``read(table)`` reads its TOML section through ``Table``: fields,
defaults, checks and the reading in one place, as Drake's config structs keep theirs; an
unknown key, a missing one, a value of the wrong type or out of range is an
``ExperimentError`` whose one-line message names the key and the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from replicate.errors import UsageError
from replicate.geometry import Array, pose


class ExperimentError(UsageError, ValueError):
    """A bad experiment name or file; the message is one line naming the problem and fix."""


_REQUIRED = object()


class Table:
    """One TOML table read key by key, so that unknown keys can be reported at the end."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ExperimentError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQUIRED) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise ExperimentError(f"{self.where}: missing key '{key}'; add it to the file")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
            name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            raise ExperimentError(f"{self.where}.{key}: expected {name}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ExperimentError(f"{self.where}.{key}: expected a finite number, got {value}")
        return value

    def count(self, key: str, default: Any = _REQUIRED, minimum: int = 1) -> int:
        """An integer >= ``minimum`` from the file."""
        value = self.get(key, int, default)
        if value < minimum:
            raise ExperimentError(f"{self.where}.{key} must be an integer >= {minimum}")
        return value

    def positive(self, key: str, default: Any = _REQUIRED) -> Any:
        """A positive number from the file; an absent optional key gives its default as it
        is (None: no bound)."""
        value = self.get(key, float, default)
        if key in self.data and not value > 0:
            raise ExperimentError(f"{self.where}.{key} must be positive, got {value}")
        return value

    def choice(self, key: str, options: tuple[str, ...], default: Any = _REQUIRED) -> str:
        value = self.get(key, str, default)
        if value not in options:
            raise ExperimentError(
                f"{self.where}.{key}: unknown value {value!r}; choose one of {', '.join(options)}"
            )
        return value

    def vector(self, key: str, n: int | None, default: Any = _REQUIRED) -> Array:
        """A list of ``n`` numbers (any length but empty when n is None); an absent key
        with a None default gives None."""
        value = self.get(key, list, default)
        if value is None:
            return None
        if (len(value) != n if n is not None else not value) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in value
        ):
            size = "numbers" if n is None else f"{n} numbers"
            raise ExperimentError(f"{self.where}.{key}: expected a list of {size}")
        if not all(math.isfinite(x) for x in value):
            raise ExperimentError(f"{self.where}.{key}: expected finite numbers, got {value}")
        return np.array(value, dtype=float)

    def table(self, key: str, default: Any = _REQUIRED) -> Table:
        return Table(self.get(key, dict, default), f"{self.where}.{key}" if self.where else key)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = f"{self.where}: " if self.where else ""
            raise ExperimentError(
                f"{where}unknown key {unknown[0]!r}; remove it or check its spelling"
            )


@dataclass(frozen=True)
class Pose:
    """A pose as a translation (m) and a theta-u rotation (rad)."""

    translation: Array
    theta_u: Array

    @property
    def M(self) -> Array:
        return pose(self.translation, self.theta_u)

    @staticmethod
    def read(t: Table, key: str) -> Pose:
        sub = t.table(key)
        p = Pose(sub.vector("translation", 3), sub.vector("theta_u", 3))
        sub.done()
        return p
