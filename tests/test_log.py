"""The MCAP log read back with the mcap library: every /servo message's s and e recomputed
from the truth logged on /camera_pose."""

import numpy as np
import pytest
from conftest import unit
from mcap.reader import make_reader

from replicate import __version__
from replicate.analysis.load import read_messages, read_metadata
from replicate.features import make_feature_set
from replicate.geometry import pose, transform_points


@pytest.mark.parametrize(("name", "features"), [("A5", "sp"), ("A5", "pp"), ("A3", "sp")])
def test_s_and_e_recomputed_from_the_logged_pose(shipped_runs, name, features):
    summary, log = shipped_runs(name, features)
    servo, poses = read_messages(log, "/servo"), read_messages(log, "/camera_pose")
    assert len(servo) == len(poses) == summary.steps + 1
    first = poses[0]
    cdMc = pose(first["translation"], first["theta_u"])
    P_star = transform_points(cdMc, np.array(first["points"]))  # the points seen from c*
    fs = make_feature_set(features, unit(P_star), (0, 1))
    for m, p in zip(servo, poses, strict=True):
        assert m["k"] == p["k"] and m["t"] == p["t"]
        s = fs.value(unit(np.array(p["points"])))
        assert np.allclose(m["s"], s, rtol=0, atol=1e-9)
        assert np.allclose(m["e"], s - fs.s_star, rtol=0, atol=1e-9)
        assert np.allclose(m["s_star"], fs.s_star, atol=1e-9)


def test_log_layout_and_metadata(shipped_runs):
    summary, log = shipped_runs("A2", "pp")
    with log.open("rb") as f:
        reader = make_reader(f)
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        schemas = reader.get_summary().schemas
    assert {"/servo", "/camera_pose"} <= set(channels)
    for c in channels.values():
        assert c.message_encoding == "json"
        assert schemas[c.schema_id].encoding == "jsonschema"
    meta = read_metadata(log)
    assert meta["version"] == __version__
    assert meta["experiment"]["name"] == "A2"
    assert meta["experiment"]["control"]["gain"] == 1.0
    servo = read_messages(log, "/servo")
    assert [m["status"] for m in servo[:-1]] == [None] * (len(servo) - 1)
    assert servo[-1]["status"] == summary.status == "other_minimum"
    assert servo[-1]["cond_Lv"] is None and servo[0]["t"] == 0.0


def test_log_times_are_simulated_time_in_ns(shipped_runs):
    _, log = shipped_runs("A4", "sp")
    with log.open("rb") as f:
        stamps = [m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/servo"])]
    assert stamps[:3] == [0, 10_000_000, 20_000_000]


def test_logs_are_strict_json_with_non_finite_numbers_as_null():
    import json

    from replicate.log import encode

    data = encode({"a": float("nan"), "b": [1.0, float("inf"), {"c": -float("inf")}], "d": 2.5})
    assert json.loads(data) == {"a": None, "b": [1.0, None, {"c": None}], "d": 2.5}
    json.loads(data, parse_constant=lambda token: pytest.fail(f"{token} in the log"))
