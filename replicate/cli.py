"""The command line: ``replicate list``, ``replicate run EXPERIMENT``, and the commands of
the modules in ``COMMAND_MODULES`` (each has ``register(subparsers)``, which adds its
parser with ``func`` set).

Bad input ends with one line on stderr naming the problem and the fix, exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import NoReturn

from replicate import __version__
from replicate.errors import UsageError
from replicate.experiments import (
    Experiment,
    ExperimentError,
    available,
    load,
    resolve,
    robots_shipped,
)
from replicate.features import FEATURE_SETS
from replicate.log import check_output
from replicate.platforms import PLATFORMS
from replicate.platforms.arm_config import RENDERERS
from replicate.runner import run
from replicate.screen import summary_lines

EXIT_USAGE = 2
COMMAND_MODULES: tuple[str, ...] = ("replicate.analysis.cli", "replicate.sweep_cli")


def cmd_list(_: argparse.Namespace) -> int:
    experiments = [load(path) for robot in robots_shipped() for path in available(robot)]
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
    return 0


def log_path(out: Path | None, name: str, features: str, several: bool) -> Path:
    """logs/<experiment>-<features>.mcap, or --out (with -<features> added to its stem
    when one command runs several feature sets)."""
    if out is None:
        return Path("logs") / f"{name}-{features}.mcap"
    return out.with_stem(f"{out.stem}-{features}") if several else out


class Interrupts:
    """While entered, SIGINT (Ctrl-C) and SIGTERM are recorded instead of ending the
    process; calling it gives the reason once one arrived, so the loop can stop cleanly."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __enter__(self) -> Interrupts:
        self.received: signal.Signals | None = None
        self._previous = [signal.signal(s, self._record) for s in self.SIGNALS]
        return self

    def _record(self, signum: int, _frame: object) -> None:
        self.received = signal.Signals(signum)

    def __call__(self) -> str | None:
        return None if self.received is None else f"{self.received.name} received"

    def __exit__(self, *_: object) -> None:
        for s, handler in zip(self.SIGNALS, self._previous, strict=True):
            signal.signal(s, handler)


def with_renderer(exp: Experiment, renderer: str | None) -> Experiment:
    """``exp`` with its images drawn by ``renderer`` (--renderer), if given."""
    if renderer is None:
        return exp
    if not PLATFORMS[exp.platform].renders:
        raise UsageError(f"--renderer: {exp.name} renders no images (a {exp.platform} run)")
    return replace(exp, platform_config=replace(exp.platform_config, renderer=renderer))


def cmd_run(args: argparse.Namespace) -> int:
    exp = with_renderer(resolve(args.experiment, args.robot), args.renderer)
    sets = (args.features,) if args.features else exp.features
    paths = [log_path(args.out, exp.name, features, len(sets) > 1) for features in sets]
    for path in paths:
        check_output(path, args.force)
    with Interrupts() as interrupts:
        for features, path in zip(sets, paths, strict=True):
            summary = run(exp, features, path, not args.quiet, interrupts)
            print("\n".join(summary_lines(exp.name, features, summary)))
            print(f"  log               {path}")
            if interrupts.received is not None:  # the shell's convention: 128 + signal
                return 128 + interrupts.received.value
    return 0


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
    sub.add_parser("list", help="one line per shipped experiment").set_defaults(func=cmd_list)
    p = sub.add_parser("run", help="run an experiment and log it to MCAP")
    p.add_argument("experiment", help="A1..A7, 1..5 (robot runs B1..B5), or a .toml file")
    p.add_argument(
        "--features", choices=FEATURE_SETS.names(), help="run one feature set only (any "
        "registered set, whether or not the experiment file lists it)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, help="log file (default logs/<experiment>-<features>.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--force", action="store_true",
        help="overwrite an existing --out file that is not a log of replicate",
    )  # fmt: skip
    p.add_argument(
        "--robot", help="run the robot experiment shipped for this robot (panda; default the "
        "Viper 850's in experiments/)",
    )  # fmt: skip
    p.add_argument(
        "--renderer", choices=RENDERERS,
        help="draw the images with OpenGL (gl), pybullet's TinyRenderer (tiny), or OpenGL "
        "where it can (auto, the default of the experiment files)",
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
    except BrokenPipeError:  # output piped into a reader that stopped (head): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
