"""A study's figure: one row per factor, three panels each, every feature set on them:
the converged share by bin of the factor, the final pose error and the smooth max |v|
(metrics.SMOOTH_S average) of every run against the factor, the reference run (the base
experiment as it is: the paper's single run) marked with a star; and, for a study with a
``map``, a last row drawing its two factors against each other: per feature set every run
coloured by its final translation error, and, with two sets, which of the paired runs
ended within 1 mm and 0.1 deg of the desired pose."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from replicate.analysis.metrics import SMOOTH_S
from replicate.status import Status
from replicate.study import FACTORS, REFERENCE_RUN, REFUSED, Study
from replicate.study_report import VELOCITY, by_bin, drawn, edges, slopes, within
from replicate.sweep_report import OUTPUTS, _write

PNG_TEXT = {"Software": OUTPUTS[b"replicate.study"]}


def plot(df: pd.DataFrame, study: Study, exp: str, path: Path) -> None:
    """The study's figure (module docstring) as PNG at ``path``; ``exp``: the base's name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(study.factors) + (study.map is not None)
    fig, axes = plt.subplots(rows, 3, figsize=(14, 3.6 * rows), squeeze=False)
    if study.map is not None:
        _map(fig, axes[-1], df, study)
    fits = slopes(df, study)
    colours = {f: f"C{i}" for i, f in enumerate(study.features)}
    for ax_row, factor in zip(axes, study.factors, strict=False):
        _rates(ax_row[0], df, study, factor, colours)
        for features in study.features:
            fit = fits[(fits["features"] == features) & (fits["factor"] == factor.name)]
            text = f" ({fit.slope.iloc[0]:.3g} +- {fit.se.iloc[0]:.2g} /unit)" if len(fit) else ""
            for ax, column, scale, label in (
                (ax_row[1], "final_translation_mm", 1.0, f"s_{features}"),
                (ax_row[2], VELOCITY, 1e3, f"s_{features}{text}"),
            ):
                _runs(ax, df, factor.name, features, column, scale, colours[features], label)
                _reference(ax, df, factor.name, features, column, scale, colours[features], exp)
        started = drawn(df)[drawn(df)["outcome"] != REFUSED]  # those drawn on the panels
        _log_scale(ax_row[1], started["final_translation_mm"])
        _log_scale(ax_row[2], started[VELOCITY])  # s_pp's are a hundred times s_sp's on B1
        ax_row[1].set_ylabel("final translation error (mm)")
        ax_row[2].set_ylabel(f"max |v| averaged over {SMOOTH_S:g} s (mm/s)")
        for ax in ax_row:
            ax.set_xlabel(FACTORS[factor.name].what)
            ax.grid(alpha=0.3)
        for ax in ax_row[1:]:
            ax.legend(fontsize=7, title="x: not converged", title_fontsize=7)
    fig.suptitle(f"study {study.name}: {study.n} runs of {exp}, seed {study.seed}")
    fig.tight_layout()
    try:
        _write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png", metadata=PNG_TEXT))
    finally:
        plt.close(fig)


def _log_scale(ax, values: pd.Series) -> None:
    """A log y-axis where some value is positive (the runs may be too short for one)."""
    if (values > 0).any():
        ax.set_yscale("log")


def _rates(ax, df: pd.DataFrame, study: Study, factor, colours: dict[str, str]) -> None:
    e = edges(factor)
    table = by_bin(df, study, factor)
    centres = (e[:-1] + e[1:]) / 2 if len(e) > 2 else e[:1]
    for features in study.features:
        ax.plot(
            centres, table[(f"s_{features}", "conv %")], marker="o", color=colours[features],
            label=f"s_{features} converged",
        )  # fmt: skip
        ax.plot(
            centres, table[(f"s_{features}", "reach %")], marker="s", ls="--", mfc="none",
            color=colours[features], label=f"s_{features} within 1 mm, 0.1 deg",
        )  # fmt: skip
    refused = table[(f"s_{study.features[0]}", "refused %")]  # the same for every set
    if (refused > 0).any():
        ax.plot(centres, refused, ls=":", marker="v", color="k", label="refused (cannot start)")
    ax.set_ylim(-2, 102)
    ax.set_ylabel("runs (%)")
    ax.legend(fontsize=8)


def _runs(
    ax, df: pd.DataFrame, x: str, features: str, y: str, scale: float, colour: str, label: str
) -> None:
    """Every drawn run of ``features`` that started: converged as dots, the others as x."""
    runs = drawn(df)
    runs = runs[(runs["features"] == features) & (runs["outcome"] != REFUSED)]
    ok = runs["outcome"] == Status.CONVERGED
    ax.scatter(runs[x][ok], scale * runs[y][ok], s=8, color=colour, label=label)
    ax.scatter(runs[x][~ok], scale * runs[y][~ok], s=14, marker="x", color=colour)


def _reference(
    ax, df: pd.DataFrame, x: str, features: str, y: str, scale: float, colour: str, exp: str
) -> None:
    """The reference run (the base as it is) as a star."""
    ref = df[(df["run"] == REFERENCE_RUN) & (df["features"] == features)]
    if len(ref) and ref["outcome"].iloc[0] != REFUSED:
        ax.scatter(
            ref[x], scale * ref[y], s=180, marker="*", color=colour, edgecolor="k",
            zorder=5, label=f"{exp} as it is, s_{features}",
        )  # fmt: skip


PAIRED = (
    ("both", "tab:green", "o"), ("s_{0} only", "tab:blue", ">"), ("s_{1} only", "tab:orange", "<"),
    ("neither", "tab:red", "x"),
)  # fmt: skip
"""The paired runs of two sets by which ended within 1 mm and 0.1 deg: name, colour, marker."""


def _map(fig, row, df: pd.DataFrame, study: Study) -> None:
    """The map row (module docstring): one panel per feature set, then the paired one."""
    from matplotlib.colors import LogNorm

    x, y = study.map
    runs = drawn(df)
    runs = runs[runs["outcome"] != REFUSED]
    error = runs["final_translation_mm"]
    positive = error[error > 0]
    norm = LogNorm(positive.min(), positive.max()) if len(positive) else None
    for ax, features in zip(row, study.features, strict=False):
        of = runs[runs["features"] == features]
        ok = of["outcome"] == Status.CONVERGED
        points = ax.scatter(
            of[x][ok], of[y][ok], c=of["final_translation_mm"][ok], norm=norm, s=28,
            cmap="viridis", label="converged",
        )  # fmt: skip
        ax.scatter(
            of[x][~ok], of[y][~ok], c=of["final_translation_mm"][~ok], norm=norm, s=40,
            marker="x", cmap="viridis", label="not converged",
        )  # fmt: skip
        fig.colorbar(points, ax=ax, label="final translation error (mm)")
        ax.set_title(f"s_{features}", fontsize=9)
        ax.legend(fontsize=7)
    if len(study.features) == 2:
        _paired(row[2], runs, study)
    for ax in row[: len(study.features) + (len(study.features) == 2)]:
        _map_axes(ax, study)
    for ax in row[len(study.features) + (len(study.features) == 2) :]:
        ax.set_axis_off()


def _paired(ax, runs: pd.DataFrame, study: Study) -> None:
    """Which of each pair of runs ended within 1 mm and 0.1 deg (``within``)."""
    x, y = study.map
    a, b = (runs[runs["features"] == f].set_index("run") for f in study.features)
    both = a.index.intersection(b.index)
    a, b = within(a.loc[both]), within(b.loc[both])
    kinds = (a & b, a & ~b, ~a & b, ~a & ~b)
    where = runs[runs["features"] == study.features[0]].set_index("run").loc[both]
    for kind, (name, colour, marker) in zip(kinds, PAIRED, strict=True):
        label = f"{name.format(*study.features)} ({int(kind.sum())})"
        ax.scatter(where[x][kind], where[y][kind], s=30, color=colour, marker=marker, label=label)
    ax.set_title("within 1 mm and 0.1 deg of the desired pose", fontsize=9)
    ax.legend(fontsize=7)


def _map_axes(ax, study: Study) -> None:
    """The map's axes: each factor's name, log-scaled for a loguniform one (ticks as %g)."""
    from matplotlib.ticker import FormatStrFormatter

    factors = {f.name: f for f in study.factors}
    for name, axis, set_label, set_scale in (
        (study.map[0], ax.xaxis, ax.set_xlabel, ax.set_xscale),
        (study.map[1], ax.yaxis, ax.set_ylabel, ax.set_yscale),
    ):
        set_label(FACTORS[name].what)
        if factors[name].distribution == "loguniform":
            set_scale("log")
            axis.set_major_formatter(FormatStrFormatter("%g"))
            axis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.grid(alpha=0.3)
