"""B1's paired runs side by side: the translational velocity with the hand-eye calibration
error and with the exact calibration (the ``exact_eMc`` variant), raw and averaged over
0.4 s (``metrics.SMOOTH_S``), for README's figure.

    python benchmarks/hand_eye_b1.py LOG_WITH_ERROR LOG_EXACT [OUT.png]

(``replicate report 1`` logs both: logs/B1-sp.mcap and logs/B1-sp-exact_eMc.mcap.)
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from replicate.analysis import load_log
from replicate.analysis.metrics import SMOOTH_S, smoothed


def velocities(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, v (raw) and v averaged over SMOOTH_S (trailing window), in mm/s."""
    servo = load_log(path).frames["/servo"]
    servo = servo[servo["status"].isna()]
    t = servo["t"].to_numpy(float)
    v = 1e3 * servo[["vx", "vy", "vz"]].to_numpy(float)
    window = round(SMOOTH_S / float(np.median(np.diff(t))))
    return t, v, smoothed(v, window)


def main() -> None:
    with_error, exact = Path(sys.argv[1]), Path(sys.argv[2])
    out = Path(sys.argv[3]) if len(sys.argv) > 3 else Path("docs/figures/b1-hand-eye.png")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True, layout="constrained")
    for ax, path, title in zip(axes, (with_error, exact), (
        "with the calibration error (3, -2, 4) mm, (1.0, -1.5, 0.5) deg",
        "with the exact calibration (exact_eMc)",
    ), strict=True):  # fmt: skip
        t, v, smooth = velocities(path)
        for i, (name, colour) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
            ax.plot(t, v[:, i], colour, lw=0.6, alpha=0.35)
            ax.plot(t[len(t) - len(smooth) :], smooth[:, i], colour, lw=1.6, label=f"v{name}")
        peak = np.linalg.norm(smooth, axis=1).max()
        ax.set_title(f"{title}\nsmooth max |v| {peak:.3g} mm/s", fontsize=9)
        ax.set_xlabel("t (s)")
        ax.axhline(0, color="0.5", lw=0.5)
    axes[0].set_ylabel(f"v (mm/s): raw (light), {SMOOTH_S:g} s average")
    axes[0].legend(fontsize=8)
    fig.suptitle("B1 (pure rotation, s_sp, Viper 850, OpenGL images): the paired runs", fontsize=10)
    fig.savefig(out, dpi=150)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
