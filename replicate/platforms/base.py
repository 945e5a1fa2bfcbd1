"""What the servo loop needs of a platform: observe the scene, apply a camera velocity."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from replicate.geometry import Array


@dataclass
class Observation:
    """One look at the scene: the image where the platform renders one, and the truth the
    log records (never used by the controller): the pose of the current camera in the
    desired camera frame, c*Mc, and the servoed points in the current camera frame."""

    cdMc: Array
    points_c: Array
    image: NDArray[np.uint8] | None = None
    telemetry: dict[str, tuple[dict[str, Any], dict[str, Any]]] = field(default_factory=dict)
    """Extra channels of the platform: topic -> (JSON schema, payload)."""
    stop: tuple[str, str] | None = None
    """(status, reason) when the platform cannot go on (a joint at its limit)."""


class Platform(Protocol):
    """A camera that moves: the free-flying camera or the camera on the arm."""

    def observe(self) -> Observation:
        """The scene as the camera sees it now."""
        ...

    def observe_desired(self) -> Observation:
        """The scene seen from the desired camera pose (for the desired features)."""
        ...

    def apply(self, v_c: Array) -> None:
        """Hold the camera velocity v_c = (v, w) (camera frame) for one control period."""
        ...

    def close(self) -> None:
        """Release what the platform holds (a physics session)."""
        ...
