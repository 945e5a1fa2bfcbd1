"""What a claim is checked on, and the verdict: every check states its bound (its
criterion, from the fields the experiment file set) and what it measured.

``Evidence`` holds one experiment's runs by key: the feature set ("sp") or, for a variant
of the experiment, "<set>-<variant>" ("sp-exact_eMc"). A claim whose runs are missing is
not checked (``passed`` None) and says which run it needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from replicate.claims import ClaimSpec

if TYPE_CHECKING:
    from replicate.analysis.load import Log
    from replicate.experiments import Experiment

Row = dict[str, Any]


@dataclass(frozen=True)
class Claim:
    """One claim checked on one run: ``passed`` is None when it could not be checked."""

    name: str
    criterion: str
    measured: str
    passed: bool | None
    note: str = ""
    counted: bool = True  # False: shown, outside the tally (it cannot fail by construction)
    variant: str | None = None  # the variant whose run it was measured on (None: its own)

    @property
    def verdict(self) -> str:
        return {True: "PASS", False: "FAIL", None: "n/a"}[self.passed]

    @property
    def tallied(self) -> bool:
        """Checked, and counted in the tally of claims that pass."""
        return self.passed is not None and self.counted

    def line(self) -> str:
        """The claim on one line: verdict, name, what was measured, against what."""
        aside = "" if self.counted else " (not counted: cannot fail by construction)"
        return f"{self.verdict:4s} {self.name}: {self.measured} (bound: {self.criterion}){aside}"


@dataclass(frozen=True)
class Run:
    """A run's log and its row of figures (``metrics.analyze``)."""

    log: Log
    row: Row

    @property
    def servo(self) -> pd.DataFrame:
        return self.log.frames.get("/servo", pd.DataFrame())

    def series(self, columns: list[str]) -> np.ndarray:
        """The /servo columns as floats (steps, columns)."""
        return self.servo[columns].to_numpy(float)

    @property
    def commanded(self) -> pd.DataFrame:
        """The /servo steps that commanded a velocity: all but the last message, which
        carries the run's status and sends none (v = 0)."""
        servo = self.servo
        return servo[servo["status"].isna()] if "status" in servo else servo


def run_key(features: str, variant: str | None = None) -> str:
    return features if variant is None else f"{features}-{variant}"


@dataclass(frozen=True)
class Evidence:
    """One experiment and the runs its claims are checked on."""

    exp: Experiment
    runs: dict[str, Run]


class Missing(Exception):
    """A run or a channel that a check needs is not in the evidence."""


@dataclass(frozen=True)
class Check(ClaimSpec):
    """A claim kind: its bounds (the fields), its criterion and its measurement."""

    def criterion(self) -> str:
        raise NotImplementedError

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        """What the run shows, and whether the claim holds."""
        raise NotImplementedError

    def other(self, ev: Evidence, features: str, variant: str | None = None) -> Run:
        key = run_key(features, variant)
        if key not in ev.runs:
            raise Missing(f"needs the run {ev.exp.name}-{key}")
        return ev.runs[key]


def check(name: str, spec: Check, ev: Evidence, features: str) -> Claim:
    """The claim ``name`` (its kind's ``spec``) checked on the run of ``features``, or of
    its variant where the claim is measured on one (``measured_on``)."""
    on = spec.measured_on
    criterion = spec.criterion() + ("" if on is None else f", in the {on} run")
    try:
        with np.errstate(all="ignore"):
            measured, passed = spec.measure(ev, spec.other(ev, features, on))
    except Missing as exc:
        return Claim(name, criterion, str(exc), None, spec.note, spec.counted, on)
    return Claim(name, criterion, measured, bool(passed), spec.note, spec.counted, on)


def check_all(ev: Evidence) -> list[tuple[str, Claim]]:
    """(feature set, claim) for every claim of the experiment on a run the evidence holds,
    in the file's order (a set whose run is missing has no claims to show)."""
    return [
        (features, check(name, spec, ev, features))
        for features, specs in ev.exp.paper.claims.items()
        if features in ev.runs
        for name, spec in specs.items()
    ]
