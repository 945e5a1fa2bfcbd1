"""The log channel /image_annotations (foxglove.ImageAnnotations), drawn by Foxglove's Image
panel over /image on every step that logs an image:

- the detected dots (green points): the measurement's pixels, held points included;
- the desired dots (red points): the desired unit vectors the feature set was built at
  (``FeatureSet.p_star``, from the desired image's measurement) projected through the camera;
- the tracker's gates (blue circles): its search radius ``Measurement.gate_px`` about the
  pixels where it looked for each dot, ``Measurement.gate_centres`` (its last positions);
- each dot's trajectory so far (yellow line strips): its measured pixels since step 0.

Nothing here reads the simulator's truth: only the measurement, the features and the camera.
A trajectory keeps at most ``MAX_VERTICES`` vertices (``foxglove.Thinned``): past that, every
other one is dropped and the step between vertices doubles, so that a message stays small
however long the run (its last vertex is always the current pixel).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from replicate import foxglove
from replicate.channels import Channel, Step

MAX_VERTICES = 64
DETECTED = foxglove.color(0.1, 0.9, 0.1)
DESIRED = foxglove.color(1.0, 0.2, 0.2)
GATE = foxglove.color(0.3, 0.6, 1.0)
TRAJECTORY = foxglove.color(1.0, 0.85, 0.0)
DOT_PX = 6.0  # the drawn size of a dot (px)


class ImageAnnotator:
    """The payload of /image_annotations: a step's annotations, or None on a step that logs
    no image. It follows one run at a time, from its step 0 (the loop's order: a new run
    starts at k = 0 and the trajectories with it)."""

    def __init__(self) -> None:
        self._trajectories = foxglove.Thinned(MAX_VERTICES)

    def __call__(self, step: Step) -> dict[str, Any] | None:
        if step.k == 0:
            self._trajectories = foxglove.Thinned(MAX_VERTICES)
        if step.meas is not None:
            self._trajectories.add(step.k, step.meas.pixels)
        if step.image is None:
            return None
        return self.annotations(step)

    def annotations(self, step: Step) -> dict[str, Any]:
        """foxglove.ImageAnnotations of the step."""
        t, meas = step.t, step.meas
        circles: list[dict[str, Any]] = []
        history = self._trajectories.items()
        strips = np.stack(history, axis=1) if history else []
        points = [foxglove.points(t, foxglove.LINE_STRIP, s, TRAJECTORY, 1.5) for s in strips]
        if step.features.p_star is not None:
            desired = step.camera.project(step.features.p_star)
            points.append(foxglove.points(t, foxglove.POINTS, desired, DESIRED, DOT_PX))
        if meas is not None:
            points.append(foxglove.points(t, foxglove.POINTS, meas.pixels, DETECTED, DOT_PX))
            if meas.gate_centres is not None:
                circles = [foxglove.circle(t, c, meas.gate_px, GATE) for c in meas.gate_centres]
        return {"circles": circles, "points": points, "texts": []}


CHANNEL = Channel("/image_annotations", foxglove.IMAGE_ANNOTATIONS, ImageAnnotator())
"""Registered in replicate.channels.CHANNELS as ``image_annotations``."""
