"""Pose feature sets: position-based servoing on a pose, from solvePnP or a learned estimator.

Both give ``s = (c*t_c, theta-u(c*R_c))`` of ``c*T_c``, the current camera seen from the
desired one, with ``s* = 0`` and ``L = blockdiag(c*R_c, L_theta-u)`` [CH06], so eq. 2.7 gives
the classical PBVS law ``v = -g R^T c*t_c, w = -g theta-u``: a straight-line path of the
camera in 3-D.

* :class:`PBVSFeatureSet`: the target pose ``cT_o`` from OpenCV's solvePnP on the outline's
  image points (``c*T_c = c*T_o (cT_o)^-1``, the desired ``c*T_o`` known);
* :class:`LearnedPoseFeatureSet`: the camera pose ``T = world <- camera`` from a
  :class:`~.interface.PoseEstimator` of the moments (the DNN of thesis ch. 5, eqs. 5.1-5.3,
  handed in); the desired view's estimate ``T*`` is the reference (``c*T_c = T*^-1 T``), so a
  bias of the estimator common to both views cancels. The thesis' nearly identity L (eqs.
  5.3, 5.6), in the camera frame that our loop commands.

[CH06] Chaumette & Hutchinson, "Visual servo control, Part I: basic approaches", IEEE RAM
13(4), 2006.
"""

from __future__ import annotations

import math

import numpy as np

from momentvs.errors import InputError
from momentvs.geometry import invert, rotation_log, skew
from momentvs.servo.interface import (
    FeatureSetBase,
    PoseEstimator,
    Reference,
    View,
    as_views,
    moments_of,
    plane_from_pose,
)

__all__ = [
    "POSE_FEATURES",
    "LearnedPoseFeatureSet",
    "PBVSFeatureSet",
    "PoseFeatureSet",
    "pose_error_fast",
    "theta_u_interaction",
    "thesis_pose_matrix",
]

#: The features of a pose set: translation and theta-u of c*T_c.
POSE_FEATURES: tuple[str, ...] = ("tx", "ty", "tz", "tux", "tuy", "tuz")
_NO_ANGLES = np.zeros(6, dtype=bool)
_NO_ANGLES.flags.writeable = False


def theta_u_interaction(tu) -> np.ndarray:
    """d(theta-u)/dt = L w for theta-u of c*R_c and the camera's own angular velocity w.

    ``L = I + theta/2 [u]x + (1 - sinc(theta) / sinc^2(theta/2)) [u]x^2``: [CH06]'s matrix
    with the sign of the [u]x term that goes with ``c*R_c <- c*R_c exp([w]x dt)`` (checked by
    finite differences; [CH06] prints the minus sign of the inverse rotation). Either way
    ``L theta-u = theta-u``, so the PBVS law gives ``w = -g theta-u``.
    """
    tu = np.asarray(tu, dtype=float)
    th = float(np.linalg.norm(tu))
    if th < 1e-12:
        return np.eye(3)
    U = skew(tu / th)
    sinc = np.sinc(th / np.pi)
    sinc2 = np.sinc(th / (2.0 * np.pi))
    return np.eye(3) + 0.5 * th * U + (1.0 - sinc / sinc2**2) * (U @ U)


def pose_error_fast(T) -> tuple[np.ndarray, np.ndarray]:
    """``s = (t, theta-u)`` and ``L = blockdiag(R, L_theta-u)`` of one transform, on floats.

    The same as :func:`~momentvs.geometry.rotation_log` and :func:`theta_u_interaction`
    (tested), without numpy's per-call cost on 3x3 arrays; past 90 deg it defers to them.
    """
    (r00, r01, r02, t0), (r10, r11, r12, t1), (r20, r21, r22, t2) = T[:3].tolist()
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    if c < 0.0:
        tu = rotation_log(T[:3, :3])
        Ltu = theta_u_interaction(tu)
    else:
        th = math.acos(min(1.0, c))
        w = (r21 - r12, r02 - r20, r10 - r01)
        k = 0.5 if th < 1e-8 else th / (2.0 * math.sin(th))
        tu = np.array([k * w[0], k * w[1], k * w[2]])
        if th < 1e-12:
            Ltu = np.eye(3)
        else:
            n = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            ux, uy, uz = (v / n for v in w)
            a = 0.5 * th
            b = 1.0 - (math.sin(th) / th) / (math.sin(a) / a) ** 2
            # I + a [u]x + b [u]x^2, [u]x^2 = u u^T - I for a unit u
            Ltu = np.array([
                [1.0 + b * (ux * ux - 1.0), -a * uz + b * ux * uy, a * uy + b * ux * uz],
                [a * uz + b * ux * uy, 1.0 + b * (uy * uy - 1.0), -a * ux + b * uy * uz],
                [-a * uy + b * ux * uz, a * ux + b * uy * uz, 1.0 + b * (uz * uz - 1.0)],
            ])  # fmt: skip
    L = np.zeros((6, 6))
    L[:3, :3] = T[:3, :3]
    L[3:, 3:] = Ltu
    return np.array([t0, t1, t2, tu[0], tu[1], tu[2]]), L


def thesis_pose_matrix(p) -> np.ndarray:
    """``pose_from_thesis`` of one pose (mm, deg) on floats: R = Rx Ry Rz (eq. 3.3 order)."""
    x, y, z, rx, ry, rz = p
    cx, sx = math.cos(math.radians(rx)), math.sin(math.radians(rx))
    cy, sy = math.cos(math.radians(ry)), math.sin(math.radians(ry))
    cz, sz = math.cos(math.radians(rz)), math.sin(math.radians(rz))
    return np.array([
        [cy * cz, -cy * sz, sy, x / 1000.0],
        [sx * sy * cz + cx * sz, cx * cz - sx * sy * sz, -sx * cy, y / 1000.0],
        [sx * sz - cx * sy * cz, cx * sy * sz + sx * cz, cx * cy, z / 1000.0],
        [0.0, 0.0, 0.0, 1.0],
    ])  # fmt: skip


def _transform(T, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"{what} must be a finite 4x4 transform")
    return T


class PoseFeatureSet(FeatureSetBase):
    """What the pose sets share: six features, none of them wrapped (theta-u's norm is in
    [0, pi] by construction), the current L, no plane."""

    features = POSE_FEATURES
    interaction = "current"
    plane_name = "pose"
    angles = _NO_ANGLES

    def __init__(self, name: str, gains, description: str = ""):
        self.name, self.description = name, description
        self.gains = tuple(float(g) for g in gains)
        if len(self.gains) != 6:
            raise InputError(f"{len(self.gains)} gains for 6 pose features")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, gains={self.gains})"


class PBVSFeatureSet(PoseFeatureSet):
    """Position-based servoing on the target pose from OpenCV's solvePnP [CH06].

    The pose comes from ``cv2.solvePnP`` on the outline's vertices (``object_points``, the
    target frame) matched to their images (``view.points``: exact correspondences, as the
    simulator knows them), each solve started from the previous pose. The reference is the
    desired view's true target pose (``view.T_cam_target``). Limitation: from a real mask the
    correspondences must be recovered (e.g. ``cv2.approxPolyDP`` of the contour, matched to the
    model's corners by order and a unique feature such as the pin bar); a curved outline like
    the pin's disc has no stable corners, so that pose is far noisier than this one.
    """

    needs = frozenset({"points"})
    reference_views = 0

    def __init__(
        self,
        object_points=None,
        gains=(0.5,) * 6,
        name: str = "pbvs",
        description: str = "pose from solvePnP on the outline, error (t, theta-u)",
    ):
        super().__init__(name, gains, description)
        self.object_points = (
            None
            if object_points is None
            else np.ascontiguousarray(np.asarray(object_points, dtype=np.float64).reshape(-1, 1, 3))
        )
        self._guess = None

    @staticmethod
    def estimate_pose(points_xy, object_points, guess=None) -> np.ndarray:
        """cT_o (4, 4) from normalized image points (V, 2) of object points (V, 3) (solvePnP)."""
        import cv2

        img = np.ascontiguousarray(np.asarray(points_xy, dtype=np.float64).reshape(-1, 1, 2))
        obj = np.ascontiguousarray(np.asarray(object_points, dtype=np.float64).reshape(-1, 1, 3))
        if img.shape[0] != obj.shape[0] or img.shape[0] < 4:
            raise InputError("solvePnP needs >= 4 matched image and object points")
        if not (np.all(np.isfinite(img)) and np.all(np.isfinite(obj))):
            raise InputError("points contain NaN or inf")
        K = np.eye(3)
        if guess is not None:
            rvec0, _ = cv2.Rodrigues(np.asarray(guess, float)[:3, :3])
            tvec0 = np.asarray(guess, float)[:3, 3].reshape(3, 1).copy()
            ok, rvec, tvec = cv2.solvePnP(
                obj, img, K, None, rvec0, tvec0, True, cv2.SOLVEPNP_ITERATIVE
            )
        else:
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise InputError("solvePnP failed")
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.ravel()
        return T

    def reference(self, views) -> Reference:
        """The desired target pose in the camera, c*T_o (the desired view's true pose)."""
        vs = as_views(views)
        if len(vs) != 1 or vs[0].T_cam_target is None:
            raise InputError("the PBVS reference needs the desired view's target pose")
        T = _transform(vs[0].T_cam_target, "the desired pose")
        return Reference(np.zeros(6), np.eye(6), plane_from_pose(T), T_cam_target=T.copy())

    def from_pose(self, T_cam_target, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """s and L from a target pose cT_o (estimated or exact)."""
        Tcs_c = ref.T_cam_target @ invert(np.asarray(T_cam_target, dtype=float))
        R = Tcs_c[:3, :3]
        tu = rotation_log(R)
        L = np.zeros((6, 6))
        L[:3, :3] = R
        L[3:, 3:] = theta_u_interaction(tu)
        return np.concatenate([Tcs_c[:3, 3], tu]), L

    def measure(self, view: View, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """s and L from the view's outline points (solvePnP, started from the last pose)."""
        if view.points is None:
            raise InputError("PBVS needs the outline's image points in the frame")
        if self.object_points is None:
            raise InputError("PBVS needs the target's object points (object_points=...)")
        T = self.estimate_pose(view.points, self.object_points, self._guess)
        self._guess = T
        return self.from_pose(T, ref)


class LearnedPoseFeatureSet(PoseFeatureSet):
    """Pose features from a pose estimator of the moments, as a PBVS error (module docstring).

    Parameters
    ----------
    name : str
    gains : (6,) 1/s
    estimator : PoseEstimator
        ``pose(moments) -> T_world_cam``, handed in (e.g. the DNN of thesis ch. 5).
    reference_views : int
        Measured views of the desired pose to average into the reference (their poses'
        mean, the rotation projected on SO(3)), so that the noise of one view's estimate does
        not become the servo's final error.
    """

    needs = frozenset({"moments"})

    def __init__(
        self,
        name: str,
        gains,
        estimator: PoseEstimator,
        *,
        reference_views: int = 1,
        description: str = "",
    ):
        super().__init__(name, gains, description)
        if not isinstance(estimator, PoseEstimator):
            raise InputError(f"estimator must have pose(moments), got {type(estimator).__name__}")
        self.estimator = estimator
        self.reference_views = int(reference_views)

    def reference(self, views) -> Reference:
        """s* = 0, L* = I and the desired views' mean estimated pose (``T_cam_target`` is its
        inverse); the plane is the first view's (unused)."""
        vs = as_views(views)
        if not vs:
            raise InputError(
                "the learned pose reference needs at least one view of the desired pose"
            )
        T_star = np.mean([self.estimator.pose(moments_of(v)) for v in vs], axis=0)
        U, _, Vt = np.linalg.svd(T_star[:3, :3])
        T_star[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        pl = np.zeros(3) if vs[0].plane is None else np.asarray(vs[0].plane, dtype=float)
        return Reference(np.zeros(6), np.eye(6), pl, T_cam_target=invert(T_star))

    def measure(self, view: View, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """s and L of a view: ~10 us besides the estimator."""
        T = ref.T_cam_target @ self.estimator.pose(moments_of(view))  # c*T_c = T*^-1 T
        return pose_error_fast(T)
