"""Claims on where the camera went and how the image points moved: the cylinder of
singularities, the camera path, the image paths, and the conditioning at the start.

The cylinder of singularities (docs/conventions.md §4): its section is the circle through the three
points
(centre C, radius r, normal n, in the target frame o); the camera centre c_o is on it when
its distance to the axis, ``rho = |(c_o - C) - ((c_o - C) . n) n|``, equals r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replicate.analysis.claims.base import Check, Evidence, Run
from replicate.analysis.claims.series import sign_changes
from replicate.config import bound
from replicate.geometry import Array, circumcircle, inverse, pose, transform_points


def axis_distance(ev: Evidence, run: Run) -> tuple[Array, float]:
    """rho at every step, and r."""
    pose_frame = run.log.frames["/camera_pose"]
    cdMc = pose(
        pose_frame[["tx", "ty", "tz"]].to_numpy(float),
        pose_frame[["tux", "tuy", "tuz"]].to_numpy(float),
    )
    c_o = transform_points(inverse(ev.exp.cdMo.M), cdMc[:, :3, 3])
    centre, r, n = circumcircle(ev.exp.points[:3])
    offset = c_o - centre
    radial = offset - (offset @ n)[:, None] * n
    return np.linalg.norm(radial, axis=1), r


@dataclass(frozen=True)
class CrossesCylinder(Check):
    """The camera centre crosses the cylinder of singularities."""

    min_crossings: int = bound(1, 1, 1000)  # crossings of the cylinder

    def criterion(self) -> str:
        return (
            f"rho - r, the camera centre's distance to the cylinder's axis less its radius "
            f"(target frame), changes sign at least {self.min_crossings} time(s)"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        rho, r = axis_distance(ev, run)
        crossings = sign_changes(rho - r, 0.0)
        measured = (
            f"rho/r from {rho[0] / r:.3f} (min {rho.min() / r:.3f}, max {rho.max() / r:.3f}) "
            f"to {rho[-1] / r:.3f}: {crossings} crossing(s)"
        )
        return measured, crossings >= self.min_crossings


@dataclass(frozen=True)
class CameraPath(Check):
    """A near-straight camera path: its length over the start-to-end distance."""

    max_ratio: float = bound(1.05, 1.0, 100.0)  # path length over straight distance

    def criterion(self) -> str:
        return f"camera path length at most {self.max_ratio:g} times the straight distance"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        ratio = run.row["path_ratio"]
        return f"path/straight = {ratio:.4f}", bool(ratio <= self.max_ratio)


@dataclass(frozen=True)
class StraighterPath(Check):
    """A straighter camera path than s_pp's."""

    needs_sets = ("pp",)

    def criterion(self) -> str:
        return "camera path/straight ratio below s_pp's"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        mine, theirs = run.row["path_ratio"], self.other(ev, "pp").row["path_ratio"]
        return f"{mine:.4f} against s_pp's {theirs:.4f}", bool(mine < theirs)


@dataclass(frozen=True)
class StraightImagePaths(Check):
    """Near-straight image paths: each point's largest distance to the segment from its
    first to its last pixel, over that segment's length (``metrics``)."""

    max_rel: float = bound(0.05, 0.0, 10.0)  # deviation over the segment's length

    def criterion(self) -> str:
        return (
            f"every point's image path within {100 * self.max_rel:g} % of its length of the "
            "segment from its first to last pixel"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        rel = run.row["image_deviation_rel"]
        measured = f"{run.row['image_deviation_px']:.2f} px, {100 * rel:.1f} % of the path"
        return measured, bool(np.isfinite(rel) and rel <= self.max_rel)


@dataclass(frozen=True)
class CondAtStart(Check):
    """cond(L_v) at the start as the paper prints it."""

    paper: float = bound(70.0, 1.0, 1e12)  # the paper's value
    tolerance: float = bound(0.2, 0.0, 10.0)  # relative difference

    def criterion(self) -> str:
        return (
            f"cond(L_v) at step 0 within {100 * self.tolerance:g} % of the paper's {self.paper:g}"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        cond = float(run.servo["cond_Lv"].iloc[0])
        return f"cond(L_v) = {cond:.4g} at step 0", abs(cond / self.paper - 1) <= self.tolerance
