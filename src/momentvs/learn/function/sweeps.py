"""Camera sweeps of thesis 4.5 (Figs. 4.6-4.7): the camera above the centred target, rotated
about one axis; used by the evaluation and by the monotonicity term of cost III. No torch."""

from __future__ import annotations

import numpy as np

from momentvs.errors import InputError
from momentvs.moments import Moments

__all__ = ["sweep_inputs", "sweep_poses"]


def sweep_poses(
    dof: int, z_mm: float = 400.0, half_range_deg: float = 15.0, step_deg=0.5, rz_deg: float = 0.0
):
    """Angles (deg) and camera poses (x, y, z mm; rx, ry, rz deg) of the sweep of Figs. 4.6-4.7.

    R_x: rx from 180 - 15 to 180 + 15; R_y: ry from -15 to 15; 0.5 deg steps; the camera
    ``z_mm`` above the target at (307.5, 0, 0) mm.
    """
    if dof not in (3, 4):
        raise InputError("sweeps are defined for R_x and R_y")
    d = np.arange(-half_range_deg, half_range_deg + 1e-9, step_deg)
    poses = np.zeros((d.size, 6))
    poses[:, 0], poses[:, 2], poses[:, 3], poses[:, 5] = 307.5, z_mm, 180.0, rz_deg
    poses[:, dof] += d
    return d, poses


def sweep_inputs(dof: int, target="pin", **kw) -> tuple[np.ndarray, Moments, np.ndarray]:
    """Angles (deg), exact moments and planes along a sweep (see :func:`sweep_poses`)."""
    from momentvs.geometry import pose_from_thesis
    from momentvs.sim.truth import camera_from_target, exact_moments

    d, poses = sweep_poses(dof, **kw)
    m, mu, planes = [], [], []
    for p in poses:
        view = exact_moments(camera_from_target(pose_from_thesis(*p)), target)
        m.append(view.moments.m)
        mu.append(view.moments.mu)
        planes.append(view.plane)
    return d, Moments(np.array(m), np.array(mu), order=5), np.array(planes)
