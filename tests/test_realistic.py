"""The variant ``realistic``: the shipped error budget (experiments/budgets/calibrated.toml)
applied to a robot experiment, field by field against the file's numbers read here on their
own; a bad budget refused in one line, exit 2; the report counting the claims measured on
it (slow: B1's three robot runs); the cause of B1's translation there, by geometry alone."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from helpers import assert_usage_error, replicate

from replicate import budget
from replicate.budget import BUDGETS_DIR, Budget, load_budget
from replicate.config import ExperimentError
from replicate.experiments import resolve
from replicate.geometry import inverse, pose, transform_points
from replicate.variants import VARIANTS

SHIPPED = tomllib.loads((BUDGETS_DIR / "calibrated.toml").read_text())
ARM = ("command_delay_steps", "joint_velocity_limits", "max_joint_acceleration")


def untouched(exp) -> dict:
    """An experiment's parameters as its log states them, but what the budget sets."""
    plain = json.loads(exp.to_json())
    for key in ("camera", "believed_camera", "sensing"):
        plain.pop(key, None)
    for key in (*ARM, "velocity_time_constant_s", "image_every"):
        plain["platform_config"].pop(key, None)
    return plain


@pytest.mark.parametrize("name", ["B1", "B5"])
def test_the_variant_applies_exactly_the_budget(name):
    exp = resolve(name)
    varied = VARIANTS["realistic"](exp)
    camera, errors = exp.camera, SHIPPED["camera"]
    angle = math.radians(errors["principal_point_direction_deg"])
    believed = varied.believed_camera
    assert believed.fu == pytest.approx(camera.fu * (1 + errors["focal_error"]), rel=1e-15)
    assert believed.fv == pytest.approx(camera.fv * (1 + errors["focal_error"]), rel=1e-15)
    assert believed.u0 - camera.u0 == pytest.approx(errors["principal_point_px"] * math.cos(angle))
    assert believed.v0 - camera.v0 == pytest.approx(errors["principal_point_px"] * math.sin(angle))
    if name == "B1":  # perspective: the true lens has k1, the believed one none
        assert varied.camera == replace(camera, k1=errors["k1"]) and believed.k1 == 0.0
    else:  # unified: no k1 to err on
        assert varied.camera == camera and believed.xi_m == camera.xi_m
    assert varied.sensing.latency_steps == SHIPPED["sensing"]["latency_steps"]
    config = varied.platform_config
    assert {key: getattr(config, key) for key in ARM} == {key: SHIPPED["arm"][key] for key in ARM}
    assert config.velocity_time_constant_s is None and "velocity_time_constant_s" not in SHIPPED
    assert config.image_every == 0 and exp.platform_config.image_every == 1
    assert untouched(varied) == untouched(exp)  # the task, the hand-eye error, the rest


def test_the_variant_needs_a_robot_experiment():
    with pytest.raises(ExperimentError, match=r"A1: the realistic variant .* needs a robot"):
        VARIANTS["realistic"](resolve("A1"))


def test_the_budget_composes_with_a_believed_camera_of_the_file():
    """The budget's errors are the belief's against the truth: on top of a file's own
    [camera.believed], its k1 on top of the true lens's."""
    exp = resolve("B1")
    lens = replace(exp.camera, k1=0.01)
    own = replace(exp.camera, fu=590.0)
    varied = VARIANTS["realistic"](replace(exp, camera=lens, believed_camera=own))
    assert varied.camera.k1 == pytest.approx(0.01 + SHIPPED["camera"]["k1"], rel=1e-15)
    assert varied.believed_camera.fu == pytest.approx(590.0 * 1.02, rel=1e-15)
    assert varied.believed_camera.k1 == 0.0


BAD = {
    "a focal error of 90 %": ("focal_error = 0.02", "focal_error = 0.9",
                              "camera.focal_error must be in [-0.5, 0.5], got 0.9"),
    "an infinite principal point offset": ("principal_point_px = 5.0", "principal_point_px = inf",
                                           "camera.principal_point_px: expected a finite number"),
    "a negative latency": ("latency_steps = 1", "latency_steps = -1",
                           "sensing.latency_steps must be an integer in [0, 1000], got -1"),
    "a zero acceleration": ("max_joint_acceleration = 7.5", "max_joint_acceleration = 0.0",
                            "arm.max_joint_acceleration must be in (0, 10000]"),
    "a lens that folds the image": ("k1 = -0.05", "k1 = -1.0", "folds the image over itself"),
    "an unknown key": ("k1 = -0.05", "k1 = -0.05\nk2 = 0.1", "camera: unknown key 'k2'"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_budget_is_one_line_and_exit_2(tmp_path, case):
    """The shipped budget with one bad key, read where B1 is read (its claims measured on
    the variant): one line naming the file or the variant and the key, exit 2."""
    old, new, message = BAD[case]
    text = (BUDGETS_DIR / "calibrated.toml").read_text()
    assert text.count(f"\n{old}\n") == 1
    (tmp_path / "calibrated.toml").write_text(text.replace(f"\n{old}\n", f"\n{new}\n"))
    run = f"import replicate.budget as b, pathlib; b.BUDGETS_DIR = pathlib.Path({str(tmp_path)!r})"
    result = replicate_with(run, "run", "1", "-q", "-o", str(tmp_path / "logs/"))
    assert_usage_error(result, message)
    assert not (tmp_path / "logs").exists()


def replicate_with(setup: str, *args: str):
    """``replicate ARGS`` in a fresh interpreter after ``setup``, output captured."""
    code = f"{setup}; from replicate.cli import main; raise SystemExit(main({list(args)!r}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def test_load_budget_names_the_file(tmp_path):
    (tmp_path / "b.toml").write_text("[camera]\nfocal_error = true\n")
    with pytest.raises(ExperimentError, match=rf"budget file {tmp_path / 'b.toml'}: camera"):
        load_budget(str(tmp_path / "b.toml"))
    assert budget.REALISTIC == "calibrated"


@pytest.mark.slow
def test_the_report_counts_the_claims_on_the_realistic_cell(tmp_path):
    """``replicate report 1``: B1, its exact_eMc and its realistic run; the count includes
    the claims measured on the realistic run, and says how many of them pass."""
    out = tmp_path / "r.html"
    result = replicate("report", "1", "--log-dir", str(tmp_path), "-o", str(out), "-q")
    assert result.returncode == 0, result.stderr
    wrote, line, *failing = result.stdout.strip().splitlines()
    assert wrote == f"wrote {out}"
    exp = resolve("B1")
    claims = exp.paper.claims["sp"]
    on = [name for name, spec in claims.items() if spec.measured_on == "realistic"]
    assert len(on) == 2 and len(claims) == 5
    passed = 5 - len(failing)
    mine = 2 - sum("_realistic:" in f for f in failing)
    assert line == f"{passed} of 5 claims pass; on the realistic variant: {mine} of 2"
    assert (tmp_path / "B1-sp-realistic.mcap").is_file()
    assert "in the realistic run" in out.read_text()


def distances_along_b1(errors: dict) -> np.ndarray:
    """The range of s_sp's three distances over B1's rotation (the geodesic from c to c*,
    101 poses), the points projected by the true camera and lifted by the believed one of a
    budget with ``errors`` alone: no rendering, no control."""
    exp = resolve("B1")
    true, believed = Budget(**errors).cameras(exp.camera, exp.camera)
    believed = believed or true
    d = []
    for s in np.linspace(0.0, 1.0, 101):
        cMo = inverse(pose(np.zeros(3), s * exp.cdMc.theta_u)) @ exp.cdMo.M
        p = believed.lift(true.project(transform_points(cMo, exp.points)))
        d.append(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1))
    return np.ptp(np.array(d), axis=0)


def test_through_a_wrong_camera_model_the_distances_vary_under_rotation():
    """The cause the paired runs found for B1's translation on the realistic cell (its
    note): lifted through the true model the distances are rotation invariant; through
    each camera error of the budget they vary, most for k1, least for the focal error,
    the order of the paired runs' translational velocities."""
    camera = SHIPPED["camera"]
    assert distances_along_b1({}).max() < 1e-12
    focal = distances_along_b1({"focal_error": camera["focal_error"]}).max()
    centre = distances_along_b1({k: camera[k] for k in camera if k.startswith("principal")})
    k1 = distances_along_b1({"k1": camera["k1"]}).max()
    assert 1e-12 < focal < centre.max() < k1
