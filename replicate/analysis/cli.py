"""The analysis commands of ``replicate``:

    replicate analyze LOG... [--csv F] [--parquet F] [--json F]   one row of figures per run
    replicate plot LOG... [--out DIR] [--format png|svg|pdf]      the paper's figures
    replicate report [EXPERIMENT...] [--out FILE.html] [--logs DIR | --log-dir DIR]

A log that is missing or not MCAP, an unknown experiment, or a missing log under --logs
is one line on stderr and exit code 2 (``UsageError``).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from replicate.errors import UsageError

if TYPE_CHECKING:
    import pandas as pd

    from replicate.analysis.load import Log

# The commands import pandas, matplotlib and the runner when they run, not when
# ``replicate`` starts: ``replicate run`` and ``list`` stay quick.
FORMATS = ("png", "svg", "pdf")
WRITERS: dict[str, Callable[[pd.DataFrame, Path], None]] = {
    "csv": lambda df, path: df.to_csv(path, index=False),
    "parquet": lambda df, path: df.to_parquet(path, index=False),
    "json": lambda df, path: df.to_json(path, orient="records", indent=2, double_precision=15),
}


def _writing(path: Path, write: Callable[[Path], object]) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
    except OSError as exc:
        raise UsageError(f"cannot write {path} ({exc.strerror}); choose another path") from None
    print(f"wrote {path}")


def cmd_analyze(args: argparse.Namespace) -> int:
    from replicate.analysis.load import load_logs
    from replicate.analysis.metrics import table, terminal

    df = table(load_logs(args.logs))
    targets = [(kind, getattr(args, kind)) for kind in WRITERS if getattr(args, kind)]
    if not targets:
        print(terminal(df))
    for kind, path in targets:
        _writing(path, lambda p, kind=kind: WRITERS[kind](df, p))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from replicate.analysis import plots
    from replicate.analysis.load import load_logs

    logs = load_logs(args.logs)
    by_experiment: dict[str, list[Log]] = defaultdict(list)
    for log in logs:
        by_experiment[log.name].append(log)
        for kind in plots.kinds(log):
            path = args.out / f"{log.path.stem}-{kind}.{args.format}"
            _writing(path, lambda p, kind=kind, log=log: plots.save(plots.figure(kind, log), p))
    for name, group in by_experiment.items():
        if len(group) > 1:
            path = args.out / f"{name}-comparison.{args.format}"
            _writing(path, lambda p, group=group: plots.save(plots.comparison(group), p))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from replicate.analysis.report import existing_logs, report_html, run_experiments
    from replicate.experiments import available, load, resolve

    experiments = [resolve(n) for n in args.experiments] or [load(p) for p in available()]
    if args.logs is not None:
        sections = existing_logs(experiments, args.logs)
    else:
        sections = run_experiments(experiments, args.log_dir)
    _writing(args.out, lambda p: p.write_text(report_html(sections), encoding="utf-8"))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``analyze``, ``plot`` and ``report`` to the ``replicate`` command line."""
    p = subparsers.add_parser(
        "analyze", help="one row per log: outcome, time to 1 %%, pose error, straightness"
    )
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    for kind in WRITERS:
        p.add_argument(f"--{kind}", type=Path, metavar="FILE", help=f"write the table as {kind}")
    p.set_defaults(func=cmd_analyze)

    p = subparsers.add_parser("plot", help="the paper's figures of each log, runs side by side")
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    p.add_argument(
        "--out", type=Path, default=Path("out/figures"), help="folder (default out/figures)"
    )
    p.add_argument("--format", choices=FORMATS, default="png", help="default png")
    p.set_defaults(func=cmd_plot)

    p = subparsers.add_parser(
        "report", help="run the experiments and write the HTML replication report"
    )
    p.add_argument(
        "experiments", nargs="*", metavar="EXPERIMENT", help="A1..A7, 1..5 or B1..B5 (all)"
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/report.html"), help="default out/report.html"
    )
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--logs", type=Path, metavar="DIR", help="build from the logs in DIR, running nothing"
    )
    source.add_argument(
        "--log-dir",
        type=Path,
        default=Path("logs"),
        metavar="DIR",
        help="where the runs write their logs (default logs)",
    )
    p.set_defaults(func=cmd_report)
