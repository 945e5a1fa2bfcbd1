"""Dark discs on a light background: detection and sub-pixel centroids.

Blobs are the connected components (8-connectivity) of the pixels darker than a threshold,
kept when their pixel count lies within area bounds. Each blob's centroid is the
intensity-weighted centroid over its region (the blob grown by ``margin`` px, so that the
partly covered edge pixels count), with weights ``w = max(b - I, 0)``: ``255 - I`` less the
background's ``255 - b``, ``b`` the median gray level of a ring around the region. The
centroid is the ratio of image moments ``(m10 / m00, m01 / m00)`` (as ViSP's vpDot2), in
OpenCV's pixel convention (the centre of the top-left pixel is (0, 0)). Blobs whose region
reaches the image border are dropped: a cut disc has a biased centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from replicate.geometry import Array


@dataclass(frozen=True)
class Dots:
    """Detected blobs: centroids (n, 2) in px (u, v) and areas (n,) in pixels below threshold."""

    centroids: Array
    areas: NDArray[np.int64]


def detect_dots(
    gray: NDArray[np.uint8],
    min_area: int,
    max_area: int,
    threshold: int = 128,
    margin: int = 2,
    ring: int = 2,
) -> Dots:
    """The dark blobs of a grayscale image with ``min_area <= area <= max_area`` (module
    docstring), in the order of OpenCV's connected-component labels (raster order)."""
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise ValueError("detect_dots: expected a 2-D uint8 grayscale image")
    dark = (gray < threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    grow = margin + ring
    kernel_region = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2)
    kernel_ring = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1,) * 2)
    H, W = gray.shape
    centroids, areas = [], []
    for label in range(1, n):
        x, y, w, h, area = stats[label]
        if not min_area <= area <= max_area:
            continue
        x0, y0, x1, y1 = x - grow, y - grow, x + w + grow, y + h + grow
        if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
            continue
        crop_labels = labels[y0:y1, x0:x1]
        crop = gray[y0:y1, x0:x1].astype(np.float32)
        blob = (crop_labels == label).astype(np.uint8)
        free = (crop_labels == label) | (crop_labels == 0)  # not another blob
        region = cv2.dilate(blob, kernel_region).astype(bool) & free
        around = cv2.dilate(blob, kernel_ring).astype(bool) & free & ~region
        background = np.median(crop[around]) if around.any() else 255.0
        weights = np.where(region, np.maximum(background - crop, 0.0), 0.0)
        m = cv2.moments(weights.astype(np.float32))
        if m["m00"] <= 0:
            continue
        centroids.append((x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"]))
        areas.append(area)
    return Dots(np.array(centroids, dtype=float).reshape(-1, 2), np.array(areas, dtype=np.int64))
