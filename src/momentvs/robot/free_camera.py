"""A free-flying 6-DOF camera: ideal velocity control, no arm (as ViSP's simulator camera).

The camera screw ``v = (v, w)`` is expressed in the camera frame; held constant over ``dt``
it moves the camera exactly by ``T <- T exp(v dt)`` (:func:`momentvs.geometry.se3_exp`).
"""

from __future__ import annotations

import numpy as np

from momentvs.errors import InputError
from momentvs.geometry import se3_exp

__all__ = ["FreeCamera"]


class FreeCamera:
    """Camera pose ``world <- camera`` integrated from camera-frame screws."""

    def __init__(self, T_world_cam):
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4):
            raise InputError(f"camera pose must be 4x4, got shape {T.shape}")
        self.T = T.copy()

    @property
    def pose(self) -> np.ndarray:
        """Current ``world <- camera`` (a copy)."""
        return self.T.copy()

    def step(self, v_cam, dt: float) -> np.ndarray:
        """Apply screw ``v_cam`` (camera frame, m/s, rad/s) for ``dt`` s; returns the new pose."""
        v = np.asarray(v_cam, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)) or not dt > 0:
            raise InputError(f"need a finite 6-vector screw and dt > 0, got {v!r}, dt={dt}")
        self.T = self.T @ se3_exp(v * dt)
        return self.pose
