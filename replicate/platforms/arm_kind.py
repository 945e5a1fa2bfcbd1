"""``platform = "arm"`` as a kind of platform: its sections read by ArmConfig
(replicate.platforms.arm_config, without importing pybullet, so that every experiment file
is checked the same way before anything runs), its runs built by replicate.platforms.arm,
imported when a run starts."""

from __future__ import annotations

from typing import TYPE_CHECKING

from replicate.config import ExperimentError, Table
from replicate.platforms.arm_config import MAX_RENDERED_PX, MAX_SUBSTEPS, ArmConfig

if TYPE_CHECKING:
    from replicate.experiment import Experiment
    from replicate.platforms.kinds import Built


class ArmKind:
    """``platform = "arm"``: a camera on a simulated robot's tool, or fixed in the world
    and looking at the target the tool carries (the cell's mount), sensed through rendered
    images (replicate.platforms.arm)."""

    renders = True
    config = ArmConfig  # its sections' fields

    def read(self, t: Table) -> ArmConfig:
        return ArmConfig.read(t)

    def check(self, exp: Experiment) -> None:
        """What spans sections: a whole number of physics steps per control period, at
        most MAX_SUBSTEPS of them, and a supersampled image of at most MAX_RENDERED_PX."""
        config: ArmConfig = exp.platform_config
        substeps = exp.control.dt / config.physics_dt
        if abs(substeps - round(substeps)) > 1e-9 or not 1 <= round(substeps) <= MAX_SUBSTEPS:
            raise ExperimentError(
                f"control.dt must be a whole multiple (1 to {MAX_SUBSTEPS}) of arm.physics_dt "
                f"of the cell {config.cell} ({exp.control.dt} / {config.physics_dt} = "
                f"{substeps:.4g})"
            )
        size = max(exp.camera.width, exp.camera.height) * config.supersampling
        if size > MAX_RENDERED_PX:
            raise ExperimentError(
                f"vision.supersampling: the rendered image would be {size} px wide, more than "
                f"{MAX_RENDERED_PX}; lower the supersampling or the image size"
            )

    def build(self, exp: Experiment) -> Built:
        """The arm of ``exp``; a start it refuses (unreachable, a disc outside the image)
        names the experiment and its cell."""
        from replicate.platforms.arm import build

        try:
            return build(exp)
        except ExperimentError as exc:
            cell = exp.platform_config.cell
            raise ExperimentError(f"{exp.name} on the cell {cell}: {exc}") from None


ARM = ArmKind()
