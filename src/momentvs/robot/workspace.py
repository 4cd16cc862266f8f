"""The Table 3.2 workspace: random camera poses that look at the target (eqs. 3.3-3.8).

Recipe of thesis sec. 3.4: a camera position uniform in the box (x 207.5-407.5 mm,
y +-150 mm, z 150-500 mm), the look-at orientation towards the target centre, a rotation
about the optical axis in [45, 135] deg, then rotations about the camera x and y axes within
+-Limit_Rx, +-Limit_Ry, interpolated linearly between the limits at 160 mm and 500 mm from
the target. The thesis gives those limits only as figures (3.14-3.15); ``TILT_LIMITS_DEG``
holds assumed values (smaller about x because the D415's vertical field of view, 42.5 deg, is
narrower than its horizontal one, 69.4 deg).
"""

from __future__ import annotations

import numpy as np

from ..geometry import look_at, rotx, roty, rotz
from .models import TARGET_XYZ

__all__ = ["BOX_M", "RZ_RANGE_DEG", "TILT_LIMITS_DEG", "sample_workspace_poses", "tilt_limits"]

BOX_M = ((0.2075, 0.4075), (-0.150, 0.150), (0.150, 0.500))
RZ_RANGE_DEG = (45.0, 135.0)
#: (distance m, Limit_Rx deg, Limit_Ry deg) at the two distances of Figures 3.14-3.15.
TILT_LIMITS_DEG = ((0.160, 8.0, 14.0), (0.500, 16.0, 28.0))


def tilt_limits(distance) -> tuple[np.ndarray, np.ndarray]:
    """``(Limit_Rx, Limit_Ry)`` [rad] at a camera-target distance [m] (linear, clamped)."""
    (d0, x0, y0), (d1, x1, y1) = TILT_LIMITS_DEG
    return (np.radians(np.interp(distance, [d0, d1], [x0, x1])),
            np.radians(np.interp(distance, [d0, d1], [y0, y1])))  # fmt: skip


def sample_workspace_poses(n: int, rng: np.random.Generator, target=TARGET_XYZ) -> np.ndarray:
    """``n`` random camera poses ``world <- camera`` ``(n, 4, 4)`` per Table 3.2."""
    target = np.asarray(target, dtype=float)
    c = np.stack([rng.uniform(lo, hi, n) for lo, hi in BOX_M], axis=1)
    T = look_at(c, target)
    lx, ly = tilt_limits(np.linalg.norm(c - target, axis=1))
    th = np.radians(rng.uniform(*RZ_RANGE_DEG, n))
    ax = rng.uniform(-1.0, 1.0, n) * lx
    ay = rng.uniform(-1.0, 1.0, n) * ly
    T[:, :3, :3] = T[:, :3, :3] @ rotz(th) @ rotx(ax) @ roty(ay)
    return T
