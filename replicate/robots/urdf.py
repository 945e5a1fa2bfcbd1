"""A robot from its URDF alone: the chain of joints between a base link f and a tool link e.

``UrdfRobotSpec`` (replicate.robots.spec) names the file (a path, a shipped URDF, or one in
pybullet's data package), the two links and, optionally, the actuated joints (default:
every non-fixed joint of the chain); ``UrdfRobot.load(spec)`` reads the chain and is a
``replicate.robots.base.Robot``. Revolute, continuous and prismatic joints are allowed;
a chain joint not actuated stays at 0. The joint limits are the URDF's ``safety_controller``
soft limits where a joint has them (what the arm's controller enforces: Franka's documented
limits for the Panda), else its ``limit`` tag; a continuous joint gets +-2 pi (one turn
either way). The velocity limits are the ``limit`` tags' ``velocity``, read here by this
module's own parsing of the file.

Kinematics. The chain is composed in numpy from the URDF's joint origins and axes, each
joint's motion a rotation about its axis (Rodrigues) or a translation along it:
``fMe(q) = prod_i (M_i X_i(q_i)) M_e``, ``M_i`` the fixed transforms (joint origins, fixed
joints folded in), and the Jacobian's column i ``[z_i x (p_e - p_i); z_i]`` (revolute) or
``[z_i; 0]`` (prismatic), ``z_i`` the axis and ``p_i`` the origin of joint i in f.

Why numpy, measured by ``benchmarks/urdf_robot.py`` (us per call of fMe + fJe +
joint_velocities, the per-step cost, best of 7 x 300 calls, the 2-core Xeon at load
average 12-15, which inflates every time alike; largest differences from the hand-written
model over 1,000 configurations):

    Panda:  hand-written 1181, numpy 878 (0.74x), pybullet 551 (0.47x), Pinocchio 171 (0.14x)
    Viper:  hand-written 1029, numpy 695 (0.68x), pybullet 1113 (1.08x), Pinocchio 224 (0.22x)
    poses:  numpy and Pinocchio 6e-15 m (Panda 7e-12 m, 3e-11 rad: its URDF rounds pi/2),
            pybullet 1e-7 m, 6e-7 rad (its link states), short of the 1e-9 asked

pybullet misses the accuracy (and needs a body per robot, reset joint by joint per query).
Pinocchio (the ``pin`` package) is as accurate and its fMe and fJe take 2 us and 1 us, but
it fills 481 MB of a venv (measured here), and what it saves, under 1 ms a step, is lost
in the robot step's 24-39 ms, mostly rendering (benchmarks/README.md); numpy needs nothing new
and is faster than the hand-written models. pybullet loads the file once, for the indices
of the joints and of e in its body.

Velocities are resolved as for the Panda (``redundant_joint_velocities``): a damped
pseudo-inverse of eJe and, for n > 6, the joint-limit gradient projected on its null space;
with n = 6 that is eJe's inverse away from singularities (where the Viper's hand-written
inverse, never damped, differs), and for n < 6 the least-squares twist.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from replicate.bullet import connect, p, silenced
from replicate.config import LIMIT, ExperimentError
from replicate.geometry import Array, skew
from replicate.robots.base import damped_inverse_kinematics, yoshikawa
from replicate.robots.spec import UrdfRobotSpec, urdf_path

# The velocity resolution (redundant_joint_velocities), the Panda's numbers (their reasons:
# replicate.robots.panda.joint_velocities). Damping: the smallest singular value of eJe
# below which it is damped, and the damping at a singularity (Chiaverini 1997).
SIGMA_DAMPED = 0.05
DAMPING_MAX = 0.05
# The joint-limit term: the fraction of each joint's range, at either end, where it acts,
# and its gain (rad^2/s).
ACTIVATION = 0.1
NULL_SPACE_GAIN = 6.0

IK_ITERATIONS = 300  # the Panda's
CONTINUOUS_LIMIT = 2 * np.pi  # rad, either way: a continuous joint's range
MOVABLE = ("revolute", "continuous", "prismatic")


def joint_limit_gradient(q: ArrayLike, joint_limits: Array) -> Array:
    """The gradient of a joint-limit cost that is zero but within ACTIVATION (rho) of a
    joint's range from either limit (the activation thresholds of F. Chaumette, E. Marchand,
    "A redundancy-based iterative approach for avoiding joint limits: application to visual
    servoing", IEEE T-RA 17(5), 2001; rho = 0.1 as in ViSP's
    vpServo::secondaryTaskJointLimitAvoidance):

        H(q) = 1/2 sum_i (b_i / (q_max,i - q_min,i))^2,
        b_i = q_i - q_max,i + rho (q_max,i - q_min,i)   beyond the upper threshold,
              q_i - q_min,i - rho (q_max,i - q_min,i)   below the lower threshold, 0 between,

    ``dH/dq_i = b_i / (q_max,i - q_min,i)^2``, continuous, zero between the thresholds."""
    q = np.asarray(q, dtype=float)
    lower, upper = joint_limits[:, 0], joint_limits[:, 1]
    span = upper - lower
    high, low = upper - ACTIVATION * span, lower + ACTIVATION * span
    beyond = np.where(q > high, q - high, np.where(q < low, q - low, 0.0))
    return beyond / span**2


def redundant_joint_velocities(
    J: Array, q: ArrayLike, v_e: ArrayLike, joint_limits: Array
) -> Array:
    """dq/dt for the twist ``v_e`` from the 6 x n Jacobian ``J`` (eJe at q): a damped
    pseudo-inverse plus the joint-limit gradient projected on J's null space (Liegeois'
    gradient projection: A. Liegeois, "Automatic supervisory control of the configuration
    and behavior of multibody mechanisms", IEEE T-SMC 7(12), 1977),

        dq/dt = J# v_e - N k0 grad H(q),    J# = sum_i s_i / (s_i^2 + mu^2) v_i u_i^T,
        N = sum_{i > 6} v_i v_i^T,

    from the SVD ``J = sum_i s_i u_i v_i^T`` (s_1 >= s_2 >= ...), the ``v_i``, i > 6, the
    right singular vectors J maps to 0, so that ``J N = 0``: the null-space term moves the
    elbow, never e (none when n <= 6). Damping (S. Chiaverini, "Singularity-robust
    task-priority redundancy resolution for real-time kinematic control of robot
    manipulators", IEEE T-RA 13(3), 1997): ``mu^2 = DAMPING_MAX^2 (1 - (s_min /
    SIGMA_DAMPED)^2)`` when the smallest singular value s_min is below SIGMA_DAMPED, else 0,
    so that ``J J# = I`` away from singularities (n >= 6), every gain at most
    ``1 / SIGMA_DAMPED`` everywhere."""
    U, s, Vt = np.linalg.svd(J)
    rank = len(s)
    damping = DAMPING_MAX**2 * max(0.0, 1.0 - (s[-1] / SIGMA_DAMPED) ** 2)
    dq = Vt[:rank].T @ (s / (s**2 + damping) * (U.T[:rank] @ np.asarray(v_e, dtype=float)))
    push = NULL_SPACE_GAIN * joint_limit_gradient(q, joint_limits)
    for null in Vt[rank:]:
        dq = dq - null * (null @ push)
    return dq


def _floats(element: ET.Element | None, attribute: str, default: str, where: str) -> Array:
    """An attribute's numbers (``default`` where the element or attribute is absent),
    finite and within LIMIT."""
    raw = default if element is None else element.get(attribute, default)
    try:
        values = np.array([float(x) for x in raw.split()])
    except ValueError:
        raise ExperimentError(f"{where}: {attribute}='{raw[:60]}' is not numbers") from None
    if not np.all(np.isfinite(values)) or np.any(np.abs(values) > LIMIT):
        raise ExperimentError(f"{where}: {attribute}='{raw[:60]}' must be finite, |x| <= {LIMIT:g}")
    return values


def _vector(element: ET.Element | None, attribute: str, default: str, where: str) -> Array:
    values = _floats(element, attribute, default, where)
    if len(values) != 3:
        raise ExperimentError(
            f"{where}: {attribute} needs 3 numbers, got '{element.get(attribute)}'"
        )
    return values


def rpy_matrix(rpy: ArrayLike) -> Array:
    """URDF's fixed-axis roll, pitch, yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class Joint(NamedTuple):
    """One joint of the URDF as this module reads it."""

    name: str
    kind: str
    parent: str
    child: str
    origin: Array  # parentMjoint, (4, 4)
    element: ET.Element  # its tag: the axis and limits, read for the joints of q only


def _joint(element: ET.Element, path: Path) -> Joint:
    name, kind = element.get("name", ""), element.get("type", "")
    where = f"urdf {path.name}: joint '{name}'"
    parent, child = element.find("parent"), element.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise ExperimentError(f"{where}: needs <parent link=...> and <child link=...>")
    origin = np.eye(4)
    tag = element.find("origin")
    origin[:3, :3] = rpy_matrix(_vector(tag, "rpy", "0 0 0", where))
    origin[:3, 3] = _vector(tag, "xyz", "0 0 0", where)
    return Joint(name, kind, parent.get("link"), child.get("link"), origin, element)


def unit_axis(j: Joint, path: Path) -> Array:
    """The joint's axis, normalised (URDF's default: x)."""
    axis = _vector(j.element.find("axis"), "xyz", "1 0 0", f"urdf {path.name}: joint '{j.name}'")
    if not np.linalg.norm(axis) > 1e-9:
        raise ExperimentError(f"urdf {path.name}: joint '{j.name}': its axis must not be zero")
    return axis / np.linalg.norm(axis)


def limits(j: Joint, path: Path) -> tuple[Array, float]:
    """The joint's position limits (the soft ones where given) and its velocity limit."""
    where = f"urdf {path.name}: joint '{j.name}'"
    limit, soft = j.element.find("limit"), j.element.find("safety_controller")
    if limit is None:
        raise ExperimentError(f"{where}: a {j.kind} joint needs a <limit> tag with its velocity")
    velocity = float(_floats(limit, "velocity", "nan", where)[0])
    if not velocity > 0:
        raise ExperimentError(f"{where}: <limit velocity> must be a positive number")
    if j.kind == "continuous":
        return np.array([-CONTINUOUS_LIMIT, CONTINUOUS_LIMIT]), velocity
    bounds = np.concatenate(
        [_floats(limit, "lower", "0", where), _floats(limit, "upper", "0", where)]
    )
    if soft is not None:
        bounds = np.concatenate(
            [
                _floats(soft, "soft_lower_limit", str(bounds[0]), where),
                _floats(soft, "soft_upper_limit", str(bounds[1]), where),
            ]
        )
    if not len(bounds) == 2 or not bounds[0] < bounds[1]:
        raise ExperimentError(f"{where}: its lower limit must be below its upper limit")
    return bounds, velocity


def velocity_limits(path: Path, joint_names: tuple[str, ...]) -> Array:
    """The ``<limit velocity>`` (rad/s, m/s) of each named joint of the URDF at ``path``, in
    the order of ``joint_names`` (the hand-written robots' too): ExperimentError (one line)
    where a joint, its limit or a finite positive velocity is missing."""
    by_name = {j.name: j for j in read_urdf(path)[2].values()}
    for name in joint_names:
        if name not in by_name:
            raise ExperimentError(f"urdf {path.name}: no joint '{name}'")
    return np.array([limits(by_name[name], path)[1] for name in joint_names])


def read_urdf(path: Path) -> tuple[str, set[str], dict[str, Joint]]:
    """The robot's name, its links, and its joints by child link."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ExperimentError(f"urdf {path.name}: not valid XML ({exc})") from None
    if root.tag != "robot":
        raise ExperimentError(f"urdf {path.name}: the root element is <{root.tag}>, not <robot>")
    links = {link.get("name", "") for link in root.findall("link")}
    joints = [_joint(element, path) for element in root.findall("joint")]
    return root.get("name", path.stem), links, {j.child: j for j in joints}


def chain(
    spec: UrdfRobotSpec, links: set[str], joints: dict[str, Joint], path: Path
) -> list[Joint]:
    """The joints from base_link down to tool_link, in order."""
    for link in (spec.base_link, spec.tool_link):
        if link not in links:
            shown = ", ".join(sorted(links)[:12])
            raise ExperimentError(f"urdf {path.name}: no link '{link}'; its links: {shown}")
    found, link = [], spec.tool_link
    while link != spec.base_link:
        if link not in joints or len(found) > len(joints):  # above the root, or a loop
            raise ExperimentError(
                f"urdf {path.name}: no chain from '{spec.base_link}' down to "
                f"'{spec.tool_link}'; name a base_link above the tool_link"
            )
        found.append(joints[link])
        link = joints[link].parent
    return found[::-1]


def check_root(spec: UrdfRobotSpec, joints: dict[str, Joint], path: Path) -> None:
    """base_link is the URDF's root link, or fixed to it at the identity: pybullet puts the
    root at the world origin, which the arm platform takes for f."""
    link = spec.base_link
    for _ in range(len(joints) + 1):
        if link not in joints:
            return
        j = joints[link]
        if j.kind != "fixed" or not np.array_equal(j.origin, np.eye(4)):
            raise ExperimentError(
                f"urdf {path.name}: base_link '{spec.base_link}' must be the root link or "
                f"fixed to it at the identity (joint '{j.name}' is {j.kind}, not at the "
                "identity); name a link fixed at the root as base_link"
            )
        link = j.parent


def actuated(spec: UrdfRobotSpec, joints: list[Joint], path: Path) -> list[Joint]:
    """The chain's joints of q: spec.joints in order, else every non-fixed one."""
    for j in joints:
        if j.kind not in (*MOVABLE, "fixed"):
            raise ExperimentError(
                f"urdf {path.name}: joint '{j.name}' is {j.kind}; a chain joint must be "
                f"revolute, continuous, prismatic or fixed"
            )
    movable = {j.name: j for j in joints if j.kind in MOVABLE}
    between = f"between '{spec.base_link}' and '{spec.tool_link}'"
    if not movable:
        raise ExperimentError(
            f"urdf {path.name}: no movable joint {between}; name links with revolute, "
            "continuous or prismatic joints between them"
        )
    names = list(movable) if spec.joints is None else list(spec.joints)
    for name in names:
        if name not in movable:
            raise ExperimentError(
                f"urdf {path.name}: '{name}' is not a movable joint {between}; "
                f"those there: {', '.join(movable)}"
            )
    order = list(movable)
    if sorted(set(names), key=order.index) != names:
        raise ExperimentError(
            f"urdf {path.name}: list the joints once each, in their order from base to tool "
            f"({', '.join(order)})"
        )
    return [movable[name] for name in names]


def bullet_indices(
    path: Path, joint_names: list[str], tool_link: str
) -> tuple[tuple[int, ...], int]:
    """pybullet's indices of the joints and of the tool link in the body it loads."""
    client = connect()
    try:
        with silenced():
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        count = p.getNumJoints(body, physicsClientId=client)
        info = [p.getJointInfo(body, j, physicsClientId=client) for j in range(count)]
    except p.error:
        raise ExperimentError(f"urdf {path.name}: pybullet cannot load it (its meshes?)") from None
    finally:
        p.disconnect(client)
    joints = {i[1].decode(): i[0] for i in info}
    links = {i[12].decode(): i[0] for i in info}
    return tuple(joints[name] for name in joint_names), links[tool_link]


class Chain(NamedTuple):
    """The chain's fixed parts, precomputed: joint i's pose after its motion is
    ``fM_{i-1} [[R0_i + sin q_i RK_i + (1 - cos q_i) RK2_i, t_i + q_i Ra_i], [0, 1]]``
    with ``R0_i, t_i`` the fixed transform M_i from joint i-1's frame (f for the first) to
    joint i's, ``RK_i = R0_i [a_i]x``, ``RK2_i = R0_i [a_i]x^2`` (revolute; zero for a
    prismatic joint) and ``Ra_i = R0_i a_i`` (prismatic; zero for a revolute one)."""

    R0: Array  # (n, 3, 3)
    RK: Array  # (n, 3, 3)
    RK2: Array  # (n, 3, 3)
    t: Array  # (n, 3)
    Ra: Array  # (n, 3)
    eM: Array  # (4, 4): the last joint's frame to e
    axes: Array  # (n, 3): a_i, unit, in joint i's frame
    prismatic: Array  # (n,) bool

    @classmethod
    def of(cls, M: Array, axes: Array, prismatic: Array) -> Chain:
        """From the fixed transforms M (n + 1, 4, 4), M[n] to e, and the joints' axes."""
        R0, revolute = M[:-1, :3, :3], ~prismatic[:, None, None]
        K = np.array([skew(a) for a in axes])
        RK = R0 @ K * revolute
        return cls(
            R0,
            RK,
            RK @ K,
            M[:-1, :3, 3],
            (R0 @ axes[..., None])[..., 0] * prismatic[:, None],
            M[-1],
            axes,
            prismatic,
        )


@dataclass(frozen=True)
class UrdfRobot:
    """The chain of a URDF as a ``replicate.robots.base.Robot``."""

    name: str
    urdf_path: Path
    joint_names: tuple[str, ...]
    joint_indices: tuple[int, ...]
    ee_link: int
    joint_limits: Array
    velocity_limits: Array  # (n,), rad/s or m/s
    q_seed: Array
    manipulability_min: float
    chain: Chain = field(repr=False)

    @classmethod
    def load(cls, spec: UrdfRobotSpec) -> UrdfRobot:
        """The robot ``spec`` names; ExperimentError (one line) for a bad file or spec."""
        path = urdf_path(spec.urdf)
        name, links, joints = read_urdf(path)
        on_chain = chain(spec, links, joints, path)
        q_joints = actuated(spec, on_chain, path)
        check_root(spec, joints, path)
        names = [j.name for j in q_joints]
        M, fixed = [], np.eye(4)
        for j in on_chain:
            fixed = fixed @ j.origin
            if j.name in names:
                M.append(fixed)
                fixed = np.eye(4)
        M.append(fixed)
        bounds, velocities = zip(*(limits(j, path) for j in q_joints), strict=True)
        q_seed = np.mean(bounds, axis=1) if spec.q_seed is None else spec.q_seed
        if len(q_seed) != len(q_joints):
            raise ExperimentError(
                f"q_seed: expected {len(q_joints)} numbers, one per joint, got {len(q_seed)}"
            )
        indices, ee_link = bullet_indices(path, names, spec.tool_link)
        prismatic = np.array([j.kind == "prismatic" for j in q_joints])
        axes = np.array([unit_axis(j, path) for j in q_joints])
        return cls(
            name=name,
            urdf_path=path,
            joint_names=tuple(names),
            joint_indices=indices,
            ee_link=ee_link,
            joint_limits=np.array(bounds),
            velocity_limits=np.array(velocities),
            q_seed=np.asarray(q_seed, dtype=float),
            manipulability_min=spec.manipulability_min,
            chain=Chain.of(np.array(M), axes, prismatic),
        )

    def frames(self, q: ArrayLike) -> Array:
        """The poses in f of the joints' frames, each after its motion, then e's: (n + 1, 4, 4)."""
        q = np.asarray(q, dtype=float)
        c = self.chain
        A = np.zeros((len(q), 4, 4))
        A[:, :3, :3] = (
            c.R0 + np.sin(q)[:, None, None] * c.RK + (1.0 - np.cos(q))[:, None, None] * c.RK2
        )
        A[:, :3, 3] = c.t + q[:, None] * c.Ra
        A[:, 3, 3] = 1.0
        out = np.empty((len(q) + 1, 4, 4))
        fMi = np.eye(4)
        for i, A_i in enumerate(A):
            fMi = out[i] = fMi @ A_i
        out[-1] = fMi @ c.eM
        return out

    def jacobian(self, fMi: Array) -> Array:
        """fJe from ``frames``: column i ``[z_i x (p_e - p_i); z_i]``, or ``[z_i; 0]`` for a
        prismatic joint, ``z_i`` its axis and ``p_i`` its origin in f."""
        c = self.chain
        z = (fMi[:-1, :3, :3] @ c.axes[..., None])[..., 0]
        prismatic = c.prismatic[:, None]
        v = np.where(prismatic, z, np.cross(z, fMi[-1, :3, 3] - fMi[:-1, :3, 3]))
        return np.vstack([v.T, np.where(prismatic, 0.0, z).T])

    def fMe(self, q: ArrayLike) -> Array:
        return self.frames(q)[-1]

    def fJe(self, q: ArrayLike) -> Array:
        return self.jacobian(self.frames(q))

    def inverse_kinematics(self, fMe_target: ArrayLike, q_seed: ArrayLike) -> Array:
        """``base.damped_inverse_kinematics``, at most IK_ITERATIONS iterations."""
        return damped_inverse_kinematics(
            self, fMe_target, q_seed, self.manipulability_min, IK_ITERATIONS
        )

    def joint_velocities(self, q: ArrayLike, v_e: ArrayLike) -> Array:
        """``redundant_joint_velocities`` of ``eJe = [[eRf, 0], [0, eRf]] fJe``."""
        fMi = self.frames(q)
        fJe, eRf = self.jacobian(fMi), fMi[-1, :3, :3].T
        return redundant_joint_velocities(
            np.vstack([eRf @ fJe[:3], eRf @ fJe[3:]]), q, v_e, self.joint_limits
        )

    def manipulability(self, q: ArrayLike) -> float:
        """Yoshikawa's ``sqrt(det(fJe fJe^T))``: 0 for n < 6."""
        return yoshikawa(self.fJe(q))
