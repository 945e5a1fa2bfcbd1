"""JUnit XML of the claims (``--junit`` of run and report, replicate.analysis.junit), read
back by junitparser, an independent reader of the format: one suite per experiment, one
case per claim, failures, skips and the runs not made as the claims and logs say."""

from __future__ import annotations

import shutil

import pytest
from junitparser import Error, Failure, JUnitXml, Skipped

from replicate.analysis.claims.base import Claim
from replicate.analysis.junit import Missing, junit_xml
from replicate.analysis.verdicts import run_claims
from replicate.cli import main
from replicate.experiments import resolve


def read(path):
    """{suite name: {(classname, name): the case}} and the root, by junitparser."""
    xml = JUnitXml.fromfile(str(path))
    return {s.name: {(c.classname, c.name): c for c in s} for s in xml}, xml


def kinds(case) -> list[type]:
    return [type(r) for r in case.result]


def test_each_claim_is_a_case_and_each_outcome_its_element(tmp_path):
    claims = [
        ("B2", "sp", Claim("converges", "converged within 1 mm", "converged, 0.1 mm", True)),
        ("B2", "sp", Claim("straight", "within 5 %", "6.3 %", False, note="the hand-eye error")),
        ("B2", "sp", Claim("cause", "3 times", "needs the run B2-sp-exact_eMc", None)),
        ("A4", "pp", Claim("camera_path", "at most 1.05", "1.0000", True, counted=False)),
    ]
    path = tmp_path / "j.xml"
    path.write_text(junit_xml(claims, [Missing("B2", "B2-sp-realistic.mcap", "log missing")]))
    suites, xml = read(path)
    assert list(suites) == ["B2", "A4"]
    b2 = suites["B2"]
    assert kinds(b2["B2.s_sp", "converges"]) == []
    assert (
        b2["B2.s_sp", "converges"].system_out == "converged, 0.1 mm (bound: converged within 1 mm)"
    )
    (failure,) = b2["B2.s_sp", "straight"].result
    assert isinstance(failure, Failure) and failure.message == "6.3 % (bound: within 5 %)"
    assert failure.text == "the hand-eye error"
    assert kinds(b2["B2.s_sp", "cause"]) == [Skipped]
    assert kinds(b2["B2", "B2-sp-realistic.mcap"]) == [Error]
    (skipped,) = suites["A4"]["A4.s_pp", "camera_path"].result
    assert skipped.message.startswith("not counted: it cannot fail by construction")
    totals = [(s.tests, s.failures, s.errors, s.skipped) for s in xml]
    assert totals == [(4, 1, 1, 1), (1, 0, 0, 1)]
    xml.update_statistics()  # junitparser's own count of the cases agrees with ours
    assert (xml.tests, xml.failures, xml.errors, xml.skipped) == (5, 1, 1, 2)


def test_run_writes_a_case_per_claim_as_its_verdicts_say(tmp_path):
    """`run A4 --junit`: the cases are the claims run_claims finds on the logs, the
    failures those that fail (an independent check of the same logs)."""
    out = tmp_path / "junit.xml"
    assert main(["run", "A4", "-o", str(tmp_path / "A4"), "-q", "--junit", str(out)]) == 0
    logs = {f: tmp_path / f"A4-{f}.mcap" for f in ("sp", "pp")}
    verdicts = run_claims(resolve("A4"), logs)
    suites, _ = read(out)
    cases = suites["A4"]
    assert set(cases) == {(f"A4.s_{f}", c.name) for f, c in verdicts}
    failing = {(f"A4.s_{f}", c.name) for f, c in verdicts if c.passed is False and c.counted}
    assert failing and {k for k, c in cases.items() if Failure in kinds(c)} == failing


def test_report_names_a_missing_log_as_an_error(shipped_runs, tmp_path):
    shutil.copy(shipped_runs("A4", "sp")[1], tmp_path)
    out = tmp_path / "junit.xml"
    args = ["report", "A4", "--from-logs", str(tmp_path), "-o", str(tmp_path / "r.html"), "-q"]
    assert main([*args, "--junit", str(out)]) == 0
    cases = read(out)[0]["A4"]
    assert kinds(cases["A4", "A4-pp.mcap"]) == [Error]
    assert cases["A4", "A4-pp.mcap"].result[0].message == f"log missing from {tmp_path}"
    assert ("A4.s_sp", "converges") in cases


@pytest.mark.parametrize("command", [["run", "A4"], ["report", "A4"]])
def test_a_junit_file_that_cannot_be_written_is_refused_first(tmp_path, capsys, command):
    (tmp_path / "dir.xml").mkdir()
    assert main([*command, "--junit", str(tmp_path / "dir.xml"), "-o", str(tmp_path / "x")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--junit" in line and not (tmp_path / "x").exists()
