"""Claims on a run's time series (/servo): which features vary, how the error decays, how
the velocities oscillate.

Counting, with a hysteresis ``h`` so that round-off and image noise do not count:

- a *sign change* of a series x: x passes from above +h to below -h, or back;
- a *reversal* (an extremum): x turns from rising by at least h to falling by at least h,
  or back (the zig-zag count of its local extrema).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replicate.analysis.claims.base import Check, Evidence, Missing, Run
from replicate.config import bound, choice, flag
from replicate.geometry import Array

V, W = ["vx", "vy", "vz"], ["wx", "wy", "wz"]
EVERY_RUN = 1e6  # s: a window that holds a whole run


def sign_changes(x: Array, h: float) -> int:
    """Sign changes of ``x`` beyond +-h."""
    signs = np.sign(x[np.abs(x) >= h]) if h > 0 else np.sign(x[x != 0])
    return int(np.count_nonzero(np.diff(signs)))


def reversals(x: Array, h: float) -> int:
    """Local extrema of ``x`` separated by moves of at least h (zig-zag count)."""
    if h <= 0 or len(x) < 2:
        return 0
    count, direction, low, high = 0, 0, x[0], x[0]
    for value in x[1:]:
        if direction == 0:
            low, high = min(low, value), max(high, value)
            direction = 1 if value - low >= h else -1 if high - value >= h else 0
            low, high = (value, value) if direction else (low, high)
        elif direction > 0:
            if high - value >= h:
                count, direction, low = count + 1, -1, value
            high = max(high, value)
        else:
            if value - low >= h:
                count, direction, high = count + 1, 1, value
            low = min(low, value)
    return count


def _columns(run: Run, field: str, prefix: str = "") -> list[str]:
    labels = run.log.description.labels
    return [f"{field}_{label}" for label in labels if label.startswith(prefix)]


def _xi(run: Run) -> Array:
    columns = _columns(run, "e", "xi_")
    if len(columns) != 3:
        raise Missing(f"s_{run.log.features} has no xi")
    return run.series(columns)


@dataclass(frozen=True)
class DistancesConstant(Check):
    """s_sp under a pure rotation: only xi varies, the three distances stay put."""

    tolerance: float = bound(1e-9, 0.0, 1.0)  # change of a distance d_ij

    def criterion(self) -> str:
        return f"each d_ij within {self.tolerance:g} of its initial value; xi varies"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        d = run.series(_columns(run, "s", "d"))
        change = float(np.abs(d - d[0]).max())
        xi = _xi(run)
        xi_change = float(np.linalg.norm(xi - xi[0], axis=1).max())
        measured = f"max |d_ij - d_ij(0)| = {change:.2g}; xi changes by {xi_change:.3g} rad"
        return measured, change <= self.tolerance and xi_change > self.tolerance


@dataclass(frozen=True)
class ExponentialDecay(Check):
    """e(t) = e(0) exp(-lambda t) (or its xi part), as a vector: the error keeps its
    direction and decays at the gain's rate."""

    of: str = choice(("e", "xi"), "e")  # the whole error, or xi
    tolerance: float = bound(0.01, 0.0, 1.0)  # deviation over the initial norm

    def criterion(self) -> str:
        what = "e" if self.of == "e" else "xi"
        return f"max_k |{what}_k - {what}_0 exp(-lambda t_k)| <= {self.tolerance:g} |{what}_0|"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        e = _xi(run) if self.of == "xi" else run.series(_columns(run, "e"))
        t = run.servo["t"].to_numpy(float)
        ideal = e[0] * np.exp(-ev.exp.control.gain * t)[:, None]
        deviation = float(np.linalg.norm(e - ideal, axis=1).max() / np.linalg.norm(e[0]))
        return f"largest deviation {deviation:.3g} of |{self.of}_0|", deviation <= self.tolerance


@dataclass(frozen=True)
class WEqualsLambdaXi(Check):
    """s_sp under a pure rotation: w = lambda xi (eq. 23)."""

    tolerance: float = bound(1e-6, 0.0, 1.0)  # deviation over the largest |w|

    def criterion(self) -> str:
        return f"max_k |w_k - lambda xi_k| <= {self.tolerance:g} max_k |w_k|"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        steps = run.servo["status"].isna().to_numpy()
        w = run.series(W)[steps]
        gap = np.linalg.norm(w - ev.exp.control.gain * _xi(run)[steps], axis=1).max()
        relative = float(gap / np.linalg.norm(w, axis=1).max())
        return f"largest |w - lambda xi| = {relative:.2g} of max |w|", relative <= self.tolerance


COMPONENTS = {"v": V, "w": W, "all": V + W}  # groups; any other name is one component


@dataclass(frozen=True)
class Oscillation(Check):
    """A velocity component oscillates (``expected``) or does not: its sign changes, beyond
    ``min_lobe`` of its peak, at least ``min_sign_changes`` times within the first
    ``within_s`` seconds (v, w, all: any one of their components)."""

    component: str = choice(("v", "w", "all", *V, *W), "v")
    expected: bool = flag(True)
    min_lobe: float = bound(0.05, 0.0, 1.0)  # hysteresis, a fraction of the component's peak
    within_s: float = bound(EVERY_RUN, 0.0, EVERY_RUN)  # the window from the start (s)
    min_sign_changes: int = bound(1, 1, 1000)  # sign changes that make an oscillation
    logged_when_set = ("counted", "min_sign_changes")  # the first logs' bytes kept

    def criterion(self) -> str:
        which = {"v": "a translational component", "w": "a rotational component"}
        which |= {"all": "a velocity component"}
        window = "" if self.within_s >= EVERY_RUN else f" within the first {self.within_s:g} s"
        times = "" if self.min_sign_changes == 1 else f" {self.min_sign_changes} times or more"
        verb = "changes" if self.expected else "never changes"
        name = which.get(self.component, self.component)
        return f"{name} {verb} sign{times} beyond +-{self.min_lobe:g} of its peak{window}"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        names = COMPONENTS.get(self.component, [self.component])
        steps = run.commanded
        early = steps["t"].to_numpy(float) <= self.within_s
        counts = {}
        for name in names:
            x = steps[name].to_numpy(float)
            counts[name] = sign_changes(x[early], self.min_lobe * np.abs(x).max())
        measured = "sign changes: " + ", ".join(f"{n} {c}" for n, c in counts.items())
        oscillates = max(counts.values()) >= self.min_sign_changes
        return measured, oscillates == self.expected


@dataclass(frozen=True)
class FeaturesVary(Check):
    """Every feature changes during the run (coupled control: all six vary)."""

    min_change: float = bound(0.01, 0.0, 1.0)  # a fraction of the largest feature's change

    def criterion(self) -> str:
        return f"every feature's range at least {self.min_change:g} of the largest one's"

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        s = run.series(_columns(run, "s"))
        ranges = s.max(axis=0) - s.min(axis=0)
        smallest = float(ranges.min() / ranges.max())
        return f"smallest range {smallest:.3g} of the largest", smallest >= self.min_change


def _centred_average(x: Array, half: int) -> Array:
    """The moving average of the rows of x over 2 half + 1 rows, centred (interior rows)."""
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    return (c[2 * half + 1 :] - c[: -2 * half - 1]) / (2 * half + 1)


@dataclass(frozen=True)
class LowVelocityNoise(Check):
    """Little noise on the velocities: the high-frequency part (what a centred moving
    average removes) small against the peak, for v and for w."""

    max_ratio: float = bound(0.05, 0.0, 1.0)  # high-frequency part over the peak
    window_s: float = bound(0.4, 0.0, 100.0)  # the averaging window (s)

    def criterion(self) -> str:
        return (
            f"max |v - avg_{self.window_s:g}s(v)| <= {self.max_ratio:g} max |v|, and so for w "
            "(centred average, interior steps)"
        )

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        half = max(1, round(self.window_s / (2 * ev.exp.control.dt)))
        ratios = {}
        for name, columns in (("v", V), ("w", W)):
            x = run.commanded[columns].to_numpy(float)
            if len(x) <= 2 * half + 1:
                raise Missing(f"a run longer than {self.window_s:g} s")
            high = x[half:-half] - _centred_average(x, half)
            peak = np.linalg.norm(x, axis=1).max()
            ratios[name] = float(np.linalg.norm(high, axis=1).max() / peak)
        measured = ", ".join(f"{n}: {r:.3g} of its peak" for n, r in ratios.items())
        return measured, max(ratios.values()) <= self.max_ratio


@dataclass(frozen=True)
class SmootherVelocities(Check):
    """Smoother velocities than s_pp's: fewer extrema, all six components together."""

    min_lobe: float = bound(0.01, 0.0, 1.0)  # hysteresis, a fraction of a component's range
    needs_sets = ("pp",)

    def criterion(self) -> str:
        return (
            f"fewer extrema (reversals beyond {self.min_lobe:g} of each component's range) "
            "over the six velocity components than s_pp's"
        )

    def _extrema(self, run: Run) -> int:
        total = 0
        for name in V + W:
            x = run.commanded[name].to_numpy(float)
            total += reversals(x, self.min_lobe * float(x.max() - x.min()))
        return total

    def measure(self, ev: Evidence, run: Run) -> tuple[str, bool]:
        mine, theirs = self._extrema(run), self._extrema(self.other(ev, "pp"))
        return f"{mine} extrema against s_pp's {theirs}", mine < theirs
