"""Hostile experiment files, property-based over the whole schema: any key of any table
(nested ones included) set to a value of any type, non-finite or extreme, removed, or a
key added. Each file is refused with one line (ExperimentError, the CLI's exit 2), or it
runs to a status with no exception and no warning. Free-camera files run (capped at 30
steps); robot files are parsed and checked (a robot run takes seconds).

Budget: about 20 s on the 2-core CI machine (250 + 120 examples)."""

from __future__ import annotations

import tomllib
import warnings
from dataclasses import replace
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replicate.config import ExperimentError
from replicate.experiments import EXPERIMENTS_DIR, parse
from replicate.runner import build
from replicate.servo import servo
from replicate.status import Status

EXTREME = st.sampled_from(
    [0, -1, 1, 2**62, -(2**62), 0.0, -0.0, 1e-300, 1e308, -1e308, float("nan"), float("inf"),
     -float("inf"), True, False, "", "x" * 300, "a\nb", [], {}, [[]], [float("nan")] * 3,
     [1e308] * 3, [0.0] * 3, [True, 1, 2]]
)  # fmt: skip
VALUES = st.one_of(
    EXTREME,
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=8),
    st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), max_size=5),
    st.text(max_size=8),
)


class NoLog:
    def write(self, *args: Any) -> None:
        pass


def tables(doc: dict) -> list[dict]:
    """Every table of the document, nested ones included."""
    found = [doc]
    for value in doc.values():
        if isinstance(value, dict):
            found += tables(value)
    return found


def mutated(name: str, data: st.DataObject) -> dict:
    doc = tomllib.loads((EXPERIMENTS_DIR / f"{name}.toml").read_text())
    every = tables(doc)
    for _ in range(data.draw(st.integers(1, 3))):
        table = data.draw(st.sampled_from(every))
        action = data.draw(st.sampled_from(["set", "set", "set", "delete", "add"]))
        keys = sorted(table)
        if action == "delete" and keys:
            table.pop(data.draw(st.sampled_from(keys)))
        elif action == "set" and keys:
            table[data.draw(st.sampled_from(keys))] = data.draw(VALUES)
        else:
            table[data.draw(st.text(min_size=1, max_size=6))] = data.draw(VALUES)
    return doc


def refused_or_experiment(doc: dict):
    """parse(doc), or None when it is refused in one line; a warning is an error."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return parse(doc)
    except ExperimentError as exc:
        message = str(exc)
        assert message and "\n" not in message and len(message) < 400, message
        return None


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), name=st.sampled_from(["A1", "A3", "A6"]))
def test_a_hostile_simulation_file_is_refused_in_one_line_or_runs_to_a_status(data, name):
    exp = refused_or_experiment(mutated(name, data))
    if exp is None:
        return
    exp = replace(exp, stop=replace(exp.stop, max_steps=min(exp.stop.max_steps, 30)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for features in exp.features:
            setup = build(exp, features)
            summary = servo(setup.platform, setup.sensor, setup.law, exp.stop, exp.control,
                            NoLog())  # fmt: skip
            assert isinstance(summary.status, Status)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), name=st.sampled_from(["B1", "B5"]))
def test_a_hostile_robot_file_is_refused_in_one_line_or_parses(data, name):
    refused_or_experiment(mutated(name, data))
