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
    "FENCE_BOX_M",
    "FENCE_MARGIN_M",
    "FENCE_STANDOFF_M",
    "POSES_MM_DEG",
    "RZ_RANGE_DEG",
    "TARGET_POSE",
    "TOL_DEG",
    "TOL_MM",
    "desired_pose",
    "thesis_decay_rates",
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
#: The workspace fence of ``servo sim`` and ``servo live`` (:class:`momentvs.servo.loop.Fence`):
#: the camera's centre stays 50 mm above the target's plane (room for the camera's body and
#: mount ahead of its optical centre, and for the arm's lag), and inside the Table 3.2 box
#: grown by 100 mm on every side: x 107.5-507.5 mm, y +-250 mm, z 50-600 mm. The runs of
#: liu, tahri, chaumette, pbvs and dnn from poses A-E (100 s, free camera with exact moments
#: and Denso with rendered frames) stay within x 243-369, y +-81, z 249-496 mm.
FENCE_STANDOFF_M = 0.05
FENCE_MARGIN_M = 0.10
FENCE_BOX_M = tuple(
    (round(lo - FENCE_MARGIN_M, 9), round(hi + FENCE_MARGIN_M, 9)) for lo, hi in BOX_M
)


def desired_pose() -> np.ndarray:
    """The desired camera pose ``world <- camera`` (4, 4) [m], a fresh array."""
    return pose_from_thesis(*DESIRED_MM_DEG)


def thesis_decay_rates(method: str = "Liu", monotone_tol: float = 0.05) -> dict:
    """The decay rates (1/s) the thesis' lab reached, per pose and DOF, from Tables 5.12-5.14.

    For an error decaying as ``e(t) = e0 exp(-r t)`` over the run's ``T`` = 100 s (Table 5.11),
    ``RMS = |e0| sqrt((1 - exp(-2 r T)) / (2 r T)) ~ |e0| / sqrt(2 r T)``, so ``r = e0^2 /
    (2 T RMS^2)`` with ``e0`` = desired - initial (Table 5.10). Only DOFs whose error decays
    without growing first (``|max| <= (1 + monotone_tol) |e0|``) are returned:
    ``{"A": {"z": 0.069, ...}, ...}``.
    """
    metrics = {k: v for k, v in table("tables_5_12_to_5_14_metrics").items() if k[0] != "_"}
    T = float(table("table_5_11_gains")["duration_s"])
    out = {}
    for pose, tables in metrics.items():
        rates = {}
        for i, (dof, row) in enumerate(tables["pose_error"].items()):
            rms, peak, _ = row[method]
            e0 = DESIRED_MM_DEG[i] - POSES_MM_DEG[pose][i]
            if e0 != 0 and abs(peak) <= (1.0 + monotone_tol) * abs(e0):
                rates[dof] = e0 * e0 / (2.0 * T * rms * rms)
        out[pose] = rates
    return out
