"""The arm's low-level joint velocity controller: the joint velocities its drives apply in a
control period, from those the servo commands (after the command delay, ``replicate.delay``).

Three stages, in this order, each off by default and turned on by its key (``ArmConfig``):

1. **velocity limits** (``[arm] joint_velocity_limits``): a command beyond the URDF's
   ``<limit velocity>`` of some joint is scaled down as a whole,
   ``dq / max_i(|dq_i| / dq_max,i)``, as ViSP's vpRobot::saturateVelocities does: the
   end-effector twist keeps its direction and loses speed, where clipping joint by joint
   would turn the camera off the commanded direction. Off by default (measured): the
   shipped robot runs (B1-B5 and their exact_eMc variants) command at most 0.14 of these
   limits on the Viper and 0.73 on the Panda (its B2, lightly damped at the start), but
   runs of the shipped study initial_pose_B4 that end at a joint limit or with a lost dot
   command up to 36 times them, so that enforcing them would change its rows.
2. **acceleration limit** (``[arm] max_joint_acceleration`` A, rad/s^2): a reference
   velocity moves towards the limited command by at most ``A dt`` per joint and period,
   each joint's drive ramping on its own as an axis controller does.
3. **first-order tracking** (``[arm] velocity_time_constant_s`` tau): the applied velocity
   follows the reference with ``tau d(dq)/dt = ref - dq``, discretised exactly for a
   reference held over the period: ``dq += (ref - dq)(1 - exp(-dt / tau))``.

Both dynamic stages act once per control period, the rate at which the servo sends a
command: the kinematic mode integrates the applied velocity exactly, and the dynamic mode's
motors take it as their target for the period's physics substeps, reaching it within a few
of them (so inside a period the physics sees a velocity step of at most ``A dt``). The
stages keep the earlier ones' bounds: the ramp moves between two velocities within the
limits, the lag's output is a convex combination of references (each within the limits,
each changing by at most ``A dt``), so the applied velocity stays within the limits and
changes by at most ``A dt`` per period too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from replicate.geometry import Array

if TYPE_CHECKING:
    from replicate.platforms.arm_config import ArmConfig


@dataclass
class Actuation:
    """The controller's state, one period at a time: ``actuation(dq_commanded)`` returns the
    joint velocities (rad/s) applied over the period."""

    velocity_limits: Array | None  # (n,) rad/s; None: not enforced
    max_acceleration: float | None  # rad/s^2; None: no ramp
    time_constant: float | None  # s; None: tracked at once
    dt: float  # the control period (s)
    joints: int  # how many joints it drives, at rest before the first command
    reference: Array = field(init=False)  # the ramp's output
    dq: Array = field(init=False)  # the velocities applied last period

    def __post_init__(self) -> None:
        self.reference = self.dq = np.zeros(self.joints)

    @property
    def acts(self) -> bool:
        """Whether any stage is on (else the command is applied as it is)."""
        stages = (self.velocity_limits, self.max_acceleration, self.time_constant)
        return any(stage is not None for stage in stages)

    def __call__(self, dq_commanded: Array) -> Array:
        reference = self.limited(dq_commanded)
        if self.max_acceleration is not None:
            step = self.max_acceleration * self.dt
            reference = self.reference + np.clip(reference - self.reference, -step, step)
        self.reference = dq = reference
        if self.time_constant is not None:
            dq = self.dq - (reference - self.dq) * np.expm1(-self.dt / self.time_constant)
        self.dq = dq
        return dq

    def limited(self, dq: Array) -> Array:
        """``dq`` scaled down as a whole to the velocity limits, or as it is within them."""
        if self.velocity_limits is None:
            return dq
        excess = float(np.max(np.abs(dq) / self.velocity_limits))
        return dq / excess if excess > 1.0 else dq


def actuation_for(config: ArmConfig, velocity_limits: Array, dt: float) -> Actuation:
    """The controller of an arm with these URDF limits, configured by its [arm] keys."""
    return Actuation(
        velocity_limits if config.joint_velocity_limits else None,
        config.max_joint_acceleration,
        config.velocity_time_constant_s,
        dt,
        len(velocity_limits),
    )
