"""Feature sets for the servo loop: each gives s (k,) and its stacked L (k, 6), plus gains.

==========  ============================================  =======================================
name        features                                      reference
==========  ============================================  =======================================
liu         xg, yg, a, sx_liu, sy_liu, alpha              thesis 5.6 (the comparison method),
                                                          eqs. 2.37, 2.39, 2.50 [Liu09]
tahri       xn, yn, an, c1, c2, alpha                     eq. 2.38, eq. 5.4 [T05]
chaumette   xg, yg, a, px, py, alpha                      eqs. 2.37, 2.39, 2.45 [C04]
pbvs        c*t_c, theta-u of c*R_c (pose from solvePnP)  [CH06] (PBVS, s* = 0)
dnn         c*t_c, theta-u of c*R_c (pose from the DNN)   thesis 5.1, 5.6 (eqs. 5.1-5.3, 5.6)
function    xg, yg, a, fx, fy, alpha (fx, fy trained)     thesis ch. 4 (eqs. 4.1-4.6)
==========  ============================================  =======================================

The desired features ``s*`` (and L*, a*, Z*) are computed once, from the desired view, by
:meth:`MomentFeatureSet.reference`. The plane (A, B, C) of eq. 2.29 that the interaction
matrices need comes, per ``plane_source``, from the desired pose for every step
(``"desired"``, the usual IBVS approximation, needing no depth) or from an estimated pose
(``"estimated"``: the caller passes the plane of each view, e.g. :func:`plane_from_pose` of a
PnP estimate, or the exact plane of :func:`momentvs.sim.render.exact_moments`).

Choice of the two ``tahri`` rotation features
---------------------------------------------
[T05] controls wx, wy of a non-symmetric object with ratios of its moment invariants (ours:
c1 = I1/I2, c2 = I3/I4, c3 = I5/I6, c4 = I7/I6, eq. 5.4), which are invariant to translation
parallel to the image, to scale and to rotation about the optical axis, so that at a
parallel desired pose their L rows have only wx, wy entries. Measured at the desired pose for
the target ``pin`` (exact moments), all of c1..c4 (and px, py) give rows with zero
vx, vy, vz, wz entries (< 3e-12 of the row norm); what tells them apart is the conditioning:

* condition number of the row-normalized 6x6 L of [xn, yn, an, r1, r2, alpha]:
  (c1, c2) 6.35, (c1, c3) 6.62, (c1, c4) 5.59, (c2, c3) 3.20, (c3, c4) 2.98, (c2, c4) 47.8,
  (px, py) 13.7 (their wx/wy rows are only 9 deg apart);
* relative sensitivity ``|L_w| / |s|``: c1 0.68, c2 0.27, c3 0.011, c4 0.81.

c3 is nearly blind to wx, wy (1 % of its value per radian), so pairs with it are well
conditioned on paper only; (c2, c4) are nearly parallel. Among the rest, (c1, c2) uses only
second-order moments and squared sums of third-order ones (c4's I6, I7 are quartic in
third-order moments, the noisiest under pixelation) and is as well conditioned as (c1, c4);
we use ``c1, c2``.

Gains (Table 5.11)
------------------
The thesis' Liu gains are ``[0.9, 0.9, 150, 30, 60, 0.3]`` on features in ``[px, px, px^2,
px^(10/9), px^(10/9), rad]``. With a square, invertible L and per-feature gains, ``v = -L^-1 G
e`` is unchanged if a feature (and with it its L row) is multiplied by any constant, because
diagonal matrices commute: ``(D L)^-1 G (D e) = L^-1 G e``. So the feature units (pixels versus
our normalized coordinates, which differ by fx, fy and fx fy) do not change the meaning of a
gain: ``g_i`` is a rate (1/s), ``de_i/dt = -g_i e_i``. We read Table 5.11's gains as such rates.
A second reading was checked and rejected: the DNN row (``L_DNN ~ I``, eq. 5.6) reproduces Table
5.12's decay only if the arm read translation in mm/s and rotation in rad/s (alpha: RMS 3.5 deg
over 100 s from 16.2 deg needs 0.003 rad/s per deg = 0.17 1/s); carried to Liu's set with an
SI-column L, that would make the translation-steering gains (xg, yg, a) 1000 times smaller,
0.0009 1/s on xg, and a 20 mm x offset still had 19.5 mm left after 30 s in our simulation. The
rates 150, 30 and 60 1/s are past what a 30 Hz loop can follow (``g dt < 2`` for the sampled map
``e <- (1 - g dt) e``), so the defaults cap every rate at :data:`GAIN_CAP` = 1 1/s: ``LIU_GAINS
= [0.9, 0.9, 1, 1, 1, 0.3]`` (1/s), acting on xg, yg (normalized image coordinates), a
(normalized area), sx, sy (dimensionless) and alpha (rad).

Interaction matrix per set
--------------------------
``chaumette`` defaults to ``interaction="mean"`` with the plane of each view estimated
(``plane_source="estimated"``; the servo loop estimates it with the DNN, see
:class:`DNNPlaneEstimator`): its px, py have wx/wy rows only 9 deg apart at the desired pose,
and from A-E (free camera, exact moments, 60 s) it converges from A only with the current L
and the desired plane, from B, C with the desired L, from D with the mean L, but from all
five with the mean L and an estimated plane (DNN or exact). ``tahri`` uses the desired L
(with the current L it loses C); ``liu`` the current L, as the thesis.

[Liu09] Liu, Xie, Zhang, "Moment-based visual servoing of a robot with a single camera",
2009. [T05] Tahri & Chaumette, "Point-based and region-based image moments for visual servoing
of planar objects", IEEE T-RO 21(6), 2005. [C04] Chaumette, "Image moments: a general and
useful set of features for visual servoing", IEEE T-RO 20(4), 2004. [CH06] Chaumette &
Hutchinson, "Visual servo control, Part I: basic approaches", IEEE RAM 13(4), 2006.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from momentvs.camera import plane_coefficients
from momentvs.errors import InputError
from momentvs.features import compute_features, stack
from momentvs.geometry import invert, skew
from momentvs.moments import Moments

__all__ = [
    "DNN_GAINS",
    "DNNFeatureSet",
    "DNNPlaneEstimator",
    "FEATURE_SETS",
    "FunctionFeatureSet",
    "LIU_GAINS",
    "TABLE_5_11_DNN_GAINS",
    "TABLE_5_11_LIU_GAINS",
    "MomentFeatureSet",
    "PBVSFeatureSet",
    "Reference",
    "get_feature_set",
    "plane_from_pose",
    "rotation_log",
    "theta_u_interaction",
]

#: Table 5.11, Liu row, as printed: gains on [xg, yg, a, sx, sy, alpha] in the thesis' units.
TABLE_5_11_LIU_GAINS: tuple[float, ...] = (0.9, 0.9, 150.0, 30.0, 60.0, 0.3)
#: Highest per-feature rate (1/s) used by default for a 30 Hz loop: g dt = 1/30 * 1 keeps
#: the sampled error map e <- (1 - g dt) e well inside (0, 1) even where L changes fast.
GAIN_CAP = 1.0


def _liu_gains() -> np.ndarray:
    return np.minimum(np.asarray(TABLE_5_11_LIU_GAINS), GAIN_CAP)


#: Default gains (1/s) of ``liu``: Table 5.11 read as rates, capped at GAIN_CAP.
LIU_GAINS: tuple[float, ...] = tuple(float(g) for g in _liu_gains())


def plane_from_pose(T_cam_target) -> np.ndarray:
    """(A, B, C) of the target plane (its z = 0 plane) seen from the camera, eq. 2.29."""
    T = np.asarray(T_cam_target, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"T_cam_target must be a finite 4x4 transform, got shape {T.shape}")
    return plane_coefficients(T[:3, 2], T[:3, 3])


@dataclass(frozen=True)
class Reference:
    """What a feature set keeps of the desired view: s*, L*, and what the features need."""

    s: np.ndarray
    L: np.ndarray
    plane: np.ndarray
    a_star: float = 1.0
    z_star: float = 1.0
    T_cam_target: np.ndarray | None = None


@dataclass(frozen=True)
class MomentFeatureSet:
    """A stack of moment features of :mod:`momentvs.features`.

    Attributes
    ----------
    name : str
    features : names of the k features, in order
    gains : default per-feature gains (1/s)
    interaction : the interaction matrix the law should use by default (see IBVSLaw)
    plane_source : "desired" or "estimated" (see the module docstring)
    """

    name: str
    features: tuple[str, ...]
    gains: tuple[float, ...]
    plane_source: str = "desired"
    description: str = ""
    interaction: str = "current"

    def __post_init__(self):
        if self.plane_source not in ("desired", "estimated"):
            raise InputError(
                f"plane_source must be 'desired' or 'estimated', got {self.plane_source!r}"
            )
        if len(self.gains) != len(self.features):
            raise InputError(f"{len(self.gains)} gains for {len(self.features)} features")

    @property
    def angles(self) -> np.ndarray:
        """Which features are angles (their errors are wrapped to (-pi, pi])."""
        return np.array([f == "alpha" for f in self.features])

    def with_plane_source(self, plane_source: str) -> MomentFeatureSet:
        """A copy taking the plane from ``"desired"`` or ``"estimated"`` poses."""
        return MomentFeatureSet(
            self.name, self.features, self.gains, plane_source, self.description, self.interaction
        )

    def _compute(self, moments, plane, a_star, z_star):
        if not isinstance(moments, Moments) or moments.batch_shape != ():
            raise InputError("a feature set needs the Moments of one view (no batch axis)")
        f = compute_features(moments, plane, self.features, a_star=a_star, z_star=z_star)
        return stack(f, self.features)

    def reference(self, moments: Moments, plane) -> Reference:
        """s*, L* and a*, Z* (depth at the centroid, 1/Z = A xg + B yg + C) of the desired view."""
        plane = np.asarray(plane, dtype=float)
        if plane.shape != (3,) or not np.all(np.isfinite(plane)):
            raise InputError(f"plane must be a finite (A, B, C), got {plane!r}")
        inv_z = plane @ np.array([moments.xg, moments.yg, 1.0])
        if not inv_z > 0:
            raise InputError("the desired view's plane puts the target behind the camera")
        a_star, z_star = float(moments.m00), float(1.0 / inv_z)
        s, L = self._compute(moments, plane, a_star, z_star)
        return Reference(s, L, plane.copy(), a_star, z_star)

    def measure(
        self, moments: Moments, ref: Reference, plane=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """s (k,) and L (k, 6) of a view; ``plane`` is needed with ``plane_source="estimated"``."""
        if self.plane_source == "desired":
            plane = ref.plane
        elif plane is None:
            raise InputError("plane_source='estimated' needs the plane of each view")
        return self._compute(moments, plane, ref.a_star, ref.z_star)


def rotation_log(R) -> np.ndarray:
    """theta-u (3,) of a rotation matrix, theta in [0, pi]."""
    R = np.asarray(R, dtype=float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return 0.5 * w
    if np.pi - th < 1e-6:  # near pi: axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        u = B[np.argmax(np.diag(B))]
        u = u / np.linalg.norm(u)
        return th * np.sign(u @ w if abs(u @ w) > 0 else 1.0) * u
    return th / (2.0 * np.sin(th)) * w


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


@dataclass(frozen=True)
class PBVSFeatureSet:
    """Position-based servoing on the target pose from OpenCV's solvePnP [CH06].

    ``s = (c*t_c, theta-u(c*R_c))`` with ``c*T_c = c*T_o (cT_o)^-1`` and ``s* = 0``;
    ``L = blockdiag(c*R_c, L_theta-u)``, so eq. 2.7 gives the classical PBVS law
    ``v = -g R^T c*t_c, w = -g theta-u``: a straight-line path of the camera in 3-D.

    The pose comes from ``cv2.solvePnP`` on the outline's vertices matched to their images
    (exact correspondences, as the simulator knows them). Limitation: from a real mask the
    correspondences must be recovered (e.g. ``cv2.approxPolyDP`` of the contour, matched to
    the model's corners by order and a unique feature such as the pin bar); a curved outline
    like the pin's disc has no stable corners, so that pose is far noisier than this one.
    """

    name: str = "pbvs"
    gains: tuple[float, ...] = (0.5,) * 6
    description: str = "pose from solvePnP on the outline, error (t, theta-u)"
    features: tuple[str, ...] = ("tx", "ty", "tz", "tux", "tuy", "tuz")
    plane_source: str = field(default="estimated")
    interaction: str = "current"

    @property
    def angles(self) -> np.ndarray:
        """theta-u is not wrapped (its norm is in [0, pi] by construction)."""
        return np.zeros(6, dtype=bool)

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

    def reference(self, T_cam_target_desired) -> Reference:
        """The desired target pose in the camera, c*T_o (from the desired view or known)."""
        T = np.asarray(T_cam_target_desired, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("the desired pose must be a finite 4x4 transform")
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

    def measure(self, points_xy, ref: Reference, object_points, guess=None):
        """s and L from the outline's image points (normalized) and its model points."""
        T = self.estimate_pose(points_xy, object_points, guess)
        return self.from_pose(T, ref)


#: Table 5.11, DNN row, as printed: on (x, y, z mm, rx, ry, rz deg), read by the arm as mm/s
#: per mm and rad/s per deg (see "Gains" above).
TABLE_5_11_DNN_GAINS: tuple[float, ...] = (0.09, 0.09, 0.12, 0.003, 0.003, 0.003)
#: The same as rates (1/s): translation unchanged, rotation 0.003 rad/s per deg = 0.172 1/s.
DNN_GAINS: tuple[float, ...] = (0.09, 0.09, 0.12) + (round(0.003 * 180.0 / np.pi, 4),) * 3


DNN_FEATURES: tuple[str, ...] = ("tx", "ty", "tz", "tux", "tuy", "tuz")


@dataclass(frozen=True)
class DNNFeatureSet(MomentFeatureSet):
    """Pose features from the DNN of thesis ch. 5 (eqs. 5.1-5.3), as a PBVS error.

    The network (:mod:`momentvs.learn.dnn.model`, numpy, loaded on first use from
    ``model_path`` or the shipped model) predicts the camera pose ``T`` from the moments of
    each view. The desired view's prediction ``T*`` is the reference, so a bias of the
    network common to both views cancels. ``s = (c*t_c, theta-u(c*R_c))`` of ``c*T_c = T*^-1
    T`` with ``s* = 0`` and ``L = blockdiag(c*R_c, L_theta-u)`` (:meth:`PBVSFeatureSet.
    from_pose`): the thesis' nearly identity L (eqs. 5.3, 5.6) in the camera frame that our
    loop commands, where the thesis' arm took base-frame rates of (x, y, z, rx, ry, rz). A
    :class:`MomentFeatureSet` because it is a function of the moments only (the loop feeds it
    the moments of every frame); the plane is not used.
    """

    model_path: str | None = None

    @property
    def angles(self) -> np.ndarray:
        return np.zeros(6, dtype=bool)

    def with_plane_source(self, plane_source: str) -> DNNFeatureSet:
        return self

    def model(self):
        """The :class:`~momentvs.learn.dnn.model.DNNModel` (cached per path)."""
        return _dnn_model(self.model_path)

    def pose(self, moments: Moments) -> np.ndarray:
        """Predicted camera pose ``world <- camera`` (4, 4) [m] of one view."""
        if not isinstance(moments, Moments) or moments.batch_shape != ():
            raise InputError("a feature set needs the Moments of one view (no batch axis)")
        p = self.model().predict_moments(moments)
        if not np.all(np.isfinite(p)):
            raise InputError("the DNN's pose is not finite (degenerate moments)")
        return _thesis_pose_matrix(p.tolist())

    def reference(self, moments, plane=None) -> Reference:
        """s* = 0, L* = I and the desired view's predicted pose (kept as ``T_cam_target``).

        ``moments`` may be a list of several frames of the desired view: their predicted poses
        are averaged (rotation: the mean matrix projected on SO(3)), so that the noise of one
        frame's prediction does not become the servo's final error.
        """
        views = list(moments) if isinstance(moments, list | tuple) else [moments]
        if not views:
            raise InputError("the DNN reference needs at least one view of the desired pose")
        T_star = np.mean([self.pose(m) for m in views], axis=0)
        U, _, Vt = np.linalg.svd(T_star[:3, :3])
        T_star[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        pl = np.zeros(3) if plane is None else np.asarray(plane, dtype=float)
        return Reference(np.zeros(6), np.eye(6), pl, T_cam_target=invert(T_star))

    def measure(self, moments: Moments, ref: Reference, plane=None):
        """s and L of a view (see the class docstring); ~10 us besides the network."""
        T = ref.T_cam_target @ self.pose(moments)  # c*T_c = T*^-1 T
        return _pbvs_error(T)


class DNNPlaneEstimator:
    """The plane (A, B, C) of a view from the DNN's pose estimate (eq. 2.29), for sets with
    ``plane_source="estimated"`` where no other estimate exists (real frames).

    ``plane = plane_from_pose(T^-1 T_world_target)`` with ``T`` the pose the network predicts
    from the view's moments (camera in the world frame, the thesis' output) and
    ``T_world_target`` where the target lies (the default: on the table, 307.5 mm in front of
    the base, the pose the shipped network was trained with). Measured on 500 exact views
    drawn from the data-set distribution (:class:`momentvs.datasets.sampler.PoseSampler`): the
    plane's normal is off by 0.29 deg median (95 %: 0.73 deg) and its depth on the optical
    axis by 0.75 mm median (95 %: 2.6 mm). Outside the distribution the network was trained
    on (e.g. rotations about the optical axis beyond +-45 deg) the estimate is meaningless.
    """

    def __init__(self, T_world_target=None, model_path: str | None = None):
        from momentvs.setup.lab import TARGET_POSE

        T = TARGET_POSE if T_world_target is None else T_world_target
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("T_world_target must be a finite 4x4 transform")
        self.T_world_target = T
        self._dnn = DNNFeatureSet("dnn", DNN_FEATURES, DNN_GAINS, model_path=model_path)

    def __call__(self, moments: Moments) -> np.ndarray:
        T_world_cam = self._dnn.pose(moments)
        return plane_from_pose(invert(T_world_cam) @ self.T_world_target)


def _pbvs_error(T) -> tuple[np.ndarray, np.ndarray]:
    """``s = (t, theta-u)`` and ``L = blockdiag(R, L_theta-u)`` of one transform on floats.

    The same as :func:`rotation_log` and :func:`theta_u_interaction` (tested), without
    numpy's per-call cost on 3x3 arrays; near theta = pi it defers to them.
    """
    (r00, r01, r02, t0), (r10, r11, r12, t1), (r20, r21, r22, t2) = T[:3].tolist()
    th = math.acos(min(1.0, max(-1.0, 0.5 * (r00 + r11 + r22 - 1.0))))
    w = (r21 - r12, r02 - r20, r10 - r01)
    if math.pi - th < 1e-6:
        tu = rotation_log(T[:3, :3])
        Ltu = theta_u_interaction(tu)
    else:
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


def _thesis_pose_matrix(p) -> np.ndarray:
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


_DNN_CACHE: dict = {}


def _dnn_model(path):
    key = None if path is None else str(path)
    if key not in _DNN_CACHE:
        from momentvs.learn.dnn.model import load_model

        _DNN_CACHE[key] = load_model(path)
    return _DNN_CACHE[key]


@dataclass(frozen=True)
class FunctionFeatureSet(MomentFeatureSet):
    """Liu's set with sx, sy replaced by trained function features F = A/B (thesis ch. 4).

    ``features`` are ``xg, yg, a, fx, fy, alpha``: fx, fy and their interaction matrices
    (eqs. 4.1-4.6) come from the models in ``models`` (folders written by ``momentvs train
    function --axis x`` / ``--axis y``, :mod:`momentvs.learn.function.features`, torch loaded
    on first use); the others are Liu's (eqs. 2.37, 2.39).
    """

    models: tuple[str, str] | None = None

    def with_plane_source(self, plane_source: str) -> FunctionFeatureSet:
        from dataclasses import replace

        return replace(self, plane_source=plane_source)

    def _compute(self, moments, plane, a_star, z_star):
        if self.models is None:
            raise InputError(
                "method 'function' needs trained models: --function-models DIR_X,DIR_Y "
                "(SimConfig.function_models) from `momentvs train function --axis x|y`"
            )
        if not isinstance(moments, Moments) or moments.batch_shape != ():
            raise InputError("a feature set needs the Moments of one view (no batch axis)")
        names = ("xg", "yg", "a", "alpha")
        s, L = stack(compute_features(moments, plane, names, a_star=a_star, z_star=z_star), names)
        rows = [_function_model(path).evaluate(moments, plane) for path in self.models]
        s = np.array([s[0], s[1], s[2], float(rows[0][0]), float(rows[1][0]), s[3]])
        L = np.stack([L[0], L[1], L[2], rows[0][1], rows[1][1], L[3]])
        return s, L


_FUNCTION_CACHE: dict = {}


def _function_model(path):
    key = str(path)
    if key not in _FUNCTION_CACHE:
        from momentvs.learn.function.features import load_model

        _FUNCTION_CACHE[key] = load_model(path)[0]
    return _FUNCTION_CACHE[key]


_TAHRI_CHAUMETTE_GAINS = (0.5,) * 6

FEATURE_SETS: dict[str, MomentFeatureSet | PBVSFeatureSet] = {
    "liu": MomentFeatureSet(
        "liu",
        ("xg", "yg", "a", "sx_liu", "sy_liu", "alpha"),
        LIU_GAINS,
        description="thesis 5.6 comparison method (Liu et al. 2009 sx, sy)",
    ),
    "tahri": MomentFeatureSet(
        "tahri",
        ("xn", "yn", "an", "c1", "c2", "alpha"),
        _TAHRI_CHAUMETTE_GAINS,
        description="Tahri & Chaumette 2005 normalized centroid/area, invariant ratios c1, c2",
        interaction="desired",  # converges from all of A-E (free camera); current L loses C
    ),
    "chaumette": MomentFeatureSet(
        "chaumette",
        ("xg", "yg", "a", "px", "py", "alpha"),
        _TAHRI_CHAUMETTE_GAINS,
        description="Chaumette 2004 centroid, area, px, py, alpha",
        plane_source="estimated",
        interaction="mean",
    ),
    "pbvs": PBVSFeatureSet(),
    "dnn": DNNFeatureSet(
        "dnn",
        DNN_FEATURES,
        DNN_GAINS,
        description="thesis ch. 5: pose from a DNN on moments (shipped model), PBVS error",
    ),
    "function": FunctionFeatureSet(
        "function",
        ("xg", "yg", "a", "fx", "fy", "alpha"),
        LIU_GAINS,
        description="thesis ch. 4: trained F = A/B for rx, ry (SimConfig.function_models), "
        "Liu's xg, yg, a, alpha",
    ),
}


def get_feature_set(name: str, plane_source: str | None = None):
    """The registered feature set ``name``, optionally with another ``plane_source``."""
    try:
        fs = FEATURE_SETS[name]
    except KeyError:
        raise InputError(
            f"unknown feature set {name!r}; known sets: {', '.join(FEATURE_SETS)}"
        ) from None
    if plane_source is not None and isinstance(fs, MomentFeatureSet):
        fs = fs.with_plane_source(plane_source)
    return fs
