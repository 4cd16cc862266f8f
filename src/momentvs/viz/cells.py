"""Table cells shared by the Markdown and HTML reports of a comparison (thesis 5.6)."""

from __future__ import annotations

import math

__all__ = ["ERR_KEYS", "STOP_WORDS", "UNITS", "convergence_cell", "fmt_number", "run_sentence"]

#: The keys of a run summary's ``final_error`` (mm, deg).
ERR_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")

#: The unit of each (data, dof) row of a Tables 5.12-5.14-shaped table.
UNITS = {
    ("pose_error", "x"): "mm", ("pose_error", "y"): "mm", ("pose_error", "z"): "mm",
    ("pose_error", "rx"): "deg", ("pose_error", "ry"): "deg", ("pose_error", "rz"): "deg",
    ("velocity", "x"): "mm/s", ("velocity", "y"): "mm/s", ("velocity", "z"): "mm/s",
    ("velocity", "rx"): "rad/s", ("velocity", "ry"): "rad/s", ("velocity", "rz"): "rad/s",
}  # fmt: skip

#: A run's stop reason (``summary["stop_reason"]``, :class:`momentvs.servo.loop.StopReason`)
#: in words.
STOP_WORDS = {
    "duration": "ran the full {d} s",
    "converged": "stopped at {d} s once converged",
    "target_lost": "stopped at {d} s: target lost",
    "non_finite": "stopped at {d} s: a feature, L or velocity not finite",
    "joint_limit": "stopped at {d} s: joint limit",
    "robot_fault": "stopped at {d} s: the robot refused",
    "stalled_source": "stopped at {d} s: the camera stalled",
    "source_ended": "ran to the recording's end, {d} s",
    "bad_frame": "stopped at {d} s: bad frames",
    "interrupted": "interrupted at {d} s",
    "fence": "stopped at {d} s by the workspace fence",
}


def fmt_number(x) -> str:
    """A table cell: 3 decimals, small values in scientific notation, None as n/a."""
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.3f}" if abs(x) >= 0.01 or x == 0 else f"{x:.2e}"


def convergence_cell(summary: dict) -> str:
    """``yes, 12.3 s (final 0.4 mm, 0.08 deg)``, ``no (...)`` or ``not run: why`` of a run."""
    if "error" in summary:
        return "not run: " + summary["error"].split(";")[0]
    fe = summary["final_error"]
    et = max(abs(fe[k]) for k in ERR_KEYS[:3])
    er = max(abs(fe[k]) for k in ERR_KEYS[3:])
    ttc = summary["time_to_converge_s"]
    state = f"yes, {ttc:.1f} s" if summary["converged"] else "no"
    stop = "" if summary["stop_reason"] == "duration" else f", stopped: {summary['stop_reason']}"
    return f"{state} (final {et:.1f} mm, {er:.2f} deg{stop})"


def run_sentence(label: str, summary: dict) -> str:
    """``liu from A: converged in 47.6 s, final error 0.2 mm / 0.04 deg, ran the full 100 s``
    (the largest translation / rotation error at the end; desired - current)."""
    if "error" in summary:
        return f"{label}: not run: {summary['error']}"
    fe = summary["final_error"]
    et = max(abs(fe[k]) for k in ERR_KEYS[:3])
    er = max(abs(fe[k]) for k in ERR_KEYS[3:])
    ttc = summary["time_to_converge_s"]
    state = f"converged in {ttc:.1f} s" if summary["converged"] else "did not converge"
    reason = summary["stop_reason"]
    d = f"{summary.get('duration_s', float('nan')):.4g}"
    stop = STOP_WORDS.get(reason, reason + " at {d} s").format(d=d)
    return f"{label}: {state}, final error {et:.1f} mm / {er:.2f} deg, {stop}"
