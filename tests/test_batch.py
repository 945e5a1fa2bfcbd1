"""The batched free-flying camera against the one-run loop (servo), step by step, for both
feature sets and every choice of Lhat; its geometry and linear algebra against scipy and
LAPACK."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from replicate.analysis.load import read_messages
from replicate.batch import simulate
from replicate.control import DEPTHS, MATRICES
from replicate.experiments import Pose, resolve
from replicate.geometry import exp_twist, pose, theta_u
from replicate.linalg import cond3_bound, cond_exceeds, solve_with_cond_bound
from replicate.runner import run
from replicate.status import Status
from replicate.stopping import CODES

TOLERANCE = 1e-9  # per-step camera pose, m and rad


def one_run(exp, features: str, tmp_path: Path):
    """The one-run loop's summary and its per-step c*Mc translations and theta-u."""
    log = tmp_path / f"{exp.name}-{features}.mcap"
    summary = run(exp, features, log)
    poses = read_messages(log, "/camera_pose")
    return (
        summary,
        np.array([p["translation"] for p in poses]),
        np.array([p["theta_u"] for p in poses]),
    )


def batch_poses(exp, features: str, cdMc: np.ndarray):
    """The batch's result and the per-step c*Mc of its first run."""
    steps = []
    result = simulate(
        exp, features, cdMc, on_step=lambda k, runs, M: runs[0] == 0 and steps.append(M[0])
    )
    return result, np.array(steps)


def assert_same_run(exp, features: str, tmp_path: Path) -> None:
    summary, t, tu = one_run(exp, features, tmp_path)
    result, M = batch_poses(exp, features, exp.cdMc.M[None])
    assert result.statuses[0] == summary.status
    assert result.steps[0] == summary.steps
    assert len(M) == len(t) == summary.steps + 1
    assert np.abs(M[:, :3, 3] - t).max() < TOLERANCE
    assert np.abs(theta_u(M[:, :3, :3]) - tu).max() < TOLERANCE
    assert np.isclose(result.final_error[0], summary.final_error, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_a1_follows_the_one_run_loop_step_by_step(tmp_path, features):
    assert_same_run(resolve("A1"), features, tmp_path)


def test_a5_with_nine_features_follows_the_one_run_loop(tmp_path):
    """A set of another size (s_us, 9 features: the pseudo-inverse law) batches too."""
    assert_same_run(resolve("A5"), "us", tmp_path)


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("matrix", MATRICES)
@pytest.mark.parametrize("depths", DEPTHS)
def test_every_Lhat_follows_the_one_run_loop(tmp_path, features, matrix, depths):
    # A4 (a translation): with A5 or A1 and the desired depths in the current matrix the
    # camera flies off at up to 60 m/s, and A2 and A6 with s_pp cross the cylinder of
    # singularities; there any round-off, the one-run loop's own included, grows a millionfold
    exp = resolve("A4")
    control = replace(
        exp.control, matrix=matrix, depths=depths, depth_scale=np.array([0.5, 0.3, 0.75])
    )
    exp = replace(exp, control=control, stop=replace(exp.stop, max_steps=120))
    assert_same_run(exp, features, tmp_path)


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_saturated_velocities_follow_the_one_run_loop(tmp_path, features):
    exp = resolve("A5")
    control = replace(exp.control, max_v=0.05, max_w=0.1)
    assert_same_run(
        replace(exp, control=control, stop=replace(exp.stop, max_steps=200)), features, tmp_path
    )


def scenario_poses(n: int = 60) -> np.ndarray:
    rng = np.random.default_rng(7)
    return pose(rng.normal(size=(n, 3)) * 0.3, rng.normal(size=(n, 3)) * 0.8)


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_every_stopping_rule_ends_runs_as_the_one_run_loop(tmp_path, features):
    """Per status the batch gives, one of its runs replayed by the one-run loop; the
    rules are tightened so that every status occurs."""
    exp = resolve("A6")
    stop = replace(exp.stop, divergence=1.0, max_steps=150, max_cond_Lv=150.0)
    exp = replace(exp, stop=stop)
    cdMc = scenario_poses()
    result = simulate(exp, features, cdMc)
    seen = set(result.statuses)
    assert {"lost_feature", "max_steps"} <= seen
    assert ("singular" in seen) == (features == "sp")  # only s_sp has L_v
    for status in seen:
        i = result.statuses.index(status)
        t, tu = cdMc[i, :3, 3], Rotation.from_matrix(cdMc[i, :3, :3]).as_rotvec()
        summary = run(replace(exp, cdMc=Pose(t, tu)), features, tmp_path / f"{i}.mcap")
        assert (summary.status, summary.steps) == (status, result.steps[i])
        assert np.isclose(summary.final_translation_m, result.final_translation_m[i], atol=1e-9)
        assert np.isclose(summary.final_error, result.final_error[i], equal_nan=True)


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_a_run_does_not_depend_on_the_batch_it_is_in(features):
    exp = resolve("A1")
    exp = replace(exp, stop=replace(exp.stop, max_steps=200, divergence=1.0))
    cdMc = scenario_poses(12)
    together = simulate(exp, features, cdMc, fov_deg=120.0)
    for i in [0, 3, 5, 11]:
        alone = simulate(exp, features, cdMc[i : i + 1], fov_deg=120.0)
        assert alone.status[0] == together.status[i]
        assert alone.steps[0] == together.steps[i]
        assert np.array_equal(alone.cdMc[0], together.cdMc[i])


def test_field_of_view_loses_a_point_as_the_image_border_would():
    exp = resolve("A1")
    tilted = pose([0.0, 0.0, 0.0], [0.0, np.radians(40.0), 0.0])[None]  # target ~40 deg off axis
    assert simulate(exp, "sp", tilted, fov_deg=60.0).statuses == ["lost_feature"]
    wide = simulate(replace(exp, stop=replace(exp.stop, max_steps=5)), "sp", tilted, fov_deg=120.0)
    assert wide.statuses == ["max_steps"]


def test_robot_experiments_are_refused():
    with pytest.raises(ValueError, match="free-flying camera"):
        simulate(resolve("B1"), "sp", np.eye(4)[None])


def test_statuses_are_the_shared_ones():
    """The batch reports replicate.status's statuses, other_minimum told apart: A2 s_pp."""
    exp = resolve("A2")
    result = simulate(exp, "pp", exp.cdMc.M[None])
    assert result.statuses == [Status.OTHER_MINIMUM]
    assert all(isinstance(CODES[c], Status) for c in result.status)


def test_exp_twist_and_theta_u_agree_with_scipy():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(500, 6)) * rng.choice([1e-5, 0.05, 1.0, 30.0], size=(500, 1))
    coords = np.concatenate([v[:, 3:], v[:, :3]], axis=1) * 0.1
    expected = RigidTransform.from_exp_coords(coords).as_matrix()
    assert np.abs(exp_twist(v, 0.1) - expected).max() < 1e-12
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 400), [0.0, 1e-4, np.pi / 2] * 20, [np.pi] * 40])
    R = Rotation.from_rotvec(axes * angles[:, None]).as_matrix()
    tu = theta_u(R)
    assert np.abs(Rotation.from_rotvec(tu).as_matrix() - R).max() < 1e-12  # the same rotation
    below_pi = angles < np.pi - 1e-6  # away from pi, the same vector as scipy's
    assert np.abs(tu[below_pi] - Rotation.from_matrix(R[below_pi]).as_rotvec()).max() < 1e-12
    assert np.allclose(theta_u(R[0]), tu[0], rtol=0, atol=0)


def test_solvers_agree_with_lapack_and_bound_the_condition_number():
    rng = np.random.default_rng(4)
    L = rng.normal(size=(300, 6, 6))
    e = rng.normal(size=(300, 6))
    cond = np.linalg.cond(L)
    x, bound = solve_with_cond_bound(L, e)  # Gaussian elimination
    assert np.allclose(x, np.linalg.solve(L, e[..., None])[..., 0], rtol=1e-8, atol=1e-10)
    assert (bound >= cond).all()
    L[:, :3, 3:] = 0.0
    x, bound = solve_with_cond_bound(L, e)  # the block-triangular inverse
    assert np.allclose(x, np.linalg.solve(L, e[..., None])[..., 0], rtol=1e-8, atol=1e-10)
    assert (bound >= np.linalg.cond(L)).all()
    assert (cond3_bound(L[:, :3, :3]) >= np.linalg.cond(L[:, :3, :3])).all()


def test_cond_exceeds_is_exact_where_the_bound_is_not_enough():
    rng = np.random.default_rng(5)
    L = rng.normal(size=(200, 6, 6))
    L[7] = 0.0  # singular
    L[8, 0, 0] = np.nan  # undefined
    _, bound = solve_with_cond_bound(L, np.ones((200, 6)))
    rows = np.ones(200, dtype=bool)
    rows[9] = False
    for threshold in (30.0, 1e3, 1e10):
        above = cond_exceeds(L, bound, threshold, rows)
        expected = np.linalg.cond(np.nan_to_num(L, nan=0.0)) > threshold
        expected[8], expected[9] = True, False
        assert np.array_equal(above, expected)
