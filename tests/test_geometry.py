import numpy as np
import scipy.linalg
from helpers import FISHEYE, PERSPECTIVE
from scipy.spatial.transform import Rotation

from replicate.geometry import (
    exp_twist,
    inverse,
    pose,
    pose_error,
    rotation,
    skew,
    theta_u,
    transform_points,
)


def test_exp_twist_is_the_matrix_exponential_of_the_twist():
    rng = np.random.default_rng(1)
    for _ in range(50):
        v_c, dt = rng.normal(size=6), rng.uniform(0.01, 1.0)
        hat = np.zeros((4, 4))
        hat[:3, :3], hat[:3, 3] = skew(v_c[3:]), v_c[:3]
        assert np.allclose(exp_twist(v_c, dt), scipy.linalg.expm(hat * dt), atol=1e-12)


def test_rotation_is_scipys_and_the_exponential_of_the_skew_matrix():
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.r_[0.0, 1e-9, 1e-4, 9.99e-4, 1e-3, rng.uniform(0, np.pi, 194), np.pi]
    tu = axes * angles[:, None]
    R = rotation(tu)
    assert np.abs(R - Rotation.from_rotvec(tu).as_matrix()).max() < 1e-14
    for i in range(0, 200, 20):
        assert np.allclose(R[i], scipy.linalg.expm(skew(tu[i])), atol=1e-13)
    assert rotation(tu[7]).shape == (3, 3)


def test_pose_inverse_and_theta_u_round_trip():
    rng = np.random.default_rng(2)
    t, tu = rng.normal(size=(20, 3)), rng.uniform(-1.5, 1.5, size=(20, 3))
    M = pose(t, tu)
    assert np.allclose(theta_u(M[:, :3, :3]), tu, atol=1e-12)
    assert np.allclose(inverse(M) @ M, np.eye(4), atol=1e-12)
    P = rng.normal(size=(20, 3, 3))
    assert np.allclose(transform_points(inverse(M), transform_points(M, P)), P, atol=1e-12)
    translation, angle = pose_error(M)
    assert np.allclose(translation, np.linalg.norm(t, axis=1))
    assert np.allclose(angle, np.linalg.norm(tu, axis=1))


def test_unified_project_then_lift_returns_the_unit_vector():
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(1000, 3))
    directions[:, 2] = np.abs(directions[:, 2]) + 0.3  # within the fish-eye's field
    P = directions * rng.uniform(0.1, 5, size=(1000, 1))
    p_s = P / np.linalg.norm(P, axis=1, keepdims=True)
    assert FISHEYE.liftable(FISHEYE.project(P)).all()
    assert np.abs(FISHEYE.lift(FISHEYE.project(P)) - p_s).max() < 1e-12


def test_unified_lift_then_project_returns_the_pixel():
    rng = np.random.default_rng(4)
    uv = rng.uniform([0, 0], [640, 480], size=(1000, 2))
    assert np.abs(FISHEYE.project(FISHEYE.lift(uv)) - uv).max() < 1e-9
    assert np.allclose(np.linalg.norm(FISHEYE.lift(uv), axis=1), 1.0, atol=1e-14)


def test_lifting_a_perspective_pixel_gives_P_over_its_norm():
    rng = np.random.default_rng(5)
    P = np.column_stack(
        [rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), rng.uniform(0.2, 4, 500)]
    )
    uv = P[:, :2] / P[:, 2:] * 600 + [320, 240]  # the pinhole model, written independently
    assert np.allclose(PERSPECTIVE.project(P), uv, atol=1e-9)
    assert np.abs(PERSPECTIVE.lift(uv) - P / np.linalg.norm(P, axis=1, keepdims=True)).max() < 1e-12


def test_fisheye_field_reaches_the_papers_angles():
    corner = FISHEYE.lift([[0.0, 0.0]])[0]
    edge = FISHEYE.lift([[0.0, 243.05]])[0]
    assert 80 < np.degrees(np.arccos(corner[2])) < 90
    assert 64 < np.degrees(np.arccos(edge[2])) < 72
