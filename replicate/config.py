"""Reading experiment, study and sweep files strictly: one schema per section.

Each component (camera model, platform, robot, fault set, control, stopping rule, claim,
study, sweep) owns a frozen dataclass whose fields carry their keys: the default in the
field, the type and range in its ``Key`` (``number``, ``integer``, ``flag``, ``text``,
``choice``, ``vector``, ``section``, ``bound``), as Drake's config structs keep each
default once. One generic reader (``read_fields``) reads a section through ``Table``, and
``key_rows`` lists the keys for docs/experiment-format.md from the fields alone; an
unknown key, a missing one, a value of the wrong type or out of range is an
``ExperimentError`` whose one-line message names the key and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from copy import copy
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any, TypeVar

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
        self,
        data: Any,
        where: str,
        ranges: dict[str, tuple[str, str, str]] | None = None,
        names: dict[str, str] | None = None,
    ) -> None:
        if not isinstance(data, dict):
            raise ExperimentError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()
        self.ranges = {} if ranges is None else ranges
        self.names = names or {}  # what a key is called where it is given (a flag)

    def _name(self, key: str) -> str:
        if key in self.names:
            return self.names[key]
        return f"{self.where}.{key}" if self.where else key

    def note(self, key: str, kind: str, bounds: str, default: Any = _REQUIRED) -> None:
        """Record ``key``'s type, range and default in ``ranges`` (the readers' methods do;
        a reader that checks a value itself says so here)."""
        self.ranges.setdefault(self._name(key), (kind, str(bounds), shown(default)))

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
        self.note(key, "number", _interval(low, high, above), default)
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
        if key in self.data and not minimum <= value <= maximum:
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
        if key in self.data and (len(value) > max_length or "\n" in value or "\r" in value):
            raise ExperimentError(
                f"{self._name(key)}: expected one line of at most {max_length} characters"
            )
        return value

    def choice(self, key: str, options: tuple[str, ...], default: Any = _REQUIRED) -> str:
        self.note(key, "choice", ", ".join(options), default)
        value = self.get(key, str, default)
        if key in self.data and value not in options:
            raise ExperimentError(
                f"{self._name(key)}: unknown value {_short(value)}; choose one of "
                f"{options_text(options)}"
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


def _interval(low: float, high: float, above: bool) -> str:
    return f"{'(' if above else '['}{low:g}, {high:g}]"


OPTIONS_SHOWN = 160
"""The most characters of a list of choices a one-line message shows."""


def options_text(options: tuple[str, ...]) -> str:
    """The choices for a message: all of them, or the first ones and where the rest are
    listed when they would not fit one line (``OPTIONS_SHOWN``)."""
    text = ", ".join(options)
    if len(text) <= OPTIONS_SHOWN:
        return text
    shown = text[:OPTIONS_SHOWN].rsplit(", ", 1)[0]
    return f"{shown}, ... ({len(options)} in all: docs/experiment-format.md lists them)"


def _short(value: Any, length: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``length`` characters."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= length else text[: length - 3] + "..."


Reader = Callable[[Table, str, Any], Any]
"""``read(table, key, default)``: a key's value, checked (a ``Table`` method)."""


@dataclass(frozen=True)
class Key:
    """How a field of a section is read from a file: its type and range as the docs show
    them, the reading (a ``Table`` method with the field's bounds), and where the key is
    when it is not the field's own name in the section's own table."""

    kind: str
    bounds: str
    read: Reader
    name: str | None = None  # the key in the file (default: the field's name)
    table: str | None = None  # the sub-table it is in (default: the section's own)
    section: type | None = None  # a nested section's dataclass (``section``)


def _field(key: Key, default: Any) -> Any:
    if default is _REQUIRED:
        return field(metadata={"key": key})
    if type(default).__hash__ is None:  # an array or a list: a fresh copy per instance
        return field(default_factory=lambda: copy(default), metadata={"key": key})
    return field(default=default, metadata={"key": key})


def number(
    low: float = -LIMIT,
    high: float = LIMIT,
    default: Any = _REQUIRED,
    above: bool = False,
    name: str | None = None,
    table: str | None = None,
) -> Any:
    """A number in [low, high] ((low, high] with ``above``); default None: off."""
    read: Reader = lambda t, k, d: t.number(k, low, high, d, above)  # noqa: E731
    return _field(Key("number", _interval(low, high, above), read, name, table), default)


def positive(high: float = LIMIT, default: Any = _REQUIRED, **where: Any) -> Any:
    """A number in (0, high]."""
    return number(0.0, high, default, above=True, **where)


def integer(low: int = 1, high: int = MAX_COUNT, default: Any = _REQUIRED, **where: Any) -> Any:
    """An integer in [low, high]."""
    read: Reader = lambda t, k, d: t.count(k, d, low, high)  # noqa: E731
    return _field(Key("integer", f"[{low}, {high}]", read, **where), default)


def flag(default: Any = _REQUIRED, **where: Any) -> Any:
    return _field(Key("boolean", "true, false", lambda t, k, d: t.flag(k, d), **where), default)


def text(default: Any = _REQUIRED, max_length: int = 200, **where: Any) -> Any:
    """A string of one line, at most ``max_length`` characters."""
    read: Reader = lambda t, k, d: t.text(k, d, max_length)  # noqa: E731
    return _field(Key("string", f"one line, <= {max_length} characters", read, **where), default)


def choice(
    options: tuple[str, ...] | Callable[[], tuple[str, ...]], default: Any = _REQUIRED, **where: Any
) -> Any:
    """One of ``options`` (or of ``options()``, a registry's names when the key is read)."""
    names = options if callable(options) else lambda: options
    read: Reader = lambda t, k, d: t.choice(k, tuple(names()), d)  # noqa: E731
    return _field(Key("choice", Lazy(lambda: ", ".join(names())), read, **where), default)


def vector(n: int | None, high: float = LIMIT, default: Any = _REQUIRED, **where: Any) -> Any:
    """A list of ``n`` numbers (1 to 1000 when n is None) within +-high."""
    size = "1..1000" if n is None else str(n)
    read: Reader = lambda t, k, d: t.vector(k, n, d, high)  # noqa: E731
    return _field(Key(f"list of {size} numbers", f"[{-high:g}, {high:g}]", read, **where), default)


def custom(kind: str, bounds: str, read: Reader, default: Any = _REQUIRED, **where: Any) -> Any:
    """A key checked by its own ``read`` (which notes nothing: the Key says kind and bounds)."""

    def noted(t: Table, k: str, d: Any) -> Any:
        t.note(k, kind, bounds, d)
        return read(t, k, d)

    return _field(Key(kind, bounds, noted, **where), default)


def section(cls: type, default: Any = _REQUIRED, **where: Any) -> Any:
    """A nested table read by ``cls``'s own fields; an absent optional one gives ``default``."""

    def read(t: Table, k: str, d: Any) -> Any:
        if k not in t.data and d is not _REQUIRED:
            t.used.add(k)
            return d
        return read_section(cls, t, k)

    return _field(Key("table", "", read, section=cls, **where), default)


def bound(default: float, low: float, high: float, **where: Any) -> Any:
    """A bound of a claim: an integer in [low, high] where the default is one, else a
    number in [low, high]."""
    if isinstance(default, int) and not isinstance(default, bool):
        return integer(int(low), int(high), default, **where)
    return number(low, high, default, **where)


class Lazy(str):
    """A string computed when first shown (a registry's names, once it is filled)."""

    def __new__(cls, make: Callable[[], str]) -> Lazy:
        self = super().__new__(cls, "")
        self.make = make
        return self

    def __str__(self) -> str:
        return self.make()


T = TypeVar("T")


def key_of(f: Field) -> Key | None:
    return f.metadata.get("key")


def default_of(f: Field) -> Any:
    """The field's default as the readers take it: _REQUIRED where it has none."""
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else _REQUIRED


def read_field(cls: type, name: str, t: Table) -> Any:
    """One field of ``cls`` read from ``t`` (or the sub-table its key names) by its key."""
    f = next(f for f in fields(cls) if f.name == name)
    key = key_of(f)
    if key.table is None:
        return key.read(t, key.name or f.name, default_of(f))
    table = t.table(key.table)
    value = key.read(table, key.name or f.name, default_of(f))
    table.done()
    return value


def read_fields(cls: type[T], t: Table, **given: Any) -> T:
    """``cls`` from table ``t``: every field with a key read by it (keys in a sub-table from
    that sub-table, checked for unknown keys once read), the others ``given``."""
    values, tables = dict(given), {}
    for f in fields(cls):
        key = key_of(f)
        if key is None or f.name in given:
            continue
        table = t if key.table is None else tables.setdefault(key.table, t.table(key.table))
        values[f.name] = key.read(table, key.name or f.name, default_of(f))
    for table in tables.values():
        table.done()
    return cls(**values)


def read_section(cls: type[T], t: Table, name: str, **given: Any) -> T:
    """``cls`` from the sub-table ``name`` of ``t``, which may hold nothing else."""
    sub = t.table(name)
    value = read_fields(cls, sub, **given)
    sub.done()
    return value


def like(cls: type, name: str, default: Any = _REQUIRED) -> Any:
    """A field with the key of ``cls``'s field ``name`` (its type and range) and another
    default: a section that bounds what another component reads (a claim's sweep)."""
    f = next(f for f in fields(cls) if f.name == name)
    return _field(key_of(f), default)


def from_options(cls: type[T], options: dict[str, Any], flags: dict[str, str]) -> T:
    """``cls`` from command-line options (None: the field's default), each checked by its
    field's key; a refusal names the option's flag (``flags``: field -> flag)."""
    t = Table({k: v for k, v in options.items() if v is not None}, "", names=flags)
    value = read_fields(cls, t)
    t.done()
    return value


def check_option(cls: type, name: str, value: Any, flag: str) -> Any:
    """``value`` of a command-line option for the field ``name`` of ``cls``, checked by the
    field's key (the refusal names ``flag``); None stays None (not given)."""
    if value is None:
        return None
    return read_field(cls, name, Table({name: value}, "", names={name: flag}))


def described(cls: type, name: str) -> str:
    """The range and default of ``cls``'s field ``name``, for an option's help."""
    f = next(f for f in fields(cls) if f.name == name)
    return f"{key_of(f).bounds} (default {shown(default_of(f))})"


MAX_SEED = 2**63 - 1
"""Seeds of experiments, studies and sweeps: any 64-bit unsigned value numpy takes."""


def seed(default: Any = _REQUIRED) -> Any:
    """A seed, in [0, MAX_SEED]."""
    return integer(0, MAX_SEED, default)


def key_rows(cls: type, prefix: str = "") -> dict[str, tuple[str, str, str]]:
    """Every key of ``cls``'s fields (nested sections' too) as ``prefix.key``: its type,
    range and default as the docs list them (the same texts ``Table.note`` records)."""
    rows: dict[str, tuple[str, str, str]] = {}
    for f in fields(cls):
        key = key_of(f)
        if key is None:
            continue
        path = prefix + (f"{key.table}." if key.table else "") + (key.name or f.name)
        if key.section is not None:
            rows |= key_rows(key.section, f"{path}.")
        if key.section is None or key.kind != "table":  # a value or a table (``custom``)
            rows[path] = (key.kind, str(key.bounds), shown(default_of(f)))
    return rows


def shown(default: Any) -> str:
    """A default as the docs show it."""
    if default is _REQUIRED:
        return "required"
    if isinstance(default, tuple):  # as a file writes it, a list
        default = list(default)
    return "none" if default is None else repr(default)


@dataclass(frozen=True)
class Pose:
    """A pose as a translation (m) and a theta-u rotation (rad)."""

    translation: Array = vector(3, high=1e3)
    theta_u: Array = vector(3, high=10.0)

    @property
    def M(self) -> Array:
        return pose(self.translation, self.theta_u)
