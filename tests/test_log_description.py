"""Logs that describe themselves (``replicate.log.RunDescription``): the analysis sizes every
table from the metadata, so a 9-feature log and a 7-joint log with four points load,
analyse and plot with no special case; an older log, without the description, loads as
before, with what it lacks derived from the log."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from synthetic import CAMERA, DESCRIPTION_KEYS, older, perspective, synthetic_log, unit_vectors

from replicate.analysis import analyze, load_log, plots, table
from replicate.analysis.load import read_messages
from replicate.cli import main
from replicate.log import RunDescription

US = RunDescription(
    features="us",
    labels=tuple(f"ps{i}{a}" for i in range(3) for a in "xyz"),
    n_points=3,
    joint_names=(),
    camera=CAMERA,
)
PANDA = RunDescription(
    features="pp",
    labels=tuple(f"{a}{i}" for i in range(4) for a in "xy"),
    n_points=4,
    joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
    camera=CAMERA,
)


@pytest.fixture
def nine_features(tmp_path) -> Path:
    """Nine features (the unit vectors), three points, no arm, no L_v block."""
    return synthetic_log(tmp_path / "S-us.mcap", US, unit_vectors)


@pytest.fixture
def seven_joints(tmp_path) -> Path:
    """Four points (eight features), seven joints, cond(L_v), converged 0.3 m away."""
    return synthetic_log(tmp_path / "S-pp.mcap", PANDA, perspective, (0.3, 0, 0), cond_Lv=True)


def test_a_nine_feature_log_is_sized_by_its_description(nine_features):
    log = load_log(nine_features)
    assert log.description == US and log.features == "us" and log.camera == "perspective"
    servo, points = log.frames["/servo"], log.frames["/points"]
    raw = read_messages(nine_features, "/servo")
    for field in ("s", "s_star", "e"):
        columns = log.feature_columns(field)
        assert columns == [f"{field}_ps{i}{a}" for i in range(3) for a in "xyz"]
        assert np.array_equal(servo[columns], [m[field] for m in raw])
    assert [c for c in points.columns if c.startswith("held")] == ["held0", "held1", "held2"]
    assert "/joints" not in log.frames
    row = analyze(log)
    assert row["outcome"] == "converged" and row["steps"] == 11
    assert row["final_e"] == pytest.approx(np.linalg.norm(raw[-1]["e"]), abs=1e-15)
    assert np.isnan(row["max_cond_Lv"])


def test_a_seven_joint_log_with_four_points_is_sized_by_its_description(seven_joints):
    log = load_log(seven_joints)
    assert log.description == PANDA
    joints, pose, points = (log.frames[t] for t in ("/joints", "/camera_pose", "/points"))
    raw = read_messages(seven_joints, "/joints")
    for field, key in (("q", "q"), ("dq_cmd", "dq_commanded"), ("dq", "dq_measured")):
        columns = [f"{field}_panda_joint{i}" for i in range(1, 8)]
        assert np.array_equal(joints[columns], [m[key] for m in raw])
    assert {"X3", "Y3", "Z3"} <= set(pose.columns) and {"u3", "v3", "ps3z", "held3"} <= set(
        points.columns
    )
    assert log.feature_columns("e") == [f"e_{a}{i}" for i in range(4) for a in "xy"]
    row = analyze(log)
    # converged in the image 0.3 m away: another global minimum, although the log says
    # converged
    assert raw and read_messages(seven_joints, "/servo")[-1]["status"] == "converged"
    assert row["outcome"] == log.frames["/servo"]["status"].iloc[-1] == "other_minimum"
    assert row["final_translation_mm"] == pytest.approx(300.0)
    assert row["max_cond_Lv"] == pytest.approx(3.1)
    assert row["image_deviation_px"] > 0  # four points' paths, the fourth included


def test_they_plot_every_figure_they_have(nine_features, seven_joints, tmp_path):
    out = tmp_path / "figures"
    assert main(["plot", str(nine_features), str(seven_joints), "--out", str(out)]) == 0
    single = {"image", "errors", "velocities", "trajectory"}
    expected = {f"S-us-{kind}.png" for kind in single} | {f"S-pp-{k}.png" for k in single}
    expected |= {"S-pp-cond.png", "S-comparison.png"}  # no L_v block: no cond figure
    assert {p.name for p in out.iterdir()} == expected
    us, pp = load_log(nine_features), load_log(seven_joints)
    errors = plots.figure("errors", us).axes[0]
    assert [t.get_text() for t in errors.get_legend().get_texts()] == list(US.labels)
    image = plots.figure("image", pp).axes[0]
    assert len([line for line in image.get_lines() if line.get_label().startswith("point")]) == 4
    with pytest.raises(plots.LogError, match="no cond figure"):
        plots.figure("cond", us)
    # side by side: the cond row only in the column of the run that has it
    assert len(plots.comparison([us, pp]).axes) == 2 * 5 + 1
    assert len(plots.comparison([us]).axes) == 5


def test_an_older_log_without_the_description_derives_it(nine_features, seven_joints, tmp_path):
    """Written with the mcap Writer, its metadata without the new keys: the set recognised
    from s (s_pp) with its labels, or unknown with its features numbered; the points and
    the joints as logged, these numbered; the camera the experiment's; another global
    minimum read from a log that says converged."""
    pp = load_log(older(seven_joints, tmp_path / "old-pp.mcap"))
    numbered = tuple(f"joint{i}" for i in range(1, 8))
    assert pp.description == replace(PANDA, joint_names=numbered)
    assert analyze(pp)["outcome"] == "other_minimum"
    assert list(pp.frames["/joints"].columns[2:4]) == ["q_joint1", "q_joint2"]
    us = load_log(older(nine_features, tmp_path / "old-us.mcap"))
    assert us.description == replace(
        US, features="unknown", labels=tuple(str(i) for i in range(1, 10))
    )
    assert us.feature_columns("e")[:2] == ["e_1", "e_2"]
    assert analyze(us)["final_e"] == analyze(load_log(nine_features))["final_e"]
    assert main(["plot", str(us.path), "--out", str(tmp_path / "figures")]) == 0


@pytest.mark.parametrize(("name", "features"), [("A2", "sp"), ("A2", "pp"), ("B5", "sp")])
def test_a_shipped_log_reads_the_same_without_its_description(shipped_runs, tmp_path, name,
                                                             features):  # fmt: skip
    """An older log (no features, labels, n_points, joint_names, camera; converged for
    another global minimum) gives the same description and the same tables."""
    _, log = shipped_runs(name, features)
    new, old = load_log(log), load_log(older(log, tmp_path / "old.mcap"))
    assert "labels" not in old.metadata and old.description == new.description
    assert old.frames.keys() == new.frames.keys()
    for topic in new.frames:
        pd.testing.assert_frame_equal(old.frames[topic], new.frames[topic], check_like=True)
    pd.testing.assert_frame_equal(
        table([old]).drop(columns="log"), table([new]).drop(columns="log")
    )
    # the features key alone, as the logs before the labels had it
    kept = load_log(older(log, tmp_path / "kept.mcap", drop=DESCRIPTION_KEYS[1:]))
    assert kept.description == new.description
