"""Figures in the paper's style (Figs. 5-15): image trajectories of the points over the
desired image, errors and camera velocities against time, the camera's 3D trajectory with
the cylinder of singularities, cond(L_v) against time; and one figure that sets several
runs of an experiment side by side (s_sp beside s_pp, as Figs. 5-9 compare them).

Matplotlib's object API only (``Figure``, no pyplot state), so any backend-free process
can render them; ``save`` writes PNG, SVG or PDF.

The cylinder (Theorem 1, SPEC 7): det L_v = 0 when the optical centre lies on the cylinder
whose section is the circle through the three points, with its axis normal to their plane.
Through P0, P1, P2 with a = P1 - P0, b = P2 - P0, n = a x b, the circle's centre is

    C = P0 + (|b|^2 (n x a) + |a|^2 (b x n)) / (2 |n|^2),   radius |C - P0|.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from replicate.analysis.load import Log
from replicate.analysis.metrics import E_COLUMNS, image_paths
from replicate.analysis.scan import LogError
from replicate.cameras import CameraModel
from replicate.geometry import Array, pose, rotation, transform_points
from replicate.servo import outcome

ERROR_LABELS = {
    "sp": ["$d_{01}$", "$d_{02}$", "$d_{12}$", r"$\xi_x$", r"$\xi_y$", r"$\xi_z$"],
    "pp": ["$x_0$", "$y_0$", "$x_1$", "$y_1$", "$x_2$", "$y_2$"],
}
ERROR_UNITS = {
    "sp": "e = s − s*  (d: unit sphere, ξ: rad)",
    "pp": "e = s − s*  (normalised coordinates)",
}
COLORS = ["C0", "C1", "C2"]
MIN_SPAN = 1e-3  # velocity axes span at least +-1e-3 (m/s, rad/s)


def circumcircle(P: Array) -> tuple[Array, float, Array]:
    """Centre, radius and unit normal of the circle through the three points P (3, 3)."""
    a, b = P[1] - P[0], P[2] - P[0]
    n = np.cross(a, b)
    centre = P[0] + (b @ b * np.cross(n, a) + a @ a * np.cross(b, n)) / (2 * n @ n)
    return centre, float(np.linalg.norm(centre - P[0])), n / np.linalg.norm(n)


def _vector(row: pd.Series, columns: list[str]) -> Array:
    return np.array(row[columns], dtype=float)  # a copy: pandas' views are read-only


def desired_points(log: Log) -> Array:
    """The points in the desired camera frame, P*_i = c*Mc cP_i (constant; first step)."""
    first = log.frames["/camera_pose"].iloc[0]
    cdMc = pose(_vector(first, ["tx", "ty", "tz"]), _vector(first, ["tux", "tuy", "tuz"]))
    P_c = np.array([[first[f"{a}{i}"] for a in "XYZ"] for i in range(3)])
    return transform_points(cdMc, P_c)


def _title(log: Log) -> str:
    """The run and how it ended, as its end-of-run screen says (``servo.outcome``)."""
    if log.truncated:
        return f"{log.name} s_{log.features}: truncated"
    final = log.frames["/camera_pose"].iloc[-1]
    translation_m = float(np.linalg.norm(_vector(final, ["tx", "ty", "tz"])))
    status = outcome(log.frames["/servo"]["status"].iloc[-1], translation_m)
    return f"{log.name} s_{log.features}: {status}"


def draw_image(ax: Axes, log: Log) -> None:
    """Each point's pixel path, its initial pixel and its desired one: the projection of
    P*_i through the logged camera model."""
    camera = CameraModel(**log.experiment["camera"])
    desired = camera.project(desired_points(log))
    for i, m in enumerate(image_paths(log.frames["/points"])):
        ax.plot(m[:, 0], m[:, 1], color=COLORS[i], lw=1.2, label=f"point {i}")
        ax.plot(*m[0], "o", mfc="none", mec=COLORS[i], ms=7)
        ax.plot(*desired[i], "*", color=COLORS[i], mec="k", ms=11)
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
    servo = log.frames["/servo"]
    labels = ERROR_LABELS.get(log.features, [f"$e_{i}$" for i in range(1, 7)])
    for column, label in zip(E_COLUMNS, labels, strict=True):
        ax.plot(servo["t"], servo[column], label=label)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set(xlabel="t (s)", ylabel=ERROR_UNITS.get(log.features, "e = s − s*"), title="errors")
    ax.legend(fontsize=8, ncol=2)


def _velocity(ax: Axes, log: Log, columns: tuple[str, ...], symbol: str, unit: str) -> None:
    """Three velocity components; the axis spans at least +-MIN_SPAN so that a velocity
    that is numerically zero draws as zero, and the panel states the largest norm."""
    servo = log.frames["/servo"]
    for c in columns:
        ax.plot(servo["t"], servo[c], label=f"${symbol}_{c[1]}$")
    peak = float(np.linalg.norm(servo[list(columns)].to_numpy(float), axis=1).max())
    low, high = ax.get_ylim()
    ax.set_ylim(min(low, -MIN_SPAN), max(high, MIN_SPAN))
    ax.text(
        0.02,
        0.04,
        f"max norm {peak:.3g} {unit}",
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


def draw_cond(ax: Axes, log: Log) -> None:
    servo = log.frames["/servo"]
    ax.set(xlabel="t (s)", ylabel="cond(L_v)", title="condition number of L_v")
    if servo["cond_Lv"].notna().any():
        ax.plot(servo["t"], servo["cond_Lv"], color="C3", label="cond(L_v)")
        ax.set_ylim(0, 1.1 * servo["cond_Lv"].max())  # cond >= 1: from 0, no offset
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, f"s_{log.features}: no L_v block", ha="center", transform=ax.transAxes)


def _screen(P: Array) -> Array:
    """Matplotlib's 3D axes keep their third axis vertical: plot (x, z, y) so that the
    optical axis z of c* runs into the picture and y (down in the image) is vertical."""
    return np.asarray(P)[..., [0, 2, 1]]


def draw_trajectory(ax: Axes, log: Log) -> None:
    """The camera centre c*tc in the desired camera frame c*, the optical axis at the start
    and at the end, the three points and the cylinder of singularities through them."""
    pose_df = log.frames["/camera_pose"]
    c = pose_df[["tx", "ty", "tz"]].to_numpy(float)
    P = desired_points(log)
    centre, radius, n = circumcircle(P)
    everything = np.vstack([c, P, np.zeros((1, 3))])
    size = max(float(np.ptp(everything, axis=0).max()), 2 * radius)
    heights = (everything - centre) @ n
    span = np.linspace(heights.min() - 0.05 * size, heights.max() + 0.05 * size, 2)
    u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    phi = np.linspace(0, 2 * np.pi, 61)
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * np.cross(n, u))
    surface = _screen(centre + ring[:, None, :] + span[None, :, None] * n)
    ax.plot_surface(*surface.transpose(2, 0, 1), color="C7", alpha=0.15, linewidth=0)
    ax.plot(*_screen(np.vstack([P, P[:1]])).T, "k-o", ms=4, lw=0.8, label="points P*")
    ax.plot(*_screen(c).T, color="C0", lw=1.5, label="camera centre")
    ax.plot(*_screen(c[0]), "o", color="C0", mfc="none", ms=8, label="initial")
    ax.plot(0, 0, 0, "*", color="C3", ms=12, label="desired c*")
    for row, color in ((pose_df.iloc[0], "C0"), (pose_df.iloc[-1], "C3")):
        axis = rotation(_vector(row, ["tux", "tuy", "tuz"]))[:, 2] * 0.2 * size
        start = _vector(row, ["tx", "ty", "tz"])
        ax.quiver(*_screen(start), *_screen(axis), color=color, arrow_length_ratio=0.25)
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
        Patch(color="C7", alpha=0.3, label="cylinder of singularities"),
    ]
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


def _add_axes(fig: Figure, spec, drawer: Drawer) -> Axes:
    return fig.add_subplot(spec, projection="3d" if drawer is draw_trajectory else None)


def check_plottable(log: Log) -> None:
    """Raise ``LogError`` unless the log has what every figure draws (a cut log may not)."""
    missing = [c for c in ("/servo", "/camera_pose", "/points") if c not in log.frames]
    if missing or "camera" not in log.experiment:
        what = ", ".join(missing) if missing else "the experiment metadata"
        raise LogError(f"{log.path}: nothing to plot, the log has no {what}")


def figure(kind: str, log: Log) -> Figure:
    """One figure of one run: ``kind`` is a key of ``SINGLE``."""
    check_plottable(log)
    drawers, size = SINGLE[kind]
    fig = Figure(figsize=size, layout="constrained")
    grid = fig.add_gridspec(len(drawers), 1)
    for i, drawer in enumerate(drawers):
        drawer(_add_axes(fig, grid[i, 0], drawer), log)
    fig.suptitle(_title(log))
    return fig


def comparison(logs: Sequence[Log]) -> Figure:
    """The runs side by side, one column each (s_sp beside s_pp), every panel of a run in
    its column: image trajectories, 3D trajectory, errors, velocities, cond(L_v)."""
    for log in logs:
        check_plottable(log)
    heights = [h for _, h in ROWS]
    fig = Figure(figsize=(6.2 * len(logs), sum(heights)), layout="constrained")
    grid = fig.add_gridspec(len(ROWS), len(logs), height_ratios=heights)
    for j, log in enumerate(logs):
        for i, (drawer, _) in enumerate(ROWS):
            ax = _add_axes(fig, grid[i, j], drawer)
            drawer(ax, log)
            if i == 0:
                ax.set_title(f"{_title(log)}\nimage trajectories", fontsize=11)
    title = f"{logs[0].name}: {logs[0].experiment.get('title', '')}"
    fig.suptitle(textwrap.fill(title, 60 * len(logs)), fontsize=13)
    return fig


def save(fig: Figure, path: Path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` (format from its suffix)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
