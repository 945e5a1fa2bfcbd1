"""``replicate study STUDY.toml``: many runs of a robot experiment with drawn factors
(docs/studies.md); ``replicate study --summary TABLE`` prints an existing table's summary.

Bad input (a study file with an unknown key or factor, a range out of bounds, n = 0, a
free-camera base, an output that must not or cannot be written, a Dask scheduler that
cannot be reached) is one line on stderr and exit code 2, before anything runs. Each
finished run's row goes to <out stem>.partial.jsonl at once; SIGINT or SIGTERM stops the
study within a fraction of a second (the runs under way are dropped, their workers
killed), exit code 130 or 143, and ``--resume`` runs only what is missing: the final table
is the one an uninterrupted study writes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replicate.cli import add_runner_options, runner_of, scheduler_of, with_renderer
from replicate.errors import UsageError
from replicate.executor import Interrupts, worker_count
from replicate.renderers import RENDERERS
from replicate.study import MAX_RUNS, base_experiment, complete, find, load, run_study, tasks

if TYPE_CHECKING:
    import pandas as pd

    from replicate.executor import Runner
    from replicate.experiments import Experiment
    from replicate.study import Study
    from replicate.study_report import PartialRows


def cmd_study(args: argparse.Namespace) -> int:
    from replicate import study_report

    if args.summary is not None:
        df, study, experiment = study_report.read_table(args.summary)
        print(study_report.summary(df, study, experiment))
        return 0
    if args.study is None:
        raise UsageError("give a study file (replicate study STUDY.toml), or --summary TABLE")
    source = find(args.study)
    study = load(source).with_options(args.n, args.seed)
    scheduler = scheduler_of(args)
    exp = with_renderer(base_experiment(study, source.parent), args.renderer)
    out = args.out or Path("studies") / f"{study.name}.parquet"
    study_report.check(out, source, args.force)
    partial = study_report.partial_path(out)
    if partial.exists() and not (args.resume or args.force):
        raise UsageError(
            f"{partial} holds the runs of a stopped study: --resume continues it, --force "
            "starts over"
        )
    done = study_report.read_partial(partial, study, exp) if args.resume else []
    logs = study_report.logs_path(out) if args.keep_logs else None
    if logs is not None:
        logs.mkdir(parents=True, exist_ok=True)
    runner = runner_of(scheduler, args.workers, renders=True)
    first = None if args.resume and partial.exists() else study_report.header(study, exp)
    rows = study_report.PartialRows(partial, first)
    with Interrupts() as interrupts:
        start = time.perf_counter()
        try:
            df = _run(exp, study, runner, done, rows, interrupts, logs, args.quiet)
        finally:
            rows.close()
        elapsed = time.perf_counter() - start
        ran = len(df) - len(done)
        if not complete(df, study):
            assert interrupts.received is not None  # a study stops early only when told to
            print(
                f"replicate: {interrupts()}: stopped after {len(df)} of {len(tasks(study))} "
                f"runs; they are in {partial}: --resume runs the rest",
                file=sys.stderr,
            )
            return interrupts.code
        _report(df, study, exp, out)
        partial.unlink()
    count = worker_count(args.workers)
    local = f"on {count} local worker{'s' * (count > 1)}"
    where = local if scheduler is None else f"on {scheduler.address}"
    per_run = f" ({elapsed / ran:.2f} s per run, overall)" if ran else ""
    print(f"\n{ran} runs in {elapsed:.1f} s {where}{per_run}")
    return interrupts.code


def _run(
    exp: Experiment,
    study: Study,
    runner: Runner,
    done: list[dict[str, Any]],
    rows: PartialRows,
    stop: Interrupts,
    logs: Path | None,
    quiet: bool,
) -> pd.DataFrame:
    """The study's table, a progress bar on stderr meanwhile (unless ``quiet``): the runs
    done and the time left at the rate of this session's runs."""
    from tqdm import tqdm

    with tqdm(
        total=len(tasks(study)), initial=len(done), desc=f"study {study.name}", unit="run",
        disable=quiet or None, smoothing=0,
    ) as bar:  # fmt: skip

        def on_row(row: dict[str, Any]) -> None:
            rows.write(row)
            bar.update(1)

        return run_study(exp, study, runner, done, on_row, stop, logs)


def _report(df: pd.DataFrame, study: Study, exp: Experiment, out: Path) -> None:
    """The table, its figure and the summary of a complete study."""
    from replicate import study_plots, study_report

    study_report.write_table(df, out, study, exp)
    png = study_report.plot_path(out)
    study_plots.plot(df, study, exp.name, png)
    print(study_report.summary(df, study, exp.name))
    print(f"table {out}\nplot  {png}")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study",
        help="a robot experiment run many times, its factors drawn at random",
        description="Runs a study file's base robot experiment N times with each of its "
        "feature sets, drawing per run the factors the file names (hand-eye error, pixel "
        "noise, initial-pose perturbation, desired-depth error, the believed camera's focal "
        "length, principal point and xi_m, latency, gain); writes one Parquet row per "
        "run and set, a PNG figure beside it and a summary (docs/studies.md). Ctrl-C or "
        "SIGTERM stops it, keeping the runs finished for --resume.",
    )
    p.add_argument(
        "study", nargs="?", help="a study file, or a shipped study by name (hand_eye_B1, noise_B4, "
        "initial_pose_B4, intrinsics_B4, fisheye_model_B5, latency_gain_B4: experiments/studies/)",
    )  # fmt: skip
    p.add_argument("--n", type=int, help=f"runs, 1 to {MAX_RUNS:,} (default: the file's)")
    p.add_argument("--seed", type=int, help="seed of the draws, 0 to 2**63-1 (default: the file's)")
    p.add_argument(
        "-o", "--out", type=Path,
        help="the table, a .parquet name (default studies/<study>.parquet); the figure goes "
        "beside it as .png",
    )  # fmt: skip
    p.add_argument("--resume", action="store_true", help="run only the runs a stopped study "
                   "lacks (its <out stem>.partial.jsonl)")  # fmt: skip
    p.add_argument("--keep-logs", action="store_true", help="keep every run's MCAP log, "
                   "images included, in <out stem>-logs/ (slower)")  # fmt: skip
    p.add_argument(
        "--force", action="store_true",
        help="overwrite --out files that are not outputs of replicate; drop a stopped study's "
        "runs",
    )  # fmt: skip
    add_runner_options(p)
    p.add_argument("--renderer", choices=RENDERERS, help="draw the images with gl, tiny or "
                   "auto (default: the study's, else the base experiment's)")  # fmt: skip
    p.add_argument("--summary", type=Path, metavar="TABLE", help="print the summary of an "
                   "existing study table and exit")  # fmt: skip
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)
