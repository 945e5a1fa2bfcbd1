"""A sweep's table on disk and on screen: Parquet with the sweep's parameters in its
metadata, success rates of s_sp and s_pp by displacement size, and their plot."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import numpy as np
import pandas as pd

from replicate import __version__
from replicate.errors import UsageError
from replicate.status import (
    OTHER_MINIMUM_DEG,
    OTHER_MINIMUM_M,
    REACHED_DEG,
    REACHED_M,
    Status,
    reached,
)
from replicate.sweep import OUTCOMES, SETS, Sweep

METADATA_KEY = b"replicate.sweep"
SOFTWARE = "replicate sweep"
"""The PNG plot's Software text: what marks a PNG as this tool's output."""
OUTPUTS = {METADATA_KEY: SOFTWARE, b"replicate.study": "replicate study"}
"""The commands that write tables and plots, by their tables' metadata key and their
plots' Software text (``is_ours``: ``replicate study`` checks its outputs here too); a
JSON-lines file whose first line opens with a key of them is a command's partial rows."""
PNG_TEXT = {"Software": SOFTWARE}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def plot_path(table: Path) -> Path:
    """The plot beside the table: <table>.png."""
    return table.with_suffix(".png")


def partial_path(table: Path) -> Path:
    """Where an interrupted sweep writes the runs it finished: <stem>.partial.parquet."""
    return table.with_name(f"{table.stem}.partial{table.suffix}")


def _temporary(path: Path) -> Path:
    """Where ``path`` is written before it is renamed onto ``path``."""
    return path.with_name(f"{path.name}.tmp")


def write_table(
    df: pd.DataFrame, path: Path, experiment: str, sweep: Sweep, interrupted: str | None = None
) -> None:
    """The table as Parquet, the experiment and sweep parameters under METADATA_KEY, and
    ``partial`` (with the reason it was ``interrupted``) when it lacks runs. Written beside
    ``path`` and renamed onto it: ``path`` is never a half-written table."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = {
        "experiment": experiment,
        "version": __version__,
        **vars(sweep),
        "partial": interrupted is not None,
        "interrupted": interrupted,
    }
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), METADATA_KEY: json.dumps(meta).encode()}
    )
    _write(path, lambda tmp: pq.write_table(table, tmp))


def _write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)``, then ``tmp`` renamed onto ``path``; OS errors as UsageErrors."""
    tmp = _temporary(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"cannot write {path} ({exc.strerror}); choose another --out") from None


def check_outputs(
    table: Path, experiment: Path, force: bool = False, extra: tuple[Path, ...] = ()
) -> None:
    """Refuses, before anything runs and creating nothing, a table path that must not or
    cannot be written, with its plot and its partial table: not a .parquet name, the
    ``experiment`` file, a directory, an existing file that is not this tool's output (``force``
    overwrites it), a read-only file, a parent that is a file or not writable, a name too
    long for the file system; and the ``extra`` outputs beside it."""
    if table.suffix != ".parquet":
        raise UsageError(
            f"--out {table}: the table's name must end in .parquet (the plot goes beside it, "
            "as .png); choose another --out"
        )
    for path in (table, plot_path(table), partial_path(table), *extra):
        try:
            problem = _problem(path, experiment, force)
        except OSError as exc:  # a name too long, a symbolic-link loop, ...
            problem = (exc.strerror or str(exc)).lower()
        if problem:
            raise UsageError(f"cannot write {path}: {problem}; choose another --out")


def _problem(path: Path, experiment: Path, force: bool) -> str | None:
    """What stops ``path`` being written as this tool's output, or None."""
    if path.exists() and experiment.exists() and path.samefile(experiment):
        return "it is this sweep's experiment file"
    if path.is_dir():
        return "it is a directory"
    if path.exists() or path.is_symlink():
        if not path.is_file():
            return "it is not a regular file"
        if not os.access(path, os.W_OK):
            return "the file is read-only"
        if not force and not is_ours(path):
            return (
                f"it exists and is not an output of {' or '.join(OUTPUTS.values())} (add --force "
                "to overwrite it)"
            )
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        return f"{folder} is not a directory"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"{folder} is not writable"
    if len(_temporary(path).name.encode()) > _name_max(folder):
        return "its name is too long for the file system"
    return None


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def is_ours(path: Path) -> bool:
    """Whether ``path`` is a table (Parquet with a key of OUTPUTS), a plot (PNG whose
    Software text is one of OUTPUTS) or a partial table (JSON lines) written by this tool."""
    try:
        with path.open("rb") as f:
            head = f.read(4096)
        if head.startswith(PNG_MAGIC):
            return any(b"tEXtSoftware\x00" + text.encode() in head for text in OUTPUTS.values())
        if any(head.startswith(b'{"' + key + b'"') for key in OUTPUTS):
            return True
        import pyarrow.parquet as pq

        return bool(set(OUTPUTS) & set(pq.read_schema(path).metadata or {}))
    except Exception:  # any unreadable or foreign file: not ours
        return False


def read_parameters(path: Path) -> dict:
    """The experiment and sweep parameters a table was written with."""
    import pyarrow.parquet as pq

    return json.loads(pq.read_schema(path).metadata[METADATA_KEY])


def success_by(df: pd.DataFrame, column: str, edges: np.ndarray) -> pd.DataFrame:
    """Per bin of ``column`` (edges): the runs and the converged share of each set (%)."""
    bins = pd.cut(df[column], edges, include_lowest=True)
    rates = (df["outcome"] == "converged").groupby(
        [bins, df["features"]], observed=False
    ).mean().unstack("features")[list(SETS)] * 100
    rates.insert(0, "runs", bins[df["features"] == SETS[0]].value_counts(sort=False).to_numpy())
    rates.index = [f"{lo:.3g}-{hi:.3g}" for lo, hi in pairwise(edges)]
    rates.columns.name = None
    return rates.rename(columns={f: f"s_{f} %" for f in SETS})


def bin_edges(sweep: Sweep) -> dict[str, np.ndarray]:
    """Six bins of rotation angle and five of translation length, over the sampled ranges."""
    return {
        "angle_deg": np.linspace(0.0, sweep.max_angle_deg, 7),
        "translation_m": np.linspace(0.0, sweep.max_translation_m, 6),
    }


def summary(df: pd.DataFrame, sweep: Sweep) -> str:
    """Outcome counts and success rates by rotation angle and by translation length."""
    counts = (
        df.groupby(["features", "outcome"]).size().unstack(fill_value=0)
        .reindex(index=list(SETS), columns=list(OUTCOMES), fill_value=0)
    )  # fmt: skip
    counts.index = [f"s_{f}" for f in counts.index]
    first = df[df["features"] == SETS[0]]
    lost_at_start = int(((first["outcome"] == Status.LOST_FEATURE) & (first["steps"] == 0)).sum())
    converged = df[df["outcome"] == Status.CONVERGED]
    near = converged[~reached(converged["final_translation_m"], converged["final_rotation_deg"])]
    lines = [
        f"{sweep.n} initial poses, rotation up to {sweep.max_angle_deg:g} deg, translation up "
        f"to {sweep.max_translation_m:g} m, seed {sweep.seed}, field of view {sweep.fov_deg:g} deg",
        f"{lost_at_start} initial poses ({100 * lost_at_start / sweep.n:.1f} %) do not see all "
        "three points: lost_feature at step 0 for both sets",
        "",
        counts.to_string(),
    ]
    if len(near):
        lines.append(
            f"note: {len(near)} converged runs ended within {OTHER_MINIMUM_M * 1e3:g} mm and "
            f"{OTHER_MINIMUM_DEG:g} deg of the desired pose but not within "
            f"{REACHED_M * 1e3:g} mm / {REACHED_DEG:g} deg"
        )
    for column, label in (
        ("angle_deg", "rotation angle (deg)"),
        ("translation_m", "translation (m)"),
    ):
        table = success_by(df, column, bin_edges(sweep)[column])
        lines += ["", f"converged (%) by {label}", table.to_string(float_format="%.1f")]
    return "\n".join(lines)


def plot(df: pd.DataFrame, sweep: Sweep, path: Path) -> None:
    """Success rate of both sets against the rotation angle and the translation length."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (column, label) in zip(
        axes, (("angle_deg", "rotation angle (deg)"), ("translation_m", "translation (m)")),
        strict=True,
    ):  # fmt: skip
        e = bin_edges(sweep)[column]
        table = success_by(df, column, e)
        centres = (e[:-1] + e[1:]) / 2
        for f in SETS:
            ax.plot(centres, table[f"s_{f} %"], marker="o", label=f"s_{f}")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("converged to the desired pose (%)")
    axes[0].set_ylim(0, 100)
    axes[0].legend()
    fig.suptitle(
        f"{sweep.n} initial poses: rotation up to {sweep.max_angle_deg:g} deg, "
        f"translation up to {sweep.max_translation_m:g} m"
    )
    fig.tight_layout()
    try:
        _write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png", metadata=PNG_TEXT))
    finally:
        plt.close(fig)
