"""What a run did, in numbers: one row per log (``analyze``), a table for several (``table``).

With ``e_k`` the error of step k, ``c_k`` = c*tc_k the camera centre in the desired camera
frame and ``m_ik`` the pixel of point i:

- time to 1 %: the first ``t_k`` with ``|e_k| <= 0.01 |e_0|``;
- final pose error: ``|c*tc|`` (mm) and ``|thetau(c*Rc)|`` (deg) of the last /camera_pose;
- path ratio: ``sum_k |c_{k+1} - c_k| / |c_N - c_0|``, 1 for a straight path (undefined,
  NaN, when the camera ends within ``MIN_CHORD_M`` of where it started);
- smooth translational velocity: ``max_k |mean(v_{k-w+1..k})|``, the largest norm of the
  translational velocity averaged over ``SMOOTH_S`` (w steps): what a frame-to-frame noise
  leaves of it (white noise shrinks as 1/sqrt(w), a slowly varying part stays);
- mean translational velocity: the time average of ``|v_k|`` over the run;
- image deviation: ``max_i max_k dist(m_ik, [m_i0, m_iN])``, the largest distance of a
  point's image path to the segment from its first to its last pixel (px); relative: each
  point's deviation over its segment's length, the largest.
"""

from __future__ import annotations

import shutil
import textwrap
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from replicate.analysis.frames import PIXEL, of_point
from replicate.analysis.load import Log
from replicate.geometry import Array

MIN_CHORD_M = 1e-3  # below this the start-to-end distance cannot normalise a path length
FRACTION = 0.01  # "time to 1 % of the initial error"
SMOOTH_S = 0.4  # the averaging window of the smooth translational velocity (s)

# column -> (header on the terminal, format)
COLUMNS: dict[str, tuple[str, str]] = {
    "experiment": ("exp", "{}"),
    "features": ("set", "{}"),
    "camera": ("camera", "{}"),
    "outcome": ("outcome", "{}"),
    "steps": ("steps", "{:.0f}"),
    "t_1pct_s": ("t 1% (s)", "{:.2f}"),
    "final_e": ("final |e|", "{:.2e}"),
    "final_translation_mm": ("pose err (mm)", "{:.4f}"),
    "final_rotation_deg": ("pose err (deg)", "{:.4f}"),
    "max_v_m_s": ("max |v| (m/s)", "{:.3g}"),
    "max_w_rad_s": ("max |w| (rad/s)", "{:.3g}"),
    "max_cond_Lv": ("max cond(L_v)", "{:.3g}"),
    "path_ratio": ("path/straight", "{:.4f}"),
    "image_deviation_px": ("img dev (px)", "{:.2f}"),
}
# the rest of ``analyze``'s row, shown by ``analyze --wide``
WIDE: dict[str, tuple[str, str]] = COLUMNS | {
    "duration_s": ("duration (s)", "{:.2f}"),
    "max_v_smooth_m_s": (f"max |v| {SMOOTH_S:g} s avg", "{:.3g}"),
    "mean_v_m_s": ("mean |v| (m/s)", "{:.3g}"),
    "path_length_m": ("path (m)", "{:.4f}"),
    "image_deviation_rel": ("img dev (rel)", "{:.3f}"),
    "truncated": ("truncated", "{}"),
    "messages": ("messages", "{}"),
    "log": ("log", "{}"),
}
# ``analyze``'s default on the terminal: column -> short header, under COMPACT_NOTE
COMPACT: dict[str, str] = {
    "experiment": "exp",
    "features": "set",
    "outcome": "outcome",
    "steps": "steps",
    "final_e": "|e| end",
    "final_translation_mm": "err mm",
    "final_rotation_deg": "err deg",
    "max_v_m_s": "max |v|",
    "max_w_rad_s": "max |w|",
    "max_cond_Lv": "cond",
}
COMPACT_NOTE = (
    "|e| end: the final error; err: the final pose error; |v| in m/s, |w| in rad/s; "
    "cond: the largest cond(L_v); --wide: every column"
)


def time_to_fraction(t: Array, e_norm: Array, fraction: float = FRACTION) -> float:
    """The first time at which |e| <= fraction |e_0| (NaN if never)."""
    finite = np.isfinite(e_norm)
    if not finite.any():
        return float("nan")
    reached = np.flatnonzero(finite & (e_norm <= fraction * e_norm[finite][0]))
    return float(t[reached[0]]) if reached.size else float("nan")


def path_length(c: Array) -> float:
    """sum_k |c_{k+1} - c_k| of a path (n, d)."""
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())


def path_ratio(c: Array) -> float:
    """Path length over the straight-line distance from its start to its end."""
    chord = float(np.linalg.norm(c[-1] - c[0]))
    return path_length(c) / chord if chord >= MIN_CHORD_M else float("nan")


def segment_deviation(m: Array) -> float:
    """max_k of the distance of m_k (n, 2) to the segment [m_0, m_{n-1}]."""
    a, b = m[0], m[-1]
    ab = b - a
    length2 = float(ab @ ab)
    s = np.clip((m - a) @ ab / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(m))
    return float(np.linalg.norm(m - (a + s[:, None] * ab), axis=1).max())


def image_paths(points: pd.DataFrame, n_points: int) -> list[Array]:
    """Each point's pixel path (n, 2), from the /points frame."""
    return [points[of_point(PIXEL, i)].to_numpy(float) for i in range(n_points)]


def _image_deviation(log: Log) -> tuple[float, float]:
    points = log.frames.get("/points")
    if points is None:
        return float("nan"), float("nan")
    paths = image_paths(points, log.description.n_points)
    deviations = [segment_deviation(m) for m in paths]
    chords = [float(np.linalg.norm(m[-1] - m[0])) for m in paths]
    relative = [d / c if c > 0 else float("nan") for d, c in zip(deviations, chords, strict=True)]
    return max(deviations), max(relative)


def smoothed(v: Array, window: int) -> Array:
    """The moving average of the rows of ``v`` (n, d) over ``window`` rows (n - window + 1
    of them; none when the run is shorter than the window)."""
    if window < 1 or len(v) < window:
        return np.empty((0, v.shape[1]))
    c = np.cumsum(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0)
    return (c[window:] - c[:-window]) / window


def _velocity_figures(servo: pd.DataFrame) -> dict[str, float]:
    """The smooth (SMOOTH_S moving average) and mean translational velocity of a run."""
    v = servo[["vx", "vy", "vz"]].to_numpy(float)
    v = v[np.isfinite(v).all(axis=1)]
    t = servo["t"].to_numpy(float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    window = max(1, round(SMOOTH_S / dt)) if np.isfinite(dt) and dt > 0 else 1
    smooth = np.linalg.norm(smoothed(v, window), axis=1)
    nan = float("nan")
    return {
        "max_v_smooth_m_s": float(smooth.max()) if smooth.size else nan,
        "mean_v_m_s": float(np.linalg.norm(v, axis=1).mean()) if len(v) else nan,
    }


def _max_norm(df: pd.DataFrame, columns: list[str]) -> float:
    """The largest finite norm of the rows of ``columns`` (NaN without one)."""
    norms = np.linalg.norm(df[columns].to_numpy(float), axis=1)
    finite = norms[np.isfinite(norms)]
    return float(finite.max()) if finite.size else float("nan")


def analyze(log: Log) -> dict[str, Any]:
    """One row of figures for a run (NaN where the log lacks what a figure needs; the
    non-finite values of a diverged run, or of an older log's NaN tokens, make NaN figures,
    never warnings)."""
    with np.errstate(all="ignore"):
        return _analyzed(log)


def _analyzed(log: Log) -> dict[str, Any]:
    nan = float("nan")
    servo, pose = log.frames.get("/servo"), log.frames.get("/camera_pose")
    row: dict[str, Any] = {
        "experiment": log.name,
        "features": log.features,
        "camera": log.camera,
        "outcome": log.outcome,
        **{c: nan for c in list(COLUMNS)[4:]},
        "duration_s": nan,
        "path_length_m": nan,
        "image_deviation_rel": nan,
        "max_v_smooth_m_s": nan,
        "mean_v_m_s": nan,
    }
    if servo is not None and not servo.empty:
        e_norm = np.linalg.norm(servo[log.feature_columns("e")].to_numpy(float), axis=1)
        finite = e_norm[np.isfinite(e_norm)]
        row |= {
            "steps": int(servo["k"].iloc[-1]),
            "duration_s": float(servo["t"].iloc[-1]),
            "t_1pct_s": time_to_fraction(servo["t"].to_numpy(float), e_norm),
            "final_e": float(finite[-1]) if finite.size else nan,
            "max_v_m_s": _max_norm(servo, ["vx", "vy", "vz"]),
            "max_w_rad_s": _max_norm(servo, ["wx", "wy", "wz"]),
            "max_cond_Lv": float(servo["cond_Lv"].max()),  # NaN: a set without L_v
        } | _velocity_figures(servo)
    if pose is not None and not pose.empty:
        c = pose[["tx", "ty", "tz"]].to_numpy(float)
        last = pose.iloc[-1]
        row |= {
            "final_translation_mm": float(np.linalg.norm(c[-1]) * 1e3),
            "final_rotation_deg": float(np.degrees(np.linalg.norm(last[["tux", "tuy", "tuz"]]))),
            "path_length_m": path_length(c),
            "path_ratio": path_ratio(c),
        }
    row["image_deviation_px"], row["image_deviation_rel"] = _image_deviation(log)
    row |= {"truncated": log.truncated, "messages": log.messages, "log": str(log.path)}
    return row


def table(logs: Iterable[Log]) -> pd.DataFrame:
    """One row per log (``analyze``)."""
    return pd.DataFrame([analyze(log) for log in logs])


def formatted(df: pd.DataFrame, columns: dict[str, tuple[str, str]] = COLUMNS) -> pd.DataFrame:
    """``columns`` of ``table`` (the main ones by default) as strings under their headers
    ('-': none)."""
    return pd.DataFrame(
        {
            header: [fmt.format(v) if pd.notna(v) else "-" for v in df[name]]
            for name, (header, fmt) in columns.items()
        }
    )


def terminal(df: pd.DataFrame, wide: bool = False, width: int | None = None) -> str:
    """``table`` as text ``width`` characters wide (the terminal's by default): the
    ``COMPACT`` columns with a note on their units, or every column (``WIDE``); a table
    wider than that continues below, its columns in blocks."""
    width = width or shutil.get_terminal_size().columns
    if wide:
        return formatted(df, WIDE).to_string(index=False, line_width=width)
    compact = {name: (header, COLUMNS[name][1]) for name, header in COMPACT.items()}
    text = formatted(df, compact).to_string(index=False, line_width=width)
    return f"{text}\n{textwrap.fill(COMPACT_NOTE, width)}"
