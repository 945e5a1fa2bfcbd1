"""Frame-to-frame correspondence of the servoed dots, by nearest detection within a gate.

The tracker starts from the expected pixels of the dots (the user's initial click, as in
ViSP's ``vpDot2::initClick``; in simulation the projections of the known disc centres at the
initial pose). Each frame, point i takes the one detection j within its gate,
``|d_j - u_i| <= gate`` about its last position. It never guesses: a point with no detection
in its gate is lost (``TrackingLost``); a point with two detections in its gate, or a
detection in the gates of two points, is ambiguous (``TrackingAmbiguous``, checked first).
With ``max_missing`` > 0 a point without a detection is held at its last position for up
to that many consecutive frames (a short occlusion) before it is lost. On failure the
tracked positions are left as they were.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from replicate.geometry import Array


class TrackingError(RuntimeError):
    """A tracking failure; ``points`` are the indices of the tracked points concerned."""

    def __init__(self, message: str, points: list[int]) -> None:
        super().__init__(message)
        self.points = points


class TrackingLost(TrackingError):
    """Some tracked point has no detection within its gate."""


class TrackingAmbiguous(TrackingError):
    """Some tracked point has several detections in its gate, or shares one with another."""


class DotTracker:
    """Nearest-detection tracking of n points (module docstring); ``gate`` in px."""

    def __init__(self, initial_uv: ArrayLike, gate: float, max_missing: int = 0) -> None:
        initial_uv = np.asarray(initial_uv, dtype=float)
        if initial_uv.ndim != 2 or initial_uv.shape[1] != 2 or len(initial_uv) == 0:
            raise ValueError("DotTracker: initial_uv must have shape (n, 2), n >= 1")
        if gate <= 0:
            raise ValueError("DotTracker: the gate must be positive")
        if max_missing < 0:
            raise ValueError("DotTracker: max_missing must be >= 0")
        self._uv = initial_uv.copy()
        self.gate = float(gate)
        self.max_missing = max_missing
        self._missing = np.zeros(len(initial_uv), dtype=int)
        self.held: tuple[int, ...] = ()
        """The points held at their last position by the last update (no detection)."""

    @property
    def positions(self) -> Array:
        """The last pixel positions (n, 2) of the tracked points."""
        return self._uv.copy()

    def update(self, detections: ArrayLike) -> Array:
        """Matches the detections (m, 2) to the tracked points and returns their new positions
        (n, 2), row i for point i; raises ``TrackingAmbiguous`` or ``TrackingLost``."""
        detections = np.asarray(detections, dtype=float).reshape(-1, 2)
        distance = np.linalg.norm(self._uv[:, None, :] - detections[None, :, :], axis=-1)
        in_gate = distance <= self.gate
        per_point = in_gate.sum(axis=1)
        shared = in_gate[:, in_gate.sum(axis=0) > 1].any(axis=1)
        ambiguous = np.flatnonzero((per_point > 1) | shared).tolist()
        if ambiguous:
            raise TrackingAmbiguous(
                f"tracking: points {ambiguous} have ambiguous detections within {self.gate:g} px",
                ambiguous,
            )
        found = per_point == 1
        missing = np.where(found, 0, self._missing + 1)
        lost = np.flatnonzero(missing > self.max_missing).tolist()
        if lost:
            held = f" for more than {self.max_missing} frame(s)" if self.max_missing else ""
            raise TrackingLost(
                f"tracking: points {lost} have no detection within {self.gate:g} px{held}", lost
            )
        self._missing = missing
        self._uv[found] = detections[np.argmax(in_gate[found], axis=1)]
        self.held = tuple(np.flatnonzero(~found).tolist())
        return self._uv.copy()
