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

LIMIT = 1e6
"""Every number read is finite and at most this in magnitude unless its key says less: a
coordinate of a million metres, a gain of a million per second are already absurd, and
beyond it the arithmetic of a run (times in nanoseconds, squared distances) loses its
meaning."""
MAX_COUNT = 1_000_000
"""The default upper bound of an integer (steps, frames, indices) read from a file."""


class Table:
    """One TOML table read key by key, so that unknown keys can be reported at the end.

    ``ranges`` (shared with the tables it opens) records, for every key read, its type,
    range and default: ``replicate.ranges`` turns that into docs/experiment-format.md."""

    def __init__(
        self, data: Any, where: str, ranges: dict[str, tuple[str, str, str]] | None = None
    ) -> None:
        if not isinstance(data, dict):
            raise ExperimentError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()
        self.ranges = {} if ranges is None else ranges

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def note(self, key: str, kind: str, bounds: str, default: Any = _REQUIRED) -> None:
        """Record ``key``'s type, range and default in ``ranges`` (the readers' methods do;
        a reader that checks a value itself says so here)."""
        shown = (
            "required" if default is _REQUIRED else ("none" if default is None else repr(default))
        )
        self.ranges.setdefault(self._name(key), (kind, bounds, shown))

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQUIRED) -> Any:
        """The value of ``key``, of type ``kind`` (a bool is not a number, a float is
        finite); ``default`` where the key is absent (required without one). Numbers are
        read through ``number``, ``positive``, ``count`` and ``vector``, which bound them."""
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
            raise ExperimentError(f"{self._name(key)}: expected {name}, got {_short(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ExperimentError(f"{self._name(key)}: expected a finite number, got {value}")
        return value

    def number(
        self,
        key: str,
        low: float = -LIMIT,
        high: float = LIMIT,
        default: Any = _REQUIRED,
        above: bool = False,
    ) -> Any:
        """A number in [low, high], or (low, high] with ``above``; an absent optional key
        gives its default as it is (None: no bound)."""
        opening = "(" if above else "["
        self.note(key, "number", f"{opening}{low:g}, {high:g}]", default)
        value = self.get(key, float, default)
        if key in self.data and not ((value > low if above else value >= low) and value <= high):
            raise ExperimentError(
                f"{self._name(key)} must be in {opening}{low:g}, {high:g}], got {value}"
            )
        return value

    def positive(self, key: str, high: float = LIMIT, default: Any = _REQUIRED) -> Any:
        """A number in (0, high]."""
        return self.number(key, 0.0, high, default, above=True)

    def count(
        self, key: str, default: Any = _REQUIRED, minimum: int = 1, maximum: int = MAX_COUNT
    ) -> int:
        """An integer in [minimum, maximum]."""
        self.note(key, "integer", f"[{minimum}, {maximum}]", default)
        value = self.get(key, int, default)
        if not minimum <= value <= maximum:
            raise ExperimentError(
                f"{self._name(key)} must be an integer in [{minimum}, {maximum}], got {value}"
            )
        return value

    def flag(self, key: str, default: Any = _REQUIRED) -> bool:
        self.note(key, "boolean", "true, false", default)
        return self.get(key, bool, default)

    def text(self, key: str, default: Any = _REQUIRED, max_length: int = 200) -> str:
        """A string of at most ``max_length`` characters, on one line."""
        self.note(key, "string", f"one line, <= {max_length} characters", default)
        value = self.get(key, str, default)
        if len(value) > max_length or "\n" in value or "\r" in value:
            raise ExperimentError(
                f"{self._name(key)}: expected one line of at most {max_length} characters"
            )
        return value

    def choice(self, key: str, options: tuple[str, ...], default: Any = _REQUIRED) -> str:
        self.note(key, "choice", ", ".join(options), default)
        value = self.get(key, str, default)
        if value not in options:
            raise ExperimentError(
                f"{self._name(key)}: unknown value {_short(value)}; choose one of "
                f"{', '.join(options)}"
            )
        return value

    def vector(
        self, key: str, n: int | None, default: Any = _REQUIRED, high: float = LIMIT
    ) -> Array:
        """A list of ``n`` numbers (1 to 1000 when n is None), each within +-high; an
        absent key with a None default gives None."""
        size = "1..1000" if n is None else str(n)
        self.note(key, f"list of {size} numbers", f"[{-high:g}, {high:g}]", default)
        value = self.get(key, list, default)
        if value is None:
            return None
        if (len(value) != n if n is not None else not 0 < len(value) <= 1000) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in value
        ):
            raise ExperimentError(f"{self._name(key)}: expected a list of {size} numbers")
        if not all(math.isfinite(x) and abs(x) <= high for x in value):
            raise ExperimentError(
                f"{self._name(key)}: expected finite numbers within +-{high:g}, got {_short(value)}"
            )
        return np.array(value, dtype=float)

    def table(self, key: str, default: Any = _REQUIRED) -> Table:
        return Table(self.get(key, dict, default), self._name(key), self.ranges)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = f"{self.where}: " if self.where else ""
            raise ExperimentError(
                f"{where}unknown key {_short(unknown[0])}; remove it or check its spelling"
            )


def _short(value: Any, length: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``length`` characters."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= length else text[: length - 3] + "..."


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
        p = Pose(sub.vector("translation", 3, high=1e3), sub.vector("theta_u", 3, high=10.0))
        sub.done()
        return p
