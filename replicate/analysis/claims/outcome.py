"""Claims on how a run ended and how fast the camera translated, read from its row of
``metrics.analyze``. How a run ended is its outcome, ``replicate.status``'s
(``other_minimum`` included), never redefined here.
"""

from __future__ import annotations

from dataclasses import dataclass

from replicate.analysis.claims.base import Check, Evidence, Run
from replicate.config import bound
from replicate.status import (
    OTHER_MINIMUM_DEG,
    OTHER_MINIMUM_M,
    REACHED_DEG,
    REACHED_M,
    Status,
    reached,
)


def final_pose(run: Run) -> str:
    r = run.row
    return f"{r['final_translation_mm']:.4g} mm, {r['final_rotation_deg']:.4g} deg from c*"


@dataclass(frozen=True)
class Converges(Check):
    """The run converged at the desired pose."""

    def criterion(self) -> str:
        return (
            f"outcome {Status.CONVERGED}, final pose within {1e3 * REACHED_M:g} mm and "
            f"{REACHED_DEG:g} deg"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        r = run.row
        near = reached(1e-3 * r["final_translation_mm"], r["final_rotation_deg"])
        return f"{r['outcome']}, {final_pose(run)}", r["outcome"] == Status.CONVERGED and near


@dataclass(frozen=True)
class OtherMinimum(Check):
    """The image error converged with the camera elsewhere: another global minimum."""

    def criterion(self) -> str:
        return (
            f"outcome {Status.OTHER_MINIMUM}: |e| converged with the camera more than "
            f"{1e3 * OTHER_MINIMUM_M:g} mm or {OTHER_MINIMUM_DEG:g} deg from c*"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        r = run.row
        measured = f"{r['outcome']}, |e| = {r['final_e']:.3g}, camera {final_pose(run)}"
        return measured, r["outcome"] == Status.OTHER_MINIMUM


def _max_v(run: Run) -> tuple[str, float]:
    v = run.row["max_v_m_s"]
    return f"max |v| = {v:.3g} m/s", v


@dataclass(frozen=True)
class RotationOnly(Check):
    """No translation at all: the translational velocity numerically zero."""

    max_v_m_s: float = bound(1e-9, 0.0, 1.0)  # translational velocity (m/s)

    def criterion(self) -> str:
        return f"translational velocity below {self.max_v_m_s:g} m/s at every step"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        measured, v = _max_v(run)
        return measured, v < self.max_v_m_s


@dataclass(frozen=True)
class Translates(Check):
    """The camera translates although the displacement is a rotation."""

    min_v_m_s: float = bound(0.1, 0.0, 100.0)  # translational velocity (m/s)

    def criterion(self) -> str:
        return f"translational velocity above {self.min_v_m_s:g} m/s"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        measured, v = _max_v(run)
        return measured, v > self.min_v_m_s


@dataclass(frozen=True)
class SmallTranslation(Check):
    """Small translational velocities: below ``max_v_m_s``, and not zero unless
    ``min_v_m_s`` is 0 (no lower bound, where another claim shows them)."""

    min_v_m_s: float = bound(1e-9, 0.0, 1.0)  # translational velocity (m/s); 0: no lower bound
    max_v_m_s: float = bound(5e-3, 0.0, 1.0)  # translational velocity (m/s)

    def criterion(self) -> str:
        below = f"translational velocity below {1e3 * self.max_v_m_s:g} mm/s"
        return below if self.min_v_m_s == 0 else f"{below}, nonzero (> {self.min_v_m_s:g} m/s)"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        measured, v = _max_v(run)
        return measured, self.min_v_m_s <= v < self.max_v_m_s
