"""The thesis' lab as data, once: the target's pose, the desired and initial camera poses, the
data-set workspace and the convergence criterion. Everything that needs one of these reads it
from here.

Poses are (x, y, z mm; rx, ry, rz deg) of the camera in the world frame with R = Rx Ry Rz
(:func:`momentvs.geometry.pose_from_thesis`); the world frame is the table's, the target lies
on it 307.5 mm in front of the robot's base.
"""

from __future__ import annotations

import numpy as np

from momentvs.geometry import pose_from_thesis, pose_to_matrix
from momentvs.setup.reference import table

__all__ = [
    "BOX_M",
    "DESIRED_MM_DEG",
    "POSES_MM_DEG",
    "RZ_RANGE_DEG",
    "TARGET_POSE",
    "TOL_DEG",
    "TOL_MM",
    "desired_pose",
]

#: world <- target: the pin on the table, 307.5 mm in front of the base (thesis 3.2).
TARGET_POSE: np.ndarray = pose_to_matrix(0.3075, 0.0, 0.0, 0.0, 0.0, 0.0)
_T510 = table("table_5_10_poses")
_T32 = table("table_3_2_pose_ranges")
#: Desired camera pose (Table 5.10): 300 mm straight above the target, looking down.
DESIRED_MM_DEG: tuple[float, ...] = tuple(float(v) for v in _T510["desired"])
#: Table 5.10: initial poses A-E.
POSES_MM_DEG: dict[str, tuple[float, ...]] = {k: tuple(float(v) for v in _T510[k]) for k in "ABCDE"}
#: Camera position box [m] of Table 3.2: x 207.5-407.5 mm, y +-150 mm, z 150-500 mm.
BOX_M = tuple((lo / 1000.0, hi / 1000.0) for lo, hi in (_T32[k] for k in ("x_mm", "y_mm", "z_mm")))
#: Rotation about the optical axis [deg] of Table 3.2.
RZ_RANGE_DEG = tuple(float(v) for v in _T32["rz_deg"])
#: Thesis 5.6's convergence criterion: within 1 cm and 3 deg of the desired pose.
TOL_MM, TOL_DEG = 10.0, 3.0


def desired_pose() -> np.ndarray:
    """The desired camera pose ``world <- camera`` (4, 4) [m], a fresh array."""
    return pose_from_thesis(*DESIRED_MM_DEG)
