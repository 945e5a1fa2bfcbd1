"""The numbers of docs/paper-notes.md, the open discrepancies between the paper and this
replication, recomputed with the repository's own code (the experiments as
``replicate.experiments.resolve`` reads them, ``replicate.runner.build``'s feature set,
depth model and control law, the free camera and the batch simulator).

1. cond(L_v) at the start of A6 and A7: the paper prints "almost 70" and "almost 200"; each
   hypothesis below is one short function that changes one thing and returns
   (cond for A6, cond for A7). 1b: cond(L_v) against the optical centre's distance to the
   cylinder of singularities (about 8.8 m / delta near it), and A3's xi against A2's.
2. The sign of the rotation law, eq. (20): as printed (w = -L_wv v + lambda xi) against the
   block inverse of eq. (18) that the code uses (w = +L_wv v + lambda xi), on A4-A6.
3. The scene height: the extraction prints P0 = r(0, 1, 0.30); s_pp's outcome in A2 and A6
   for the points' z in the target frame.
4. Velocity saturation: s_pp in A2 and A6 under the velocity bounds of ViSP's camera
   simulators.

    python benchmarks/paper_notes.py            # every table (about 20 s)
    python benchmarks/paper_notes.py cond       # only table 1 (under a second)
    python benchmarks/paper_notes.py cylinder   # 1b: cond(L_v) against the distance to the cylinder
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from replicate.batch import simulate
from replicate.config import Pose
from replicate.control import ControlLaw
from replicate.experiments import Experiment, resolve
from replicate.features.spherical import OrientationXi
from replicate.geometry import Array, inverse, pose, rotation, theta_u
from replicate.runner import build

PAPER = {"A6": 70.0, "A7": 200.0}
"""cond(L_v) at the start of the servo as the paper prints it (section IV-A, Fig. 9(a) and
10(a)): "almost 70" and "almost 200"."""

PAIRS = ((0, 1), (0, 2), (1, 2))  # the rows of L_v: d01, d02, d12


# ---------------------------------------------------------------------------------------
# 1. cond(L_v) at the start of A6 and A7


@dataclass(frozen=True)
class Start:
    """One experiment at its first step: the control law ``build`` makes for s_sp, the
    measured unit vectors, the true points in the camera frame and their ranges."""

    exp: Experiment
    law: ControlLaw
    p_s: Array  # (3, 3)
    cP: Array  # (3, 3), the true points in the initial camera frame
    ranges: Array  # |Phat_i| as the experiment's depth model gives them to Lhat

    @property
    def scale(self) -> Array:
        """a_i of depths = "scaled" (ones for the true depths)."""
        a = self.exp.control.depth_scale
        return np.ones(len(self.cP)) if a is None else np.asarray(a, dtype=float)

    def L(self, ranges: Array | None = None) -> Array:
        """Lhat (6 x 6) at the start, with ``ranges`` in place of the depth model's."""
        return self.law.features.interaction(self.p_s, self.ranges if ranges is None else ranges)

    def L_v(self, ranges: Array | None = None) -> Array:
        return self.L(ranges)[:3, :3]


def start(exp: Experiment) -> Start:
    """The first step of ``exp`` with s_sp, measured as the servo loop measures it."""
    setup = build(exp, "sp")
    obs = setup.platform.observe()
    p_s = setup.sensor.measure(obs).p_s
    truth = np.linalg.norm(obs.cP, axis=-1)
    ranges = setup.law.depths.ranges(p_s, truth if setup.law.depths.uses_truth else None)
    return Start(exp, setup.law, p_s, obs.cP, ranges)


def both(f: Callable[[Experiment], float]) -> tuple[float, float]:
    """f on A6 and on A7 as shipped."""
    return f(resolve("A6")), f(resolve("A7"))


def cond(M: Array, p: float | str | None = None) -> float:
    return float(np.linalg.cond(M, p))


def as_shipped() -> tuple[float, float]:
    """cond_2(L_v) of s_sp at the first step, as the log's cond_Lv: the current matrix with
    the experiment's depths (A7: every |Phat_i| = 0.5 |P_i|, a uniform factor, so the
    same number)."""
    return both(lambda e: cond(start(e).L_v()))


def inverse_distances() -> tuple[float, float]:
    """The features s_t = 1/d_ij instead of d_ij: row ij of L_v times -1/d_ij^2."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        d = s.law.features.value(s.p_s)[:3]
        return cond(s.L_v() * (-1 / d**2)[:, None])

    return both(f)


def squared_distances() -> tuple[float, float]:
    """The features s_t = d_ij^2 instead of d_ij: row ij of L_v times 2 d_ij."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        d = s.law.features.value(s.p_s)[:3]
        return cond(s.L_v() * (2 * d)[:, None])

    return both(f)


def rows_times_ranges() -> tuple[float, float]:
    """Row ij of L_v times |Phat_i| |Phat_j| (L_v without the factors 1/(|P_i| |P_j|) of
    Theorem 1's a_ij)."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        r = s.ranges
        return cond(s.L_v() * np.array([r[i] * r[j] for i, j in PAIRS])[:, None])

    return both(f)


def frobenius_norm() -> tuple[float, float]:
    """The condition number in the Frobenius norm instead of the 2-norm."""
    return both(lambda e: cond(start(e).L_v(), "fro"))


def one_norm() -> tuple[float, float]:
    """The condition number in the 1-norm (largest column sum)."""
    return both(lambda e: cond(start(e).L_v(), 1))


def inf_norm() -> tuple[float, float]:
    """The condition number in the infinity-norm (largest row sum)."""
    return both(lambda e: cond(start(e).L_v(), np.inf))


def full_matrix() -> tuple[float, float]:
    """cond_2 of the whole 6 x 6 Lhat instead of its block L_v: the depths scale only the
    translational columns, so A7 differs from A6 here."""
    return both(lambda e: cond(start(e).L()))


def depth_error_on_z_only() -> tuple[float, float]:
    """A7's error read as Phat_i = (X_i, Y_i, a_i Z_i), the range |Phat_i| of that point
    (not uniform: rho_i changes); A6 (a_i = 1) unchanged."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        P = s.cP * np.column_stack([np.ones((3, 2)), s.scale])
        return cond(s.L_v(np.linalg.norm(P, axis=-1)))

    return both(f)


def depth_z_for_range() -> tuple[float, float]:
    """The depth a_i Z_i put where L_v takes the range |P_i| (rho_i left out)."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        return cond(s.L_v(s.scale * s.cP[:, 2]))

    return both(f)


def desired_matrix() -> tuple[float, float]:
    """L_v of the desired matrix L(s*, P*hat), constant over the run."""
    return both(lambda e: cond(start(e).law.L_star[:3, :3]))


def mean_matrix() -> tuple[float, float]:
    """L_v of the mean matrix (L + L*)/2 at the start (ViSP's vpServo::MEAN)."""

    def f(exp: Experiment) -> float:
        s = start(exp)
        return cond(0.5 * (s.L() + s.law.L_star)[:3, :3])

    return both(f)


def poses_along_run(exp: Experiment, steps: int) -> list[Array]:
    """c*Mc at steps 0..steps of the s_sp run of ``exp`` (the batch simulator)."""
    short = replace(exp, stop=replace(exp.stop, max_steps=steps))
    poses: list[Array] = []
    simulate(short, "sp", exp.cdMc.M[None], on_step=lambda k, runs, cdMc: poses.append(cdMc[0]))
    return poses


def conds_along_run(exp: Experiment, steps: int) -> Array:
    """cond_2(L_v) at steps 0..steps of the s_sp run of ``exp`` (L_v with the experiment's
    depth model)."""
    poses = poses_along_run(exp, steps)
    return np.array([cond(start(replace(exp, cdMc=pose_of(M))).L_v()) for M in poses])


def at_step(k: int = 5) -> tuple[float, float]:
    """cond_2(L_v) at step k of the run instead of its first (k = 5: A6 has just dropped
    below 70, see ``first_below``)."""
    return conds_along_run(resolve("A6"), k)[k], conds_along_run(resolve("A7"), k)[k]


def first_below(threshold: float = 70.0, steps: int = 30) -> int:
    """The first step at which A6's cond_2(L_v) is below ``threshold``."""
    return int(np.argmax(conds_along_run(resolve("A6"), steps) < threshold))


def pose_of(M: Array) -> Pose:
    """The Pose (translation, theta-u) of a 4 x 4 matrix."""
    return Pose(M[:3, 3].copy(), theta_u(M[:3, :3]))


def with_initial(M: Callable[[Array, Array], Array]) -> tuple[float, float]:
    """A6 and A7 with the initial pose c*Mc = M(t, thetau) of the file's pair (t, thetau)."""

    def f(exp: Experiment) -> float:
        t, tu = exp.cdMc.translation, exp.cdMc.theta_u
        return cond(start(replace(exp, cdMc=pose_of(M(t, tu)))).L_v())

    return both(f)


def pose_read_as_cMcd() -> tuple[float, float]:
    """The pair (c*tc, thetau(c*Rc)) read as cMc* instead of c*Mc: c*Mc = its inverse
    (the camera centre at -R^T t)."""
    return with_initial(lambda t, tu: inverse(pose(t, tu)))


def centre_at_minus_t() -> tuple[float, float]:
    """The camera centre at -t in c* (the translation's sign flipped), rotation kept."""
    return with_initial(lambda t, tu: pose(-t, tu))


def centre_at_minus_Rt() -> tuple[float, float]:
    """The camera centre at -R t in c* (R = exp([thetau]x)), rotation kept."""
    return with_initial(lambda t, tu: pose(-rotation(tu) @ t, tu))


def with_scene(
    points: Array | None = None, depth: float | None = None
) -> Callable[[Experiment], Experiment]:
    """An experiment with other points in the target frame, or the target at ``depth``
    (m) on the desired camera's axis (c*to = (0, 0, depth))."""

    def change(exp: Experiment) -> Experiment:
        if points is not None:
            exp = replace(exp, points=points)
        if depth is not None:
            exp = replace(exp, cdMo=Pose(np.array([0.0, 0.0, depth]), np.zeros(3)))
        return exp

    return change


def circumradius(r: float = 0.6) -> tuple[float, float]:
    """The triangle's circumradius r = 0.6 m instead of 0.5 m (z kept at 0.30 m)."""
    P = resolve("A6").points.copy()
    P[:, :2] *= r / 0.5
    change = with_scene(points=P)
    return both(lambda e: cond(start(change(e)).L_v()))


def desired_distance(depth: float) -> tuple[float, float]:
    """The target at ``depth`` on the desired camera's axis instead of 2.35 m."""
    change = with_scene(depth=depth)
    return both(lambda e: cond(start(change(e)).L_v()))


HYPOTHESES: list[tuple[str, Callable[[], tuple[float, float]]]] = [
    ("as shipped (2-norm, current L_v, first step)", as_shipped),
    ("s_t = 1/d_ij", inverse_distances),
    ("s_t = d_ij^2", squared_distances),
    ("rows times the ranges R_i R_j", rows_times_ranges),
    ("Frobenius-norm condition number", frobenius_norm),
    ("1-norm condition number", one_norm),
    ("inf-norm condition number", inf_norm),
    ("the full 6x6 Lhat", full_matrix),
    ("A7 error on Z only: the range of (X, Y, a Z)", depth_error_on_z_only),
    ("a Z in place of the range", depth_z_for_range),
    ("desired matrix L*", desired_matrix),
    ("mean matrix (L + L*)/2", mean_matrix),
    ("at step k = 5", at_step),
    ("pose pair read as cMc*", pose_read_as_cMcd),
    ("camera centre at -t", centre_at_minus_t),
    ("camera centre at -R t", centre_at_minus_Rt),
    ("circumradius 0.6 m", circumradius),
    *[(f"desired distance {z:.1f} m", lambda z=z: desired_distance(z)) for z in (1.5, 2.0, 3.0)],
]


def cylinder_distance(exp: Experiment) -> float:
    """How far the initial optical centre is from the cylinder of singularities (m): its
    distance from the target's z axis less the circumradius (negative: inside)."""
    oMc = inverse(exp.cdMo.M) @ exp.cdMc.M
    centre = exp.points.mean(axis=0)
    radius = float(np.linalg.norm(exp.points[0] - centre))
    return float(np.hypot(*(oMc[:2, 3] - centre[:2]))) - radius


def camera_at(exp: Experiment, oMc: Array) -> Experiment:
    """``exp`` with its initial camera at oMc (the camera in the target frame)."""
    return replace(exp, cdMc=pose_of(exp.cdMo.M @ oMc))


def initial_oMc(exp: Experiment) -> Array:
    """The initial camera in the target frame: oMc = (c*Mo)^-1 c*Mc."""
    return inverse(exp.cdMo.M) @ exp.cdMc.M


def cond_Lv_at(exp: Experiment, oMc: Array) -> float:
    """cond_2(L_v) of s_sp with the initial camera at oMc, the experiment's depths."""
    return cond(start(camera_at(exp, oMc)).L_v())


def radial_pose(exp: Experiment, delta: float) -> Array:
    """oMc: the initial camera's orientation and height, its centre moved along the radius
    through its start to ``delta`` (m) from the cylinder of singularities (negative:
    inside; the axis along the target's z, through the triangle's centre)."""
    oMc = initial_oMc(exp)
    centre = exp.points.mean(axis=0)
    radius = float(np.linalg.norm(exp.points[0] - centre))
    out = oMc[:2, 3] - centre[:2]
    oMc[:2, 3] = centre[:2] + (radius + delta) * out / np.linalg.norm(out)
    return oMc


CYLINDER_DELTAS = (-0.125, -0.044, -0.030, -0.010, -0.001, 0.001, 0.010, 0.044, 0.125)
"""Distances (m) of the optical centre from the cylinder, inside (-) and out, along A6's
radius: the paper's 70 and 200 fall near 12.5 and 4.4 cm, A6's start at 3.0 cm."""


def near_cylinder(exp: Experiment, deltas: tuple[float, ...] = CYLINDER_DELTAS) -> Array:
    """cond_2(L_v) at each distance of ``deltas`` along ``exp``'s radius (``radial_pose``)."""
    return np.array([cond_Lv_at(exp, radial_pose(exp, d)) for d in deltas])


def xi_run(exp: Experiment, steps: int) -> Array:
    """xi at each of the first ``steps`` steps of s_sp on the free camera, the code's law
    (``block_velocity`` with the plus sign)."""
    setup = build(exp, "sp")
    law, platform, sensor = setup.law, setup.platform, setup.sensor
    xis = []
    for _ in range(steps):
        obs = platform.observe()
        p_s = sensor.measure(obs).p_s
        truth = np.linalg.norm(obs.cP, axis=-1) if law.depths.uses_truth else None
        e = law.features.error(law.features.value(p_s))
        xis.append(e[3:])
        platform.apply(block_velocity(law, p_s, law.depths.ranges(p_s, truth), e, +1.0))
    return np.array(xis)


def a3_against_a2(steps: int = 1324) -> float:
    """The largest |xi_A3 - xi_A2| (rad) over A2's run: A3's depth errors against A2's
    true depths, the same start (section IV-A: "exactly the same ideal behavior")."""
    return float(np.abs(xi_run(resolve("A3"), steps) - xi_run(resolve("A2"), steps)).max())


# ---------------------------------------------------------------------------------------
# 2. The sign of eq. (20)


def block_velocity(law: ControlLaw, p_s: Array, ranges: Array, e: Array, sign: float) -> Array:
    """The s_sp law written by blocks: v = -lambda L_v^-1 e_t, w = sign L_wv v + lambda xi.
    sign = +1 is the block inverse of eq. (18), the code's law (``ControlLaw.velocity``, to
    round-off); sign = -1 is eq. (20) as printed."""
    fs = law.features
    xi_feature = fs.features[3]
    assert isinstance(xi_feature, OrientationXi)
    L_v = fs.interaction(p_s, ranges)[:3, :3]
    v = -law.gain * np.linalg.solve(L_v, e[:3])
    w = sign * xi_feature.L_wv(p_s, ranges) @ v + law.gain * e[3:]
    return np.concatenate([v, w])


@dataclass(frozen=True)
class Run:
    """A free-camera run: |e| at each measured step, and the steps to converge (None if
    it did not within the experiment's max_steps)."""

    errors: Array
    steps: int | None
    dt: float
    gain: float

    def exponential_departure(self) -> float:
        """max over the run of |log(|e_k| / |e_0|) + lambda t_k|: how far log|e| departs
        from the straight line of slope -lambda that an exponential decay follows."""
        t = np.arange(len(self.errors)) * self.dt
        return float(np.max(np.abs(np.log(self.errors / self.errors[0]) + self.gain * t)))


def run_sign(exp: Experiment, sign: float) -> Run:
    """``exp`` with s_sp on the free camera (the platform, exact sensor and depth model of
    ``build``), the rotation law with ``sign`` (``block_velocity``); converged when |e| is
    below the experiment's tolerance, as the servo loop stops."""
    setup = build(exp, "sp")
    law, platform, sensor = setup.law, setup.platform, setup.sensor
    errors = []
    for k in range(exp.stop.max_steps + 1):
        obs = platform.observe()
        p_s = sensor.measure(obs).p_s
        truth = np.linalg.norm(obs.cP, axis=-1) if law.depths.uses_truth else None
        ranges = law.depths.ranges(p_s, truth)
        e = law.features.error(law.features.value(p_s))
        errors.append(float(np.linalg.norm(e)))
        if errors[-1] < exp.stop.tolerance:
            return Run(np.array(errors), k, exp.control.dt, law.gain)
        platform.apply(block_velocity(law, p_s, ranges, e, sign))
    return Run(np.array(errors), None, exp.control.dt, law.gain)


# ---------------------------------------------------------------------------------------
# 3. The scene height, 4. velocity saturation


def pp_outcome(exp: Experiment, features: str = "pp") -> tuple[str, int]:  # s_pp by default
    """The batch simulator's status and steps for one run of ``exp``."""
    result = simulate(exp, features, exp.cdMc.M[None])
    return result.statuses[0], int(result.steps[0])


HEIGHTS = (0.0, 0.05, 0.10, 0.15, 0.20, 0.25, *(k / 100 for k in range(26, 35)), 0.35, 0.40)
"""The heights of table 3 (m): 0.15 is r times 0.30, the extraction's r(0, 1, 0.30) read
literally; 0.30, the reading of docs/conventions.md §7.1; 0.26-0.34 by 0.01 around it."""


def at_height(exp: Experiment, z: float) -> Experiment:
    """``exp`` with every point at height z (m) in the target frame (0.30 as shipped)."""
    P = exp.points.copy()
    P[:, 2] = z
    return replace(exp, points=P)


VISP_LIMITS = {
    "none (ViSP 2.x vpRobotCamera, 2010)": (None, None),
    "vpSimulatorCamera / ViSP 3 vpRobotCamera: 1 m/s, 90 deg/s": (1.0, np.pi / 2),
    "vpRobot's generic defaults: 0.2 m/s, 0.7 rad/s": (0.2, 0.7),
}
"""Per-component velocity bounds (max_v m/s, max_w rad/s), each scaling the whole twist
down as vpRobot::saturateVelocities does (replicate.control.saturate)."""


def saturated(exp: Experiment, max_v: float | None, max_w: float | None, steps: int) -> Experiment:
    """``exp`` with the velocity bounds and ``steps`` as its max_steps."""
    control = replace(exp.control, max_v=max_v, max_w=max_w)
    return replace(exp, control=control, stop=replace(exp.stop, max_steps=steps))


VISP_2010_PERIOD = 0.040
"""The sampling time vpRobotCamera::init() set in ViSP 2.x (2010): 40 ms (the files: 10 ms)."""


def with_period(exp: Experiment, dt: float) -> Experiment:
    """``exp`` with the control period ``dt`` (s), the gain kept."""
    return replace(exp, control=replace(exp.control, dt=dt))


# ---------------------------------------------------------------------------------------


def table_cond() -> None:
    print("## 1. cond(L_v) at the start of A6 / A7 (paper: almost 70 / almost 200)\n")
    print("| hypothesis | A6 | A7 |")
    print("|---|---|---|")
    print(f"| the paper | {PAPER['A6']:.0f} | {PAPER['A7']:.0f} |")
    for label, h in HYPOTHESES:
        a6, a7 = h()
        print(f"| {label} | {a6:.1f} | {a7:.1f} |")
    k = first_below(70.0)
    c6, c7 = conds_along_run(resolve("A6"), k), conds_along_run(resolve("A7"), k)
    print(f"\nA6 drops below 70 at step k = {k} ({c6[k]:.1f}), when A7 is at {c7[k]:.1f}.")
    print("Steps 0..k, A6: " + ", ".join(f"{c:.1f}" for c in c6))
    print("Steps 0..k, A7: " + ", ".join(f"{c:.1f}" for c in c7))
    print(
        f"A6/A7's initial optical centre is {cylinder_distance(resolve('A6')):+.3f} m from the "
        "cylinder of singularities (radial distance to the axis less r)."
    )


def table_sign() -> None:
    print("\n## 2. eq. (20): w = +L_wv v + lambda xi (code) against -L_wv v (printed)\n")
    print("| experiment | steps, code | steps, printed | departure, code | departure, printed |")
    print("|---|---|---|---|---|")
    for name in ("A4", "A5", "A6"):
        exp = resolve(name)
        code, printed = run_sign(exp, +1.0), run_sign(exp, -1.0)
        print(
            f"| {name} | {code.steps} | {printed.steps} | {code.exponential_departure():.3f} "
            f"| {printed.exponential_departure():.3f} |"
        )


def table_height() -> None:
    print("\n## 3. s_pp (and s_sp) with the points at height z in the target frame\n")
    print("| z (m) | A2 s_pp | A6 s_pp | A2 s_sp | A6 s_sp |")
    print("|---|---|---|---|---|")
    for z in HEIGHTS:
        cells = [
            pp_outcome(at_height(resolve(n), z), f) for f in ("pp", "sp") for n in ("A2", "A6")
        ]
        print(f"| {z:.2f} | " + " | ".join(f"{s} ({k})" for s, k in cells) + " |")


def table_saturation() -> None:
    print("\n## 4. s_pp under the velocity bounds of ViSP's camera simulators\n")
    print("| bounds | A2 s_pp | A6 s_pp |")
    print("|---|---|---|")
    for label, (max_v, max_w) in VISP_LIMITS.items():
        cells = [pp_outcome(saturated(resolve(n), max_v, max_w, 20000)) for n in ("A2", "A6")]
        print(f"| {label} | " + " | ".join(f"{s} ({k})" for s, k in cells) + " |")
    cells = [pp_outcome(with_period(resolve(n), VISP_2010_PERIOD)) for n in ("A2", "A6")]
    label = f"none, dt = {VISP_2010_PERIOD * 1e3:.0f} ms (vpRobotCamera's 2010 default period)"
    print(f"| {label} | " + " | ".join(f"{s} ({k})" for s, k in cells) + " |")


def table_cylinder() -> None:
    print("\n## 1b. cond(L_v) near the cylinder of singularities, along A6's radius\n")
    print("| delta (m) | cond(L_v) | cond(L_v) |delta| (m) |")
    print("|---|---|---|")
    exp = resolve("A6")
    for d, c in zip(CYLINDER_DELTAS, near_cylinder(exp), strict=True):
        print(f"| {d:+.3f} | {c:.1f} | {c * abs(d):.3f} |")
    for name in ("A6", "A4"):
        e = resolve(name)
        c = cond_Lv_at(e, initial_oMc(e))
        d = cylinder_distance(e)
        print(f"\n{name}'s start: delta {d:+.4f} m, cond(L_v) {c:.1f}, product {c * abs(d):.3f} m")
    print(f"A3 against A2: max |xi_A3 - xi_A2| = {a3_against_a2():.2g} rad over A2's run")


TABLES = {
    "cond": table_cond,
    "cylinder": table_cylinder,
    "sign": table_sign,
    "height": table_height,
    "sat": table_saturation,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tables", nargs="*", help=f"some of {', '.join(TABLES)} (default: all)")
    names = parser.parse_args().tables or list(TABLES)
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        parser.error(f"unknown table(s) {', '.join(unknown)}; choose from {', '.join(TABLES)}")
    for name in names:
        TABLES[name]()


if __name__ == "__main__":
    main()
