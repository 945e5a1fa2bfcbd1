"""The numbers of docs/paper-notes.md, from benchmarks/paper_notes.py: the printed sign of the
rotation law (eq. 20) against the block inverse of eq. (18) the code uses, a few of the
cond(L_v) hypotheses for A6/A7, the scene-height reading and ViSP's velocity bounds.
Cheap: the runs are single free-camera runs or the batch simulator's (about 10 s)."""

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from replicate.batch import simulate
from replicate.experiments import resolve
from replicate.geometry import rotation

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "paper_notes.py"


def _load():
    spec = importlib.util.spec_from_file_location("paper_notes", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


notes = _load()

# --- eq. (20): w = +L_wv v + lambda xi (the block inverse, the code) or -L_wv v (printed)

SIGN_EXPERIMENTS = ("A4", "A5", "A6")

EXPONENTIAL_TOLERANCE = 0.2
"""How far log(|e_k|/|e_0|) may depart from -lambda t_k for a law that decays |e|
exponentially, stated before the runs were looked at: the closed loop is de/dt = -lambda e
only in continuous time; a velocity held over dt = 0.01 s decays |e| by about (1 - lambda dt)
per step, log(1 - 0.01)/0.01 = -1.005 lambda, a drift of 0.005 per second, 0.07 over the
14 s of these runs, and the same order again for the second-order terms of the held step:
0.2 leaves a margin of about 1.5 over that."""

NOT_EXPONENTIAL = 1.0
"""The least departure, in the same measure, that counts as "not exponential" for the
printed sign: a factor e between |e| and the exponential. With the printed sign e_t still
decays exactly (v is unchanged), but dxi/dt = -lambda xi - 2 L_w L_wv v: xi is driven by the
translation, which adds a t exp(-lambda t) term; the issue's 300 extra steps (3 s at
lambda = 1) would put the end of the run about 3 (a factor 20) off the line."""


@pytest.fixture(scope="module")
def sign_runs():
    return {
        name: (notes.run_sign(resolve(name), +1.0), notes.run_sign(resolve(name), -1.0))
        for name in SIGN_EXPERIMENTS
    }


@pytest.mark.parametrize("name", ["A5", "A6", "A7"])
def test_the_plus_sign_is_the_code_law(name):
    """block_velocity(+1) is ControlLaw.velocity (the block inverse of eq. 18), here at the
    start of A5-A7 (A7: scaled depths) and at a pose 10 steps into the run."""
    for steps in (0, 10):
        exp = resolve(name)
        exp = replace(exp, cdMc=notes.pose_of(notes.poses_along_run(exp, steps)[steps]))
        s = notes.start(exp)
        e = s.law.features.error(s.law.features.value(s.p_s))
        code = s.law.velocity(s.L(), e)
        np.testing.assert_allclose(
            notes.block_velocity(s.law, s.p_s, s.ranges, e, +1.0), code, rtol=1e-9, atol=1e-12
        )
        printed = notes.block_velocity(s.law, s.p_s, s.ranges, e, -1.0)
        np.testing.assert_allclose(printed[:3], code[:3], rtol=1e-9, atol=1e-12)  # v: unchanged
        assert np.linalg.norm(printed[3:] - code[3:]) > 1e-3  # w is not


def test_the_sign_loop_is_the_simulators_run(sign_runs):
    """With the code's sign, run_sign takes the batch simulator's steps: the loop changes
    the law and nothing else."""
    for name in SIGN_EXPERIMENTS:
        exp = resolve(name)
        assert sign_runs[name][0].steps == int(simulate(exp, "sp", exp.cdMc.M[None]).steps[0])


def test_the_printed_sign_converges_in_more_steps(sign_runs):
    for name in SIGN_EXPERIMENTS:
        code, printed = sign_runs[name]
        assert code.steps is not None and printed.steps is not None, name  # both converge
        assert printed.steps > code.steps, name


def test_the_printed_sign_is_not_exponential(sign_runs):
    for name in SIGN_EXPERIMENTS:
        code, printed = sign_runs[name]
        assert code.exponential_departure() < EXPONENTIAL_TOLERANCE, name
        assert printed.exponential_departure() > NOT_EXPONENTIAL, name


# --- cond(L_v) at the start of A6 / A7 (the paper: almost 70 and almost 200)


@pytest.mark.parametrize(
    ("hypothesis", "a6", "a7"),
    [
        (notes.as_shipped, 293.0, 293.0),
        (notes.full_matrix, 2259.5, 1430.1),
        (notes.depth_error_on_z_only, 293.0, 26.7),
        (notes.depth_z_for_range, 18.9, 18.9),
        (notes.desired_matrix, 15.0, 15.0),
        (notes.pose_read_as_cMcd, 29.6, 29.6),
        (notes.centre_at_minus_t, 200.0, 200.0),
        (notes.circumradius, 67.2, 67.2),
    ],
)
def test_cond_hypothesis(hypothesis, a6, a7):
    """The page's table, to its one decimal."""
    assert np.allclose(hypothesis(), (a6, a7), atol=0.05)


def test_a_uniform_depth_error_leaves_cond_Lv_unchanged():
    """|Phat_i| = a |P_i| scales L_v by 1/a: its condition number cannot change (A7 = A6)."""
    s = notes.start(resolve("A6"))
    for a in (0.1, 0.5, 2.0, 7.0):
        assert np.isclose(np.linalg.cond(s.L_v(a * s.ranges)), np.linalg.cond(s.L_v()))
        np.testing.assert_allclose(s.L_v(a * s.ranges), s.L_v() / a, rtol=1e-12)
        # the whole Lhat is not (1/a) L (section III-B prints it so): L_w does not depend on
        # the depths, only the translational columns scale
        L, La = s.L(), s.L(a * s.ranges)
        np.testing.assert_allclose(La[:, :3], L[:, :3] / a, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(La[:, 3:], L[:, 3:])


def test_a6_drops_below_70_at_step_5_when_a7_is_at_95():
    assert notes.first_below(70.0) == 5
    a6, a7 = notes.at_step(5)
    assert a6 < 70 < 90 < a7 < 100


# --- cond(L_v) depends on the camera centre only, and goes as 1/delta near the cylinder


def spherical_L_v(cP: np.ndarray) -> np.ndarray:
    """L_v of (d01, d02, d12), d_ij = |s_i - s_j|, s_i = cP_i / |cP_i|, from the textbook
    derivative alone (a translation v of the camera moves cP_i by -v; ds_i/dt = -(I - s_i
    s_i^T) v / |cP_i|; dd_ij/dt = (s_i - s_j) . (ds_i/dt - ds_j/dt) / d_ij): independent of
    the feature code."""
    R = np.linalg.norm(cP, axis=1)
    s = cP / R[:, None]
    G = [-(np.eye(3) - np.outer(si, si)) / Ri for si, Ri in zip(s, R, strict=True)]
    rows = [(s[i] - s[j]) @ (G[i] - G[j]) / np.linalg.norm(s[i] - s[j]) for i, j in notes.PAIRS]
    return np.array(rows)


def test_the_code_L_v_is_the_textbook_one():
    """At A6's start and 12.5 cm from the cylinder, the feature code's L_v is the one
    spherical_L_v derives (the independent route the law below is checked against)."""
    exp = resolve("A6")
    for oMc in (notes.initial_oMc(exp), notes.radial_pose(exp, 0.125)):
        s = notes.start(notes.camera_at(exp, oMc))
        np.testing.assert_allclose(s.L_v(), spherical_L_v(s.cP), rtol=1e-9, atol=1e-12)


def test_cond_L_v_depends_only_on_the_camera_centre():
    """Turning the camera about its centre by c1Rc2 maps L_v to L_v c1Rc2 (v expressed in
    the turned frame), which keeps its singular values: cond(L_v) is a function of the
    centre's position alone. Checked exactly (to round-off) at A6's start for rotations of
    up to 0.3 rad, which keep the three points in front of the perspective camera."""
    exp = resolve("A6")
    oMc1 = notes.initial_oMc(exp)
    L1 = notes.start(exp).L_v()
    rng = np.random.default_rng(0)
    for _ in range(5):
        c1Rc2 = rotation(rng.uniform(-0.3, 0.3, 3) / np.sqrt(3))
        oMc2 = oMc1.copy()
        oMc2[:3, :3] = oMc1[:3, :3] @ c1Rc2
        L2 = notes.start(notes.camera_at(exp, oMc2)).L_v()
        np.testing.assert_allclose(L2, L1 @ c1Rc2, rtol=0, atol=1e-13 * np.abs(L1).max())
        assert np.isclose(np.linalg.cond(L2), np.linalg.cond(L1), rtol=1e-10, atol=0)


CYLINDER_CONSTANT_M = 8.8
"""The issue's law near the cylinder: cond(L_v) about 8.8 m / delta, to its two digits."""

LAW_TOLERANCE = 0.01
"""How far cond(L_v) |delta| may stray from its value 1 mm from the cylinder, out to
12.5 cm (a quarter of the radius) on either side: a first-order law (the smallest singular
value linear in delta, the largest constant) bounded at 1 %, the precision at which the
page quotes the paper's 70 and 200 as distances (12.5 and 4.4 cm)."""


def test_cond_L_v_goes_as_one_over_the_distance_to_the_cylinder():
    """Along A6's radius, cond(L_v) from the independent L_v (spherical_L_v) is the code's,
    and cond |delta| stays within LAW_TOLERANCE of its value at 1 mm, which is 8.8 m to two
    digits: so 70 and 200 sit 12.5 and 4.4 cm from the cylinder, A6's start (3.0 cm) at
    293, A4's (12.6 cm) at 70.2."""
    exp = resolve("A6")
    code = notes.near_cylinder(exp)
    textbook = [
        np.linalg.cond(
            spherical_L_v(notes.start(notes.camera_at(exp, notes.radial_pose(exp, d))).cP)
        )
        for d in notes.CYLINDER_DELTAS
    ]
    np.testing.assert_allclose(code, textbook, rtol=1e-9)
    k = code * np.abs(notes.CYLINDER_DELTAS)
    near = notes.near_cylinder(exp, (-0.001,))[0] * 0.001
    assert round(near, 1) == CYLINDER_CONSTANT_M
    assert np.all(np.abs(k / near - 1) <= LAW_TOLERANCE)
    for name, delta, value in (("A6", -0.030, 293.0), ("A4", -0.126, 70.2)):
        e = resolve(name)
        assert round(notes.cylinder_distance(e), 3) == delta
        assert round(notes.cond_Lv_at(e, notes.initial_oMc(e)), 1) == value


def test_a3_xi_is_a2s_to_round_off():
    """Section IV-A: A3 "displays exactly the same ideal behavior" as A2: with v = 0 the
    law w = lambda xi does not involve the depths, so A3's xi is A2's at every step."""
    assert notes.a3_against_a2() < 1e-12


# --- the scene height and ViSP's velocity bounds (s_pp, batch simulator)


@pytest.mark.parametrize(
    ("z", "a2", "a6"),
    [
        # the reading of docs/conventions.md §7.1: both fail, as the paper
        (0.30, "other_minimum", "other_minimum"),
        (0.15, "converged", "converged"),  # r times 0.30, the extraction's r(0, 1, 0.30)
        (0.0, "converged", "other_minimum"),  # the points in the target frame's plane
    ],
)
def test_s_pp_outcome_at_scene_height(z, a2, a6):
    assert notes.pp_outcome(notes.at_height(resolve("A2"), z))[0] == a2
    assert notes.pp_outcome(notes.at_height(resolve("A6"), z))[0] == a6


def test_s_pp_under_visp_camera_simulator_bounds():
    """vpSimulatorCamera's (and ViSP 3's vpRobotCamera's) 1 m/s and 90 deg/s per component:
    A2 converges, A6 still reaches the other minimum; vpRobot's generic 0.2 m/s and 0.7 rad/s:
    A6 converges too, after more steps than the shipped 5000."""
    a2, a6 = resolve("A2"), resolve("A6")
    assert notes.pp_outcome(notes.saturated(a2, 1.0, np.pi / 2, 5000))[0] == "converged"
    assert notes.pp_outcome(notes.saturated(a6, 1.0, np.pi / 2, 5000))[0] == "other_minimum"
    status, steps = notes.pp_outcome(notes.saturated(a6, 0.2, 0.7, 8000))
    assert status == "converged" and steps > 5000
