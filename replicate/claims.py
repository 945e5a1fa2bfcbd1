"""The paper's claims as data: ``[paper.claims.<set>.<claim>]`` tables of an experiment file.

Each claim is a registered kind (``CLAIMS``) whose dataclass fields are its bounds, with
their ranges and defaults in the field (``bound``): the file states them before any run,
and they are read and checked here with the rest of the file, strictly (an unknown claim or
key, a bound out of range is one line and exit 2). The checks themselves, on the runs'
logs, live with the analysis (``replicate.analysis.claims``), imported only when a claim is
read.

A claim may need runs beyond its own: another feature set of the same experiment
(``needs_sets``) or a *variant* of the experiment (``VARIANTS``: the same file with one
thing changed, such as the exact hand-eye calibration), run and logged beside the others;
any claim may be measured on a variant's run (``variant = "..."``, its ``measured_on``).
A table's name is its claim's kind, or any name with ``kind = "..."`` (a second claim of
one kind).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Self

from replicate.config import (
    ExperimentError,
    Table,
    choice,
    flag,
    key_rows,
    options_text,
    read_fields,
    text,
)
from replicate.registry import Registry
from replicate.variants import VARIANTS

MAX_CLAIMS = 64  # claims per feature set: a page of the paper, not a database
MAX_NOTE = 600  # characters of a claim's note


@dataclass(frozen=True)
class ClaimSpec:
    """A claim with its bounds, each field a key of the claim's table (``replicate.config``:
    ``bound``, ``choice``, ``flag``). ``note`` (optional, in the file) says what a reader
    should know beside the verdict: why a bound is a judgement, or why the claim fails.
    ``counted = false`` (with a note saying why) shows a claim that cannot fail by
    construction beside the others, outside the tally of claims that pass. ``variant``
    names the variant of the experiment whose run the claim is measured on (the
    experiment's own by default)."""

    note: str = text("", max_length=MAX_NOTE)
    counted: bool = flag(True)  # in the tally; false for a claim that cannot fail
    variant: str = choice(("none", *VARIANTS), "none")  # measured on this variant's run
    logged_when_set: ClassVar[tuple[str, ...]] = ("counted", "variant")  # older logs' bytes
    needs_sets: ClassVar[tuple[str, ...]] = ()  # other feature sets whose runs it compares
    needs_variant: ClassVar[str | None] = None  # a variant of the experiment it compares with

    @property
    def measured_on(self) -> str | None:
        """The variant whose run the claim is measured on (None: the experiment's own)."""
        return None if self.variant == "none" else self.variant

    @property
    def variants(self) -> tuple[str, ...]:
        """The variants whose runs the claim needs."""
        wanted = (self.needs_variant, self.measured_on)
        return tuple(v for v in dict.fromkeys(wanted) if v is not None)

    @classmethod
    def read(cls, t: Table) -> Self:
        """The claim from its table, by its fields' keys."""
        spec = read_fields(cls, t)
        if not spec.counted and not spec.note:
            raise ExperimentError(
                f"{t.where}: counted = false needs a note saying why the claim cannot fail"
            )
        t.done()
        return spec


CLAIMS: Registry[type[ClaimSpec]] = Registry("claim")
_HOME = "replicate.analysis.claims"
for _name, _where in {
    "converges": "outcome:Converges",
    "other_minimum": "outcome:OtherMinimum",
    "rotation_only": "outcome:RotationOnly",
    "translates": "outcome:Translates",
    "small_translation": "outcome:SmallTranslation",
    "distances_constant": "series:DistancesConstant",
    "exponential_decay": "series:ExponentialDecay",
    "w_equals_lambda_xi": "series:WEqualsLambdaXi",
    "oscillation": "series:Oscillation",
    "features_vary": "series:FeaturesVary",
    "low_velocity_noise": "series:LowVelocityNoise",
    "smoother_velocities": "series:SmootherVelocities",
    "crosses_cylinder": "paths:CrossesCylinder",
    "camera_path": "paths:CameraPath",
    "straighter_path": "paths:StraighterPath",
    "straight_image_paths": "paths:StraightImagePaths",
    "cond_at_start": "paths:CondAtStart",
    "hand_eye_cause": "hand_eye:HandEyeCause",
    "larger_domain": "domain:LargerDomain",
}.items():
    CLAIMS.add(_name, f"{_HOME}.{_where}")


def claim_keys(prefix: str) -> dict[str, tuple[str, str, str]]:
    """The keys of every claim kind's table under ``prefix``, from their fields; a table
    named freely (``<name>``) takes ``kind`` and the keys of its kind."""
    rows = {f"{prefix}<name>.kind": ("choice", ", ".join(CLAIMS.names()), "the table's name")}
    for name in CLAIMS:
        rows |= key_rows(CLAIMS[name], f"{prefix}{name}.")
    return rows


def read_claims(t: Table, sets: tuple[str, ...]) -> dict[str, dict[str, ClaimSpec]]:
    """``[paper.claims]``: per feature set of the file, its claims by name, each read by
    its kind (``CLAIMS``)."""
    claims: dict[str, dict[str, ClaimSpec]] = {}
    for features in list(t.data):
        if features not in sets:
            raise ExperimentError(
                f"{t.where}.{features}: not a feature set of this experiment; use one of "
                f"{', '.join(sets)}"
            )
        per_set = t.table(features)
        if len(per_set.data) > MAX_CLAIMS:
            raise ExperimentError(f"{per_set.where}: more than {MAX_CLAIMS} claims")
        claims[features] = {}
        for name in list(per_set.data):
            table = per_set.table(name)
            if "kind" in table.data:  # a second claim of a kind, under its own name
                kind_name = table.choice("kind", CLAIMS.names())
            elif name in CLAIMS:
                kind_name = name
            else:
                raise ExperimentError(
                    f"{table.where}: unknown claim; give its kind, one of "
                    f"{options_text(CLAIMS.names())}"
                )
            kind = CLAIMS[kind_name]
            spec = kind.read(table)
            for other in kind.needs_sets:
                if other not in sets:
                    raise ExperimentError(
                        f"{per_set.where}.{name}: compares with s_{other}, which this "
                        f"experiment does not run; add {other!r} to features"
                    )
            claims[features][name] = spec
        per_set.done()
    t.done()
    return claims


def variant_runs(claims: dict[str, dict[str, ClaimSpec]]) -> list[tuple[str, str]]:
    """(feature set, variant) of every variant run the claims need, in order, once each."""
    runs = [
        (features, variant)
        for features, specs in claims.items()
        for spec in specs.values()
        for variant in spec.variants
    ]
    return list(dict.fromkeys(runs))
