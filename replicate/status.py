"""How a run ends: one status type for the servo loop, the batch simulator, the sweep, the
studies and the analysis, and the one definition of "another global minimum".

The loop stops on the controller's own information (the measured error, the matrix it
inverts, the platform's joints); a run that converged in the image is then told apart,
from the simulator's truth (the final camera pose, never given to the controller), as
having reached the desired pose or another global minimum of the image error: the
paper's A2 and A6 with s_pp, 0.987 m and 21.4 deg away.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike


class Status(StrEnum):
    """The outcome of a run, written on its last /servo message."""

    CONVERGED = "converged"  # |e| < tolerance at the desired pose
    OTHER_MINIMUM = "other_minimum"  # |e| < tolerance, the camera elsewhere (see below)
    MAX_STEPS = "max_steps"  # stop.max_steps reached first
    DIVERGED = "diverged"  # |e| grew past stop.divergence |e0|, or became non-finite
    SINGULAR = "singular"  # cond(Lhat) or cond(L_v) over its bound
    LOST_FEATURE = "lost_feature"  # a point behind the camera, out of the image or untracked
    JOINT_LIMIT = "joint_limit"  # a joint within arm.joint_margin_deg of its limit
    INTERRUPTED = "interrupted"  # SIGINT or SIGTERM


OTHER_MINIMUM_M = 0.01
OTHER_MINIMUM_DEG = 1.0
"""A run whose image error converged with the camera farther than 1 cm or 1 degree from the
desired pose has reached another global minimum: ten times the bounds of REACHED_M /
REACHED_DEG, far beyond what the rendered images resolve (at most 0.42 mm and 0.042 deg
on the robot runs) and far below the paper's other minimum (0.987 m)."""

REACHED_M = 1e-3
REACHED_DEG = 0.1
"""The claims' bound "reached the desired pose": within 1 mm and 0.1 degree of it."""


def final_status(status: Status | str, translation_m: ArrayLike, rotation_deg: ArrayLike):
    """``status`` of the stopping rule, with a convergence farther than OTHER_MINIMUM_M or
    OTHER_MINIMUM_DEG from the desired pose named ``other_minimum``; vectorised (arrays of
    status strings and pose errors give an array of statuses)."""
    far = (np.asarray(translation_m) > OTHER_MINIMUM_M) | (
        np.asarray(rotation_deg) > OTHER_MINIMUM_DEG
    )
    converged = np.asarray(status) == Status.CONVERGED
    if np.ndim(converged) == 0:
        return Status.OTHER_MINIMUM if converged and far else Status(status)
    return np.where(converged & far, Status.OTHER_MINIMUM.value, np.asarray(status))


def reached(translation_m: ArrayLike, rotation_deg: ArrayLike) -> ArrayLike:
    """Whether final pose errors are within REACHED_M and REACHED_DEG."""
    return (np.asarray(translation_m) < REACHED_M) & (np.asarray(rotation_deg) < REACHED_DEG)
