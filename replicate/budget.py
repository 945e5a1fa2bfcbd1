"""An error budget: what a realistic cell gets wrong beside the hand-eye calibration, stated
in a file (experiments/budgets/<name>.toml, each number with its source), and the variant
``realistic`` of a robot experiment that applies the shipped one (``REALISTIC``).

The budget's camera errors are the controller's belief against the true camera: the
believed focal lengths are ``(1 + focal_error)`` times the true ones, its principal point
``principal_point_px`` off the true one in the direction ``principal_point_direction_deg``
(from +u towards +v), and the true lens has the radial distortion ``k1`` more than the
controller believes (a perspective camera's; the unified model has none). [sensing] and the
[arm] actuation keys are those of an experiment (``Sensing``) and of a cell (``Cell``),
with their ranges, and replace the experiment's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replicate import shipped
from replicate.cameras import CameraModel
from replicate.cameras.perspective import MAX_RADIAL, PerspectiveCamera
from replicate.config import (
    ExperimentError,
    Table,
    default_of,
    like,
    number,
    read_fields,
    section,
)  # fmt: skip
from replicate.files import read_toml
from replicate.platforms.arm_config import ArmConfig, Cell
from replicate.sensing import Sensing

if TYPE_CHECKING:
    from replicate.experiment import Experiment

BUDGETS_DIR = shipped.EXPERIMENTS_DIR / "budgets"
BUDGET_KEYS = "<budget>."
"""The prefix of a budget file's keys in docs/experiment-format.md."""
REALISTIC = "calibrated"
"""The budget of the variant ``realistic``: experiments/budgets/calibrated.toml."""
MAX_FOCAL_ERROR = 0.5  # relative: a focal length believed half or 1.5 times the true one
MAX_PRINCIPAL_POINT_PX = 100.0  # a sixth of the paper's 640 px image


def _arm(name: str) -> Any:
    """A field with the key (in [arm]) and the default of the cell's field ``name``."""
    return like(Cell, name, default_of(next(f for f in fields(Cell) if f.name == name)))


@dataclass(frozen=True)
class Budget:
    """A budget file's [camera], [sensing] and [arm] tables (module docstring)."""

    focal_error: float = number(-MAX_FOCAL_ERROR, MAX_FOCAL_ERROR, 0.0, table="camera")
    principal_point_px: float = number(0.0, MAX_PRINCIPAL_POINT_PX, 0.0, table="camera")
    principal_point_direction_deg: float = number(-180.0, 180.0, 0.0, table="camera")
    k1: float = number(-MAX_RADIAL, MAX_RADIAL, 0.0, table="camera")  # true minus believed
    sensing: Sensing = section(Sensing, Sensing())
    command_delay_steps: int = _arm("command_delay_steps")
    joint_velocity_limits: bool = _arm("joint_velocity_limits")
    max_joint_acceleration: float | None = _arm("max_joint_acceleration")
    velocity_time_constant_s: float | None = _arm("velocity_time_constant_s")

    def cameras(
        self, camera: CameraModel, believed: CameraModel
    ) -> tuple[CameraModel, CameraModel | None]:
        """The true camera (``camera`` with the lens error) and the one the controller
        believes (``believed`` with the intrinsics' errors; None: the true one)."""
        true = camera
        if isinstance(camera, PerspectiveCamera) and self.k1:
            true = replace(camera, k1=camera.k1 + self.k1)
        angle = math.radians(self.principal_point_direction_deg)
        off, scale = self.principal_point_px, 1.0 + self.focal_error
        erred = replace(believed, fu=believed.fu * scale, fv=believed.fv * scale,
                        u0=believed.u0 + off * math.cos(angle),
                        v0=believed.v0 + off * math.sin(angle))  # fmt: skip
        return true, None if erred == true else erred


ACTUATION = tuple(f.name for f in fields(Budget) if f.name in {c.name for c in fields(Cell)})
"""The budget's fields that are a cell's [arm] keys."""


def budget_path(name: str) -> Path:
    """A budget's file: a shipped budget by name, else the .toml file ``name``."""
    return Path(name) if Path(name).suffix == ".toml" else BUDGETS_DIR / f"{name}.toml"


def load_budget(name: str, ranges: dict[str, tuple[str, str, str]] | None = None) -> Budget:
    """Read one budget file (``ranges``, where given, receives its keys' types and ranges
    under BUDGET_KEYS); a bad one is one ExperimentError line naming the file."""
    path = budget_path(name)
    noted: dict[str, tuple[str, str, str]] = {}
    try:
        t = Table(read_toml(path, "budget"), "", noted)
        budget = read_fields(Budget, t)
        t.done()
    except ExperimentError as exc:
        raise ExperimentError(f"budget file {path}: {exc}") from None
    if ranges is not None:
        ranges |= {BUDGET_KEYS + key: row for key, row in noted.items()}
    return budget


def with_budget(exp: Experiment, budget: Budget, where: str) -> Experiment:
    """``exp`` with ``budget`` applied (``where``: what refusals name). It logs no images:
    the claims read its velocities, poses and points (``exact_hand_eye``)."""
    config = exp.platform_config
    if not isinstance(config, ArmConfig):
        raise ExperimentError(f"{exp.name}: {where} needs a robot experiment")
    try:
        camera, believed = budget.cameras(exp.camera, exp.believed_camera or exp.camera)
    except ExperimentError as exc:  # a lens that folds the image
        raise ExperimentError(f"{where}: {exc}") from None
    arm = {name: getattr(budget, name) for name in ACTUATION}
    return replace(
        exp, camera=camera, believed_camera=believed, sensing=budget.sensing,
        platform_config=replace(config, image_every=0, **arm),
    )  # fmt: skip


def realistic(exp: Experiment) -> Experiment:
    """The variant ``realistic``: ``exp`` with the shipped budget ``REALISTIC``."""
    return with_budget(exp, load_budget(REALISTIC), f"the realistic variant ({REALISTIC})")
