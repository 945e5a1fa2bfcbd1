"""A study's table on disk and on screen: the partial rows (JSON lines, one per finished
run, what ``--resume`` continues), the Parquet table with the study in its metadata, the
summary by factor bin, and the slope of the smooth translational velocity on the factors."""

from __future__ import annotations

import json
import os
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replicate import __version__
from replicate.errors import UsageError
from replicate.experiments import Experiment
from replicate.status import Status, reached
from replicate.study import FACTORS, REFERENCE_RUN, REFUSED, Factor, Study
from replicate.sweep_report import OUTPUTS, _write, check_outputs, plot_path

METADATA_KEY = b"replicate.study"
assert METADATA_KEY in OUTPUTS
BINS = 5
OUTCOMES = (*(str(s) for s in Status if s != Status.INTERRUPTED), REFUSED)
"""The outcomes a study's row can have: the statuses of a robot run, and ``refused``."""
VELOCITY = "max_v_smooth_m_s"  # the figure the slopes fit (metrics.SMOOTH_S average)


def partial_path(table: Path) -> Path:
    """Where a study writes each row as it finishes: <stem>.partial.jsonl."""
    return table.with_name(f"{table.stem}.partial.jsonl")


def logs_path(table: Path) -> Path:
    """Where --keep-logs keeps the runs' logs: <stem>-logs/."""
    return table.with_name(f"{table.stem}-logs")


def check(table: Path, study_file: Path, force: bool) -> None:
    """Refuses, before anything runs, outputs that must not or cannot be written
    (``sweep_report.check_outputs``): the table, its plot, its partial rows."""
    check_outputs(table, study_file, force, (partial_path(table),))


def header(study: Study, exp: Experiment) -> dict[str, Any]:
    """The partial file's first line: what its rows were run with."""
    return {METADATA_KEY.decode(): json.loads(study.to_json()), "base": json.loads(exp.to_json())}


def read_partial(path: Path, study: Study, exp: Experiment) -> list[dict[str, Any]]:
    """The rows a stopped study finished (none without the file); a torn last line (a
    kill during the write) is dropped, a file of another study or base refused."""
    try:
        lines = path.read_bytes().splitlines()
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise UsageError(f"cannot read {path} ({exc.strerror}); choose another --out") from None
    rows = []
    for i, line in enumerate(lines):
        try:
            rows.append(json.loads(line))
        except ValueError:
            if i == len(lines) - 1:
                break
            raise UsageError(f"{path}: line {i + 1} is not JSON; delete the file") from None
    if not rows or rows[0] != header(study, exp):
        raise UsageError(
            f"{path} holds runs of another study, --n, --seed or base experiment; rerun with "
            "the same ones, or start over with --force"
        )
    return rows[1:]


class PartialRows:
    """Appends each finished row to the partial file, flushed and synced per run."""

    def __init__(self, path: Path, first: dict[str, Any] | None) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.file = path.open("ab" if first is None else "wb")
        except OSError as exc:
            why = exc.strerror
            raise UsageError(f"cannot write {path} ({why}); choose another --out") from None
        if first is not None:
            self.write(first)

    def write(self, row: dict[str, Any]) -> None:
        self.file.write(json.dumps(row).encode() + b"\n")
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self) -> None:
        self.file.close()


def write_table(df: pd.DataFrame, path: Path, study: Study, exp: Experiment) -> None:
    """The table as Parquet, the study, its base experiment's name and resolved
    parameters under METADATA_KEY; written beside ``path`` and renamed onto it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = {"study": json.loads(study.to_json()), "experiment": exp.name, "version": __version__}
    meta["base"] = json.loads(exp.to_json())
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), METADATA_KEY: json.dumps(meta).encode()}
    )
    _write(path, lambda tmp: pq.write_table(table, tmp))


def read_table(path: Path) -> tuple[pd.DataFrame, Study, str]:
    """A study's table, its study and the base experiment's name (``--summary``)."""
    import pyarrow.parquet as pq

    try:
        meta = json.loads((pq.read_schema(path).metadata or {})[METADATA_KEY])
        df = pd.read_parquet(path)
    except FileNotFoundError:
        raise UsageError(f"--summary: no such table: {path}") from None
    except (KeyError, OSError, ValueError) as exc:
        raise UsageError(
            f"--summary: {path} is not a table of replicate study ({type(exc).__name__})"
        ) from None
    s = meta["study"]
    factors = tuple(Factor(**f) for f in s.pop("factors"))
    pair = {"map": tuple(s["map"])} if "map" in s else {}
    study = Study(**{**s, "features": tuple(s["features"]), "factors": factors, **pair})
    return df, study, meta["experiment"]


def edges(factor: Factor) -> np.ndarray:
    """BINS equal bins over the factor's range (log-spaced for a loguniform one); one per
    value for an integer factor of at most BINS values."""
    if FACTORS[factor.name].integer and factor.high - factor.low < BINS:
        return np.arange(factor.low, factor.high + 2) - 0.5
    if factor.low == factor.high:
        return np.array([factor.low, factor.high])
    if factor.distribution == "loguniform":
        return np.geomspace(factor.low, factor.high, BINS + 1)
    return np.linspace(factor.low, factor.high, BINS + 1)


def drawn(df: pd.DataFrame) -> pd.DataFrame:
    """The drawn runs (not the reference)."""
    return df[df["run"] != REFERENCE_RUN]


def within(df: pd.DataFrame) -> pd.Series:
    """Whether each run ended within 1 mm and 0.1 deg of the desired pose (``reached``),
    whatever stopped it: a noisy run never meets the |e| tolerance, it can still get there."""
    return pd.Series(
        reached(df["final_translation_mm"] * 1e-3, df["final_rotation_deg"]), index=df.index
    )


def by_bin(df: pd.DataFrame, study: Study, factor: Factor) -> pd.DataFrame:
    """Per bin of ``factor`` and feature set: the runs, the converged share (%), the share
    within 1 mm and 0.1 deg of the desired pose (%), the refused share (%), the median
    final pose error (mm, deg) and the median smooth max |v| (mm/s)."""
    df = drawn(df).assign(reached=lambda d: within(d).astype(float))
    e = edges(factor)
    bins = pd.cut(df[factor.name], e, include_lowest=True)
    frames = {}
    for features in study.features:
        of = df["features"] == features
        g = df[of].groupby(bins[of], observed=False)
        frames[f"s_{features}"] = pd.DataFrame(
            {
                "runs": g.size(),
                "conv %": g["outcome"].apply(lambda s: 100 * (s == Status.CONVERGED).mean()),
                "reach %": g["reached"].mean() * 100,
                "refused %": g["outcome"].apply(lambda s: 100 * (s == REFUSED).mean()),
                "err mm": g["final_translation_mm"].median(),
                "err deg": g["final_rotation_deg"].median(),
                "|v| mm/s": g[VELOCITY].median() * 1e3,
            }
        )
    out = pd.concat(frames, axis=1)
    out.index = labels(factor, e)
    return out


def labels(factor: Factor, e: np.ndarray) -> list[str]:
    """The bins' names: their ranges, or the value of a bin of one value."""
    if FACTORS[factor.name].integer and factor.high - factor.low < BINS:
        return [f"{lo + 0.5:g}" for lo in e[:-1]]
    return [f"{lo:.3g}-{hi:.3g}" for lo, hi in pairwise(e)] if len(e) > 2 else [f"{e[0]:g}"]


def grid(df: pd.DataFrame, study: Study, features: str) -> pd.DataFrame:
    """The share (%) of ``features``'s drawn runs within 1 mm and 0.1 deg of the desired
    pose, per bin of the study's map: the first factor's bins down, the second's across,
    with the runs per cell after a slash."""
    (a, b) = (next(f for f in study.factors if f.name == name) for name in study.map)
    runs = drawn(df)
    runs = runs[runs["features"] == features].assign(reached=lambda d: within(d).astype(float))
    rows = pd.cut(runs[a.name], edges(a), include_lowest=True, labels=labels(a, edges(a)))
    columns = pd.cut(runs[b.name], edges(b), include_lowest=True, labels=labels(b, edges(b)))
    g = runs.groupby([rows, columns], observed=False)["reached"]
    share, count = (g.mean() * 100).unstack(), g.size().unstack()
    cells = (
        share.round().astype("Int64").astype(str).where(count > 0, "-") + "/" + count.astype(str)
    )
    cells.index.name, cells.columns.name = a.name, b.name
    return cells


def slopes(df: pd.DataFrame, study: Study) -> pd.DataFrame:
    """Per feature set, the least-squares fit of the smooth max |v| (mm/s) of the converged
    drawn runs on every factor at once (an intercept beside them): each factor's slope
    and its standard error (from the residual variance), and the runs fitted."""
    rows = []
    names = [f.name for f in study.factors if f.low < f.high]
    for features in study.features:
        ok = drawn(df)
        ok = ok[(ok["features"] == features) & (ok["outcome"] == Status.CONVERGED)]
        ok = ok[np.isfinite(ok[VELOCITY])]
        X = np.column_stack([np.ones(len(ok)), *(ok[n].to_numpy(float) for n in names)])
        y = ok[VELOCITY].to_numpy(float) * 1e3
        if len(ok) <= X.shape[1]:
            continue
        beta, *_ = np.linalg.lstsq(X, y, rcond=None)
        residual = y - X @ beta
        variance = residual @ residual / (len(y) - X.shape[1])
        se = np.sqrt(np.diag(variance * np.linalg.pinv(X.T @ X)))
        for i, name in enumerate(names, start=1):
            rows.append(
                {
                    "features": features, "factor": name, "runs": len(ok),
                    "intercept_mm_s": beta[0], "slope": beta[i], "se": se[i],
                }
            )  # fmt: skip
    return pd.DataFrame(
        rows, columns=["features", "factor", "runs", "intercept_mm_s", "slope", "se"]
    )


def summary(df: pd.DataFrame, study: Study, experiment: str) -> str:
    """Outcome counts per set, the figures by bin of each factor, the velocity slopes and
    the reference run."""
    runs = drawn(df)
    counts = (
        runs.groupby(["features", "outcome"]).size().unstack(fill_value=0)
        .reindex(index=list(study.features), columns=list(OUTCOMES), fill_value=0)
    )  # fmt: skip
    counts = counts.loc[:, (counts != 0).any()]
    counts.index = [f"s_{f}" for f in counts.index]
    drawn_factors = ", ".join(
        f"{f.name} {f.distribution} [{f.low:g}, {f.high:g}]" for f in study.factors
    )
    lines = [
        f"study {study.name}: {study.n} runs of {experiment}, seed {study.seed}; {drawn_factors}",
        "",
        counts.to_string(),
    ]
    for factor in study.factors:
        lines += ["", f"by {FACTORS[factor.name].what}", by_bin(df, study, factor).to_string(
            float_format=lambda x: f"{x:.3g}"
        )]  # fmt: skip
    for features in study.features if study.map else ():
        lines += [
            "",
            f"s_{features}: % within 1 mm and 0.1 deg / runs, by {' and '.join(study.map)}",
        ]
        lines.append(grid(df, study, features).to_string())
    fits = slopes(df, study)
    if not fits.empty:
        lines += ["", "max |v| (0.4 s average, mm/s) fitted on the factors, converged runs:"]
        lines += [
            f"  s_{r.features}: {r.slope:.4g} +- {r.se:.2g} mm/s per unit of {r.factor} "
            f"({r.runs} runs)"
            for r in fits.itertuples()
        ]
    reference = df[df["run"] == REFERENCE_RUN]
    for r in reference.itertuples():
        lines.append(
            f"reference ({experiment} as it is), s_{r.features}: {r.outcome}, {r.steps:.0f} steps, "
            f"max |v| 0.4 s {1e3 * r.max_v_smooth_m_s:.3g} mm/s, final error "
            f"{r.final_translation_mm:.3g} mm {r.final_rotation_deg:.3g} deg"
        )
    return "\n".join(lines)


__all__ = ["check", "logs_path", "partial_path", "plot_path", "read_partial", "summary"]
