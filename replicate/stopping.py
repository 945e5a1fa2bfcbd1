"""The stopping rules of a run, one function for the servo loop and the batch simulator.

On each measured step, in this order: ``diverged`` when |e| is not finite or exceeds
``divergence`` |e0|; ``converged`` when |e| < ``tolerance``; ``singular`` when cond(L_v)
exceeds ``max_cond_Lv`` (sets with an L_v block) or cond(Lhat) exceeds ``singular_cond``.
A step with no measurement (a point lost) stops as ``lost_feature`` before any of them;
after them come the platform's own stop (a joint at its limit), an interrupt, and
``max_steps`` once ``k`` reaches it (replicate.servo).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from replicate.config import Table
from replicate.geometry import Array
from replicate.status import Status

CODES: tuple[Status | None, ...] = (None, *Status)
"""The rule answers with int8 codes, indices into CODES (batches of runs stay compact);
code 0 (RUNNING) is a run that goes on."""
RUNNING = 0


def code(status: Status) -> int:
    """The int8 code of a status."""
    return CODES.index(status)


Exceeds = Callable[[np.ndarray, float], np.ndarray]
"""``exceeds(rows, threshold)``: whether a condition number is over ``threshold`` for the
runs ``rows`` (a mask); asked only for runs still going, so a batch may bound it cheaply
before computing it."""


MAX_STEPS = 1_000_000  # a run's steps: bounds its time and its log
MAX_COND = 1e16  # condition-number bounds: beyond 1/eps every matrix is singular


@dataclass(frozen=True)
class Stop:
    """The [stop] section of an experiment file."""

    tolerance: float  # converged when |e| < tolerance
    max_steps: int
    divergence: float  # diverged when |e| > divergence |e0|
    singular_cond: float  # singular when cond(Lhat) > singular_cond
    in_image: bool  # a point leaving the image is lost
    max_cond_Lv: float | None = None  # singular when cond(L_v) > max_cond_Lv (sets with L_v)

    @staticmethod
    def read(t: Table) -> Stop:
        s = t.table("stop")
        stop = Stop(
            s.positive("tolerance"), s.count("max_steps", maximum=MAX_STEPS),
            s.positive("divergence"), s.positive("singular_cond", MAX_COND),
            s.flag("in_image"), s.positive("max_cond_Lv", MAX_COND, None),
        )  # fmt: skip
        s.done()
        return stop


DIVERGED, CONVERGED, SINGULAR = (
    code(s) for s in (Status.DIVERGED, Status.CONVERGED, Status.SINGULAR)
)


def stopping_rule(
    stop: Stop,
    e_norm: Array,
    e0_norm: Array,
    cond_Lv_exceeds: Exceeds | None,
    cond_Lhat_exceeds: Exceeds,
) -> np.ndarray:
    """The status code (module docstring, CODES) of each measured run, RUNNING for those
    that go on; ``e_norm`` and ``e0_norm`` have shape (runs,) or () and so has the answer."""
    e_norm, e0_norm = np.asarray(e_norm, dtype=float), np.asarray(e0_norm, dtype=float)
    status = np.zeros(e_norm.shape, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        status[~np.isfinite(e_norm) | (e_norm > stop.divergence * e0_norm)] = DIVERGED
        status[(status == RUNNING) & (e_norm < stop.tolerance)] = CONVERGED
    if stop.max_cond_Lv is not None and cond_Lv_exceeds is not None:
        status[cond_Lv_exceeds(status == RUNNING, stop.max_cond_Lv)] = SINGULAR
    status[cond_Lhat_exceeds(status == RUNNING, stop.singular_cond)] = SINGULAR
    return status


def reason(stop: Stop, status: str, e_norm: float, cond_Lv: float | None, cond: float) -> str:
    """The one-line reason of a rule's status on one run, with the figures that decided."""
    if status == Status.DIVERGED:
        return f"|e| = {e_norm:.3g} > {stop.divergence:g} |e0|"
    if status == Status.CONVERGED:
        return f"|e| = {e_norm:.6g} < {stop.tolerance:g}"
    if stop.max_cond_Lv is not None and cond_Lv is not None and cond_Lv > stop.max_cond_Lv:
        return f"cond(L_v) = {cond_Lv:.3g} > {stop.max_cond_Lv:g}"
    return f"cond(Lhat) = {cond:.3g} > {stop.singular_cond:g}"
