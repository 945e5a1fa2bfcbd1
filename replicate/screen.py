"""The end-of-run screen of ``replicate run``."""

from __future__ import annotations

from replicate.servo import RunSummary


def summary_lines(name: str, features: str, summary: RunSummary) -> list[str]:
    """The lines printed after a run: status, reason and the run's figures."""
    cond = "n/a" if summary.max_cond_Lv is None else f"{summary.max_cond_Lv:.4g}"
    return [
        f"{name} s_{features}: {summary.status}",
        f"  reason            {summary.reason}",
        f"  steps             {summary.steps}",
        f"  final |e|         {summary.final_error:.3e}",
        f"  final pose error  {summary.final_translation_m * 1e3:.4f} mm, "
        f"{summary.final_rotation_deg:.4f} deg",
        f"  max |v|, |w|      {summary.max_v:.4g} m/s, {summary.max_w:.4g} rad/s",
        f"  max cond(L_v)     {cond}",
    ]
