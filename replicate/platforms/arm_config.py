"""The arm platform's own sections, read without importing pybullet
(``replicate.platforms.arm_kind`` registers the kind): a robot cell's file (``Cell``:
experiments/cells/<name>.toml, the robot, where the target lies, how the camera is mounted,
the IK seed and the physics) and a robot experiment's own keys (the cell it runs on, the
hand-eye calibration error of [hand_eye], the image processing of [vision]), composed into
an ``ArmConfig``; and its variant with the exact hand-eye calibration.

A cell mounts its camera on the tool (``[hand_eye] mount = "hand"``: [hand_eye.true] is
eMc, the target lies at [arm.fMo]) or fixes it in the world (``"world"``: [hand_eye.true]
is the camera's placement fMc in the robot base frame, the tool carries the target at
[arm.eMo]); replicate.platforms.mounts moves each. The true_eMc and believed_eMc fields hold
the camera in its mount's frame m (e or f), mMc, so that the hand-eye error cMc_hat and
everything read from it (the claims, the studies) mean the same on both mounts."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from replicate import shipped
from replicate.config import (
    ExperimentError,
    Lazy,
    Pose,
    Table,
    choice,
    custom,
    flag,
    integer,
    positive,
    read_field,
    read_fields,
    read_section,
    section,
)  # fmt: skip
from replicate.files import read_toml
from replicate.geometry import Array, compose, theta_u
from replicate.platforms.mounts import MOUNTS
from replicate.renderers import RENDERERS
from replicate.robots import ROBOTS, UrdfRobotSpec, robot_model
from replicate.robots.spec import read_spec, urdf_path

if TYPE_CHECKING:
    from replicate.experiment import Experiment

ARM_MODES = ("dynamic", "kinematic")
DEFAULT_ROBOT = "viper850"  # the paper's: the Adept Viper 850, a 6-DOF arm
DEFAULT_CELL = "viper850"  # the paper's robot, where a robot experiment names no cell
CELLS_DIR = shipped.EXPERIMENTS_DIR / "cells"
CELL_KEYS = "<cell>."
"""The prefix of a cell file's keys in docs/experiment-format.md (``experiments.file_keys``)."""
MAX_SUPERSAMPLING = 8
MAX_RENDERED_PX = 8192  # the supersampled image's width and height
MAX_SUBSTEPS = 1000  # physics steps per control period
MAX_COMMAND_DELAY_STEPS = 1000  # control periods a command can be late
MAX_JOINT_ACCELERATION = 1e4  # rad/s^2; Franka documents 7.5-20 for the Panda's joints
MAX_VELOCITY_TIME_CONSTANT_S = 10.0  # ten times the servo's own 1 s


def _robot(t: Table, key: str, default: str) -> str | UrdfRobotSpec:
    """A registered robot's name, or a table naming a URDF (``[arm.robot]``, its path as
    given: ``load_cell`` resolves it against the cell file's folder)."""
    if isinstance(t.data.get(key), dict):
        return read_spec(t.table(key))
    return t.choice(key, tuple(ROBOTS.names()), default)


def _q_seed(t: Table, key: str, default: Any) -> Array | None:
    """The IK seed, as many angles as the robot has joints (``load_cell`` counts them)."""
    return t.vector(key, None, default, high=4 * np.pi)


@dataclass(frozen=True, kw_only=True)
class Cell:
    """A robot cell, what a robot experiment's task leaves to the robot it runs on: the
    [arm] and [hand_eye] tables of a cell file (experiments/cells/<name>.toml)."""

    robot: str | UrdfRobotSpec = custom(  # a robot of replicate.robots, or its URDF
        "string or table", Lazy(lambda: f"{', '.join(ROBOTS.names())}, or an [arm.robot] "
        "table naming a URDF (arm.robot.*)"), _robot, DEFAULT_ROBOT, table="arm",
        section=UrdfRobotSpec,
    )  # fmt: skip
    fMo: Pose | None = section(Pose, None, table="arm")  # the fixed target in f (hand mount)
    eMo: Pose | None = section(Pose, None, table="arm")  # the target on the tool (world mount)
    mode: str = choice(ARM_MODES, table="arm")  # dynamic: motors, physics; kinematic: exact
    physics_dt: float = positive(1.0, table="arm")  # the control period: whole physics steps
    q_seed: Array | None = custom(  # the seed (rad) of the IK of the initial pose
        "list of n_joints numbers", f"[{-4 * np.pi:g}, {4 * np.pi:g}]", _q_seed, None,
        table="arm",
    )  # fmt: skip
    joint_margin_deg: float = positive(90.0, 2.0, table="arm")  # nearer a limit: stop
    command_delay_steps: int = integer(0, MAX_COMMAND_DELAY_STEPS, 0, table="arm")
    """The joint velocities applied at step k are those commanded at step k - d (zero
    before): the arm controller's and the link's delay, in control periods."""
    joint_velocity_limits: bool = flag(False, table="arm")
    """The URDF's joint velocity limits enforced: a command beyond them is scaled down as a
    whole (replicate.platforms.actuation; off by default: runs of a shipped study exceed
    them)."""
    max_joint_acceleration: float | None = positive(MAX_JOINT_ACCELERATION, None, table="arm")
    """rad/s^2: each joint's velocity ramps towards the command by at most this times dt per
    control period (none: at once, the paper's setting)."""
    velocity_time_constant_s: float | None = positive(
        MAX_VELOCITY_TIME_CONSTANT_S, None, table="arm"
    )
    """tau (s): the joints track the (ramped) command as a first-order lag (none: at once)."""
    mount: str = choice(MOUNTS, "hand", table="hand_eye")  # the camera on the tool or fixed
    true_eMc: Pose = section(Pose, name="true", table="hand_eye")  # as mounted: mMc, m = e or f
    believed_eMc: Pose | None = section(Pose, None, name="believed", table="hand_eye")
    """The mounting as the cell's own hand-eye calibration found it (None: the true one)."""

    def check(self) -> None:
        """ExperimentError unless the target is placed as the mount needs: fixed at fMo for
        a camera on the tool, on the tool at eMo for a camera fixed in the world."""
        needed, other = ("eMo", "fMo") if self.mount == "world" else ("fMo", "eMo")
        if getattr(self, needed) is None or getattr(self, other) is not None:
            raise ExperimentError(
                f"hand_eye.mount {self.mount!r} places the target at [arm.{needed}] alone: "
                f"state it, and not [arm.{other}]"
            )


@dataclass(frozen=True)
class HandEye:
    """A robot experiment's [hand_eye]: the calibration error of the controller's belief,
    cMc_hat (the believed camera frame in the true one), composed with its cell's believed
    mounting (``believed``)."""

    error: Pose = section(Pose)


def check_cell(name: str, what: str) -> None:
    """ExperimentError (``what``: the key or option) unless ``name`` is a shipped cell or a
    .toml file."""
    if Path(name).suffix != ".toml" and name not in cells():
        raise ExperimentError(
            f"{what}: unknown cell {name!r}; choose one of {', '.join(cells())} or a .toml file"
        )


def _cell_name(t: Table, key: str, default: str) -> str:
    name = t.text(key, default, max_length=1000)
    check_cell(name, key)
    return name


@dataclass(frozen=True, kw_only=True)
class ArmConfig(Cell):
    """A robot experiment's arm: the fields of the cell it runs on (``cell``), the
    controller's believed mounting composed with the experiment's hand-eye error, and the
    experiment's image processing (its [vision] table)."""

    cell: str = custom(  # a shipped cell's name, or a cell file
        "string", f"a cell of {CELLS_DIR.parent.name}/{CELLS_DIR.name}/ by name, or a .toml file",
        _cell_name, DEFAULT_CELL,
    )  # fmt: skip
    believed_eMc: Pose  # as the controller believes it (``believed``)
    renderer: str = choice(RENDERERS, "auto", table="vision")
    supersampling: int = integer(high=MAX_SUPERSAMPLING, table="vision")  # k x, averaged
    image_every: int = integer(0, table="vision")  # log every n-th image on /image (0: none)
    gate_px: float = positive(1e4, table="vision")  # the tracker's search radius
    min_area_px: float = positive(1e8, table="vision")  # the dot detector's blob areas
    max_area_px: float = positive(1e8, table="vision")
    max_missing_frames: int = integer(0, default=0, table="vision")  # held unseen frames
    logged_when_set: ClassVar[tuple[str, ...]] = (
        "command_delay_steps",
        "joint_velocity_limits",
        "max_joint_acceleration",
        "velocity_time_constant_s",
        "cell",
        "eMo",
        "mount",
    )

    @staticmethod
    def read(t: Table) -> ArmConfig:
        """A robot experiment's arm from its file's table ``t`` and the cell it names."""
        hand_eye = t.data.get("hand_eye")
        if "arm" in t.data or (isinstance(hand_eye, dict) and {"true", "believed"} & set(hand_eye)):
            raise ExperimentError(
                "[arm], [hand_eye.true] and [hand_eye.believed] are a cell's: move them to a "
                f"cell file ({CELLS_DIR.parent.name}/{CELLS_DIR.name}/<name>.toml) and name "
                "it with cell = ..."
            )
        name = read_field(ArmConfig, "cell", t)
        cell = load_cell(name, t.ranges)
        error = read_section(HandEye, t, "hand_eye").error
        given = {f.name: getattr(cell, f.name) for f in fields(Cell)}
        given |= {"cell": name, "believed_eMc": believed(cell, error)}
        return read_fields(ArmConfig, t, **given)


def believed(cell: Cell, error: Pose) -> Pose:
    """eMc_hat = eMc' cMc_hat: the cell's believed mounting eMc' (its true one where it
    states none) composed with the error cMc_hat in its camera frame (as
    ``replicate.study`` draws one). Where either rotation is none the other's theta-u is
    kept as stated, not recomputed from the product: its rotation matrix, to the last bit."""
    mounting = cell.true_eMc if cell.believed_eMc is None else cell.believed_eMc
    M = compose(mounting.M, error.M)
    if not mounting.theta_u.any():
        tu = error.theta_u
    elif not error.theta_u.any():
        tu = mounting.theta_u
    else:
        tu = theta_u(M[:3, :3])
    return Pose(M[:3, 3].copy(), np.array(tu, dtype=float))


def cells() -> list[str]:
    """The shipped cells' names (experiments/cells/<name>.toml)."""
    return sorted(p.stem for p in CELLS_DIR.glob("*.toml"))


def cell_path(name: str) -> Path:
    """A cell's file: a shipped cell by name, else the .toml file ``name``."""
    return Path(name) if Path(name).suffix == ".toml" else CELLS_DIR / f"{name}.toml"


def cell_stem(name: str) -> str:
    """What a cell is called in an experiment's name: its file's stem."""
    return cell_path(name).stem


def load_cell(name: str, ranges: dict[str, tuple[str, str, str]] | None = None) -> Cell:
    """Read one cell file (``ranges``, where given, receives its keys' types and ranges
    under CELL_KEYS); a bad one is one ExperimentError line naming the file."""
    path = cell_path(name)
    data = read_toml(path, "cell")
    noted: dict[str, tuple[str, str, str]] = {}
    try:
        t = Table(data, "", noted)
        cell = _with_robot(read_fields(Cell, t), path.parent)
        t.done()
        cell.check()
    except ExperimentError as exc:
        raise ExperimentError(f"cell file {path}: {exc}") from None
    if ranges is not None:
        ranges |= {CELL_KEYS + key: row for key, row in noted.items()}
    return cell


def _with_robot(cell: Cell, folder: Path) -> Cell:
    """The cell with its URDF found (a relative path against the cell file's ``folder``
    first), the robot read from it, and its IK seed checked against the robot's joints."""
    robot = cell.robot
    if isinstance(robot, UrdfRobotSpec):
        found = urdf_path(robot.urdf, folder)
        if found == (folder / robot.urdf).resolve():
            robot = replace(robot, urdf=str(found))
        cell = replace(cell, robot=robot)
    n_joints = len(robot_model(robot).joint_names)
    if cell.q_seed is not None and len(cell.q_seed) != n_joints:
        raise ExperimentError(
            f"arm.q_seed: expected a list of {n_joints} numbers, one per joint of the robot, got "
            f"{len(cell.q_seed)}"
        )
    return cell


def exact_hand_eye(exp: Experiment) -> Experiment:
    """The experiment with the controller believing the true camera mounting, on the tool
    or in the world (the variant ``exact_eMc``). It logs no images: the claims read its
    velocities, poses and points, and an image that is not logged is drawn only around the
    dots (``replicate.rendering``'s ``dots_only``)."""
    config = exp.platform_config
    if not isinstance(config, ArmConfig):
        raise ExperimentError(f"{exp.name}: the exact_eMc variant needs a robot experiment")
    exact = replace(config, believed_eMc=config.true_eMc, image_every=0)
    return replace(exp, platform_config=exact)
