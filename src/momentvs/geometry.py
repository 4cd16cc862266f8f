"""SE(3) helpers, the thesis' Euler convention and its look-at function (eqs. 3.3-3.8).

Everything is SI (metres, radians) and numpy only; functions broadcast over leading axes
where that is natural (``rotx(np.array([...]))`` gives ``(n, 3, 3)``). Millimetres and degrees
appear only in :func:`pose_from_thesis` / :func:`pose_to_thesis`, whose names say so.

Conventions (``DESIGN.md``)
---------------------------
- Homogeneous transforms ``T = [[R, p], [0, 1]]``; ``T_a_b`` maps coordinates in frame b to
  frame a (the pose of b in a).
- Euler angles as printed in the thesis: ``(rx, ry, rz) = (beta, gamma, alpha)`` with
  ``R = Rx(rx) @ Ry(ry) @ Rz(rz)``.
- Velocity screws are ordered ``(vx, vy, vz, wx, wy, wz)``.
- Camera frame as OpenCV / ViSP: z along the optical axis, x right, y down.

spatialmath-python was considered and not used: the few operations needed here are a dozen
lines of numpy each, and the dependency (and its own conventions) is not worth carrying.
"""

from __future__ import annotations

import math

import numpy as np

from momentvs.errors import InputError

__all__ = [
    "adjoint",
    "euler_to_matrix",
    "invert",
    "look_at",
    "look_at_rotation",
    "matrix_to_euler",
    "matrix_to_pose",
    "pose_from_thesis",
    "pose_to_matrix",
    "pose_to_thesis",
    "rotation_log",
    "rotation_screw_matrix",
    "rotation_vector_transform",
    "rotx",
    "roty",
    "rotz",
    "se3_exp",
    "skew",
    "so3_exp",
    "wrap_angle",
]

_GIMBAL_TOL = 1e-9


def _rot(axis: int, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def rotx(a) -> np.ndarray:
    """Rotation about x by ``a`` radians, shape ``a.shape + (3, 3)``."""
    return _rot(0, a)


def roty(a) -> np.ndarray:
    """Rotation about y by ``a`` radians, shape ``a.shape + (3, 3)``."""
    return _rot(1, a)


def rotz(a) -> np.ndarray:
    """Rotation about z by ``a`` radians, shape ``a.shape + (3, 3)``."""
    return _rot(2, a)


def wrap_angle(a) -> np.ndarray | float:
    """Wrap angles (radians) to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=float)
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return float(w) if w.ndim == 0 else w


def euler_to_matrix(rx, ry, rz) -> np.ndarray:
    """Thesis Euler angles to a rotation, ``R = Rx(rx) Ry(ry) Rz(rz)`` (radians, broadcast)."""
    rx, ry, rz = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (rx, ry, rz)))
    return rotx(rx) @ roty(ry) @ rotz(rz)


def matrix_to_euler(R) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix`: ``(..., 3, 3) -> (..., 3)`` as ``(rx, ry, rz)``.

    ``ry`` lies in ``[-pi/2, pi/2]``, ``rx`` and ``rz`` in ``(-pi, pi]``. At gimbal lock
    (``|cos ry| < 1e-9``) only ``rx + rz`` (or ``rz - rx``) is defined; then ``rz = 0`` and all
    of the rotation goes to ``rx``, deterministically.
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise InputError(f"rotation must have shape (..., 3, 3), got {R.shape}")
    r02 = np.clip(R[..., 0, 2], -1.0, 1.0)
    cb = np.hypot(R[..., 0, 0], R[..., 0, 1])
    ry = np.arctan2(r02, cb)
    rx = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    rz = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    lock = cb < _GIMBAL_TOL
    if np.any(lock):
        # R = Rx(rx) Ry(+-pi/2): R10 = sin(rx), R11 = cos(rx) for ry = +pi/2,
        # R10 = -sin(rx), R11 = cos(rx) for ry = -pi/2.
        sgn = np.where(r02 >= 0, 1.0, -1.0)
        rx_lock = np.arctan2(sgn * R[..., 1, 0], R[..., 1, 1])
        rx = np.where(lock, rx_lock, rx)
        rz = np.where(lock, 0.0, rz)
        ry = np.where(lock, sgn * np.pi / 2, ry)
    return np.stack([wrap_angle(rx), ry, wrap_angle(rz)], axis=-1)


def pose_to_matrix(x, y, z, rx, ry, rz) -> np.ndarray:
    """Pose (metres, radians; thesis Euler convention) to a ``(..., 4, 4)`` transform."""
    x, y, z, rx, ry, rz = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (x, y, z, rx, ry, rz))
    )
    T = np.zeros(x.shape + (4, 4))
    T[..., :3, :3] = euler_to_matrix(rx, ry, rz)
    T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = x, y, z
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T) -> np.ndarray:
    """Transform ``(..., 4, 4)`` to a pose ``(..., 6)`` = (x, y, z [m], rx, ry, rz [rad])."""
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise InputError(f"transform must have shape (..., 4, 4), got {T.shape}")
    return np.concatenate([T[..., :3, 3], matrix_to_euler(T[..., :3, :3])], axis=-1)


def pose_from_thesis(x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg) -> np.ndarray:
    """Pose as printed in the thesis (mm, degrees, e.g. Table 5.10) to a transform in SI."""
    return pose_to_matrix(
        np.asarray(x_mm, dtype=float) / 1000.0,
        np.asarray(y_mm, dtype=float) / 1000.0,
        np.asarray(z_mm, dtype=float) / 1000.0,
        np.radians(rx_deg),
        np.radians(ry_deg),
        np.radians(rz_deg),
    )


def pose_to_thesis(T) -> np.ndarray:
    """Transform to a pose as the thesis prints it: ``(x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg)``.

    ``rx`` is given in ``[0, 360)`` degrees, as the thesis prints it (180 for a camera looking
    straight down, 200.75 for pose B of Table 5.10); ``ry`` in ``[-90, 90]``, ``rz`` in
    ``(-180, 180]``.
    """
    p = matrix_to_pose(T)
    out = np.empty_like(p)
    out[..., :3] = p[..., :3] * 1000.0
    out[..., 3:] = np.degrees(p[..., 3:])
    out[..., 3] = np.mod(out[..., 3], 360.0)
    out[..., 3] = np.where(out[..., 3] >= 360.0 - 1e-12, 0.0, out[..., 3])
    return out


def invert(T) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``: ``[[R^T, -R^T p], [0, 1]]``."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    Ti = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    Ti[..., :3, :3] = Rt
    Ti[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, p)
    Ti[..., 3, 3] = 1.0
    return Ti


def skew(w) -> np.ndarray:
    """Skew-symmetric matrix ``[w]_x`` with ``[w]_x v = w x v``; ``(..., 3) -> (..., 3, 3)``."""
    w = np.asarray(w, dtype=float)
    S = np.zeros(w.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def adjoint(T) -> np.ndarray:
    """Screw (velocity twist) transform of ``T_a_b``: ``(..., 4, 4) -> (..., 6, 6)``.

    Maps a screw ``(v, w)`` of a rigid body expressed in frame b (``v`` the velocity of the
    point at b's origin) to the same motion expressed in frame a (``v`` the velocity of the
    point at a's origin): ``[[R, [p]_x R], [0, R]]`` (ViSP's ``vpVelocityTwistMatrix``).
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    A = np.zeros(T.shape[:-2] + (6, 6))
    A[..., :3, :3] = R
    A[..., 3:, 3:] = R
    A[..., :3, 3:] = skew(p) @ R
    return A


def rotation_screw_matrix(R) -> np.ndarray:
    """``blockdiag(R, R)``: re-expresses a screw in a rotated frame, same reference point.

    This is the ``T_v`` of eq. 3.2 when the Jacobian is the geometric one (eq. 2.3), whose
    linear part is the velocity of the end-effector (camera) origin in base coordinates.
    """
    R = np.asarray(R, dtype=float)
    M = np.zeros(R.shape[:-2] + (6, 6))
    M[..., :3, :3] = R
    M[..., 3:, 3:] = R
    return M


def so3_exp(w) -> np.ndarray:
    """Rodrigues' formula: rotation ``exp([w]_x)`` for rotation vectors ``(..., 3)``."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * W + b * (W @ W)


def se3_exp(twist) -> np.ndarray:
    """Exponential of a twist ``(v, w)`` (``(..., 6)``): the ``(..., 4, 4)`` displacement.

    A body moving with constant screw ``xi`` expressed in its own frame for ``dt`` seconds
    moves by ``T(t + dt) = T(t) @ se3_exp(xi * dt)``.
    """
    xi = np.asarray(twist, dtype=float)
    if xi.shape[-1] != 6:
        raise InputError(f"twist must have shape (..., 6), got {xi.shape}")
    v, w = xi[..., :3], xi[..., 3:]
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    WW = W @ W
    R = np.eye(3) + a * W + b * WW
    V = np.eye(3) + b * W + c * WW
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = np.einsum("...ij,...j->...i", V, v)
    T[..., 3, 3] = 1.0
    return T


def look_at_rotation(eye, target, up=(0.0, 1.0, 0.0), fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``cRo`` of eq. 3.7: the rows ``V', U', F'`` of the thesis' look-at (eqs. 3.3-3.7).

    ``F' = (x_o - x_c) / |x_o - x_c|`` (3.4); ``U' = U - (U.F')F'`` normalized (3.5), with
    ``U' = F`` (the ``fallback``, eq. 3.3's ``F = e_z``) when that has zero length (below
    1e-12); ``V' = U' x F'`` (3.6). Broadcasts over leading axes of ``eye``/``target``.
    """
    eye = np.asarray(eye, dtype=float)
    target = np.asarray(target, dtype=float)
    d = target - eye
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    if np.any(n < 1e-12) or not np.all(np.isfinite(d)):
        raise InputError("look_at needs a finite target distinct from the eye (camera) position")
    Fp = d / n
    U = np.broadcast_to(np.asarray(up, dtype=float), Fp.shape)
    Up = U - np.sum(U * Fp, axis=-1, keepdims=True) * Fp
    un = np.linalg.norm(Up, axis=-1, keepdims=True)
    zero = un < 1e-12
    Up = np.where(zero, np.broadcast_to(np.asarray(fallback, dtype=float), Fp.shape), Up)
    Up = Up / np.where(zero, 1.0, un)
    Vp = np.cross(Up, Fp)
    return np.stack([Vp, Up, Fp], axis=-2)


def look_at(eye, target, up=(0.0, 1.0, 0.0), fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose that looks from ``eye`` (``x_c``) at ``target`` (``x_o``), eq. 3.8.

    Returns ``(..., 4, 4)`` with the camera axes ``V', U', F'`` (x right, y down, z = optical
    axis towards the target) as the columns of the rotation and ``x_c`` as translation.
    Eq. 3.7 stacks ``V', U', F'`` as the rows of ``cRo`` (world -> camera); the pose of the
    camera in the world, which eq. 3.8 means, is its transpose. ``fallback`` is used for
    ``U'`` when ``up`` is parallel to the viewing direction (the thesis' ``U' = F`` case).
    Note ``fallback`` need not be orthogonal to ``F'`` in general; with the thesis defaults it
    is (``F'`` parallel to ``e_y`` is the only degenerate direction).
    """
    cRo = look_at_rotation(eye, target, up, fallback)
    eye = np.asarray(eye, dtype=float)
    shape = np.broadcast_shapes(eye.shape, np.asarray(target).shape)[:-1]
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = np.swapaxes(cRo, -1, -2)
    T[..., :3, 3] = eye
    T[..., 3, 3] = 1.0
    return T


def rotation_log(R) -> np.ndarray:
    """theta-u ``(3,)`` of a rotation matrix, the inverse of :func:`so3_exp` (theta in [0, pi]).

    With ``w = (R32 - R23, R13 - R31, R21 - R12) = 2 sin(theta) u`` and ``cos(theta) = (tr R -
    1) / 2``: ``theta-u = theta / (2 sin theta) w``, and ``w / 2`` below 1e-8 rad. Past 90 deg
    (``cos(theta) < 0``), where ``arccos`` and ``sin`` lose their digits towards pi, ``theta =
    atan2(|w| / 2, cos theta)`` and ``u`` is the largest column of the symmetric part ``(R +
    R^T) / 2 - cos(theta) I = (1 - cos theta) u u^T``, normalized and signed by ``w`` (at theta
    = pi exactly both signs are right). Accurate to ~1e-15 rad everywhere, within 1e-9 rad of
    pi included.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise InputError(f"rotation must have shape (3, 3), got {R.shape}")
    cos = (np.trace(R) - 1.0) / 2.0
    c = np.clip(cos, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return 0.5 * w
    if c < 0.0:
        th = float(np.arctan2(0.5 * np.linalg.norm(w), cos))
        B = 0.5 * (R + R.T) - cos * np.eye(3)
        u = B[:, int(np.argmax(np.diag(B)))]
        u = u / np.linalg.norm(u)
        return th * (-u if u @ w < 0 else u)
    return th / (2.0 * np.sin(th)) * w


def rotation_vector_transform(rx: float, ry: float, rz: float, t) -> np.ndarray:
    """The rigid transform (4, 4) of rotation vector (rx, ry, rz) and translation ``t`` (3,).

    A fast path of :func:`so3_exp` for one pose in plain floats, ``R = cos(a) I + (1 - cos(a))
    k k^T + sin(a) [k]_x`` with ``a k = (rx, ry, rz)``: about 8x faster than ``so3_exp`` on one
    rotation (the renderer's per-frame jitter) and equal to it to rounding (tested).
    """
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-300:
        return np.array([[1.0, 0, 0, t[0]], [0, 1.0, 0, t[1]], [0, 0, 1.0, t[2]], [0, 0, 0, 1.0]])
    x, y, z = rx / a, ry / a, rz / a
    c, s = math.cos(a), math.sin(a)
    d = 1.0 - c
    return np.array([
        [c + d * x * x, d * x * y - s * z, d * x * z + s * y, t[0]],
        [d * x * y + s * z, c + d * y * y, d * y * z - s * x, t[1]],
        [d * x * z - s * y, d * y * z + s * x, c + d * z * z, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ])  # fmt: skip
