"""Figures of a servo run (thesis Figs. 5.13-5.20), each written to a PNG.

matplotlib (Agg backend) is imported when a function is called, never at import time.
Inputs are SI except where the name says mm or deg.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from momentvs.errors import InputError
from momentvs.servo.metrics import DOF_NAMES, normalized_velocity

__all__ = ["plot_centroid_path", "plot_normalized_velocity", "plot_pose_error", "plot_trajectory"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def _check(name, arr, width):
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != width or a.shape[0] < 1:
        raise InputError(f"{name} must have shape (T, {width}), got {a.shape}")
    return a


def plot_trajectory(path, positions_m: dict, goal_m=None, title="Camera trajectory") -> Path:
    """3-D trajectories (Figs. 5.13-5.14): ``{label: (T, 3) positions in metres}``, drawn in mm."""
    plt = _pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    allp = []
    for i, (label, p) in enumerate(positions_m.items()):
        p = _check(f"positions {label!r}", p, 3) * 1000.0
        (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], label=label)
        ax.scatter(*p[0], marker="o", s=20, color=line.get_color(),
                   label="start" if i == 0 else None)  # fmt: skip
        allp.append(p)
    if goal_m is not None:
        g = np.asarray(goal_m, dtype=float) * 1000.0
        ax.scatter(*g, marker="*", s=80, color="k", label="desired")
        allp.append(g[None])
    allp = np.vstack(allp)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1.0)
    ax.set_xlim(mid[0] - half, mid[0] + half)  # equal axes: one scale in x, y and z
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)


def plot_pose_error(path, t_s, pose_error_mm_deg, title="Pose error") -> Path:
    """Pose error vs time (Figs. 5.15-5.17): translation (mm) and rotation (deg) panels."""
    plt = _pyplot()
    e = _check("pose_error_mm_deg", pose_error_mm_deg, 6)
    t = np.asarray(t_s, dtype=float)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i in range(3):
        a1.plot(t, e[:, i], label=DOF_NAMES[i])
        a2.plot(t, e[:, 3 + i], label=DOF_NAMES[3 + i])
    a1.set_ylabel("error (mm)")
    a2.set_ylabel("error (deg)")
    a2.set_xlabel("time (s)")
    a1.legend()
    a2.legend()
    a1.set_title(title)
    return _save(fig, path)


def plot_normalized_velocity(path, t_s, velocity, title="Normalized velocity") -> Path:
    """Normalized velocity (eqs. 5.7-5.8) vs time (Figs. 5.18-5.20)."""
    plt = _pyplot()
    vn = normalized_velocity(_check("velocity", velocity, 6))
    t = np.asarray(t_s, dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, n in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
        ax.plot(t, vn[:, i], label=n)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("v / order(v(0)), eqs. 5.7-5.8 (unitless)")
    ax.set_title(title)
    ax.legend(ncol=3)
    return _save(fig, path)


def plot_centroid_path(path, xg_yg, desired=None, intrinsics=None, title="Centroid") -> Path:
    """The centroid's path in the image (normalized, or pixels given ``intrinsics``)."""
    plt = _pyplot()
    c = _check("xg_yg", xg_yg, 2)
    unit = "normalized"
    if intrinsics is not None:
        c = intrinsics.to_pixels(c)
        desired = None if desired is None else intrinsics.to_pixels(desired)
        unit = "px"
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(c[:, 0], c[:, 1], "-", label="centroid")
    ax.plot(*c[0], "o", label="start")
    if intrinsics is not None and intrinsics.width and intrinsics.height:
        w, h = intrinsics.width, intrinsics.height
        ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], "k-", linewidth=0.8, label="image border")
    if desired is not None:
        ax.plot(*np.asarray(desired, dtype=float), "k*", markersize=10, label="desired")
    ax.invert_yaxis()  # image y points down
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)
