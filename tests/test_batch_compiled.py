"""The batch's compiled step (numba: replicate.batch_kernels and the camera's compiled
sensing) against its numpy reference, bit for bit: statuses, steps, final errors, final
poses and the poses of every step, on the A-series and their edge cases."""

from dataclasses import fields, replace

import numpy as np
import pytest

from replicate.batch import NumpyStep, simulate, step_for
from replicate.cameras.unified import UnifiedCamera
from replicate.control import DEPTHS
from replicate.experiments import resolve
from replicate.geometry import pose
from replicate.runner import build
from replicate.sweep import Sweep, sample_poses

pytest.importorskip("numba")


def recorded(exp, features: str, cdMc: np.ndarray, reference: bool, fov_deg=None):
    """The batch's result and, per step, the runs going and their poses c*Mc."""
    steps = []
    result = simulate(
        exp, features, cdMc, fov_deg, lambda k, runs, M: steps.append((k, runs, M)), reference
    )
    return result, steps


def assert_bit_identical(exp, features: str, cdMc: np.ndarray, fov_deg=None) -> None:
    setup = build(exp, features)
    step = step_for(setup.law, setup.platform.oP, exp.control.dt, None)
    assert not isinstance(step, NumpyStep)  # the compiled step runs
    compiled, compiled_steps = recorded(exp, features, cdMc, False, fov_deg)
    reference, reference_steps = recorded(exp, features, cdMc, True, fov_deg)
    assert np.array_equal(compiled.status, reference.status)
    assert np.array_equal(compiled.steps, reference.steps)
    assert np.array_equal(compiled.final_error, reference.final_error, equal_nan=True)
    assert np.array_equal(compiled.cdMc, reference.cdMc, equal_nan=True)
    for (k, runs, M), (k_ref, runs_ref, M_ref) in zip(compiled_steps, reference_steps, strict=True):
        assert k == k_ref and np.array_equal(runs, runs_ref)
        assert np.array_equal(M, M_ref, equal_nan=True)


def sampled(n: int, max_angle_deg: float, max_translation_m: float) -> np.ndarray:
    """Initial poses c*Mc drawn as ``replicate sweep`` draws them."""
    return pose(*sample_poses(Sweep(n, 0, max_angle_deg, max_translation_m)))


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("name", ["A1", "A4", "A6"])
def test_the_experiments_own_runs(name, features):
    exp = resolve(name)
    assert_bit_identical(exp, features, exp.cdMc.M[None])


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("bounds", [(60.0, 0.5), (180.0, 1.0)])
def test_sampled_poses(features, bounds):
    """A few hundred runs, a third lost at their first step under the wider bounds."""
    assert_bit_identical(resolve("A1"), features, sampled(300, *bounds))


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_every_stopping_rule(features):
    """The rules tightened (A6, test_batch) so that runs diverge, converge, are lost, run
    out of steps and, for s_sp, have cond(L_v) over its bound."""
    exp = resolve("A6")
    stop = replace(exp.stop, divergence=1.0, max_steps=150, max_cond_Lv=150.0)
    assert_bit_identical(replace(exp, stop=stop), features, sampled(200, 180.0, 1.0))


@pytest.mark.parametrize("features", ["sp", "pp"])
def test_saturated_velocities(features):
    exp = resolve("A5")
    control = replace(exp.control, max_v=0.05, max_w=0.1)
    exp = replace(exp, control=control, stop=replace(exp.stop, max_steps=200))
    assert_bit_identical(exp, features, sampled(100, 90.0, 0.5))


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("depths", DEPTHS)
def test_depth_models(features, depths):
    exp = resolve("A4")
    control = replace(exp.control, depths=depths, depth_scale=np.array([0.5, 0.3, 0.75]))
    exp = replace(exp, control=control, stop=replace(exp.stop, max_steps=120))
    assert_bit_identical(exp, features, sampled(100, 60.0, 0.5))


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("fov_deg", [60.0, 120.0])
def test_field_of_view(features, fov_deg):
    assert_bit_identical(resolve("A1"), features, sampled(200, 90.0, 0.5), fov_deg)


@pytest.mark.parametrize("features", ["sp", "pp"])
@pytest.mark.parametrize("xi_m", [0.0, 1.71])
def test_image_border_perspective_and_fish_eye(features, xi_m):
    """A point leaving the image is lost (most runs, perspective; some, fish-eye)."""
    exp = resolve("A1")
    exp = replace(
        exp,
        camera=UnifiedCamera(
            **{f.name: getattr(exp.camera, f.name) for f in fields(UnifiedCamera)} | {"xi_m": xi_m}
        ),
        stop=replace(exp.stop, in_image=True, max_steps=300),
    )
    assert_bit_identical(exp, features, sampled(150, 90.0, 0.5))
