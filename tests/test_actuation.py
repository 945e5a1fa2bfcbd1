"""The arm's low-level controller (replicate.platforms.actuation, issue 19 item 4): the URDF's
joint velocity limits, the acceleration ramp and the first-order lag, alone and on B4."""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet
import pytest

from replicate.analysis.load import read_messages, read_metadata
from replicate.config import ExperimentError
from replicate.experiments import EXPERIMENTS_DIR, parse
from replicate.platforms import arm
from replicate.platforms.actuation import Actuation
from replicate.robots import ROBOTS
from replicate.robots.urdf import velocity_limits
from replicate.runner import run

DT = 0.04  # B4's control period (s)
# Adept's data sheet, as urdf/viper850.urdf's comment gives it; Franka's documented limits
DATA_SHEETS = {
    "viper850": np.radians([250, 250, 250, 375, 375, 600]),
    "panda": np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
}
SLACK = 0.1
"""Dynamic mode: pybullet's velocity motors reach each period's applied velocity within the
period's 20 substeps unless effort-limited; the logged acceleration may exceed the ramp's
bound by this fraction of it (a judgement stated before any run)."""


def b4(extra: str = "", max_steps: int = 750, **arm_keys) -> object:
    text = (EXPERIMENTS_DIR / "B4.toml").read_text() + "\n" + extra
    exp = parse(tomllib.loads(text), "experiments/same.toml")
    config = replace(exp.platform_config, image_every=0, **arm_keys)
    return replace(exp, stop=replace(exp.stop, max_steps=max_steps), platform_config=config)


def joints(exp, path: Path) -> dict[str, np.ndarray]:
    run(exp, "sp", path)
    messages = read_messages(path, "/joints")
    return {key: np.array([m[key] for m in messages]) for key in messages[-1] if key != "t"}


@pytest.mark.parametrize("name", sorted(DATA_SHEETS))
def test_the_velocity_limits_are_the_urdf_s_as_pybullet_reads_them(name):
    robot = ROBOTS[name]
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(robot.urdf_path), physicsClientId=client)
        info = [pybullet.getJointInfo(body, j, physicsClientId=client) for j in robot.joint_indices]
    finally:
        pybullet.disconnect(client)
    assert [i[1].decode() for i in info] == list(robot.joint_names)
    assert np.array_equal(robot.velocity_limits, [i[11] for i in info])
    assert np.allclose(robot.velocity_limits, DATA_SHEETS[name], rtol=1e-9, atol=0)


@pytest.mark.parametrize(
    ("limit", "why"),
    [('<limit lower="-1" upper="1" effort="5"/>', "no velocity"), ("", "no limit"),
     ('<limit velocity="nan"/>', "nan"), ('<limit velocity="-2"/>', "negative")],
)  # fmt: skip
def test_a_joint_without_a_positive_velocity_limit_is_refused(tmp_path, limit, why):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><link name="b"/><joint name="j1" type="revolute">'
        f'<parent link="a"/><child link="b"/>{limit}</joint></robot>'
    )
    refusal = r"joint 'j1': (a revolute joint needs a <limit>|<limit velocity>|velocity=)"
    with pytest.raises(ExperimentError, match=refusal):
        velocity_limits(urdf, ("j1",))
    with pytest.raises(ExperimentError, match="no joint 'j2'"):
        velocity_limits(urdf, ("j2",))


def test_a_command_beyond_the_limits_is_scaled_down_whole():
    limits = np.array([1.0, 2.0, 4.0])
    clip = Actuation(limits, None, None, DT, 3)
    within = np.array([0.5, -1.9, 3.0])
    assert clip(within) is within  # the very command: nothing recomputed
    dq = clip(np.array([3.0, -2.0, 1.0]))  # joint 1 at 3 times its limit
    assert np.allclose(dq, [1.0, -2.0 / 3.0, 1.0 / 3.0], rtol=0, atol=1e-15)


def test_the_ramp_moves_each_joint_by_at_most_a_dt():
    ramp = Actuation(None, 10.0, None, DT, 2)
    applied = np.array([ramp(np.array([1.0, -0.1])) for _ in range(4)])
    step = 10.0 * DT  # 0.4 rad/s a period
    assert np.allclose(applied[:, 0], [step, 2 * step, 1.0, 1.0], rtol=0, atol=1e-15)
    assert np.allclose(applied[:, 1], -0.1, rtol=0, atol=1e-15)  # within one step: at once


def test_the_lag_follows_its_closed_form_step_response():
    tau, k = 0.05, np.arange(1, 41)
    lag = Actuation(None, None, tau, DT, 1)
    applied = np.array([lag(np.array([0.7]))[0] for _ in k])
    assert np.allclose(applied, 0.7 * (1 - np.exp(-k * DT / tau)), rtol=0, atol=1e-15)


def test_with_its_defaults_the_arm_writes_today_s_bytes(tmp_path, monkeypatch):
    """The default controller against the one the arm had before it (the command applied as
    it is), on a short B4."""
    exp = b4(max_steps=10)
    run(exp, "sp", tmp_path / "default.mcap")
    identity = lambda config, limits, dt: Actuation(None, None, None, dt, len(limits))  # noqa: E731
    monkeypatch.setattr(arm, "actuation_for", identity)
    run(exp, "sp", tmp_path / "today.mcap")
    assert (tmp_path / "default.mcap").read_bytes() == (tmp_path / "today.mcap").read_bytes()
    logged = read_metadata(tmp_path / "default.mcap")["experiment"]["platform_config"]
    actuation = {"joint_velocity_limits", "max_joint_acceleration", "velocity_time_constant_s"}
    assert "mode" in logged and not actuation & set(logged)


def test_b4_stays_below_the_velocity_limits(tmp_path):
    plain = joints(b4(max_steps=20), tmp_path / "plain.mcap")
    limited = joints(b4(max_steps=20, joint_velocity_limits=True), tmp_path / "limited.mcap")
    assert np.array_equal(limited.pop("dq_applied")[1:], plain["dq_commanded"][1:])
    assert all(np.array_equal(plain[key], limited[key]) for key in plain)


def test_velocity_limits_hold_a_command_far_beyond_them(tmp_path):
    exp = b4(max_steps=6, mode="kinematic", joint_velocity_limits=True)
    exp = replace(exp, control=replace(exp.control, gain=40.0))  # 3 times the limits
    j = joints(exp, tmp_path / "fast.mcap")
    limits = ROBOTS["viper850"].velocity_limits
    sent, measured = j["dq_commanded"][1:], j["dq_measured"][1:]  # message k + 1: period k
    assert (np.abs(sent) / limits).max() > 2.0
    assert (np.abs(measured) / limits).max() <= 1 + 1e-12
    assert np.isclose((np.abs(measured) / limits).max(), 1.0, rtol=1e-12, atol=0)
    cosine = np.sum(sent * measured, 1) / np.linalg.norm(sent, axis=1) ** 2
    assert np.allclose(measured, cosine[:, None] * sent, rtol=0, atol=1e-12)  # one direction


@pytest.mark.parametrize(("mode", "slack"), [("kinematic", 1e-9), ("dynamic", SLACK)])
def test_the_acceleration_limit_bounds_every_logged_joint_acceleration(tmp_path, mode, slack):
    A = 5.0  # rad/s^2: B4's first command is 14 rad/s^2 (0.55 rad/s in one period)
    j = joints(b4(max_steps=40, mode=mode, max_joint_acceleration=A), tmp_path / "a.mcap")
    acceleration = np.abs(np.diff(j["dq_measured"], axis=0)) / DT
    assert acceleration.max() <= A * (1 + slack)
    assert acceleration.max() >= A * (1 - slack)  # the ramp acts
    applied = np.abs(np.diff(j["dq_applied"], axis=0)) / DT
    assert applied.max() <= A * (1 + 1e-9)


def test_the_logged_lag_follows_the_commands_it_was_sent(tmp_path):
    tau = 0.05
    exp = b4(max_steps=30, mode="kinematic", velocity_time_constant_s=tau)
    j = joints(exp, tmp_path / "lag.mcap")
    sent, applied = j["dq_commanded"], j["dq_applied"]  # both of period k in message k + 1
    a = np.exp(-DT / tau)
    predicted = a * applied[:-1] + (1 - a) * sent[1:]
    assert np.allclose(applied[1:], predicted, rtol=0, atol=1e-12)
    assert np.array_equal(j["dq_measured"], applied)  # kinematic: applied exactly
    assert np.abs(applied - sent).max() > 1e-3  # the lag shows


@pytest.mark.slow
def test_b4_converges_through_a_realistic_controller(tmp_path):
    """An industrial arm's ramp (10 rad/s^2) and its drives' lag (tau = 50 ms) on the
    dynamic B4: the bounds are today's B4 convergence bounds, stated before the run."""
    exp = b4(max_joint_acceleration=10.0, velocity_time_constant_s=0.05)
    summary = run(exp, "sp", tmp_path / "real.mcap")
    assert summary.status == "converged", summary.reason
    assert summary.final_translation_m < 1e-3
    assert summary.final_rotation_deg < 0.1
