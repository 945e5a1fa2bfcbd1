"""Image processing for the simulated camera: dot detection and dot tracking."""

from replicate.vision.dots import Dots, detect_dots
from replicate.vision.tracking import DotTracker, TrackingAmbiguous, TrackingError, TrackingLost

__all__ = [
    "DotTracker",
    "Dots",
    "TrackingAmbiguous",
    "TrackingError",
    "TrackingLost",
    "detect_dots",
]
