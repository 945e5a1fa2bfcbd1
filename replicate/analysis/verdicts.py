"""The paper's claims on the terminal: under each run's summary (``replicate run``) and
as the report's tally (``replicate report``: "N of M claims pass", those measured on
each variant's runs among them, the failing ones)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

from replicate.analysis.claims.base import Claim, Evidence, Run, check_all
from replicate.analysis.load import load_logs
from replicate.analysis.metrics import analyze
from replicate.experiments import Experiment, cell_option


def run_claims(exp: Experiment, logs: Mapping[str, Path]) -> list[tuple[str, Claim]]:
    """(feature set, claim) of the claims on the runs logged in ``logs`` (feature set ->
    log): a claim that compares with a run not among them is not checked and says so."""
    loaded = load_logs(logs.values())
    runs = {features: Run(log, analyze(log)) for features, log in zip(logs, loaded, strict=True)}
    return check_all(Evidence(exp, runs))


def claim_lines(exp: Experiment, claims: Iterable[tuple[str, Claim]], features: str) -> list[str]:
    """The lines under a run's summary: the tally of its set's claims, then each claim."""
    mine = [claim for f, claim in claims if f == features]
    if not mine:
        return []
    passed, checked = tally(mine)
    left = uncounted_note(mine)
    lines = [f"  paper's claims    {passed} of {checked} pass ({exp.paper.figure}){left}"]
    for claim in mine:
        text = claim.line()
        if claim.passed is None and "needs the run" in claim.measured:
            text += f"; `replicate report {exp.source or exp.name}{cell_option(exp)}` runs it"
        lines.append(f"    {text}")
    return lines


def tally(claims: Iterable[Claim]) -> tuple[int, int]:
    """How many claims pass, of how many could be checked and are counted (``counted``)."""
    checked = [c for c in claims if c.tallied]
    return sum(bool(c.passed) for c in checked), len(checked)


def variant_note(claims: Iterable[Claim]) -> str:
    """The tally of the claims measured on each variant's run ("; on the realistic
    variant: 9 of 11"), or nothing."""
    on: dict[str, list[Claim]] = {}
    for c in claims:
        if c.variant is not None:
            on.setdefault(c.variant, []).append(c)
    parts = []
    for variant, mine in on.items():
        passed, checked = tally(mine)
        parts.append(f"; on the {variant} variant: {passed} of {checked}")
    return "".join(parts)


def uncounted_note(claims: Iterable[Claim]) -> str:
    """What the tally leaves out: the claims shown but not counted, or nothing."""
    left = [c.name for c in claims if not c.counted]
    if not left:
        return ""
    return f" ({len(left)} more shown, not counted: they cannot fail by construction)"
