"""The command line: ``replicate list``, ``replicate run EXPERIMENT``, and the commands of
the modules in ``COMMAND_MODULES`` (each has ``register(subparsers)``, which adds its
parser with ``func`` set).

Exit codes: 0 done; 2 bad input or an output that cannot be written (one line on stderr
naming the problem and the fix); 130 or 143 stopped by SIGINT or SIGTERM
(``replicate.executor.exit_code``); ``report --strict`` 1 when a claim fails.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from replicate import __version__
from replicate.errors import UsageError
from replicate.executor import (
    DEFAULT_CONNECT_TIMEOUT_S,
    MAX_CONNECT_TIMEOUT_S,
    Interrupts,
    Runner,
    Scheduler,
    Stopped,
    connect,
    exit_code,
    in_order,
    local_runner,
)
from replicate.experiments import (
    Experiment,
    ExperimentError,
    available,
    load,
    resolve,
    shipped_on,
)
from replicate.features import FEATURE_SETS
from replicate.live import run_live
from replicate.log import check_output
from replicate.platforms import PLATFORMS
from replicate.platforms.arm_config import CELLS_DIR, DEFAULT_CELL, cells, load_cell
from replicate.renderers import RENDERERS
from replicate.runs import Job, run_jobs
from replicate.screen import summary_lines
from replicate.servo import RunSummary
from replicate.status import Status

if TYPE_CHECKING:
    from replicate.analysis.claims.base import Claim

EXIT_USAGE = 2
COMMAND_MODULES: tuple[str, ...] = (
    "replicate.analysis.cli",
    "replicate.sweep_cli",
    "replicate.study_cli",
)


def cmd_list(_: argparse.Namespace) -> int:
    experiments = [load(path) for path in available()]
    rows = [
        (
            exp.name,
            exp.platform_config.robot if exp.platform_config is not None else exp.platform,
            ",".join(exp.features),
            exp.paper.figure,
        )
        for exp in experiments
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    for row, exp in zip(rows, experiments, strict=True):
        print(" ".join(f"{cell:{w}s}" for cell, w in zip(row, widths, strict=True)), exp.title)
    print(f"\ncells (the robot experiments run on one with --cell NAME; {CELLS_DIR}):")
    width = max(map(len, cells()))
    for name in cells():
        default = " (the default: the paper's robot)" if name == DEFAULT_CELL else ""
        print(f"{name:{width}s} robot {load_cell(name).robot}{default}")
    return 0


def log_paths(out: str | None, runs: list[tuple[str, str]]) -> list[Path]:
    """Where each (experiment, feature set) run logs: logs/<experiment>-<features>.mcap by
    default; in --out when it is a directory (it exists as one, ends with '/', or several
    experiments run); else --out itself as a file, with -<features> added to its stem when
    several feature sets run; the .mcap suffix always."""
    several = len({name for name, _ in runs}) > 1
    if out is None or Path(out).is_dir() or out.endswith("/") or several:
        folder = Path("logs" if out is None else out)
        return [folder / f"{name}-{features}.mcap" for name, features in runs]
    stem = Path(out).with_suffix("") if out.endswith(".mcap") else Path(out)
    if len(runs) == 1:
        return [stem.with_name(stem.name + ".mcap")]
    return [stem.with_name(f"{stem.name}-{features}.mcap") for _, features in runs]


def with_renderer(exp: Experiment, renderer: str | None) -> Experiment:
    """``exp`` with its images drawn by ``renderer`` (--renderer), if given."""
    if renderer is None:
        return exp
    if not PLATFORMS[exp.platform].renders:
        raise UsageError(f"--renderer: {exp.name} renders no images (a {exp.platform} run)")
    return replace(exp, platform_config=replace(exp.platform_config, renderer=renderer))


def add_cell(p: argparse.ArgumentParser) -> None:
    """--cell (and --robot, its alias for the shipped cells) of a command that runs
    experiments."""
    p.add_argument(
        "--cell", help="run the robot experiments on this cell: a shipped one "
        f"({', '.join(cells())}; default {DEFAULT_CELL}, the paper's robot, or the cell the "
        "file names) or a cell .toml file",
    )  # fmt: skip
    p.add_argument(
        "--robot", dest="cell", choices=cells(),
        help="the same as --cell, for the shipped cells",
    )  # fmt: skip


def add_junit(p: argparse.ArgumentParser) -> None:
    """--junit FILE, for the commands that check the paper's claims (run, report)."""
    p.add_argument(
        "--junit", type=Path, metavar="FILE",
        help="also write the claims as JUnit XML: one test suite per experiment, one test "
        "case per claim (failures as failures, a run that could not be made as an error)",
    )  # fmt: skip


def experiments_named(names: list[str], cell: str | None) -> list[Experiment]:
    """The experiments a command names: ids, robot numbers, files, or ``all`` (every
    shipped one; with --cell, every robot experiment, on that cell)."""
    if names == ["all"]:
        return shipped_on(cell)
    return [resolve(name, cell) for name in names]


def cmd_run(args: argparse.Namespace) -> int:
    experiments = [
        with_renderer(exp, args.renderer) for exp in experiments_named(args.experiment, args.cell)
    ]
    runs = [
        (exp, features)
        for exp in experiments
        for features in ((args.features,) if args.features else exp.features)
    ]
    paths = log_paths(args.out, [(exp.name, features) for exp, features in runs])
    if len(set(paths)) < len(paths):
        raise UsageError("two runs would write the same log; name the experiments apart")
    for path in paths:
        check_output(path, args.force)
    if args.junit:
        from replicate.analysis.outputs import check_files

        check_files([("--junit", args.junit)], paths)
    jobs = [Job(exp, features, path) for (exp, features), path in zip(runs, paths, strict=True)]
    checked: list[tuple[str, str, Claim]] = []
    lost: list[tuple[str, str, str]] = []  # experiment, log, why: the runs not made
    with Interrupts() as interrupts:
        if args.live is None:
            results = in_order(run_jobs(jobs, args.workers, interrupts, not args.quiet), jobs)
        else:  # one process serves the port: the runs one after the other
            results = run_live(jobs, args.live, interrupts, not args.quiet)
        pending = {id(exp): len(exp_runs) for exp, exp_runs in _by_experiment(jobs)}
        finished: dict[int, list[tuple[Job, RunSummary]]] = {}
        for job, summary in results:
            done = finished.setdefault(id(job.exp), [])
            done.append((job, summary))
            if len(done) == pending[id(job.exp)]:  # its claims may compare its sets
                verdicts = _print_runs(job.exp, done, interrupts.received is None)
                checked += [(job.exp.name, features, claim) for features, claim in verdicts]
                lost += [(job.exp.name, j.log.name, f"run {s.status}: {s.reason}")
                         for j, s in done if s.status == Status.INTERRUPTED]  # fmt: skip
    if args.junit:
        from replicate.analysis.junit import Missing, write_junit

        write_junit(args.junit, checked, [Missing(*run) for run in lost])
    return interrupts.code


def _by_experiment(jobs: list[Job]) -> list[tuple[Experiment, list[Job]]]:
    groups: dict[int, tuple[Experiment, list[Job]]] = {}
    for job in jobs:
        groups.setdefault(id(job.exp), (job.exp, []))[1].append(job)
    return list(groups.values())


def _print_runs(
    exp: Experiment, done: list[tuple[Job, RunSummary]], claims: bool
) -> list[tuple[str, Claim]]:
    """Each run's summary and log, then the verdicts of the paper's claims on it (not for
    an interrupted run, whose log is not a result); the verdicts, (feature set, claim)."""
    complete = {job.features: job.log for job, s in done if s.status != Status.INTERRUPTED}
    verdicts = []
    if claims and complete and exp.paper.claims:
        from replicate.analysis.verdicts import run_claims

        verdicts = run_claims(exp, complete)
    order = {features: i for i, features in enumerate(exp.features)}
    for job, summary in sorted(done, key=lambda pair: order.get(pair[0].features, 0)):
        print("\n".join(summary_lines(job.exp.name, job.features, summary)))
        print(f"  log               {job.log}")
        if verdicts:
            from replicate.analysis.verdicts import claim_lines

            for line in claim_lines(exp, verdicts, job.features):
                print(line)
    return verdicts


def workers(text: str) -> int:
    """--workers: an integer from 1 to 4 x the CPUs."""
    limit = 4 * (os.cpu_count() or 1)
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= limit:
        raise argparse.ArgumentTypeError(f"expected an integer from 1 to {limit}, got {text!r}")
    return value


def add_workers(p: argparse.ArgumentParser) -> None:
    """-w/--workers, for every command that runs on local worker processes (None: one per
    CPU, ``replicate.executor.worker_count``)."""
    p.add_argument(
        "-w", "--workers", type=workers,
        help="local worker processes, 1 to 4 per CPU (default one per CPU); the results do "
        "not depend on their number",
    )  # fmt: skip


def add_runner_options(p: argparse.ArgumentParser) -> None:
    """Where the runs go, for ``replicate sweep`` and ``replicate study``: --workers, or
    --scheduler with its --connect-timeout (``runner_of``)."""
    add_workers(p)
    p.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786)",
    )  # fmt: skip
    p.add_argument(
        "--connect-timeout", type=float, default=DEFAULT_CONNECT_TIMEOUT_S, metavar="SECONDS",
        help="--scheduler: how long to wait for the scheduler to answer and have a worker, "
        f"in (0, {MAX_CONNECT_TIMEOUT_S:g}] (default {DEFAULT_CONNECT_TIMEOUT_S:g})",
    )  # fmt: skip


def scheduler_of(args: argparse.Namespace) -> Scheduler | None:
    """The Dask scheduler of --scheduler, checked, not yet reached."""
    if args.scheduler is None:
        return None
    if args.workers is not None:
        raise UsageError(
            "--workers sets local processes; a Dask cluster (--scheduler) has its own "
            "workers: drop one of the two"
        )
    return Scheduler(args.scheduler, args.connect_timeout)


def runner_of(scheduler: Scheduler | None, workers: int | None, renders: bool = False) -> Runner:
    """The local workers' runner (``renders``: for runs that render), or the Dask
    cluster's once reached; Ctrl-C while connecting stops the command (``Stopped``: SIGTERM
    then ends the process; either way nothing has run)."""
    if scheduler is None:
        return local_runner(workers, renders)
    try:
        return connect(scheduler)
    except KeyboardInterrupt:
        print("replicate: interrupted while connecting to the scheduler: nothing run",
              file=sys.stderr)  # fmt: skip
        raise Stopped(signal.SIGINT) from None


def port(text: str) -> int:
    """--live PORT: an integer from 0 (any free port) to 65535."""
    value = int(text) if text.isdigit() else -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port from 0 to 65535, got {text!r}")
    return value


class Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def parser() -> argparse.ArgumentParser:
    top = Parser(
        prog="replicate",
        description="Visual servoing from three points (Tatsambon Fomena et al., T-RO 2011).",
    )
    top.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = top.add_subparsers(dest="command", required=True, parser_class=Parser)
    sub.add_parser(
        "list",
        help="one line per shipped experiment",
        description="One line per shipped experiment: its name, robot (or free camera), "
        "feature sets, the paper's figure and its title.",
    ).set_defaults(func=cmd_list)
    p = sub.add_parser(
        "run",
        help="run an experiment and log it to MCAP",
        description="Runs experiments (every feature set they list, or --features) and logs "
        "each run to MCAP, printing a summary per run; several runs go to local worker "
        "processes. SIGINT and SIGTERM end every run as interrupted, its log closed.",
    )
    p.add_argument(
        "experiment", nargs="+",
        help="A1..A7, 1..5 (robot runs B1..B5), .toml files, or all (every shipped one)",
    )  # fmt: skip
    p.add_argument(
        "--features", choices=FEATURE_SETS.names(), help="run one feature set only (any "
        "registered set, whether or not the experiment file lists it)",
    )  # fmt: skip
    p.add_argument(
        "-o", "--out",
        help="where the logs go: a directory (logs/ by default; <experiment>-<features>.mcap "
        "inside it), or, for one experiment, a file (-<features> added when several sets run)",
    )  # fmt: skip
    add_workers(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--force", action="store_true",
        help="overwrite an existing --out file that is not a log of replicate",
    )  # fmt: skip
    add_cell(p)
    add_junit(p)
    p.add_argument(
        "--renderer", choices=RENDERERS,
        help="draw the images with OpenGL (gl), pybullet's TinyRenderer (tiny), or OpenGL "
        "where it can (auto, the default of the experiment files)",
    )  # fmt: skip
    p.add_argument(
        "--live", nargs="?", const=8765, type=port, metavar="PORT",
        help="serve the run to Foxglove while it runs (Foxglove WebSocket on 127.0.0.1:PORT, "
        "8765 by default; the log is written too; one run at a time; needs the [live] extra)",
    )  # fmt: skip
    p.set_defaults(func=cmd_run)
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ExperimentError, UsageError) as exc:
        print(f"replicate: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Stopped as stopped:  # by SIGINT or SIGTERM, at once; the command said why
        return exit_code(stopped.signal)
    except BrokenPipeError:  # output piped into a reader that stopped (head): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
