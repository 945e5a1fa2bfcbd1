"""The analysis commands of ``replicate``:

    replicate analyze LOG... [--csv F] [--parquet F] [--json F]   one row of figures per run
    replicate plot LOG... [--out DIR] [--format png|svg|pdf]      the paper's figures
    replicate report [EXPERIMENT...] [-o FILE.html] [--from-logs DIR | --log-dir DIR] [-w N]

A log that is missing, not MCAP, or holding what replicate never writes, a chunk above
--max-chunk-mib, an unknown experiment, a foreign, cut or interrupted log under
--from-logs (or none of the logs there), and an output path that must not or cannot be
written (``outputs``, checked before any work) are one line on stderr and exit code 2
(``UsageError``). SIGINT and SIGTERM stop ``report`` at once, writing no page: exit code
130 or 143, one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from replicate.analysis.outputs import check_files, check_folder, write_atomically, writing
from replicate.analysis.scan import MAX_CHUNK_BYTES
from replicate.errors import UsageError
from replicate.executor import Interrupts, Stopped, exit_code

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from replicate.analysis.claims.base import Claim
    from replicate.analysis.load import Log
    from replicate.experiments import Experiment

# The commands import pandas, matplotlib and the runner when they run, not when
# ``replicate`` starts: ``replicate run`` and ``list`` stay quick.
FORMATS = ("png", "svg", "pdf")
MAX_CHUNK_MIB = 2**16  # the largest --max-chunk-mib: 64 GiB
WRITERS: dict[str, Callable[[pd.DataFrame, Path], None]] = {
    "csv": lambda df, path: df.to_csv(path, index=False),
    "parquet": lambda df, path: df.to_parquet(path, index=False),
    "json": lambda df, path: df.to_json(path, orient="records", indent=2, double_precision=15),
}


def cmd_analyze(args: argparse.Namespace) -> int:
    from replicate.analysis.load import load_logs
    from replicate.analysis.metrics import table, terminal

    targets = [(kind, getattr(args, kind)) for kind in WRITERS if getattr(args, kind)]
    check_files([(f"--{kind}", path) for kind, path in targets], args.logs)
    df = table(load_logs(args.logs, args.max_chunk_bytes))
    if not targets:
        print(terminal(df, args.wide))
    for kind, path in targets:
        writing(path, lambda p, kind=kind: WRITERS[kind](df, p))
    return 0


def _figures(logs: Sequence[Log], out: Path, fmt: str) -> list[tuple[Path, Callable[[], Figure]]]:
    """Every figure ``plot`` draws of ``logs``: where it goes, and how to draw it."""
    from replicate.analysis import plots

    figures = []
    by_experiment: dict[str, list[Log]] = defaultdict(list)
    for log in logs:
        by_experiment[log.name].append(log)
        for kind in plots.kinds(log):
            figures.append(
                (out / f"{log.path.stem}-{kind}.{fmt}", partial(plots.figure, kind, log))
            )
    for name, group in by_experiment.items():
        if len(group) > 1:
            figures.append((out / f"{name}-comparison.{fmt}", partial(plots.comparison, group)))
    return figures


def cmd_plot(args: argparse.Namespace) -> int:
    from replicate.analysis import plots
    from replicate.analysis.load import load_logs

    check_folder(args.out, "--out")
    figures = _figures(load_logs(args.logs, args.max_chunk_bytes), args.out, args.format)
    check_files([("--out", path) for path, _ in figures], args.logs)
    for path, draw in figures:
        writing(path, lambda p, draw=draw: plots.save(draw(), p))
    return 0


def _say(args: argparse.Namespace, text: str) -> None:
    """A line on stderr about the report's progress, unless --quiet."""
    if not args.quiet:
        print(text, file=sys.stderr, flush=True)


def cmd_report(args: argparse.Namespace) -> int:
    from replicate.analysis.report import log_paths
    from replicate.cli import experiments_named

    experiments = experiments_named(args.experiments or ["all"], args.cell)
    folder = args.log_dir if args.from_logs is None else args.from_logs
    logs = [path for exp in experiments for path in log_paths(exp, folder)]
    check_files([("--out", args.out)] + ([("--junit", args.junit)] if args.junit else []), logs)
    if args.from_logs is None:
        _check_logs(logs)
    try:
        with Interrupts(raising=True):  # the runs stop cleanly (their own Interrupts)
            return _report(args, experiments, folder, len(logs))
    except Stopped as stopped:
        ran = "" if args.from_logs else f" (the runs that ended are logged in {folder})"
        print(f"replicate: {stopped.signal.name} received: report stopped, no page "
              f"written{ran}", file=sys.stderr)  # fmt: skip
        return exit_code(stopped.signal)


def _report(
    args: argparse.Namespace, experiments: Sequence[Experiment], folder: Path, expected: int
) -> int:
    """Run the experiments unless --from-logs, then read the logs and write the page."""
    from replicate.analysis import report

    if args.from_logs is None:
        received = report.run_experiments(experiments, folder, args.workers, not args.quiet)
        if received is not None:
            raise Stopped(received)
    missing = report.missing_logs(experiments, folder)
    if len(missing) == expected:
        raise UsageError(f"nothing to report: {report.missing_line(missing, expected, folder)}")
    start = time.monotonic()
    sections = report.existing_logs(experiments, folder, args.max_chunk_bytes)
    read = time.monotonic()
    _say(args, f"read the logs in {read - start:.1f} s; writing figures and the page ...")
    page = report.report_html(sections, missing)
    writing(args.out, partial(write_atomically, text=page))
    _say(args, f"figures and page written in {time.monotonic() - read:.1f} s")
    if missing:
        line = report.missing_line(missing, expected, folder)
        print(f"replicate: warning: {line}", file=sys.stderr)
    claims = report.all_claims(sections)
    if args.junit:
        from replicate.analysis.junit import Missing, write_junit

        lost = [Missing(r.exp.name, r.path.name, f"log missing from {folder}") for r in missing]
        write_junit(args.junit, claims, lost)
    return _tally(claims, args.strict)


def _tally(claims: list[tuple[str, str, Claim]], strict: bool) -> int:
    """ "N of M claims pass" and each failing claim on one line; with --strict, exit 1 when
    one fails."""
    from replicate.analysis.verdicts import tally, uncounted_note, variant_note

    checks = [c for _, _, c in claims]
    passed, checked = tally(checks)
    print(f"{passed} of {checked} claims pass{variant_note(checks)}{uncounted_note(checks)}")
    for name, features, c in claims:
        if c.passed is False:
            print(f"  {name} s_{features}: {c.line()}")
    return 1 if strict and passed < checked else 0


def _check_logs(paths: Sequence[Path]) -> None:
    """The logs ``report`` will write, checked before the first run as ``replicate run``
    checks its own (``replicate.log.check_output``)."""
    from replicate.log import check_output

    for path in paths:
        try:
            check_output(path)
        except UsageError as exc:
            raise UsageError(str(exc).replace("--out", "--log-dir")) from None


def max_chunk_mib(text: str) -> int:
    """``--max-chunk-mib``: a size in MiB, as bytes."""
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not 0 < value <= MAX_CHUNK_MIB:
        raise argparse.ArgumentTypeError(
            f"expected a size in MiB above 0 and at most {MAX_CHUNK_MIB}, got {text!r}"
        )
    return int(value * 2**20)


def _limit(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-chunk-mib",
        dest="max_chunk_bytes",
        type=max_chunk_mib,
        default=MAX_CHUNK_BYTES,
        metavar="MIB",
        help=f"the largest record or decompressed chunk a log may hold (default "
        f"{MAX_CHUNK_BYTES // 2**20}); a larger one is refused as damaged or hostile",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``analyze``, ``plot`` and ``report`` to the ``replicate`` command line."""
    _analyze_parser(subparsers)
    _plot_parser(subparsers)
    _report_parser(subparsers)


def _analyze_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="one row per log: outcome, time to 1 %%, pose error, straightness",
        description="One row of figures per run log: outcome, steps, final |e|, final pose "
        "error, largest velocities and cond(L_v) on the terminal (--wide: also the camera, "
        "time to 1 % of |e0|, path and image straightness, ...); every column in the "
        "--csv, --parquet or --json file.",
    )
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    for kind in WRITERS:
        p.add_argument(f"--{kind}", type=Path, metavar="FILE", help=f"write the table as {kind}")
    p.add_argument(
        "--wide", action="store_true", help="every column on the terminal, not the main ones"
    )
    _limit(p)
    p.set_defaults(func=cmd_analyze)


def _plot_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot",
        help="the paper's figures of each log, runs side by side",
        description="The paper's figures of each run log (a robot run's desired and initial "
        "camera images, image trajectories, errors, velocities, the 3D trajectory, cond(L_v)), "
        "and the runs of one experiment side by side, one file each in --out (PNG at 150 dpi).",
    )
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    p.add_argument(
        "--out", type=Path, default=Path("out/figures"), help="folder (default out/figures)"
    )
    p.add_argument("--format", choices=FORMATS, default="png", help="default png")
    _limit(p)
    p.set_defaults(func=cmd_plot)


def _report_parser(subparsers: argparse._SubParsersAction) -> None:
    from replicate.cli import add_cell, add_junit, add_workers

    p = subparsers.add_parser(
        "report",
        help="run the experiments and write the HTML replication report",
        description="Runs the experiments (every shipped one by default: A1-A7 with both "
        "feature sets where the paper compares them, B1-B5 on the robot) into --log-dir on "
        "local worker processes, then writes one self-contained HTML page: per experiment "
        "what the paper reports, what the runs measured, each claim checked (PASS/FAIL) and "
        "the figures. --from-logs reports the logs of a folder instead, running nothing.",
    )
    p.add_argument(
        "experiments", nargs="*", metavar="EXPERIMENT",
        help="A1..A7, 1..5 or B1..B5, .toml files, or all (the default)",
    )  # fmt: skip
    p.add_argument(
        "-o", "--out", type=Path, default=Path("out/report.html"),
        help="the HTML file (default out/report.html)",
    )  # fmt: skip
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--from-logs", "--logs", dest="from_logs", type=Path, metavar="DIR",
        help="report the logs in DIR, running nothing; the logs it lacks are named on "
        "stderr and on the page (--logs: the old name)",
    )  # fmt: skip
    source.add_argument(
        "--log-dir", type=Path, default=Path("logs"), metavar="DIR",
        help="where the runs write their logs (default logs)",
    )  # fmt: skip
    add_workers(p)
    add_cell(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or phase lines")
    p.add_argument(
        "--strict", action="store_true",
        help="exit 1 when a claim fails (for CI); the page is written either way",
    )  # fmt: skip
    add_junit(p)
    _limit(p)
    p.set_defaults(func=cmd_report)
