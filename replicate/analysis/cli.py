"""The analysis commands of ``replicate``:

    replicate analyze LOG... [--csv F] [--parquet F] [--json F]   one row of figures per run
    replicate plot LOG... [--out DIR] [--format png|svg|pdf]      the paper's figures
    replicate report [EXPERIMENT...] [--out FILE.html] [--logs DIR | --log-dir DIR]

A log that is missing, not MCAP, or holding what replicate never writes, a chunk above
--max-chunk-mib, an unknown experiment, a missing, foreign, cut or interrupted log under
--logs, and an output path that must not or cannot be written (``outputs``, checked before
any work) are one line on stderr and exit code 2 (``UsageError``).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from replicate.analysis.outputs import check_files, check_folder
from replicate.analysis.scan import MAX_CHUNK_BYTES
from replicate.errors import UsageError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from replicate.analysis.load import Log

# The commands import pandas, matplotlib and the runner when they run, not when
# ``replicate`` starts: ``replicate run`` and ``list`` stay quick.
FORMATS = ("png", "svg", "pdf")
MAX_CHUNK_MIB = 2**16  # the largest --max-chunk-mib: 64 GiB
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

    targets = [(kind, getattr(args, kind)) for kind in WRITERS if getattr(args, kind)]
    check_files([(f"--{kind}", path) for kind, path in targets], args.logs)
    df = table(load_logs(args.logs, args.max_chunk_bytes))
    if not targets:
        print(terminal(df))
    for kind, path in targets:
        _writing(path, lambda p, kind=kind: WRITERS[kind](df, p))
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
        _writing(path, lambda p, draw=draw: plots.save(draw(), p))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from replicate.analysis.report import existing_logs, log_paths, report_html, run_experiments
    from replicate.experiments import available, load, resolve

    experiments = [resolve(n) for n in args.experiments] or [load(p) for p in available()]
    folder = args.log_dir if args.logs is None else args.logs
    logs = [path for exp in experiments for path in log_paths(exp, folder)]
    check_files([("--out", args.out)], logs)
    if args.logs is not None:
        sections = existing_logs(experiments, args.logs, args.max_chunk_bytes)
    else:
        _check_logs(logs)
        sections = run_experiments(experiments, args.log_dir, args.max_chunk_bytes)
    _writing(args.out, lambda p: p.write_text(report_html(sections), encoding="utf-8"))
    return 0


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
    p = subparsers.add_parser(
        "analyze", help="one row per log: outcome, time to 1 %%, pose error, straightness"
    )
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    for kind in WRITERS:
        p.add_argument(f"--{kind}", type=Path, metavar="FILE", help=f"write the table as {kind}")
    _limit(p)
    p.set_defaults(func=cmd_analyze)

    p = subparsers.add_parser("plot", help="the paper's figures of each log, runs side by side")
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="MCAP logs of runs")
    p.add_argument(
        "--out", type=Path, default=Path("out/figures"), help="folder (default out/figures)"
    )
    p.add_argument("--format", choices=FORMATS, default="png", help="default png")
    _limit(p)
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
    _limit(p)
    p.set_defaults(func=cmd_report)
