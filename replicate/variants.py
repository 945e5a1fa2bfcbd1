"""Variants of an experiment that claims compare with, by name: the same experiment with
one thing changed, run and logged beside it (``<name>-<set>-<variant>.mcap``). Each is a
function ``Experiment -> Experiment`` in the module of what it changes, registered here
with one line; it refuses (ExperimentError) an experiment it does not apply to."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from replicate.registry import Registry

VARIANTS: Registry[Callable[[Any], Any]] = Registry("variant")
VARIANTS.add("exact_eMc", "replicate.platforms.arm_config:exact_hand_eye")
VARIANTS.add("realistic", "replicate.budget:realistic")
