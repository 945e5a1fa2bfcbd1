"""The claims as JUnit XML, the test report every CI system shows (GitHub Actions, GitLab,
Jenkins): one ``<testsuite>`` per experiment, one ``<testcase>`` per claim of each feature
set (``classname`` the experiment and set, ``B2.s_sp``; ``name`` the claim's). A claim that
passes is a test case whose output is its measured value and bound; one that fails is a
``<failure>`` whose message holds them, its text the experiment file's note where there is
one; one that could not be checked (the run it needs is missing) or is not counted (it
cannot fail by construction) is ``<skipped>``; a run that could not be made (its log missing,
the run interrupted) is an ``<error>`` test case of its own, named after its log. Written by
the standard library's ElementTree, read back in the tests by junitparser."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from replicate.analysis.outputs import write_atomically, writing

if TYPE_CHECKING:
    from replicate.analysis.claims.base import Claim


@dataclass(frozen=True)
class Missing:
    """A run whose claims could not be checked: its experiment, its log's name, and why."""

    experiment: str
    log: str
    reason: str


def _case(suite: ET.Element, experiment: str, features: str, claim: Claim) -> str:
    """The claim's test case under ``suite``; its outcome: passed, failure or skipped."""
    case = ET.SubElement(
        suite, "testcase", classname=f"{experiment}.s_{features}", name=claim.name, time="0"
    )
    message = f"{claim.measured} (bound: {claim.criterion})"
    if claim.passed is None or not claim.counted:
        why = "not counted: it cannot fail by construction; " if claim.counted is False else ""
        ET.SubElement(case, "skipped", message=why + message)
        return "skipped"
    if claim.passed is False:
        failure = ET.SubElement(case, "failure", message=message, type="ClaimFailed")
        failure.text = claim.note or None
        return "failure"
    ET.SubElement(case, "system-out").text = message
    return "passed"


def junit_xml(claims: Sequence[tuple[str, str, Claim]], missing: Sequence[Missing] = ()) -> str:
    """The document of the claims (experiment, feature set, claim) and the runs ``missing``,
    the experiments in the order they first appear."""
    root = ET.Element("testsuites", name="replicate")
    suites: dict[str, ET.Element] = {}
    counts: dict[str, dict[str, int]] = {}

    def suite_of(experiment: str) -> ET.Element:
        if experiment not in suites:
            suites[experiment] = ET.SubElement(root, "testsuite", name=experiment)
            counts[experiment] = dict.fromkeys(
                ("tests", "passed", "failure", "error", "skipped"), 0
            )
        return suites[experiment]

    for experiment, features, claim in claims:
        outcome = _case(suite_of(experiment), experiment, features, claim)
        counts[experiment]["tests"] += 1
        counts[experiment][outcome] += 1
    for run in missing:
        case = ET.SubElement(
            suite_of(run.experiment), "testcase", classname=run.experiment, name=run.log, time="0"
        )
        ET.SubElement(case, "error", message=run.reason, type="RunNotMade")
        counts[run.experiment]["tests"] += 1
        counts[run.experiment]["error"] += 1
    totals = dict.fromkeys(("tests", "failures", "errors", "skipped"), 0)
    for experiment, suite in suites.items():
        c = counts[experiment]
        figures = {"tests": c["tests"], "failures": c["failure"], "errors": c["error"],
                   "skipped": c["skipped"]}  # fmt: skip
        for key, value in figures.items():
            suite.set(key, str(value))
            totals[key] += value
        suite.set("time", "0")
    for key, value in totals.items():
        root.set(key, str(value))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(
    path: Path, claims: Sequence[tuple[str, str, Claim]], missing: Sequence[Missing]
) -> None:
    """--junit: the document of ``junit_xml`` into ``path``, atomically."""
    writing(path, partial(write_atomically, text=junit_xml(claims, missing)))
