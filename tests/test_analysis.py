"""The analysis of logs: its figures against the same quantities recomputed here with plain
numpy from ``read_messages``, logs cut short (by bytes and by killing the process), and
bad files answered with one line and exit code 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import assert_usage_error, replicate
from mcap.writer import Writer

from replicate.analysis import analyze, load_log
from replicate.analysis.load import read_messages, read_metadata
from replicate.analysis.metrics import WIDE
from replicate.analysis.plots import figure
from replicate.cli import main
from replicate.errors import UsageError
from replicate.log import partial
from replicate.status import Status, final_status


def recomputed(log: Path) -> dict[str, float]:
    """The figures of a run from its raw messages, independently of replicate.analysis."""
    servo = read_messages(log, "/servo")
    poses = read_messages(log, "/camera_pose")
    pixels = np.array([m["pixels"] for m in read_messages(log, "/points")])  # (n, 3, 2)
    t = np.array([m["t"] for m in servo])
    e = np.array([np.linalg.norm(m["e"]) for m in servo])
    first = int(np.argmax(e <= 0.01 * e[0]))
    assert e[first] <= 0.01 * e[0]
    c = np.array([p["translation"] for p in poses])
    chord = np.linalg.norm(c[-1] - c[0])
    deviation = 0.0
    for i in range(3):
        a, b = pixels[0, i], pixels[-1, i]
        for m in pixels[:, i]:
            # distance to the segment [a, b]: to the line inside it, to an end outside it
            along = np.dot(m - a, b - a) / np.dot(b - a, b - a)
            if 0 <= along <= 1:
                ab, am = b - a, m - a
                d = abs(ab[0] * am[1] - ab[1] * am[0]) / np.linalg.norm(ab)
            else:
                d = min(np.linalg.norm(m - a), np.linalg.norm(m - b))
            deviation = max(deviation, d)
    v = np.array([m["v"] for m in servo])
    conds = [m["cond_Lv"] for m in servo if m["cond_Lv"] is not None]
    return {
        "steps": servo[-1]["k"],
        "t_1pct_s": t[first],
        "final_e": e[-1],
        "final_translation_mm": 1e3 * np.linalg.norm(poses[-1]["translation"]),
        "final_rotation_deg": np.degrees(np.linalg.norm(poses[-1]["theta_u"])),
        "max_v_m_s": np.linalg.norm(v[:, :3], axis=1).max(),
        "max_w_rad_s": np.linalg.norm(v[:, 3:], axis=1).max(),
        "max_cond_Lv": max(conds) if conds else np.nan,
        "path_ratio": np.sum(np.linalg.norm(np.diff(c, axis=0), axis=1)) / chord,
        "image_deviation_px": deviation,
    }


@pytest.mark.parametrize(("name", "features"), [("A5", "sp"), ("A5", "pp"), ("A4", "sp")])
def test_analysis_agrees_with_the_log_recomputed(shipped_runs, name, features):
    summary, log = shipped_runs(name, features)
    row = analyze(load_log(log))
    expected = recomputed(log)
    assert row["outcome"] == summary.status == "converged"
    assert row["experiment"] == name and row["features"] == features
    assert row["camera"] == "perspective" and not row["truncated"]
    for key, value in expected.items():
        assert row[key] == pytest.approx(value, rel=1e-9, abs=1e-12, nan_ok=True), key
    # and the run's own end-of-run summary
    assert row["steps"] == summary.steps
    assert row["final_e"] == pytest.approx(summary.final_error, rel=1e-12)
    assert row["final_translation_mm"] == pytest.approx(1e3 * summary.final_translation_m)
    assert row["max_v_m_s"] == pytest.approx(summary.max_v)


@pytest.mark.parametrize(("name", "features"), [("A2", "sp"), ("A2", "pp"), ("B5", "sp")])
def test_the_metadata_describes_the_run(shipped_runs, name, features):
    """Feature set, labels, points, joints and camera, as the log's tables are sized (an
    older log without them: tests/test_log_description.py)."""
    _, log = shipped_runs(name, features)
    loaded, meta = load_log(log), read_metadata(log)
    assert meta["features"] == loaded.features == features
    d = loaded.description
    assert list(d.labels) == json.loads(meta["labels"]) and len(d.labels) == 6
    assert d.n_points == int(meta["n_points"]) == len(loaded.experiment["points"]) == 3
    assert list(d.joint_names) == json.loads(meta["joint_names"])
    assert len(d.joint_names) == (6 if name.startswith("B") else 0)
    assert d.camera == {"model": loaded.camera, **loaded.experiment["camera"]}
    assert loaded.feature_columns("s") == [f"s_{label}" for label in d.labels]


@pytest.mark.parametrize(
    ("features", "title"), [("sp", "A2 s_sp: converged"), ("pp", "A2 s_pp: other_minimum")]
)
def test_figure_titles_say_how_the_run_ended(shipped_runs, features, title):
    summary, log = shipped_runs("A2", features)
    fig = figure("errors", load_log(log))
    assert fig.get_suptitle() == title
    status = final_status(summary.status, summary.final_translation_m, summary.final_rotation_deg)
    assert title.endswith(status)


def test_frames_hold_every_field_under_a_flat_name(shipped_runs):
    _, log = shipped_runs("A2", "pp")
    loaded = load_log(log)
    servo, pose, points = (loaded.frames[t] for t in ("/servo", "/camera_pose", "/points"))
    raw = read_messages(log, "/servo")
    assert loaded.messages == 3 * len(raw) and loaded.metadata["experiment"]["name"] == "A2"
    e = ["e_x0", "e_y0", "e_x1", "e_y1", "e_x2", "e_y2"]
    assert loaded.feature_columns("e") == e
    assert np.array_equal(servo[e], [m["e"] for m in raw])
    assert np.array_equal(servo[["vx", "vy", "vz", "wx", "wy", "wz"]], [m["v"] for m in raw])
    assert servo["cond_Lv"].isna().all() and servo["status"].iloc[-1] == "other_minimum"
    assert servo["status"].iloc[:-1].isna().all()
    raw_pose = read_messages(log, "/camera_pose")[-1]
    assert list(pose.iloc[-1][["tx", "ty", "tz"]]) == raw_pose["translation"]
    assert pose.iloc[-1]["Z2"] == raw_pose["points"][2][2]
    raw_points = read_messages(log, "/points")[7]
    assert points.iloc[7][["u1", "v1"]].tolist() == raw_points["pixels"][1]
    assert points.iloc[7]["ps2z"] == raw_points["p_s"][2][2]


def test_robot_frames_and_feature_set(shipped_runs):
    _, log = shipped_runs("B5", "sp")
    loaded = load_log(log)
    assert loaded.camera == "unified" and loaded.features == "sp"
    joints, tf = loaded.frames["/joints"], loaded.frames["/tf"]
    raw = read_messages(log, "/joints")
    q = [f"q_joint{i}" for i in range(1, 7)]
    assert [f"q_{name}" for name in loaded.description.joint_names] == q
    assert np.array_equal(joints[q], [m["q"] for m in raw])
    assert np.array_equal(joints[[f"dq_cmd_joint{i}" for i in range(1, 7)]],
                          [m["dq_commanded"] for m in raw])  # fmt: skip
    assert {"camera_tx", "camera_qw", "target_tz", "desired_camera_qx"} <= set(tf.columns)
    assert len(loaded.frames["/image"]) == len(loaded.frames["/camera_calibration"])
    fx = loaded.frames["/camera_calibration"]["fx"]  # kannala_brandt's: fu / (1 + xi_m)
    assert np.allclose(fx, 722.91 / (1 + 1.71))


def test_a_log_cut_at_any_byte_loads_and_says_what_it_recovered(shipped_runs, tmp_path, capsys):
    _, log = shipped_runs("A4", "sp")
    data = log.read_bytes()
    full = load_log(log).messages
    recovered = []
    for offset in (8, 100, 3000, len(data) // 4, len(data) // 2, len(data) - 40, len(data) - 1):
        cut = tmp_path / f"cut-{offset}.mcap"
        cut.write_bytes(data[:offset])
        loaded = load_log(cut)
        assert loaded.truncated
        assert sum(len(df) for df in loaded.frames.values()) == loaded.messages
        row = analyze(loaded)
        assert row["outcome"] == "truncated" and row["messages"] == loaded.messages
        recovered.append(loaded.messages)
        assert main(["analyze", str(cut)]) == 0
        assert "truncated" in capsys.readouterr().out
    assert recovered == sorted(recovered) and 0 < recovered[3] < full
    assert recovered[-2] == recovered[-1] == full  # only the summary was lost


def test_a_cut_log_plots_what_it_recovered(shipped_runs, tmp_path, capsys):
    _, log = shipped_runs("A4", "pp")
    data = log.read_bytes()
    half, early = tmp_path / "half.mcap", tmp_path / "early.mcap"
    half.write_bytes(data[: len(data) // 2])
    early.write_bytes(data[:3000])  # the metadata, no message
    assert main(["plot", str(half), "--out", str(tmp_path / "figures")]) == 0
    assert len(list((tmp_path / "figures").glob("half-*.png"))) == 4  # s_pp: no cond(L_v)
    assert main(["plot", str(early), "--out", str(tmp_path / "figures")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nothing to plot" in err


def test_a_killed_run_leaves_a_log_that_loads(tmp_path):
    """B1 writes a chunk every few steps; killed in mid-run, its log (still at
    ``killed.mcap.partial``) has no footer."""
    log = tmp_path / "killed.mcap"
    writing = partial(log)
    proc = subprocess.Popen(
        [sys.executable, "-m", "replicate.cli", "run", "1", "--quiet", "--out", str(log)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if writing.exists() and writing.stat().st_size > 200_000:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    loaded = load_log(writing)
    row = analyze(loaded)
    assert loaded.truncated and loaded.messages > 0 and row["outcome"] == "truncated"
    assert row["experiment"] == "B1" and row["steps"] > 0


@pytest.mark.parametrize("kind", ["missing", "text", "folder", "mcap without metadata", "empty"])
def test_analyze_a_bad_file_is_one_line_and_exit_2(tmp_path, kind):
    path = tmp_path / "bad.mcap"
    if kind == "text":
        path.write_text("not a log\n")
    elif kind == "folder":
        path.mkdir()
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "mcap without metadata":
        with path.open("wb") as f:
            writer = Writer(f)
            writer.start()
            writer.finish()
    result = replicate("analyze", str(path))
    assert_usage_error(result, str(path))
    if kind != "missing":
        with pytest.raises(UsageError):
            load_log(path)


def test_analyze_writes_csv_parquet_and_json(shipped_runs, tmp_path):
    logs = [str(shipped_runs("A1", f)[1]) for f in ("sp", "pp")]
    out = {kind: tmp_path / "out" / f"table.{kind}" for kind in ("csv", "parquet", "json")}
    result = replicate("analyze", *logs, *(f"--{k}={p}" for k, p in out.items()))
    assert result.returncode == 0, result.stderr
    csv, parquet = pd.read_csv(out["csv"]), pd.read_parquet(out["parquet"])
    records = json.loads(out["json"].read_text())
    assert list(csv["features"]) == list(parquet["features"]) == ["sp", "pp"]
    assert [r["experiment"] for r in records] == ["A1", "A1"]
    assert parquet["max_v_m_s"].iloc[0] < 1e-9 < parquet["max_v_m_s"].iloc[1]
    table = replicate("analyze", *logs)
    assert table.returncode == 0 and table.stdout.splitlines()[3].startswith("|e| end:")


def test_another_global_minimum_reads_other_minimum_in_every_table(shipped_runs, tmp_path):
    """A2 and A6 with s_pp converge in the image far from the desired pose: their outcome is
    other_minimum on the terminal and in CSV, JSON and Parquet (replicate.status)."""
    runs = [("A2", "sp"), ("A2", "pp"), ("A6", "pp")]
    logs = [str(shipped_runs(name, features)[1]) for name, features in runs]
    out = {kind: tmp_path / f"table.{kind}" for kind in ("csv", "parquet", "json")}
    result = replicate("analyze", *logs, *(f"--{k}={p}" for k, p in out.items()))
    assert result.returncode == 0, result.stderr
    expected = [Status.CONVERGED, Status.OTHER_MINIMUM, Status.OTHER_MINIMUM]
    assert list(pd.read_csv(out["csv"])["outcome"]) == expected
    assert list(pd.read_parquet(out["parquet"])["outcome"]) == expected
    assert [r["outcome"] for r in json.loads(out["json"].read_text())] == expected
    lines = replicate("analyze", *logs).stdout.splitlines()[1:4]
    assert [line.split()[2] for line in lines] == expected


def test_analyze_fits_the_terminal_and_shows_every_column_with_wide(
    shipped_runs, monkeypatch, capsys
):
    """The default: the main columns in 80 characters, their units in a note below; --wide:
    every column of the table, in blocks as wide as the terminal (CSV has them all)."""
    logs = [str(shipped_runs(name, features)[1]) for name, features in [("A2", "pp"), ("A6", "sp")]]
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["analyze", *logs]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["exp", "set", "outcome", "steps", "|e|", "end", "err", "mm",
                                "err", "deg", "max", "|v|", "max", "|w|", "cond"]  # fmt: skip
    assert lines[1].split()[:3] == ["A2", "pp", "other_minimum"]
    assert "--wide" in " ".join(lines[3:]) and all(len(line) <= 80 for line in lines)
    monkeypatch.setenv("COLUMNS", "400")
    assert main(["analyze", *logs, "--wide"]) == 0
    header, *rows = capsys.readouterr().out.splitlines()
    for name, (title, _) in WIDE.items():
        assert title in header, name
    assert len(rows) == 2 and rows[1].split()[-1] == logs[1]
    assert set(WIDE) == set(analyze(load_log(logs[0])))
