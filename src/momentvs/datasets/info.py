"""Inspection of a data set: counts, ranges of the pose elements (Table 5.4), a histogram.

matplotlib is imported only by :func:`plot_histograms` (Agg backend, no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from momentvs.datasets.store import Dataset
from momentvs.errors import InputError

__all__ = ["POSE_COLUMNS", "plot_histograms", "summarize", "summary_lines"]

POSE_COLUMNS = ("x (mm)", "y (mm)", "z (mm)", "rx (deg)", "ry (deg)", "rz (deg)")


def summarize(ds: Dataset) -> dict:
    """Counts by reason and per pose element min/max/range over the valid samples (Table 5.4)."""
    names = ds.reason_names
    codes = np.bincount(ds["reason"].astype(np.int64), minlength=len(names))
    valid = ds["valid"]
    pose = ds["pose"][valid]
    ranges = {}
    for k, name in enumerate(POSE_COLUMNS):
        if len(pose):
            lo, hi = float(pose[:, k].min()), float(pose[:, k].max())
            ranges[name] = (lo, hi, hi - lo)
        else:
            ranges[name] = (float("nan"),) * 3
    return {
        "path": ds.path,
        "n": ds.n,
        "n_valid": int(valid.sum()),
        "reasons": {n: int(c) for n, c in zip(names, codes, strict=False)},
        "ranges": ranges,
        "meta": {k: v for k, v in ds.meta.items() if k != "reason_names"},
        "area_px": (float(ds["area_px"][valid].min()), float(ds["area_px"][valid].max()))
        if valid.any()
        else (float("nan"), float("nan")),
    }


def summary_lines(s: dict) -> list[str]:
    """A printable report of :func:`summarize`."""
    meta = s["meta"]
    out = [
        f"{s['path']}: {s['n']} samples, {s['n_valid']} valid, {s['n'] - s['n_valid']} invalid",
        "  " + ", ".join(f"{k} {v}" for k, v in meta.items() if v not in ("", -1)),
        "  reasons: " + ", ".join(f"{k} {v}" for k, v in s["reasons"].items()),
        f"  area (px): {s['area_px'][0]:.0f} .. {s['area_px'][1]:.0f}",
        f"  {'element':<10}{'minimum':>11}{'maximum':>11}{'range':>11}",
    ]
    for name, (lo, hi, rg) in s["ranges"].items():
        out.append(f"  {name:<10}{lo:>11.2f}{hi:>11.2f}{rg:>11.2f}")
    return out


def plot_histograms(ds: Dataset, path, bins: int = 50) -> Path:
    """Histograms of the six pose elements and of the area (valid samples) into an image."""
    path = Path(path)
    if not path.parent.exists():
        raise InputError(f"output folder does not exist: {path.parent}")
    if path.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg"):
        raise InputError(f"--plot needs an image file name (.png, .pdf, .svg), got {str(path)!r}")
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    valid = ds["valid"]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6), constrained_layout=True)
    for k, name in enumerate(POSE_COLUMNS):
        ax = axes.flat[k]
        ax.hist(ds["pose"][valid, k], bins=bins, color="C0")
        ax.set_xlabel(name)
    axes.flat[6].hist(ds["area_px"][valid], bins=bins, color="C1")
    axes.flat[6].set_xlabel("area (px)")
    names = ds.reason_names
    counts = np.bincount(ds["reason"].astype(np.int64), minlength=len(names))
    axes.flat[7].bar(range(len(names)), counts, color="C2")
    axes.flat[7].set_xticks(range(len(names)), names, rotation=30)
    axes.flat[7].set_xlabel("reason")
    fig.suptitle(f"{Path(ds.path).name}: {ds.n} samples, {int(valid.sum())} valid")
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
