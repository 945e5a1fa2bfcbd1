"""``replicate sweep EXPERIMENT``: the convergence domain of s_sp against s_pp (docs/sweep.md).

Bad input (a non-positive count or bound, a robot experiment, an unreachable Dask
scheduler) is one line on stderr and exit code 2 (``UsageError``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from replicate.errors import UsageError
from replicate.experiments import resolve
from replicate.sweep import DEFAULT_CHUNK, DEFAULT_FOV_DEG, Sweep, run_sweep, sweep_experiment


def cmd_sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from replicate import sweep_report

    sweep = Sweep(
        args.n, args.seed, args.max_angle, args.max_translation, args.fov_deg,
        args.singular_cond, args.max_cond_lv, args.chunk,
    )  # fmt: skip
    if args.workers is not None and args.workers <= 0:
        raise UsageError(f"--workers must be a positive number of processes, got {args.workers}")
    exp = sweep_experiment(resolve(args.experiment), sweep)
    out = args.out or Path("sweeps") / f"{exp.name}.parquet"
    start = time.perf_counter()
    with tqdm(
        total=2 * sweep.n, desc=f"sweep {exp.name}", unit="run", disable=args.quiet or None
    ) as bar:
        df = run_sweep(
            exp,
            sweep,
            args.workers,
            args.scheduler,
            lambda task: bar.update(task.stop - task.start),
        )
    elapsed = time.perf_counter() - start
    sweep_report.write_table(df, out, exp.name, sweep)
    png = out.with_suffix(".png")
    sweep_report.plot(df, sweep, png)
    print(sweep_report.summary(df, sweep))
    steps = int(df["steps"].sum())
    print(f"\n{steps:,} control steps in {elapsed:.1f} s ({steps / elapsed:,.0f} steps/s)")
    print(f"table {out}\nplot  {png}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="the convergence domain: s_sp against s_pp from N random initial poses",
        description="Runs both feature sets of a free-camera experiment (its scene, desired "
        "pose, gain, dt and stopping rules) from N initial poses drawn around the desired "
        "pose, classifies every run, writes a Parquet table and a PNG plot beside it, and "
        "prints the success rates by displacement size (docs/sweep.md).",
    )
    p.add_argument("experiment", help="a free-camera experiment: A1..A7 or a .toml file")
    p.add_argument("--n", type=int, default=1000, help="initial poses (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the poses (default 0)")
    p.add_argument(
        "--max-angle",
        type=float,
        default=90.0,
        help="largest rotation angle, deg, in (0, 180] (default 90)",
    )
    p.add_argument(
        "--max-translation", type=float, default=0.5, help="largest translation, m (default 0.5)"
    )
    p.add_argument(
        "--fov-deg",
        type=float,
        default=DEFAULT_FOV_DEG,
        help="full field of view, deg: a point farther than half of it from the "
        "optical axis is lost (default 180: only points behind the camera)",
    )
    p.add_argument(
        "--singular-cond",
        type=float,
        help="singular when cond(Lhat) exceeds this (default: the experiment's)",
    )
    p.add_argument(
        "--max-cond-lv",
        type=float,
        help="s_sp: singular when cond(L_v) exceeds this (default: the experiment's, "
        "none for A1..A7)",
    )
    p.add_argument("--out", type=Path, help="the table (default sweeps/<experiment>.parquet)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per CPU)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786)",
    )
    p.add_argument(
        "--chunk",
        type=int,
        default=DEFAULT_CHUNK,
        help=f"runs per task (default {DEFAULT_CHUNK}); results do not depend on it",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
