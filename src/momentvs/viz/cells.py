"""Table cells shared by the Markdown and HTML reports of a comparison (thesis 5.6)."""

from __future__ import annotations

import math

__all__ = ["ERR_KEYS", "convergence_cell", "fmt_number"]

#: The keys of a run summary's ``final_error`` (mm, deg).
ERR_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")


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
