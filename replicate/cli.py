"""The command line: ``replicate list``, ``replicate run EXPERIMENT``, and the commands of
the modules in ``COMMAND_MODULES`` (each has ``register(subparsers)``, which adds its
parser with ``func`` set).

Bad input ends with one line on stderr naming the problem and the fix, exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import NoReturn

from replicate import __version__
from replicate.errors import UsageError
from replicate.experiments import ExperimentError, available, load, resolve
from replicate.features import FEATURE_SETS
from replicate.runner import OTHER_MINIMUM_M, run
from replicate.servo import summary_lines

EXIT_USAGE = 2
COMMAND_MODULES: tuple[str, ...] = ()


def cmd_list(_: argparse.Namespace) -> int:
    for path in available():
        exp = load(path)
        sets = ",".join(exp.features)
        print(f"{exp.name:4s} {exp.platform:12s} {sets:6s} {exp.paper.figure:12s} {exp.title}")
    return 0


def log_path(out: Path | None, name: str, features: str, several: bool) -> Path:
    """logs/<experiment>-<features>.mcap, or --out (with -<features> added to its stem
    when one command runs several feature sets)."""
    if out is None:
        return Path("logs") / f"{name}-{features}.mcap"
    return out.with_stem(f"{out.stem}-{features}") if several else out


def cmd_run(args: argparse.Namespace) -> int:
    exp = resolve(args.experiment)
    sets = (args.features,) if args.features else exp.features
    for features in sets:
        path = log_path(args.out, exp.name, features, len(sets) > 1)
        summary = run(exp, features, path, progress=not args.quiet)
        print("\n".join(summary_lines(exp.name, features, summary, OTHER_MINIMUM_M)))
        print(f"  log               {path}")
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
    p.add_argument("--features", choices=FEATURE_SETS, help="run one feature set only")
    p.add_argument("--out", type=Path, help="log file (default logs/<experiment>-<features>.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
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


if __name__ == "__main__":
    sys.exit(main())
