"""One servo loop for simulation and hardware: frame -> features -> velocity -> robot.

Each tick of :class:`ServoLoop` (period ``1 / rate_hz``):

1. ask the frame source for a :class:`Frame` (an RGB image, or moments computed elsewhere,
   e.g. :func:`momentvs.sim.render.exact_moments`; ``None`` when no new frame is ready);
2. image -> :class:`~momentvs.vision.ImagePipeline` -> moments (thesis 3.1.5), with the
   pipeline's validity verdict (thesis 3.4);
3. moments -> the feature set's ``s`` and ``L`` (:mod:`.feature_sets`);
4. ``v = -L^+ diag(g) e`` (eq. 2.7, :class:`~.law.IBVSLaw`), the camera-frame screw;
5. the robot adapter turns the camera screw into its own command (the simulated Denso: eq. 3.2,
   ``q_dot = J^-1 T_v v``) and holds it for one period.

The loop stops safely - zero velocity sent to the robot, a :class:`StopReason` and a one-line
detail - when the target is lost (an invalid frame), a feature, interaction matrix or velocity
is not finite, the robot reports a joint limit or another fault, the frame source stalls (no
new frame for ``stall_timeout_s``) or ends; otherwise after ``duration_s``. Every tick is
logged (:class:`ServoLog`).

Nothing here is specific to simulation: time comes from the frames (the simulator's clock,
or the camera's timestamps), and with ``realtime=True`` the loop paces itself to ``rate_hz`` on
the wall clock. The simulator lives in the adapters (:class:`FreeCameraAdapter`,
:class:`SimDensoAdapter`) and sources (:class:`ExactFrameSource`, :class:`RenderFrameSource`);
a hardware adapter (UDP to the robot controller) implements the same :class:`RobotAdapter`.
"""

from __future__ import annotations

import csv
import enum
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from momentvs.camera import Intrinsics, camera_preset, plane_coefficients, visible
from momentvs.errors import InputError
from momentvs.geometry import adjoint, invert
from momentvs.moments import Moments, polygon_moments
from momentvs.servo.feature_sets import MomentFeatureSet, PBVSFeatureSet, Reference
from momentvs.servo.law import IBVSLaw, feature_error
from momentvs.servo.metrics import pose_error_mm_deg
from momentvs.vision.pipeline import Verdict

__all__ = [
    "ExactFrameSource",
    "Frame",
    "FreeCameraAdapter",
    "RenderFrameSource",
    "RobotAdapter",
    "RobotState",
    "ServoLog",
    "ServoLoop",
    "SimDensoAdapter",
    "StopReason",
    "transform_screw",
]

_NEAR = 1e-3  # m: outline points closer to the camera plane than this count as lost


class StopReason(enum.Enum):
    """Why a servo run ended."""

    DURATION = "duration"  # ran for the requested time
    CONVERGED = "converged"  # pose error held within tolerance (only if asked to stop on it)
    TARGET_LOST = "target_lost"  # invalid frame: no target, several blobs, at the border
    NON_FINITE = "non_finite"  # NaN/inf feature, interaction matrix or velocity
    JOINT_LIMIT = "joint_limit"  # the command would drive a joint past its limit
    ROBOT_FAULT = "robot_fault"  # any other refusal of the robot adapter
    STALLED = "stalled_source"  # no new frame for stall_timeout_s
    SOURCE_ENDED = "source_ended"  # the frame source has no more frames
    BAD_FRAME = "bad_frame"  # the frame source returned garbage or failed (live runs)
    INTERRUPTED = "interrupted"  # stopped by the operator (Ctrl-C, live runs)


@dataclass(frozen=True, eq=False)
class Frame:
    """What a frame source delivers for one tick.

    Attributes
    ----------
    t : float
        Capture time [s] (monotonic; a repeated or older time is not a new frame).
    image : (H, W, 3) uint8, optional
        RGB frame for the image pipeline.
    moments : Moments, optional
        Moments of the target's view, when computed without pixels (exact path).
    plane : (3,), optional
        (A, B, C) of eq. 2.29 for ``plane_source="estimated"`` feature sets.
    points : (V, 2), optional
        The outline's vertices in normalized image coordinates, for PBVS's solvePnP.
    verdict : Verdict, optional
        A source's own validity verdict (the exact path checks visibility itself).
    """

    t: float
    image: np.ndarray | None = None
    moments: Moments | None = None
    plane: np.ndarray | None = None
    points: np.ndarray | None = None
    verdict: Verdict | None = None


@dataclass(frozen=True, eq=False)
class RobotState:
    """A robot adapter's report: time [s], camera pose ``world <- camera``, joints (or None).

    ``fault`` is set when the adapter refused or could not carry out a command (then it sent
    zero velocity), with a one-line ``detail``.
    """

    t: float
    T_world_cam: np.ndarray
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    fault: StopReason | None = None
    detail: str = ""


@runtime_checkable
class RobotAdapter(Protocol):
    """What the loop needs of a robot: its state, a camera-screw step and a stop."""

    def state(self) -> RobotState:
        """The current state (no motion)."""
        ...

    def step(self, v_cam: np.ndarray, dt: float) -> RobotState:
        """Hold the camera-frame screw ``v_cam`` (m/s, rad/s) for ``dt`` s; the new state."""
        ...

    def stop(self) -> RobotState:
        """Command zero velocity now; the state after stopping."""
        ...


def transform_screw(v, T_a_b) -> np.ndarray:
    """A screw given in frame b, re-expressed in frame a: ``Ad(T_a_b) v`` (camera -> ee, base).

    ``v`` is ``(v, w)`` with ``v`` the velocity of b's origin; the result's linear part is the
    velocity of a's origin (:func:`momentvs.geometry.adjoint`). With the camera as the DH
    tool (as :func:`momentvs.robot.vp6242`), eq. 3.2's ``T_v`` is the rotation-only case.
    """
    return adjoint(np.asarray(T_a_b, dtype=float)) @ np.asarray(v, dtype=float)


# ---------------------------------------------------------------------------------------------
# Simulated robots


class FreeCameraAdapter:
    """A free-flying camera (ideal velocity control): ``T <- T exp(v dt)``."""

    def __init__(self, T_world_cam):
        from momentvs.robot import FreeCamera

        self.camera = FreeCamera(T_world_cam)
        self.t = 0.0

    def state(self) -> RobotState:
        return RobotState(self.t, self.camera.T.copy())

    def step(self, v_cam, dt: float) -> RobotState:
        self.camera.step(v_cam, dt)
        self.t += dt
        return self.state()

    def stop(self) -> RobotState:
        return self.state()


class SimDensoAdapter:
    """The simulated Denso VP6242: eq. 3.2 joint rates into a :class:`~momentvs.robot.SimArm`.

    A command whose joint rates, held for ``dt``, would take a joint within ``limit_margin``
    [rad] of a limit (moving towards it) is refused: the arm gets zero velocity and the state
    reports :attr:`StopReason.JOINT_LIMIT`. The arm's internal step ``h`` can be as long as the
    period: its first-order lag is integrated exactly for a constant command.
    """

    def __init__(
        self,
        robot,
        q0,
        *,
        tau: float = 0.05,
        h: float | None = 1.0 / 120.0,
        noise_std: float = 0.0,
        seed: int = 0,
        limit_margin: float = math.radians(0.5),
    ):
        from momentvs.robot import SimArm

        self.robot = robot
        self.arm = SimArm(robot, q0, tau=tau, h=h or 1e-3, noise_std=noise_std, seed=seed)
        self.limit_margin = float(limit_margin)
        self._state = self._wrap(self.arm.state())

    def _wrap(self, st, fault=None, detail="") -> RobotState:
        return RobotState(st.t, st.T_world_cam, st.q, st.qd, fault, detail)

    def state(self) -> RobotState:
        return self._state

    def step(self, v_cam, dt: float) -> RobotState:
        from momentvs.robot import camera_to_joint_velocity

        q = self._state.q
        try:
            qd = camera_to_joint_velocity(self.robot, q, v_cam)
        except InputError as exc:
            return self._refuse(StopReason.NON_FINITE, str(exc), dt)
        q_next = self.arm.q + qd * dt
        lo = self.robot.qlim[:, 0] + self.limit_margin
        hi = self.robot.qlim[:, 1] - self.limit_margin
        bad = ((q_next < lo) & (qd < 0)) | ((q_next > hi) & (qd > 0))
        if np.any(bad):
            j = int(np.argmax(bad))
            side = "lower" if qd[j] < 0 else "upper"
            lim = math.degrees(self.robot.qlim[j, 0 if side == "lower" else 1])
            detail = (
                f"joint {j + 1} at {math.degrees(self.arm.q[j]):.2f} deg would pass its "
                f"{side} limit {lim:.0f} deg (margin {math.degrees(self.limit_margin):.2f} deg)"
            )
            return self._refuse(StopReason.JOINT_LIMIT, detail, dt)
        self._state = self._wrap(self.arm.step(qd, dt))
        return self._state

    def _refuse(self, reason: StopReason, detail: str, dt: float) -> RobotState:
        st = self.arm.step(np.zeros(self.robot.n), dt)
        self._state = self._wrap(st, reason, detail)
        return self._state

    def stop(self) -> RobotState:
        self.arm.qd[:] = 0.0  # a velocity-mode stop: the drive holds position
        self._state = self._wrap(self.arm.state(), self._state.fault, self._state.detail)
        return self._state


# ---------------------------------------------------------------------------------------------
# Simulated frame sources


def _resolve_intrinsics(intrinsics) -> Intrinsics:
    return intrinsics if isinstance(intrinsics, Intrinsics) else camera_preset(intrinsics)


def _outline_in_camera(robot, T_world_target, outline):
    """Robot state, camera <- target transform and the outline in the camera frame (None when
    any vertex is behind or within 1 mm of the camera plane)."""
    st = robot.state()
    T = invert(st.T_world_cam) @ T_world_target
    pts = outline @ T[:3, :3].T + T[:3, 3]
    return st, T, None if np.any(pts[:, 2] <= _NEAR) else pts


class ExactFrameSource:
    """Exact moments of the target seen from the robot's current pose (no pixels).

    The visibility test mirrors the pipeline's (thesis 3.4): every outline vertex at least
    ``border_margin_px`` inside the image, else :attr:`Verdict.AT_BORDER` (some vertex still
    inside) or :attr:`Verdict.TARGET_LOST`.
    """

    def __init__(
        self,
        robot: RobotAdapter,
        target="pin",
        intrinsics="d415-640x480",
        T_world_target=None,
        border_margin_px: float = 10.0,
        order: int = 5,
    ):
        from momentvs.setup.lab import TARGET_POSE
        from momentvs.sim.targets import load_target

        self.robot = robot
        self.target = load_target(target)
        self.intrinsics = _resolve_intrinsics(intrinsics)
        self.T_world_target = TARGET_POSE if T_world_target is None else T_world_target
        self.margin = float(border_margin_px)
        self.order = int(order)
        self._outline = self.target.outline_points()

    def __call__(self) -> Frame:
        st, T, pts = _outline_in_camera(self.robot, self.T_world_target, self._outline)
        if pts is None:
            return Frame(st.t, verdict=Verdict.TARGET_LOST)
        if not np.all(visible(pts, self.intrinsics, self.margin)):
            seen = np.any(visible(pts, self.intrinsics))
            return Frame(st.t, verdict=Verdict.AT_BORDER if seen else Verdict.TARGET_LOST)
        xy = pts[:, :2] / pts[:, 2:3]
        moments = polygon_moments(xy, order=self.order, check=False)
        plane = plane_coefficients(T[:3, 2], T[:3, 3])
        return Frame(st.t, moments=moments, plane=plane, points=xy)


class RenderFrameSource:
    """RGB frames rendered at the robot's current pose (:class:`momentvs.sim.render.Renderer`).

    The frame also carries the exact plane and outline projection of the (un-jittered) pose:
    the plane for ``plane_source="estimated"`` sets and the points for PBVS's solvePnP (the
    correspondences a real detector would have to recover from the mask).
    """

    def __init__(self, robot: RobotAdapter, renderer, T_world_target=None):
        from momentvs.setup.lab import TARGET_POSE

        self.robot = robot
        self.renderer = renderer
        self.T_world_target = TARGET_POSE if T_world_target is None else T_world_target
        self._outline = renderer.target.outline_points()
        self._buf = np.empty(renderer.shape, np.uint8)

    def __call__(self) -> Frame:
        st, T, pts = _outline_in_camera(self.robot, self.T_world_target, self._outline)
        if pts is None:
            return Frame(st.t, verdict=Verdict.TARGET_LOST)
        img = self.renderer.render(T, out=self._buf, incremental=True)
        plane = plane_coefficients(T[:3, 2], T[:3, 3])
        return Frame(st.t, image=img, plane=plane, points=pts[:, :2] / pts[:, 2:3])


# ---------------------------------------------------------------------------------------------
# The log


@dataclass(eq=False)
class ServoLog:
    """Every tick of a run (SI unless the name says mm/deg); row i is tick i.

    ``T_world_cam`` is the pose at the frame, ``velocity`` the camera screw then commanded
    (zero on the stop row), ``pose_error_mm_deg`` = desired - current as the thesis plots it
    (NaN without a desired pose), ``verdict`` the frame's ("ok", "no_frame", "target_lost",
    ...). The last row is the stop.
    """

    t: np.ndarray
    T_world_cam: np.ndarray
    pose_error_mm_deg: np.ndarray
    features: np.ndarray
    feature_error: np.ndarray
    velocity: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    centroid: np.ndarray
    verdict: np.ndarray
    feature_names: tuple[str, ...]
    stop_reason: StopReason
    stop_detail: str
    wall_time_s: float
    period_s: float
    T_desired: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        """Number of control ticks (rows but the stop row)."""
        return max(len(self.t) - 1, 0)

    @property
    def positions(self) -> np.ndarray:
        """Camera positions (T, 3) [m]."""
        return self.T_world_cam[:, :3, 3]

    def to_csv(self, path) -> Path:
        """Write the log as CSV: time, pose (mm, deg), pose error, features, error, velocity,
        joints (deg), verdict."""
        from momentvs.geometry import pose_to_thesis

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        pose = pose_to_thesis(self.T_world_cam)
        dofs = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
        nq = self.q.shape[1]
        head = ["t_s", *dofs, *(f"err_{d}" for d in dofs)]
        head += [f"s_{n}" for n in self.feature_names]
        head += [f"e_{n}" for n in self.feature_names]
        head += ["vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s"]
        head += [f"q{i + 1}_deg" for i in range(nq)] + [f"qd{i + 1}_deg_s" for i in range(nq)]
        head += ["verdict"]
        num = np.hstack(
            [
                self.t[:, None],
                pose,
                self.pose_error_mm_deg,
                self.features,
                self.feature_error,
                self.velocity,
                np.degrees(self.q),
                np.degrees(self.qd),
            ]
        )
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(head)
            for row, verdict in zip(num, self.verdict, strict=True):
                w.writerow([f"{x:.9g}" for x in row] + [verdict])
        return path


# ---------------------------------------------------------------------------------------------
# The loop


FrameSource = Callable[[], Frame | None] | Iterator[Frame | None]


class ServoLoop:
    """The servo loop of the module docstring.

    Parameters
    ----------
    source : callable () -> Frame | None, or an iterator of them
        ``None`` (or a frame whose ``t`` does not advance) means no new frame this tick: the
        robot gets zero velocity, and after ``stall_timeout_s`` the loop stops (STALLED).
    feature_set : MomentFeatureSet or PBVSFeatureSet
    reference : Reference
        s*, L* of the desired view (``feature_set.reference(...)``).
    law : IBVSLaw
    robot : RobotAdapter
    pipeline : ImagePipeline, optional
        Needed when frames carry images.
    rate_hz : float
        Control rate; the period ``1 / rate_hz`` is the time each command is held.
    realtime : bool
        Pace ticks on the wall clock (hardware); the simulator runs as fast as it can.
    stall_timeout_s : float
        Longest time without a new frame.
    max_invalid_frames : int
        Consecutive invalid frames tolerated (zero velocity meanwhile) before TARGET_LOST.
    T_desired : (4, 4), optional
        Desired camera pose ``world <- camera``, for the logged pose error.
    object_points : (V, 3), optional
        The outline in the target frame, for PBVS.
    stop_on_converged : (tol_mm, tol_deg, hold_s), optional
        Stop (CONVERGED) once the pose error has stayed within tolerance for ``hold_s``.
    plane_estimator : callable (Moments) -> (A, B, C), optional
        For ``plane_source="estimated"`` sets: the plane of each view from its moments (e.g.
        :class:`~momentvs.servo.feature_sets.DNNPlaneEstimator`); without it the frame's
        own ``plane`` (the simulator's truth) is used.
    """

    def __init__(
        self,
        source: FrameSource,
        feature_set,
        reference: Reference,
        law: IBVSLaw,
        robot: RobotAdapter,
        pipeline=None,
        *,
        rate_hz: float = 30.0,
        realtime: bool = False,
        stall_timeout_s: float = 0.5,
        max_invalid_frames: int = 0,
        T_desired=None,
        object_points=None,
        stop_on_converged: tuple[float, float, float] | None = None,
        plane_estimator: Callable | None = None,
    ):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise InputError(f"rate must be a positive number of Hz, got {rate_hz}")
        if not stall_timeout_s > 0 or max_invalid_frames < 0:
            raise InputError("need stall_timeout_s > 0 and max_invalid_frames >= 0")
        if isinstance(feature_set, PBVSFeatureSet) and object_points is None:
            raise InputError("a PBVS loop needs the target's object_points")
        if not isinstance(feature_set, MomentFeatureSet | PBVSFeatureSet):
            raise InputError(f"unsupported feature set {type(feature_set).__name__}")
        self.source = source
        self.feature_set = feature_set
        self.reference = reference
        self.law = law
        self.robot = robot
        self.pipeline = pipeline
        self.period = 1.0 / float(rate_hz)
        self.realtime = bool(realtime)
        self.stall_timeout_s = float(stall_timeout_s)
        self.max_invalid = int(max_invalid_frames)
        self.T_desired = None if T_desired is None else np.asarray(T_desired, dtype=float)
        self.object_points = object_points
        self.stop_on_converged = stop_on_converged
        self.plane_estimator = plane_estimator
        self._pose_guess = None

    # -- one observation ------------------------------------------------------------------------

    def _next_frame(self) -> Frame | None:
        if callable(self.source):
            return self.source()
        return next(self.source)

    def _observe(self, frame: Frame):
        """(verdict, moments, s, L, detail) of a frame; s, L are None when not valid."""
        if frame.verdict is not None and frame.verdict is not Verdict.OK:
            return frame.verdict, None, None, None, f"frame verdict {frame.verdict.value}"
        moments = frame.moments
        if frame.image is not None:
            if self.pipeline is None:
                raise InputError("frames carry images but the loop has no image pipeline")
            res = self.pipeline.process(frame.image)
            if not res.valid:
                return res.reason, None, None, None, f"image pipeline: {res.reason.value}"
            moments = res.moments
        fs, ref = self.feature_set, self.reference
        try:
            if isinstance(fs, PBVSFeatureSet):
                if frame.points is None:
                    raise InputError("PBVS needs the outline's image points in the frame")
                T = fs.estimate_pose(frame.points, self.object_points, self._pose_guess)
                self._pose_guess = T
                s, L = fs.from_pose(T, ref)
            else:
                if moments is None:
                    raise InputError("the frame has neither an image nor moments")
                plane = frame.plane
                if self.plane_estimator is not None and fs.plane_source == "estimated":
                    plane = self.plane_estimator(moments)
                s, L = fs.measure(moments, ref, plane)
        except InputError as exc:
            return None, moments, None, None, str(exc)
        return Verdict.OK, moments, s, L, ""

    # -- the run --------------------------------------------------------------------------------

    def run(self, duration_s: float, progress: Callable[[float], None] | None = None) -> ServoLog:
        """Servo for ``duration_s`` seconds of loop time (or until a stop); the log."""
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise InputError(f"duration must be a positive number of seconds, got {duration_s}")
        dt = self.period
        n_ticks = int(math.floor(duration_s / dt + 1e-9))
        k_feat = len(self.feature_set.features)
        st = self.robot.state()
        nq = 0 if st.q is None else len(st.q)
        N = n_ticks + 1
        t_log = np.full(N, np.nan)
        T_log = np.zeros((N, 4, 4))
        s_log = np.full((N, k_feat), np.nan)
        e_log = np.full((N, k_feat), np.nan)
        v_log = np.zeros((N, 6))
        q_log = np.full((N, nq), np.nan)
        qd_log = np.full((N, nq), np.nan)
        c_log = np.full((N, 2), np.nan)
        verdicts: list[str] = []
        angles = self.feature_set.angles
        reason, detail = StopReason.DURATION, f"ran {n_ticks * dt:.3f} s"
        stop_verdict = "stop"
        last_t = -math.inf
        since_frame = 0.0
        invalid = 0
        held = 0.0
        wall0 = time.perf_counter()
        next_tick = wall0
        zero = np.zeros(6)
        m = 0  # completed tick rows
        for i in range(n_ticks):
            if self.realtime:
                delay = next_tick - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                next_tick += dt
            t_log[i] = st.t
            T_log[i] = st.T_world_cam
            if nq:
                q_log[i], qd_log[i] = st.q, st.qd
            try:
                frame = self._next_frame()
            except StopIteration:
                reason, detail = StopReason.SOURCE_ENDED, "the frame source has no more frames"
                break
            if frame is None or not frame.t > last_t:
                since_frame += dt
                if since_frame >= self.stall_timeout_s - 1e-9:
                    reason = StopReason.STALLED
                    detail = (
                        f"no new frame for {since_frame:.3f} s (timeout {self.stall_timeout_s:g} s)"
                    )
                    break
                verdicts.append("no_frame")
                st = self.robot.step(zero, dt)
                m = i + 1
                continue
            last_t, since_frame = frame.t, 0.0
            verdict, moments, s, L, why = self._observe(frame)
            if moments is not None:
                c_log[i] = moments.xg, moments.yg
            if verdict is None:  # the features could not be formed
                reason, detail = StopReason.NON_FINITE, f"features: {why}"
                break
            if verdict is not Verdict.OK:
                invalid += 1
                if invalid > self.max_invalid:
                    reason, detail, stop_verdict = StopReason.TARGET_LOST, why, verdict.value
                    break
                verdicts.append(verdict.value)
                st = self.robot.step(zero, dt)
                m = i + 1
                continue
            invalid = 0
            s_log[i] = s
            if not (np.all(np.isfinite(s)) and np.all(np.isfinite(L))):
                reason, detail = StopReason.NON_FINITE, "feature or interaction matrix not finite"
                break
            e = feature_error(s, self.reference.s, angles)
            e_log[i] = e
            try:
                v = self.law.velocity(e, L, self.reference.L)
            except InputError as exc:
                reason, detail = StopReason.NON_FINITE, f"control law: {exc}"
                break
            if not np.all(np.isfinite(v)):
                reason, detail = StopReason.NON_FINITE, "velocity not finite"
                break
            verdicts.append("ok")
            v_log[i] = v
            st = self.robot.step(v, dt)
            m = i + 1
            if st.fault is not None:
                v_log[i] = 0.0  # refused by the robot: nothing was sent
                reason, detail = st.fault, st.detail
                break
            if self.stop_on_converged is not None and self.T_desired is not None:
                tol_mm, tol_deg, hold_s = self.stop_on_converged
                err = pose_error_mm_deg(st.T_world_cam, self.T_desired)[0]
                ok = np.all(np.abs(err[:3]) <= tol_mm) and np.all(np.abs(err[3:]) <= tol_deg)
                held = held + dt if ok else 0.0
                if ok and held >= hold_s - 1e-9:
                    reason, detail = StopReason.CONVERGED, f"within tolerance for {held:.3f} s"
                    break
            if progress is not None:
                progress(st.t)
        # the stop row: the state after stopping, zero velocity, why it stopped
        if reason is not StopReason.DURATION and stop_verdict == "stop":
            stop_verdict = reason.value
        st = self.robot.stop()
        t_log[m], T_log[m], v_log[m] = st.t, st.T_world_cam, 0.0
        s_log[m], e_log[m] = np.nan, np.nan
        if nq:
            q_log[m], qd_log[m] = st.q, st.qd
        verdicts = verdicts[:m] + [stop_verdict]
        n = m + 1
        wall = time.perf_counter() - wall0
        T_log = T_log[:n]
        if self.T_desired is not None:
            pe = pose_error_mm_deg(T_log, self.T_desired)
        else:
            pe = np.full((n, 6), np.nan)
        names = tuple(self.feature_set.features)
        return ServoLog(
            t_log[:n], T_log, pe, s_log[:n], e_log[:n], v_log[:n], q_log[:n], qd_log[:n],
            c_log[:n], np.array(verdicts, dtype=object), names, reason, detail, wall, dt,
            self.T_desired,
        )  # fmt: skip
