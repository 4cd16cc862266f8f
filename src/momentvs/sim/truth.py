"""Ground truth of a view, no pixels: the target in the camera, its projected outline, and the
exact moments of the outline with the plane of eq. 2.29 (thesis 3.2).

The image of a planar silhouette is the polygon through its projected vertices (a plane maps
to a plane under perspective, eq. 2.8), so :func:`exact_moments` (Green's theorem,
:func:`~momentvs.moments.polygon_moments`) is what a perfect camera would measure.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from momentvs.camera import plane_coefficients
from momentvs.errors import InputError
from momentvs.moments import Moments, polygon_moments
from momentvs.setup.lab import TARGET_POSE
from momentvs.sim.targets import Target, load_target

__all__ = [
    "ExactView",
    "camera_from_target",
    "check_transform",
    "exact_moments",
    "project_outline",
    "resolve_target",
]

_NEAR = 1e-3  # metres: geometry closer to the camera plane than this is rejected


def check_transform(T, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not math.isfinite(sum(T.ravel().tolist())):  # inf - inf is NaN
        raise InputError(f"{what} must be a finite 4x4 transform, got shape {T.shape}")
    # plain floats: a 3x3 block is too small for numpy to pay off
    (a, b, c, _), (d, e, f, _), (g, h, i, _), _ = T.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    gram = (  # R R^T - I, upper triangle
        a * a + b * b + c * c - 1.0,
        d * d + e * e + f * f - 1.0,
        g * g + h * h + i * i - 1.0,
        a * d + b * e + c * f,
        a * g + b * h + c * i,
        d * g + e * h + f * i,
    )
    if abs(det - 1.0) > 1e-6 or max(map(abs, gram)) > 1e-6:
        raise InputError(f"{what} must hold a rotation matrix in its upper-left 3x3 block")
    return T


def camera_from_target(T_base_cam, T_base_target=None) -> np.ndarray:
    """T_cam_target = inv(T_base_cam) @ T_base_target (default target pose on the table)."""
    T_base_cam = check_transform(T_base_cam, "camera pose")
    T_bt = TARGET_POSE if T_base_target is None else T_base_target
    T_bt = check_transform(T_bt, "target pose")
    Rt = T_base_cam[:3, :3].T
    out = np.empty((4, 4))
    out[:3] = Rt @ T_bt[:3]  # [R^T R_bt | R^T t_bt], then minus R^T t_cam
    out[:3, 3] -= Rt @ T_base_cam[:3, 3]
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def resolve_target(target) -> Target:
    return target if isinstance(target, Target) else load_target(target)


def project_outline(T_cam_target, target) -> np.ndarray:
    """The silhouette's vertices in normalized image coordinates (V, 2), exactly (eq. 2.8).

    Raises InputError if any vertex lies behind (or within 1 mm of) the camera plane.
    """
    T = check_transform(T_cam_target, "T_cam_target")
    target = resolve_target(target)
    pts = target.outline_points() @ T[:3, :3].T + T[:3, 3]
    if np.any(pts[:, 2] <= _NEAR):
        raise InputError("the target is behind the camera (or crosses its plane): cannot render")
    return pts[:, :2] / pts[:, 2:3]


class ExactView(NamedTuple):
    """Ground truth of a view: moments of the projected outline and the plane (A, B, C)."""

    moments: Moments
    plane: np.ndarray


def exact_moments(T_cam_target, target="pin", order: int = 5) -> ExactView:
    """Exact moments of the projected silhouette and its plane, no pixels (eqs. 2.15-2.16, 2.29).

    Parameters
    ----------
    T_cam_target : (4, 4)
        Target frame in the camera frame (SI).
    target : Target or str
    order : int
        Highest moment order.

    Returns
    -------
    ExactView
        ``moments`` by Green's theorem on the projected outline (normalized coordinates) and
        ``plane`` = (A, B, C) with 1/Z = A x + B y + C in the camera frame.
    """
    target = resolve_target(target)
    T = check_transform(T_cam_target, "T_cam_target")
    xy = project_outline(T, target)
    moments = polygon_moments(xy, order=order, check=True)
    plane = plane_coefficients(T[:3, 2], T[:3, 3])
    return ExactView(moments, plane)
