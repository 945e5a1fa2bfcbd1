"""The replication report: one self-contained HTML page (figures embedded as base64 PNG).

For each experiment: what the paper reports (``exp.paper``), what the runs measured (the
rows of ``metrics.analyze``), a pass or fail for each claim of ``[paper.claims]`` with the
bound it was checked against (``claims``), and the runs side by side (``plots.comparison``).
"""

from __future__ import annotations

import base64
import html
import json
import signal
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

from replicate import __version__
from replicate.analysis import plots
from replicate.analysis.claims.base import Claim, Evidence, Run, check_all
from replicate.analysis.load import Log, load_logs
from replicate.analysis.metrics import formatted, table
from replicate.analysis.plan import PlannedRun, planned_runs
from replicate.analysis.scan import MAX_CHUNK_BYTES
from replicate.analysis.verdicts import tally, uncounted_note, variant_note
from replicate.errors import UsageError
from replicate.executor import Interrupts, worker_count
from replicate.experiments import Experiment, cell_option, rerun_name
from replicate.platforms import PLATFORMS
from replicate.runs import Job, run_jobs
from replicate.status import Status

STYLE = """
body { font-family: sans-serif; max-width: 1300px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; }
td.note { text-align: left; max-width: 28em; font-size: 0.85em; }
td.pass { background: #d9f2d9; } td.fail { background: #f7d4d4; } td.none { background: #eee; }
.paper { background: #f6f6ff; border-left: 4px solid #88a; padding: 0.5em 1em; }
img { max-width: 100%; }
.missing { background: #fff3cd; border-left: 4px solid #c90; padding: 0.5em 1em; }
"""
VERDICT = {True: ("pass", "PASS"), False: ("fail", "FAIL"), None: ("none", "not checked")}
VARIANTS_TEXT = (
    "exact_eMc, the controller believing the true camera mounting; realistic, the error "
    "budget of a calibrated cell, experiments/budgets/calibrated.toml, on top of the "
    "hand-eye error"
)


@dataclass
class Section:
    """One experiment in the report: its definition, its runs' logs and their rows, and the
    logs and rows of the variant runs its claims compare with (``paired``, keyed
    "<set>-<variant>")."""

    exp: Experiment
    logs: list[Log]
    rows: pd.DataFrame
    paired: dict[str, Log] = field(default_factory=dict)

    @cached_property
    def paired_rows(self) -> pd.DataFrame:
        rows = table(self.paired.values())
        if not rows.empty:
            rows["features"] = list(self.paired)
        return rows

    @cached_property
    def claims(self) -> list[tuple[str, Claim]]:
        """(feature set, claim) for every claim the paper makes about these runs (each
        checked once: a claim may run a sweep)."""
        runs = {
            log.features: Run(log, row)
            for log, row in zip(self.logs, self.rows.to_dict("records"), strict=True)
        }
        for (key, log), row in zip(
            self.paired.items(), self.paired_rows.to_dict("records"), strict=True
        ):
            runs[key] = Run(log, row)
        return check_all(Evidence(self.exp, runs))


def log_paths(exp: Experiment, folder: Path) -> list[Path]:
    """Where the report's runs of ``exp`` log: folder/<name>-<features>.mcap as ``replicate
    run`` writes them, then its claims' variant runs (``replicate.analysis.plan.planned_runs``)."""
    return [run.path for run in planned_runs(exp, folder)]


VARIABLE = {"source", "paper", "title", "features"}
"""What a log's experiment may say otherwise than its file now (``_filing_problem``)."""


def _differences(logged: Any, expected: Any, where: str) -> list[str]:
    """The keys at which ``logged`` differs from ``expected``: only keys both have (an
    older log lacks the keys added since, a newer one has more)."""
    if not (isinstance(logged, dict) and isinstance(expected, dict)):
        return [] if logged == expected else [where]
    return [
        found
        for key in sorted(logged.keys() & expected.keys())
        for found in _differences(logged[key], expected[key], f"{where}.{key}")
    ]


def _filing_problem(log: Log, exp: Experiment, features: str) -> str | None:
    """Why ``log`` is not a complete run of ``exp`` with ``features``, or None. The paper's
    text, the title, the listed feature sets and the file's path may change (``VARIABLE``);
    what the run did (scene, poses, camera, control, stopping rules, platform, faults,
    seed) may not."""
    if log.name != exp.name:
        return f"it is a log of the experiment {log.name!r}"
    expected = {k: v for k, v in json.loads(exp.to_json()).items() if k not in VARIABLE}
    differs = _differences(log.experiment, expected, "")
    if differs:
        return f"its experiment differs from {exp.source or exp.name} in {differs[0][1:]}"
    if log.features != features:
        return f"it is a run of s_{log.features}"
    if log.truncated:
        return "it is truncated (its run was killed before the end): not a complete run"
    if log.outcome == Status.INTERRUPTED:
        return "its run was interrupted (Ctrl-C or SIGTERM): not a complete run"
    return None


def missing_logs(experiments: Sequence[Experiment], folder: Path) -> list[PlannedRun]:
    """The runs of ``experiments`` whose logs ``folder`` lacks."""
    return [
        run for exp in experiments for run in planned_runs(exp, folder) if not run.path.is_file()
    ]


def existing_logs(
    experiments: Sequence[Experiment], folder: Path, max_chunk_bytes: int = MAX_CHUNK_BYTES
) -> list[Section]:
    """The sections from the logs found in ``folder`` (an experiment's section holds the
    runs found; one without any has none; ``missing_logs`` names the others). A log that
    is there but not a complete run of the experiment it is filed under
    (``_filing_problem``) is a usage error: the report never presents a cut or
    interrupted run as a result."""
    sections = []
    for exp in experiments:
        found = [run for run in planned_runs(exp, folder) if run.path.is_file()]
        if not any(run.variant is None for run in found):
            continue
        logs = load_logs([run.path for run in found], max_chunk_bytes)
        for log, run in zip(logs, found, strict=True):
            problem = _filing_problem(log, run.exp, run.features)
            if problem is not None:
                raise UsageError(
                    f"{log.path}: filed under {exp.name} s_{run.key}, but {problem}; rerun "
                    f"it with `replicate report {exp.source or exp.name} --log-dir {folder}`"
                )
        main = [log for log, run in zip(logs, found, strict=True) if run.variant is None]
        paired = {run.key: log for log, run in zip(logs, found, strict=True) if run.variant}
        sections.append(Section(exp, main, table(main), paired))
    return sections


def missing_line(missing: Sequence[PlannedRun], expected: int, folder: Path) -> str:
    """One line naming the logs ``--from-logs`` did not find, and how to make them."""
    names = sorted({rerun_name(run.exp) for run in missing})
    cells = {cell_option(run.exp) for run in missing}  # one --cell per command
    names += [c.strip() for c in cells if c] if len(cells) == 1 else []
    return (
        f"{len(missing)} of {expected} logs missing from {folder}, not reported: "
        f"{', '.join(run.path.name for run in missing)}; `replicate report {' '.join(names)} "
        f"--log-dir {folder}` runs them"
    )


def report_jobs(experiments: Sequence[Experiment], folder: Path) -> list[Job]:
    """Every feature set of every experiment as a job logging into ``folder``, the robot
    runs (10 to 20 s each, rendering) first so that the short simulations fill the
    workers' time at the end."""
    jobs = [
        Job(run.exp, run.features, run.path)
        for exp in experiments
        for run in planned_runs(exp, folder)
    ]
    return sorted(jobs, key=lambda job: not PLATFORMS[job.exp.platform].renders)


def run_experiments(
    experiments: Sequence[Experiment], folder: Path, workers: int | None, progress: bool
) -> signal.Signals | None:
    """Run every feature set of every experiment into ``folder`` on ``workers`` processes
    (None: one per CPU; ``replicate.runs``: logs identical to a sequential run's), with a
    progress bar over the runs done (no time estimate: a robot run takes ten simulations'
    time). On SIGINT or SIGTERM the running jobs end as interrupted, the others are not
    run, and the signal is returned; None when every run ended."""
    jobs = report_jobs(experiments, folder)
    start = time.monotonic()
    with (
        tqdm(total=len(jobs), desc="runs", unit="run", disable=None if progress else True,
             bar_format="{desc}: {n}/{total} |{bar}| {elapsed}{postfix}") as bar,
        Interrupts() as interrupts,
    ):  # fmt: skip
        for job, _ in run_jobs(jobs, workers, interrupts):
            bar.set_postfix_str(f"{job.exp.name} s_{job.features} done", refresh=False)
            bar.update(1)
    if interrupts.received is None and progress:
        count = min(worker_count(workers), len(jobs))
        print(f"ran {len(jobs)} runs in {time.monotonic() - start:.1f} s on {count} "
              f"worker{'s' * (count > 1)}", file=sys.stderr)  # fmt: skip
    return interrupts.received


def _png(section: Section) -> str:
    """The section's runs side by side, a PNG at ``plots.DPI`` (150 dpi), base64."""
    return base64.b64encode(plots.png(plots.comparison(section.logs))).decode()


def _rows_html(rows: pd.DataFrame) -> str:
    return formatted(rows).to_html(index=False, border=0, classes="rows")


def _claims_html(claims: Iterable[tuple[str, str, Claim]], show_experiment: bool) -> str:
    """A table of (experiment, feature set, claim) with their verdicts."""
    first = "<th>experiment</th>" if show_experiment else ""
    lines = [
        f"<table><tr>{first}<th>set</th><th>claim</th><th>criterion</th>"
        "<th>measured</th><th>verdict</th><th>note</th></tr>"
    ]
    for name, features, c in claims:
        css, word = VERDICT[c.passed]
        word += "" if c.counted else " (not counted)"
        cell = f'<td><a href="#{html.escape(name)}">{html.escape(name)}</a></td>'
        lines.append(
            f"<tr>{cell if show_experiment else ''}<td>s_{html.escape(features)}</td>"
            f"<td>{html.escape(c.name)}</td><td>{html.escape(c.criterion)}</td>"
            f'<td>{html.escape(c.measured)}</td><td class="{css}">{word}</td>'
            f'<td class="note">{html.escape(c.note)}</td></tr>'
        )
    return "\n".join([*lines, "</table>"])


def _section_html(s: Section) -> str:
    p = s.exp.paper
    return f"""
<section id="{html.escape(s.exp.name)}">
<h2>{html.escape(s.exp.name)}: {html.escape(s.exp.title)}</h2>
<div class="paper"><b>The paper</b> (section {html.escape(p.section)}, {html.escape(p.figure)})
reports: {html.escape(p.reports)}</div>
<h3>Measured</h3>
{_rows_html(s.rows)}
{_paired_html(s)}
<h3>Claims</h3>
{_claims_html(((s.exp.name, f, c) for f, c in s.claims), show_experiment=False)}
<h3>Figures</h3>
<img alt="{html.escape(s.exp.name)} figures" src="data:image/png;base64,{_png(s)}">
</section>"""


def _paired_html(s: Section) -> str:
    if not s.paired:
        return ""
    return (
        "<p>The variant runs its claims compare with or are measured on (set-variant: "
        f"{html.escape(VARIANTS_TEXT)}):</p>\n{_rows_html(s.paired_rows)}"
    )


def _missing_html(missing: Sequence[PlannedRun]) -> str:
    if not missing:
        return ""
    names = ", ".join(html.escape(run.path.name) for run in missing)
    return (
        f'<p class="missing"><b>Partial report</b>: {len(missing)} logs were not found, and '
        f"neither their runs nor their claims are in it: {names}.</p>"
    )


def all_claims(sections: Sequence[Section]) -> list[tuple[str, str, Claim]]:
    """(experiment, feature set, claim) of every section."""
    return [(s.exp.name, f, c) for s in sections for f, c in s.claims]


def report_html(sections: Sequence[Section], missing: Sequence[PlannedRun] = ()) -> str:
    """The whole report as one HTML document; ``missing``: the logs it lacks, named at
    its top as a partial report."""
    everything = all_claims(sections)
    checks = [c for _, _, c in everything]
    passed, checked = tally(checks)
    all_rows = pd.concat([s.rows for s in sections], ignore_index=True)
    toc = " · ".join(f'<a href="#{html.escape(s.exp.name)}">{html.escape(s.exp.name)}</a>'
                     for s in sections)  # fmt: skip
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>Replication report: three-point visual servoing</title><style>{STYLE}</style></head>
<body>
<h1>Replication report</h1>
<p>Tatsambon Fomena, Tahri, Chaumette, <i>Distance-Based and Orientation-Based Visual
Servoing From Three Points</i>, IEEE T-RO 27(2), 2011; fomena-vs-replicator
{html.escape(__version__)}. {len(all_rows)} runs; {passed} of {checked} checked claims
pass{html.escape(variant_note(checks) + uncounted_note(checks))}.</p>
{_missing_html(missing)}
<p>{toc}</p>
<h2>All runs</h2>
{_rows_html(all_rows)}
<h2>All claims</h2>
{_claims_html(everything, show_experiment=True)}
{"".join(_section_html(s) for s in sections)}
</body></html>
"""
