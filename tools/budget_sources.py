"""The paired runs that isolate an error budget's sources (docs/results.md, "The realistic
cell"): a robot experiment with the whole budget (the variant ``realistic``), with each
source alone, with each source removed, and with the whole budget but the exact hand-eye
calibration; a markdown table of the figures its claims read, one row per run.

    python tools/budget_sources.py EXPERIMENT [--budget calibrated] [--log-dir DIR] [-w N]

The sources are the budget's groups of fields (``SOURCES``): the focal error, the
principal point's offset, the uncorrected k1, the latency and the arm's actuation.
"""

from __future__ import annotations

import argparse
from dataclasses import fields, replace
from pathlib import Path

from replicate.analysis.load import load_logs
from replicate.analysis.metrics import table
from replicate.budget import ACTUATION, Budget, load_budget, with_budget
from replicate.config import default_of
from replicate.executor import Interrupts
from replicate.experiments import Experiment, resolve
from replicate.platforms.arm_config import exact_hand_eye
from replicate.runs import Job, run_jobs

SOURCES = {
    "focal": ("focal_error",),
    "principal point": ("principal_point_px",),
    "k1": ("k1",),
    "latency": ("sensing",),
    "actuation": ACTUATION,
}
COLUMNS = {  # the row's figure, its heading, its format
    "outcome": ("outcome", "{}"),
    "steps": ("steps", "{}"),
    "final_translation_mm": ("err mm", "{:.3f}"),
    "final_rotation_deg": ("err deg", "{:.4f}"),
    "max_v_m_s": ("max |v| mm/s", "{:.3g}"),
    "max_v_smooth_m_s": ("smooth |v| mm/s", "{:.3g}"),
    "path_ratio": ("path ratio", "{:.4f}"),
    "image_deviation_rel": ("image dev %", "{:.2f}"),
}
SCALE = {"max_v_m_s": 1e3, "max_v_smooth_m_s": 1e3, "image_deviation_rel": 100.0}


def defaults(budget: Budget, names: tuple[str, ...]) -> Budget:
    """``budget`` with the fields ``names`` at their defaults (that source removed)."""
    return replace(budget, **{f.name: default_of(f) for f in fields(Budget) if f.name in names})


def variants(exp: Experiment, budget: Budget) -> dict[str, Experiment]:
    """Each paired run's experiment, by its label."""
    where = "the budget"
    runs = {"whole budget": with_budget(exp, budget, where)}
    runs["whole budget, exact eMc"] = exact_hand_eye(runs["whole budget"])
    every = tuple(f.name for f in fields(Budget))
    for source, names in SOURCES.items():
        alone = defaults(budget, tuple(n for n in every if n not in names))
        runs[f"{source} alone"] = with_budget(exp, alone, where)
        runs[f"all but {source}"] = with_budget(exp, defaults(budget, names), where)
    return runs


def row(label: str, figures: dict) -> str:
    cells = [
        fmt.format(SCALE.get(key, 1) * figures[key]) if key in figures else "-"
        for key, (_, fmt) in COLUMNS.items()
    ]
    return f"| {label} | {' | '.join(cells)} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment")
    parser.add_argument("--budget", default="calibrated")
    parser.add_argument("--log-dir", type=Path, default=Path("logs/budget"))
    parser.add_argument("-w", "--workers", type=int, default=None)
    args = parser.parse_args()
    exp = resolve(args.experiment)
    runs = variants(exp, load_budget(args.budget))
    args.log_dir.mkdir(parents=True, exist_ok=True)
    features = exp.features[0]
    stem = f"{exp.name}-{features}"
    paths = {label: args.log_dir / f"{stem}-{label.replace(',', '').replace(' ', '_')}.mcap"
             for label in runs}  # fmt: skip
    jobs = [Job(runs[label], features, paths[label]) for label in runs]
    with Interrupts() as interrupts:
        for _ in run_jobs(jobs, args.workers, interrupts):
            pass
    rows = table(load_logs(paths.values())).to_dict("records")
    print(f"| {exp.name} s_{features} | {' | '.join(h for h, _ in COLUMNS.values())} |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for label, figures in zip(runs, rows, strict=True):
        print(row(label, figures))


if __name__ == "__main__":
    main()
