"""Camera screw -> joint velocities (eq. 3.2), damped near singularities, speed-limited.

Eq. 3.2, ``q_dot = J^-1  o_ee T_v  ee_v``: the IBVS law gives the camera screw ``ee_v`` in the
camera frame; ``T_v = blockdiag(R, R)`` with ``R = world R camera`` re-expresses it in the world
frame of the geometric Jacobian ``J`` (eq. 2.3), whose linear part is the velocity of the camera
origin (so no lever-arm term). The inverse is damped where the smallest singular value
``sigma_min`` of ``J`` falls below ``eps`` (Nakamura & Hanafusa 1986; Chiaverini 1997):
``lambda^2 = (1 - (sigma_min / eps)^2) lambda_max^2``, ``q_dot = V diag(s/(s^2 + lambda^2)) U^T
T_v v``. If any ``|q_dot_i|`` exceeds its limit the whole vector is scaled down (direction kept).
"""

from __future__ import annotations

import numpy as np

from momentvs.errors import InputError
from momentvs.geometry import rotation_screw_matrix
from momentvs.robot.dh import DHRobot

__all__ = ["camera_to_joint_velocity", "damped_inverse", "scale_to_limits"]


def damped_inverse(J, eps: float = 0.02, lambda_max: float = 0.05) -> np.ndarray:
    """Damped (pseudo-)inverse of ``J``; the exact inverse while ``sigma_min >= eps``."""
    U, s, Vt = np.linalg.svd(np.asarray(J, dtype=float), full_matrices=False)
    smin = s[-1]
    lam2 = 0.0 if smin >= eps else (1.0 - (smin / eps) ** 2) * lambda_max**2
    return (Vt.T * (s / (s**2 + lam2))) @ U.T


def scale_to_limits(qd, qd_max) -> np.ndarray:
    """Scale the whole vector so that ``|qd_i| <= qd_max_i``; its direction is kept."""
    qd = np.asarray(qd, dtype=float)
    ratio = np.max(np.abs(qd) / np.asarray(qd_max, dtype=float))
    return qd / ratio if ratio > 1.0 else qd.copy()


def camera_to_joint_velocity(
    robot: DHRobot,
    q,
    v_cam,
    *,
    eps: float = 0.02,
    lambda_max: float = 0.05,
    limit: bool = True,
) -> np.ndarray:
    """Eq. 3.2: joint rates [rad/s] for the camera screw ``v_cam`` (camera frame, SI)."""
    v_cam = np.asarray(v_cam, dtype=float)
    if v_cam.shape != (6,) or not np.all(np.isfinite(v_cam)):
        raise InputError(f"camera screw must be 6 finite numbers, got {v_cam!r}")
    q = np.asarray(q, dtype=float)
    Ts = robot.fkine_all(q)
    J = robot.jacobian(q)
    Tv = rotation_screw_matrix(Ts[-1, :3, :3])
    qd = damped_inverse(J, eps, lambda_max) @ (Tv @ v_cam)
    return scale_to_limits(qd, robot.qd_max) if limit else qd
