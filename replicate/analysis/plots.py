"""Figures in the paper's style (Figs. 5-15): image trajectories of the points over the
desired image, errors and camera velocities against time, the camera's 3D trajectory with
the cylinder of singularities, cond(L_v) against time; and one figure that sets several
runs of an experiment side by side (s_sp beside s_pp, as Figs. 5-9 compare them). Points,
features, their labels and the camera are the run's description (``Log.description``); a
panel a run has nothing for (cond(L_v) of a set without an L_v block) is left out.

Matplotlib's object API only (``Figure``, no pyplot state), so any backend-free process
can render them; ``save`` writes PNG, SVG or PDF.

The cylinder (Theorem 1, SPEC 7): det L_v = 0 when the optical centre lies on the cylinder
whose section is the circle through the three points, with its axis normal to their plane
(drawn for runs of three points, the theorem's).
Through P0, P1, P2 with a = P1 - P0, b = P2 - P0, n = a x b, the circle's centre is

    C = P0 + (|b|^2 (n x a) + |a|^2 (b x n)) / (2 |n|^2),   radius |C - P0|.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from replicate.analysis.frames import POSE, POSITION, of_point
from replicate.analysis.load import Log
from replicate.analysis.metrics import image_paths
from replicate.analysis.scan import LogError
from replicate.cameras import CameraModel
from replicate.geometry import Array, pose, rotation, transform_points

MIN_SPAN = 1e-3  # velocity axes span at least +-1e-3 (m/s, rad/s)
LEGEND_ROWS = 4  # error labels per legend column


def circumcircle(P: Array) -> tuple[Array, float, Array]:
    """Centre, radius and unit normal of the circle through the three points P (3, 3)."""
    a, b = P[1] - P[0], P[2] - P[0]
    n = np.cross(a, b)
    centre = P[0] + (b @ b * np.cross(n, a) + a @ a * np.cross(b, n)) / (2 * n @ n)
    return centre, float(np.linalg.norm(centre - P[0])), n / np.linalg.norm(n)


def _vector(row: pd.Series, columns: list[str]) -> Array:
    return np.array(row[columns], dtype=float)  # a copy: pandas' views are read-only


def _finite_rows(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """The rows of ``df`` whose ``columns`` are all finite."""
    return df[np.isfinite(df[columns].to_numpy(float)).all(axis=1)]


def _point_columns(log: Log) -> list[str]:
    return [c for i in range(log.description.n_points) for c in of_point(POSITION, i)]


def desired_points(log: Log) -> Array:
    """The points in the desired camera frame, P*_i = c*Mc cP_i (constant; at the first
    step whose pose and points are finite; NaN without one)."""
    columns = _point_columns(log)
    rows = _finite_rows(log.frames["/camera_pose"], [*POSE, *columns])
    if rows.empty:
        return np.full((log.description.n_points, 3), np.nan)
    first = rows.iloc[0]
    cdMc = pose(_vector(first, ["tx", "ty", "tz"]), _vector(first, ["tux", "tuy", "tuz"]))
    return transform_points(cdMc, _vector(first, columns).reshape(-1, 3))


def plain(text: object) -> str:
    """Text from a log as matplotlib draws it literally (a ``$`` starts no mathtext)."""
    return str(text).replace("$", r"\$")


def peak(values: Array) -> float:
    """The largest finite value (NaN without one)."""
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else math.nan


def camera_model(log: Log) -> CameraModel:
    """The logged camera (``RunDescription.camera``: its model's name and parameters)."""
    return CameraModel(**{k: v for k, v in log.description.camera.items() if k != "model"})


def _title(log: Log) -> str:
    """The run and how it ended: its outcome (``Log.outcome``), as ``analyze`` says it."""
    return plain(f"{log.name} s_{log.features}: {log.outcome}")


def draw_image(ax: Axes, log: Log) -> None:
    """Each point's pixel path, its initial pixel and its desired one: the projection of
    P*_i through the logged camera model."""
    camera = camera_model(log)
    desired = camera.project(desired_points(log))
    for i, m in enumerate(image_paths(log.frames["/points"], log.description.n_points)):
        ax.plot(m[:, 0], m[:, 1], color=f"C{i}", lw=1.2, label=f"point {i}")
        ax.plot(*m[0], "o", mfc="none", mec=f"C{i}", ms=7)
        ax.plot(*desired[i], "*", color=f"C{i}", mec="k", ms=11)
    ax.add_patch(
        Rectangle((-0.5, -0.5), camera.width, camera.height, fill=False, ls="--", ec="0.5")
    )
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], ls="none", marker="o", mfc="none", mec="k", label="initial"),
        Line2D([], [], ls="none", marker="*", color="k", ms=10, label="desired"),
        Patch(fill=False, ls="--", ec="0.5", label=f"image {camera.width}×{camera.height}"),
    ]
    ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set(xlabel="u (px)", ylabel="v (px)", aspect="equal", title="image trajectories")
    ax.autoscale_view()
    if not ax.yaxis_inverted():
        ax.invert_yaxis()  # v down, as in the image


def draw_errors(ax: Axes, log: Log) -> None:
    """Each feature's error, labelled as the feature set labels it."""
    servo, labels = log.frames["/servo"], log.description.labels
    for column, label in zip(log.feature_columns("e"), labels, strict=True):
        ax.plot(servo["t"], servo[column], label=plain(label))
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set(xlabel="t (s)", ylabel="e = s − s*", title="errors")
    ax.legend(fontsize=8, ncol=math.ceil(len(labels) / LEGEND_ROWS))


def _velocity(ax: Axes, log: Log, columns: tuple[str, ...], symbol: str, unit: str) -> None:
    """Three velocity components; the axis spans at least +-MIN_SPAN so that a velocity
    that is numerically zero draws as zero, and the panel states the largest norm."""
    servo = log.frames["/servo"]
    for c in columns:
        ax.plot(servo["t"], servo[c], label=f"${symbol}_{c[1]}$")
    largest = peak(np.linalg.norm(servo[list(columns)].to_numpy(float), axis=1))
    low, high = ax.get_ylim()
    ax.set_ylim(min(low, -MIN_SPAN), max(high, MIN_SPAN))
    ax.text(
        0.02,
        0.04,
        f"max norm {largest:.3g} {unit}",
        transform=ax.transAxes,
        bbox={"fc": "white", "ec": "0.8", "alpha": 0.9},
    )
    ax.legend(fontsize=8)


def draw_translational_velocity(ax: Axes, log: Log) -> None:
    _velocity(ax, log, ("vx", "vy", "vz"), "v", "m/s")
    ax.set(xlabel="t (s)", ylabel="v (m/s)", title="translational velocity")


def draw_rotational_velocity(ax: Axes, log: Log) -> None:
    _velocity(ax, log, ("wx", "wy", "wz"), r"\omega", "rad/s")
    ax.set(xlabel="t (s)", ylabel="ω (rad/s)", title="rotational velocity")


def has_cond(log: Log) -> bool:
    """Whether the run logged cond(L_v) (its set has an L_v block): a finite one."""
    return bool(np.isfinite(log.frames["/servo"]["cond_Lv"].to_numpy(float)).any())


def draw_cond(ax: Axes, log: Log) -> None:
    servo = log.frames["/servo"]
    ax.plot(servo["t"], servo["cond_Lv"], color="C3", label="cond(L_v)")
    ax.set_ylim(0, 1.1 * peak(servo["cond_Lv"].to_numpy(float)))  # cond >= 1: from 0
    ax.set(xlabel="t (s)", ylabel="cond(L_v)", title="condition number of L_v")
    ax.legend(fontsize=8)


def _screen(P: Array) -> Array:
    """Matplotlib's 3D axes keep their third axis vertical: plot (x, z, y) so that the
    optical axis z of c* runs into the picture and y (down in the image) is vertical."""
    return np.asarray(P)[..., [0, 2, 1]]


def _draw_cylinder(ax: Axes, P: Array, everything: Array, size: float) -> Patch:
    """The cylinder of singularities through the three points P, along its axis as far as
    ``everything`` reaches; its legend entry."""
    centre, radius, n = circumcircle(P)
    heights = (everything - centre) @ n
    span = np.linspace(heights.min() - 0.05 * size, heights.max() + 0.05 * size, 2)
    u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    phi = np.linspace(0, 2 * np.pi, 61)
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * np.cross(n, u))
    surface = _screen(centre + ring[:, None, :] + span[None, :, None] * n)
    ax.plot_surface(*surface.transpose(2, 0, 1), color="C7", alpha=0.15, linewidth=0)
    return Patch(color="C7", alpha=0.3, label="cylinder of singularities")


def _spans_a_circle(P: Array) -> bool:
    """Whether three finite points P (3, 3) are apart and not aligned (a cylinder)."""
    return bool(
        len(P) == 3 and np.isfinite(P).all() and np.linalg.norm(np.cross(P[1] - P[0], P[2] - P[0]))
    )


def draw_trajectory(ax: Axes, log: Log) -> None:
    """The camera centre c*tc in the desired camera frame c*, the optical axis at the start
    and at the end, the points, and for three points the cylinder of singularities through
    them (the steps whose pose is not finite left out)."""
    pose_df = _finite_rows(log.frames["/camera_pose"], list(POSE))
    c = pose_df[["tx", "ty", "tz"]].to_numpy(float)
    P = desired_points(log)
    cylinder = _spans_a_circle(P)
    everything = np.vstack([c, P[np.isfinite(P).all(axis=1)], np.zeros((1, 3))])
    size = max(float(np.ptp(everything, axis=0).max()), 2 * circumcircle(P)[1] if cylinder else 0)
    size = size or 1.0
    ax.plot(*_screen(np.vstack([P, P[:1]])).T, "k-o", ms=4, lw=0.8, label="points P*")
    ax.plot(*_screen(c).T, color="C0", lw=1.5, label="camera centre")
    ax.plot(0, 0, 0, "*", color="C3", ms=12, label="desired c*")
    ends = ((pose_df.iloc[0], "C0"), (pose_df.iloc[-1], "C3")) if len(c) else ()
    for row, color in ends:
        axis = rotation(_vector(row, ["tux", "tuy", "tuz"]))[:, 2] * 0.2 * size
        start = _vector(row, ["tx", "ty", "tz"])
        ax.quiver(*_screen(start), *_screen(axis), color=color, arrow_length_ratio=0.25)
    if len(c):
        ax.plot(*_screen(c[0]), "o", color="C0", mfc="none", ms=8, label="initial")
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D(
            [],
            [],
            color="C0",
            marker=r"$\rightarrow$",
            ls="none",
            ms=12,
            label="optical axis (blue: start, red: end)",
        ),
    ]
    if cylinder:
        handles.append(_draw_cylinder(ax, P, everything, size))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(-0.1, 1.02))
    middle = _screen(everything.min(axis=0) + everything.max(axis=0)) / 2
    half = 0.6 * size
    ax.set(
        xlim=(middle[0] - half, middle[0] + half),
        ylim=(middle[1] - half, middle[1] + half),
        zlim=(middle[2] + half, middle[2] - half),  # y down
        xlabel="x (m)",
        ylabel="z (m)",
        zlabel="y (m)",
        title="camera trajectory in c*",
    )
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-120)


Drawer = Callable[[Axes, Log], None]
SINGLE: dict[str, tuple[tuple[Drawer, ...], tuple[float, float]]] = {
    "image": ((draw_image,), (6.4, 5.2)),
    "errors": ((draw_errors,), (6.4, 4.0)),
    "velocities": ((draw_translational_velocity, draw_rotational_velocity), (6.4, 6.4)),
    "trajectory": ((draw_trajectory,), (6.4, 6.4)),
    "cond": ((draw_cond,), (6.4, 3.6)),
}
ROWS: tuple[tuple[Drawer, float], ...] = (
    (draw_image, 5.0),
    (draw_trajectory, 6.0),
    (draw_errors, 3.6),
    (draw_translational_velocity, 3.2),
    (draw_rotational_velocity, 3.2),
    (draw_cond, 3.0),
)
FIGURE_KINDS = (*SINGLE, "comparison")
APPLIES: dict[Drawer, Callable[[Log], bool]] = {draw_cond: has_cond}
"""The panels drawn only for the runs that have what they show; the others, for every run."""


def check_plottable(log: Log) -> None:
    """Raise ``LogError`` unless the log has what every figure draws (a cut log may not)."""
    missing = [c for c in ("/servo", "/camera_pose", "/points") if c not in log.frames]
    if missing or not log.description.camera:
        what = ", ".join(missing) if missing else "camera in its metadata"
        raise LogError(f"{log.path}: nothing to plot, the log has no {what}")


def drawn(drawer: Drawer, log: Log) -> bool:
    """Whether ``log`` has what the panel ``drawer`` shows."""
    return APPLIES.get(drawer, lambda _: True)(log)


def kinds(log: Log) -> list[str]:
    """The figures of ``SINGLE`` that ``log`` has every panel of (``LogError`` for a log
    with nothing to plot)."""
    check_plottable(log)
    return [kind for kind, (drawers, _) in SINGLE.items() if all(drawn(d, log) for d in drawers)]


def _add_axes(fig: Figure, spec, drawer: Drawer) -> Axes:
    return fig.add_subplot(spec, projection="3d" if drawer is draw_trajectory else None)


def _finite(log: Log) -> Log:
    """``log`` with its infinities (an older log's Infinity tokens) as NaN, which matplotlib
    leaves out as it does the NaN of nulls: a figure draws the finite values."""
    return replace(
        log, frames={t: df.replace([np.inf, -np.inf], np.nan) for t, df in log.frames.items()}
    )


def figure(kind: str, log: Log) -> Figure:
    """One figure of one run: ``kind`` is one of ``kinds(log)``."""
    if kind not in kinds(log):
        raise LogError(f"{log.path}: no {kind} figure, s_{log.features} does not log what it shows")
    drawers, size = SINGLE[kind]
    fig = Figure(figsize=size, layout="constrained")
    grid = fig.add_gridspec(len(drawers), 1)
    with np.errstate(all="ignore"):
        for i, drawer in enumerate(drawers):
            drawer(_add_axes(fig, grid[i, 0], drawer), _finite(log))
    fig.suptitle(_title(log))
    return fig


def comparison(logs: Sequence[Log]) -> Figure:
    """The runs side by side, one column each (s_sp beside s_pp), every panel of a run in
    its column: image trajectories, 3D trajectory, errors, velocities, cond(L_v) (a row
    only where a run has its panel, left blank in the columns of the others)."""
    for log in logs:
        check_plottable(log)
    rows = [(drawer, h) for drawer, h in ROWS if any(drawn(drawer, log) for log in logs)]
    heights = [h for _, h in rows]
    fig = Figure(figsize=(6.2 * len(logs), sum(heights)), layout="constrained")
    grid = fig.add_gridspec(len(rows), len(logs), height_ratios=heights)
    for j, log in enumerate(map(_finite, logs)):
        for i, (drawer, _) in enumerate(rows):
            if not drawn(drawer, log):
                continue
            ax = _add_axes(fig, grid[i, j], drawer)
            with np.errstate(all="ignore"):
                drawer(ax, log)
            if i == 0:
                ax.set_title(f"{_title(log)}\nimage trajectories", fontsize=11)
    title = plain(f"{logs[0].name}: {logs[0].experiment.get('title', '')}")
    fig.suptitle(textwrap.fill(title, 60 * len(logs)), fontsize=13)
    return fig


def save(fig: Figure, path: Path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` (format from its suffix)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with np.errstate(all="ignore"):
        fig.savefig(path, dpi=dpi)
    return path
