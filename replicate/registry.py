"""Components registered by name: one registry per kind (feature sets, camera models,
robots, platforms, log channels).

A component is one module that defines it, and one line that registers it in its kind's
registry: ``ROBOTS.add("panda", "replicate.robots.panda:PANDA")``. The entry names where the
component lives and is imported on first use, so a registry imports nothing it holds (no
import cycles; a command loads only the components it runs). Experiment files, the
command line and the analysis find components by their names.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """Named components of one kind, in registration order, each given as the object
    itself or as ``"package.module:attribute"``, imported when first asked for."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T | str] = {}

    def add(self, name: str, item: T | str) -> None:
        """Register ``item`` under ``name``, once."""
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._items[name] = item

    def __getitem__(self, name: str) -> T:
        if name not in self._items:
            raise KeyError(f"unknown {self.kind} {name!r}; choose one of {', '.join(self)}")
        item = self._items[name]
        if isinstance(item, str):
            module, _, attribute = item.partition(":")
            item = self._items[name] = getattr(importlib.import_module(module), attribute)
        return item

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)
