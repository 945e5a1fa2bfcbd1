"""The claims' counting rules and checks on series whose answer is known, and the report's
verdicts on the terminal: "N of M claims pass", the failing ones, --strict."""

from __future__ import annotations

import shutil
import tomllib
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from synthetic import rewritten

from replicate.analysis.claims.base import Claim, Evidence, Run, check
from replicate.analysis.claims.paths import CrossesCylinder
from replicate.analysis.claims.series import (
    ExponentialDecay,
    Oscillation,
    reversals,
    sign_changes,
)
from replicate.analysis.verdicts import tally, uncounted_note
from replicate.cli import main
from replicate.config import ExperimentError
from replicate.experiments import EXPERIMENTS_DIR, parse, resolve

T = np.linspace(0.0, 10.0, 1001)


def test_sign_changes_count_only_lobes_beyond_the_hysteresis():
    assert sign_changes(np.sin(T), 0.1) == 3  # zeros at pi, 2 pi, 3 pi
    assert sign_changes(np.exp(-T), 0.01) == 0
    assert sign_changes(1e-3 * np.sin(20 * T) + np.exp(-T), 0.01) == 0  # a ripple below h
    assert sign_changes(np.exp(-T) * np.cos(2 * T), 0.0) == 6  # every zero, h = 0


def test_reversals_count_the_extrema_of_a_zigzag():
    assert reversals(np.sin(T), 0.1) == 3  # extrema at pi/2, 3 pi/2, 5 pi/2
    assert reversals(np.exp(-T), 0.01) == 0
    assert reversals(np.exp(-T) + 0.004 * np.sin(30 * T), 0.01) == 0  # wiggles below h
    assert reversals(np.array([0.0, 1.0, 0.0, 1.0, 0.0]), 0.5) == 3


def fake_run(servo: pd.DataFrame, labels: tuple[str, ...], **frames) -> Run:
    """A run whose log holds these frames (the claims read nothing else)."""
    log = SimpleNamespace(
        frames={"/servo": servo, **frames},
        description=SimpleNamespace(labels=labels),
        features="sp",
    )
    return Run(log, {})


def decaying(e0: np.ndarray, gain: float, bump: float = 0.0) -> pd.DataFrame:
    e = e0 * np.exp(-gain * T)[:, None]
    e[100] += bump
    labels = [f"e_{i}" for i in range(len(e0))]
    return pd.DataFrame({"t": T, **dict(zip(labels, e.T, strict=True)), "status": np.nan})


def test_exponential_decay_holds_for_the_exponential_and_not_for_a_bump():
    exp = resolve("A4")  # gain 1
    e0 = np.array([0.3, -0.2, 0.1])
    spec = ExponentialDecay(of="e", tolerance=0.01)
    for bump, passed in ((0.0, True), (0.02, False)):
        run = fake_run(decaying(e0, exp.control.gain, bump), ("0", "1", "2"))
        claim = check("exponential_decay", spec, Evidence(exp, {"sp": run}), "sp")
        assert claim.passed is passed, claim.measured


def test_oscillation_within_a_window():
    exp = resolve("A4")
    vx = np.exp(-T) * np.cos(3 * T)  # sign changes at t = 0.52 and 1.57 s, then small lobes
    zero = 0 * T
    columns = {"vx": vx, "vy": zero, "vz": zero, "wx": zero, "wy": zero, "wz": zero}
    servo = pd.DataFrame({"t": T, **columns, "status": np.nan})
    ev = Evidence(exp, {"sp": fake_run(servo, ())})
    for spec, passed in (
        (Oscillation(component="vx", min_lobe=0.05, within_s=2.0), True),
        (Oscillation(component="vx", min_lobe=0.05, within_s=0.4), False),  # before the first
        (Oscillation(component="vx", expected=False, min_lobe=0.05), False),
        (Oscillation(component="vy", expected=False, min_lobe=0.05), True),
        (Oscillation(component="vx", min_lobe=0.05, within_s=2.0, min_sign_changes=2), True),
        (Oscillation(component="vx", min_lobe=0.05, within_s=1.0, min_sign_changes=2), False),
        (Oscillation(component="all", min_lobe=0.05, within_s=2.0, min_sign_changes=2), True),
        (Oscillation(component="w", expected=False, min_lobe=0.05), True),  # w is all zero
    ):
        assert check("oscillation", spec, ev, "sp").passed is passed, spec


def test_crossing_the_cylinder_counts_in_the_target_frame():
    """A camera moving sideways, in c*, through the axis of A1's cylinder (radius 0.5 m,
    the desired camera on its axis): out at x = -1, in, out again at x = +1."""
    exp = resolve("A1")
    x = np.linspace(-1.0, 1.0, 201)
    pose = pd.DataFrame({"tx": x, "ty": 0 * x, "tz": 0 * x, "tux": 0 * x, "tuy": 0 * x,
                         "tuz": 0 * x})  # fmt: skip
    run = fake_run(pd.DataFrame({"t": x}), (), **{"/camera_pose": pose})
    ev = Evidence(exp, {"sp": run})
    assert check("c", CrossesCylinder(min_crossings=2), ev, "sp").passed
    assert not check("c", CrossesCylinder(min_crossings=3), ev, "sp").passed


@pytest.fixture
def a2_logs(shipped_runs, tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    for features in ("sp", "pp"):
        shutil.copy(shipped_runs("A2", features)[1], folder / f"A2-{features}.mcap")
    return folder


def report(folder, tmp_path, *options) -> int:
    out = tmp_path / "report.html"
    return main(["report", "A2", "--from-logs", str(folder), "-o", str(out), "-q", *options])


def test_report_strict_exits_1_on_a_log_that_breaks_a_claim(a2_logs, tmp_path, capsys):
    """0 while every claim passes (A2's six), 1 once one fails; without --strict a failing
    claim is a result, exit 0 (the report test of the shipped experiments)."""
    assert report(a2_logs, tmp_path, "--strict") == 0
    assert capsys.readouterr().out.splitlines()[-1] == "6 of 6 claims pass"
    log = a2_logs / "A2-sp.mcap"
    moved = tmp_path / "moved.mcap"  # the s_sp camera translates at 1 mm/s: not a rotation
    rewritten(log, moved, message=lambda topic, m: (
        m | {"v": [1e-3, *m["v"][1:]]} if topic == "/servo" else m
    ))  # fmt: skip
    shutil.move(moved, log)
    assert report(a2_logs, tmp_path, "--strict") == 1
    out = capsys.readouterr().out.splitlines()
    assert out[-2:-1] == ["5 of 6 claims pass"]
    assert out[-1].startswith("  A2 s_sp: FAIL rotation_only: max |v| = 0.001 m/s")


def test_a_claim_not_counted_is_shown_outside_the_tally():
    """counted = false: the verdict is shown, with why, but not in "N of M"; without a
    note saying why the claim cannot fail it is refused in one line."""
    claims = [
        Claim("a", "c", "m", True),
        Claim("b", "c", "m", False),
        Claim("c", "c", "m", True, "by symmetry", counted=False),
    ]
    assert tally(claims) == (1, 2)
    assert (
        uncounted_note(claims) == " (1 more shown, not counted: they cannot fail by construction)"
    )
    assert uncounted_note(claims[:2]) == ""
    assert claims[2].line().endswith("(not counted: cannot fail by construction)")
    data = tomllib.loads((EXPERIMENTS_DIR / "A4.toml").read_text())
    del data["paper"]["claims"]["pp"]["camera_path"]["note"]
    with pytest.raises(ExperimentError) as refused:
        parse(data)
    assert str(refused.value) == (
        "paper.claims.pp.camera_path: counted = false needs a note saying why the claim cannot fail"
    )


def test_a_larger_domain_bound_the_sweep_refuses_is_refused_by_the_claim_reader():
    """The claim's sweep bounds are the sweep's own keys: a rotation range of 0, which the
    sweep cannot draw, is refused while the file is read, naming the claim's key."""
    data = tomllib.loads((EXPERIMENTS_DIR / "A6.toml").read_text())
    data["paper"]["claims"]["sp"]["larger_domain"]["max_angle_deg"] = 0.0
    with pytest.raises(ExperimentError) as refused:
        parse(data)
    assert str(refused.value) == (
        "paper.claims.sp.larger_domain.max_angle_deg must be in (0, 180], got 0.0"
    )
