"""A study's figure: one row per factor, three panels each, every feature set on them:
the converged share by bin of the factor, the final pose error and the smooth max |v|
(metrics.SMOOTH_S average) of every run against the factor, the reference run (the base
experiment as it is: the paper's single run) marked with a star."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from replicate.analysis.metrics import SMOOTH_S
from replicate.status import Status
from replicate.study import FACTORS, REFERENCE_RUN, Study
from replicate.study_report import VELOCITY, by_bin, drawn, edges, slopes
from replicate.sweep_report import OUTPUTS, _write

PNG_TEXT = {"Software": OUTPUTS[b"replicate.study"]}


def plot(df: pd.DataFrame, study: Study, experiment: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(study.factors)
    fig, axes = plt.subplots(rows, 3, figsize=(14, 3.6 * rows), squeeze=False)
    fits = slopes(df, study)
    colours = {f: f"C{i}" for i, f in enumerate(study.features)}
    for ax_row, factor in zip(axes, study.factors, strict=True):
        label = FACTORS[factor.name].what
        _rates(ax_row[0], df, study, factor, colours)
        for features in study.features:
            runs = drawn(df)
            runs = runs[runs["features"] == features]
            ok = runs["outcome"] == Status.CONVERGED
            x = runs[factor.name]
            error = runs["final_translation_mm"]
            ax_row[1].scatter(x[ok], error[ok], s=8, color=colours[features], label=f"s_{features}")
            ax_row[1].scatter(x[~ok], error[~ok], s=14, marker="x", color=colours[features])
            fit = fits[(fits["features"] == features) & (fits["factor"] == factor.name)]
            text = f" ({fit.slope.iloc[0]:.3g} +- {fit.se.iloc[0]:.2g} /unit)" if len(fit) else ""
            ax_row[2].scatter(
                x[ok], 1e3 * runs[VELOCITY][ok], s=8, color=colours[features],
                label=f"s_{features}{text}",
            )  # fmt: skip
            _reference(ax_row[2], df, factor.name, features, colours[features], experiment)
        _log_scale(ax_row[1], drawn(df)["final_translation_mm"])
        converged = df[df["outcome"] == Status.CONVERGED]  # those drawn on the panel
        _log_scale(ax_row[2], converged[VELOCITY])  # s_pp's are a hundred times s_sp's on B1
        ax_row[1].set_ylabel("final translation error (mm)")
        ax_row[2].set_ylabel(f"max |v| averaged over {SMOOTH_S:g} s (mm/s)")
        for ax in ax_row:
            ax.set_xlabel(label)
            ax.grid(alpha=0.3)
        ax_row[1].legend(fontsize=8, title="x: not converged", title_fontsize=8)
        ax_row[2].legend(fontsize=8)
    fig.suptitle(f"study {study.name}: {study.n} runs of {experiment}, seed {study.seed}")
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
    ax.set_ylim(-2, 102)
    ax.set_ylabel("runs (%)")
    ax.legend(fontsize=8)


def _reference(ax, df: pd.DataFrame, name: str, features: str, colour: str, exp: str) -> None:
    ref = df[(df["run"] == REFERENCE_RUN) & (df["features"] == features)]
    if len(ref) and ref["outcome"].iloc[0] == Status.CONVERGED:
        ax.scatter(
            ref[name], 1e3 * ref[VELOCITY], s=180, marker="*", color=colour, edgecolor="k",
            zorder=5, label=f"{exp} as it is, s_{features}",
        )  # fmt: skip
