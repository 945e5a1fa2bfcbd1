"""The paper's claims (``[paper.claims]`` of each experiment file), checked on a run's row
of ``metrics.analyze``. Every check states its bound; a claim without one is reported as
not checked rather than guessed. How a run ended is its outcome, ``replicate.status``'s
(``other_minimum`` included), never redefined here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from replicate.status import (
    OTHER_MINIMUM_DEG,
    OTHER_MINIMUM_M,
    REACHED_DEG,
    REACHED_M,
    Status,
    reached,
)

ZERO_V_M_S = 1e-9  # a translational velocity below this is numerically zero
TRANSLATES_M_S = 0.1  # s_pp under a pure rotation: translational velocities, > 0.1 m/s
SMALL_V_M_S = 5e-3  # B1: small translational velocities, below 5 mm/s (and not zero)
STRAIGHT_REL = 0.05  # B2: each image path within 5 % of its length of a straight segment

Row = dict[str, Any]


@dataclass(frozen=True)
class Claim:
    """One claim checked on one run: ``passed`` is None when there is no check for it."""

    name: str
    criterion: str
    measured: str
    passed: bool | None


def _converges(r: Row) -> tuple[str, bool]:
    measured = (
        f"{r['outcome']}, {r['final_translation_mm']:.4g} mm, {r['final_rotation_deg']:.4g} deg"
    )
    near = reached(1e-3 * r["final_translation_mm"], r["final_rotation_deg"])
    return measured, bool(r["outcome"] == Status.CONVERGED and near)


def _other_minimum(r: Row) -> tuple[str, bool]:
    measured = (
        f"{r['outcome']}, |e| = {r['final_e']:.3g}, {r['final_translation_mm']:.1f} mm, "
        f"{r['final_rotation_deg']:.1f} deg"
    )
    return measured, r["outcome"] == Status.OTHER_MINIMUM


def _max_v(test: Callable[[float], bool]) -> Callable[[Row], tuple[str, bool]]:
    return lambda r: (f"max |v| = {r['max_v_m_s']:.3g} m/s", bool(test(r["max_v_m_s"])))


def _straight(r: Row) -> tuple[str, bool]:
    rel = r["image_deviation_rel"]
    measured = f"{r['image_deviation_px']:.2f} px, {100 * rel:.1f} % of the path"
    return measured, bool(np.isfinite(rel) and rel <= STRAIGHT_REL)


CHECKS: dict[str, tuple[str, Callable[[Row], tuple[str, bool]]]] = {
    "converges": (
        f"outcome {Status.CONVERGED}, final pose within {1e3 * REACHED_M:g} mm and "
        f"{REACHED_DEG:g} deg",
        _converges,
    ),
    "rotation_only": (
        f"translational velocity below {ZERO_V_M_S:g} m/s at every step",
        _max_v(lambda v: v < ZERO_V_M_S),
    ),
    "translates": (
        f"translational velocity above {TRANSLATES_M_S:g} m/s (oscillations not checked)",
        _max_v(lambda v: v > TRANSLATES_M_S),
    ),
    "other_minimum": (
        f"outcome {Status.OTHER_MINIMUM}: |e| converged with the camera more than "
        f"{1e3 * OTHER_MINIMUM_M:g} mm or {OTHER_MINIMUM_DEG:g} deg from c*",
        _other_minimum,
    ),
    "small_translation": (
        f"translational velocity nonzero (> {ZERO_V_M_S:g} m/s) and below "
        f"{SMALL_V_M_S * 1e3:g} mm/s",
        _max_v(lambda v: ZERO_V_M_S < v < SMALL_V_M_S),
    ),
    "straight_image_paths": (
        "every point's image path within "
        f"{100 * STRAIGHT_REL:g} % of its length of the segment from its first to last pixel",
        _straight,
    ),
}


def check(name: str, row: Row) -> Claim:
    """The claim ``name`` checked on the run ``row``."""
    if name not in CHECKS:
        return Claim(name, "no automatic check", "-", None)
    criterion, test = CHECKS[name]
    measured, passed = test(row)
    return Claim(name, criterion, measured, passed)
