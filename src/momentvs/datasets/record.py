"""Recording (pose, moments) while a robot moves between random poses (second half of 3.4).

The thesis drove the real Denso from one random pose to the next and recorded during the
motion, keeping a frame only when one contour above 500 px is seen with its bounding box at
least 10 px from the borders (1912 goal poses gave 198,588 samples). :func:`record` does the
same against any :class:`RecordingRobot`; :class:`SimRecordingRobot` is the simulated one
(:class:`~momentvs.robot.SimArm` + :class:`~momentvs.sim.render.Renderer`).

Robot interface (what the hardware adapter has to provide)
----------------------------------------------------------
``move_to(T_world_cam)``
    Start moving the camera towards a goal pose (SI 4x4, world frame); returns at once.
    Raises :class:`~momentvs.robot.UnreachableError` (an InputError) for a pose the robot
    cannot reach; the recorder then draws another goal.
``step() -> RobotSample``
    Wait for (simulation: advance to) the next camera frame and return it with the camera
    pose measured at that frame and whether the robot is still moving.
``state() -> RobotSample``
    The latest sample without advancing (``frame`` may be None).

:class:`UDPRecordingRobot` implements them over the hardware interface of thesis 3.3: the
UDP adapter (:class:`~momentvs.io.udp_robot.UDPRobot`, joint-rate commands to the Simulink
controller or to ``momentvs robot-server``) moves the arm, a camera
(:func:`~momentvs.io.cameras.open_camera`: the D415, OpenCV, or ``sim``, the renderer at the
pose the controller reports) gives the frames, and the recorded pose is the forward kinematics
of the joint state the frame was taken at. :func:`udp_recorder` builds it for
``momentvs dataset record --robot udp://HOST:PORT``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from momentvs.camera import plane_coefficients
from momentvs.datasets.sampler import PoseSampler
from momentvs.datasets.store import FORMAT, ORDER, REASONS, SCHEMA_VERSION, Dataset
from momentvs.errors import InputError
from momentvs.geometry import invert, pose_to_thesis
from momentvs.robot.ik import solve_ik
from momentvs.robot.models import vp6242
from momentvs.robot.sim_arm import SimArm
from momentvs.setup.lab import TARGET_POSE
from momentvs.sim.render import Renderer
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig, Verdict

__all__ = [
    "RecordSummary",
    "RecordingRobot",
    "RobotSample",
    "SimRecordingRobot",
    "UDPRecordingRobot",
    "record",
    "simulated_recorder",
    "udp_recorder",
]


@dataclass(frozen=True)
class RobotSample:
    """One frame of a moving robot: time [s], measured camera pose, RGB frame, still moving."""

    t: float
    T_world_cam: np.ndarray
    frame: np.ndarray | None
    moving: bool


@runtime_checkable
class RecordingRobot(Protocol):
    """The minimal robot the recorder drives (module docstring)."""

    def move_to(self, T_world_cam: np.ndarray) -> None: ...

    def step(self) -> RobotSample: ...

    def state(self) -> RobotSample: ...


class SimRecordingRobot:
    """Simulated arm + camera: joint-space motion to IK goals, frames rendered at each step.

    Parameters
    ----------
    renderer : Renderer
    robot : DHRobot, optional
        Default :func:`~momentvs.robot.vp6242`.
    rate_hz : float
        Camera frame rate (one :meth:`step` per frame).
    gain : float
        Joint-space proportional gain [1/s]: ``qd = gain (q_goal - q)``, scaled into the joint
        speed limits by :class:`SimArm`.
    tol_rad : float
        The motion has arrived when every joint is within ``tol_rad`` of the goal.
    noise_std : float
        Noise of the measured joint angles [rad] (the recorded pose is the measured one).
    target_pose : (4, 4)
    seed : int
    """

    def __init__(self, renderer: Renderer, robot=None, *, rate_hz: float = 30.0,
                 gain: float = 3.0, tol_rad: float = 1e-3, noise_std: float = 0.0,
                 target_pose=None, seed: int = 0):  # fmt: skip
        self.robot = vp6242() if robot is None else robot
        self.renderer = renderer
        self.dt = 1.0 / float(rate_hz)
        self.gain, self.tol = float(gain), float(tol_rad)
        self.target_pose = TARGET_POSE if target_pose is None else target_pose
        self.arm = SimArm(self.robot, self.robot.q_home, noise_std=noise_std, seed=seed)
        self.q_goal = self.arm.q.copy()
        self._last = self._sample(None)

    def _sample(self, frame) -> RobotSample:
        st = self.arm.state()
        moving = bool(np.max(np.abs(self.q_goal - st.q_true)) > self.tol)
        T_meas = self.robot.fkine(st.q)
        return RobotSample(st.t, T_meas, frame, moving)

    def move_to(self, T_world_cam) -> None:
        res = solve_ik(self.robot, T_world_cam, self.arm.q)
        if not res.reachable:
            from momentvs.robot.ik import UnreachableError

            raise UnreachableError(T_world_cam, res.error_m, res.error_rad, self.robot.name)
        self.q_goal = res.q

    def step(self) -> RobotSample:
        self.arm.step(self.gain * (self.q_goal - self.arm.q), self.dt)
        T_true = self.robot.fkine(self.arm.q)
        frame = self.renderer.render(camera_pose=T_true, target_pose=self.target_pose)
        self._last = self._sample(frame)
        return self._last

    def state(self) -> RobotSample:
        return self._last


class _Snapshot:
    """A robot view whose ``state()`` is a fixed joint state: the sim camera renders exactly
    the pose that is recorded with its frame."""

    def __init__(self):
        self.st = None

    def state(self):
        return self.st


class UDPRecordingRobot:
    """The recorder's robot over UDP (module docstring): joint-space moves to IK goals.

    Parameters
    ----------
    udp : UDPRobot
        Connected (or connectable) adapter in ``joint`` command mode; its clock paces frames.
    camera : str or callable
        A frame source spec for :func:`~momentvs.io.cameras.open_camera` (``sim`` renders at
        the reported pose) or a source built on the robot view (a callable of it).
    rate_hz : float
        Frames (and commands) per second on the adapter's clock.
    gain : float
        Joint-space P gain [1/s]: ``qd = gain (q_goal - q)`` scaled into ``qd_max_deg``.
    tol_rad : float
        Arrived when every joint is within ``tol_rad`` of the goal and has stopped.
    camera_kw : dict
        Passed to :func:`~momentvs.io.cameras.open_camera` (intrinsics, target, profile, seed).
    """

    def __init__(self, udp, camera="sim", *, rate_hz: float = 30.0, gain: float = 3.0,
                 qd_max_deg: float = 30.0, tol_rad: float = 1e-3, connect_timeout_s: float = 2.0,
                 camera_kw: dict | None = None):  # fmt: skip
        if udp.command != "joint":
            raise InputError("recording over UDP needs joint commands (--command joint)")
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise InputError(f"rate must be a positive number, got {rate_hz}")
        self.udp = udp
        self.model = udp.model
        self.period = 1.0 / float(rate_hz)
        self.gain, self.tol = float(gain), float(tol_rad)
        self.qd_max = np.full(self.model.n, np.radians(qd_max_deg))
        self.connect_timeout_s = float(connect_timeout_s)
        self._view = _Snapshot()
        st = udp.state() if udp.q is not None else udp.connect(connect_timeout_s)
        self._view.st = st
        self.q_goal = st.q.copy()
        if callable(camera):
            self.camera = camera(self._view)
        else:
            from momentvs.io.cameras import open_camera

            self.camera = open_camera(camera, robot=self._view, clock=udp.clock,
                                      **(camera_kw or {}))  # fmt: skip
        self.intrinsics = getattr(self.camera, "intrinsics", None)
        self.camera()  # the first frame may load compiled kernels: not during a motion
        self._tick = udp.clock()
        self._last = RobotSample(st.t, st.T_world_cam, None, False)

    def move_to(self, T_world_cam) -> None:
        """Aim at the joints of ``T_world_cam`` (IK nearest the current joints); at once."""
        q_now = self.udp.state().q
        res = solve_ik(self.model, T_world_cam, q_now)
        if not res.reachable:
            from momentvs.robot.ik import UnreachableError

            raise UnreachableError(T_world_cam, res.error_m, res.error_rad, self.model.name)
        self.q_goal = res.q

    def step(self) -> RobotSample:
        """Wait for the next frame time, send the joint command, take the frame (3.4)."""
        self._tick += self.period
        clock = self.udp.clock
        if hasattr(clock, "sleep_until"):
            clock.sleep_until(self._tick)
        n0 = self.udp.states
        st = self.udp.joint_step(self.q_goal, gain=self.gain, qd_max=self.qd_max)
        if st.fault is not None:
            raise InputError(f"the robot refused the motion: {st.detail}")
        # the controller answers each command (or streams): record the state that follows it
        if not self.udp.wait_state(self.udp.state_timeout_s, since=n0):
            self.udp.stop()
            raise InputError(f"no joint state from the controller within "
                             f"{self.udp.state_timeout_s:g} s of a command")  # fmt: skip
        st = self.udp.state()
        self._view.st = st
        frame = self.camera()
        moving = bool(np.max(np.abs(self.q_goal - st.q)) > self.tol
                      or np.max(np.abs(st.qd)) > self.tol)  # fmt: skip
        img = None if frame is None else frame.image
        self._last = RobotSample(st.t, st.T_world_cam, img, moving)
        return self._last

    def state(self) -> RobotSample:
        return self._last

    def close(self) -> None:
        """Zero velocity, then close the camera and the link."""
        try:
            self.udp.stop()
        finally:
            close = getattr(self.camera, "close", None)
            if close is not None:
                close()
            self.udp.close()


@dataclass
class RecordSummary:
    """Counts of a recording: goals tried, reached, unreachable, frames kept and skipped."""

    goals: int
    unreachable: int
    frames: int
    kept: int
    skipped: dict[str, int]


def record(
    robot: RecordingRobot,
    pipeline: ImagePipeline,
    sampler: PoseSampler,
    n_goals: int,
    *,
    seed: int = 0,
    max_steps: int = 300,
    target_pose=None,
    progress: Callable[[int], None] | None = None,
) -> tuple[Dataset, RecordSummary]:
    """Drive ``robot`` through ``n_goals`` random goal poses and record valid frames (3.4).

    Each goal comes from ``sampler``; the robot moves there (at most ``max_steps`` frames);
    every frame the pipeline calls valid (one contour > 500 px, 10 px margin) is kept with the
    measured pose. Unreachable goals are redrawn (counted). The ``segment`` field numbers the
    motion each sample came from.
    """
    if n_goals < 1 or max_steps < 1:
        raise InputError(f"need n_goals >= 1 and max_steps >= 1, got {n_goals}, {max_steps}")
    if not isinstance(robot, RecordingRobot):
        raise InputError("robot must provide move_to(T), step() and state()")
    Tt = sampler.target_pose if target_pose is None else np.asarray(target_pose, float)
    rng = np.random.default_rng(seed)
    poses, ms, mus, areas, segs = [], [], [], [], []
    skipped = {v.value: 0 for v in Verdict if v is not Verdict.OK}
    skipped["no_frame"] = 0
    unreachable, frames, reached = 0, 0, 0
    while reached < n_goals:
        goal, _ = sampler.sample(1, rng)
        try:
            robot.move_to(goal[0])
        except InputError:
            unreachable += 1
            if unreachable > 20 * n_goals:
                raise InputError("the sampler's poses are out of the robot's reach") from None
            continue
        for _ in range(max_steps):
            s = robot.step()
            frames += 1
            if s.frame is None:  # a camera with no new frame this time
                skipped["no_frame"] += 1
                if not s.moving:
                    break
                continue
            res = pipeline.process(s.frame)
            if res.valid:
                poses.append(s.T_world_cam)
                ms.append(res.moments.m)
                mus.append(res.moments.mu)
                areas.append(res.area_px)
                segs.append(reached)
            else:
                skipped[res.reason.value] += 1
            if not s.moving:
                break
        reached += 1
        if progress:
            progress(1)
    n = len(poses)
    T = np.array(poses).reshape(n, 4, 4)
    Tct = invert(T) @ Tt if n else np.zeros((0, 4, 4))
    K = pipeline.intrinsics
    shape = (n, ORDER + 1, ORDER + 1)
    arrays = {
        "camera_pose": T,
        "target_pose": Tt.copy(),
        "outline": sampler.target.outline.copy(),
        "intrinsics": np.array([K.fx, K.fy, K.cx, K.cy]),
        "image_size": np.array([K.width, K.height], dtype=np.int64),
        "m": np.array(ms).reshape(shape),
        "mu": np.array(mus).reshape(shape),
        "plane": plane_coefficients(Tct[:, :3, 2], Tct[:, :3, 3]) if n else np.zeros((0, 3)),
        "pose": pose_to_thesis(T) if n else np.zeros((0, 6)),
        "area_px": np.array(areas, dtype=float),
        "valid": np.ones(n, bool),
        "reason": np.zeros(n, np.uint8),
        "segment": np.array(segs, dtype=np.int32),
    }
    meta = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "source": "record",
        "seed": seed,
        "target_name": sampler.target.name,
        "reason_names": REASONS,
    }
    return Dataset(arrays, meta), RecordSummary(n_goals, unreachable, frames, n, skipped)


def simulated_recorder(target="pin", camera="d415-640x480", profile="realistic", seed=0,
                       noise_std: float = 0.0) -> tuple[SimRecordingRobot, ImagePipeline,
                                                        PoseSampler]:  # fmt: skip
    """The simulated robot, pipeline (tracking) and sampler that ``dataset record`` uses."""
    sampler = PoseSampler(target, camera)
    renderer = Renderer(sampler.target, sampler.intrinsics, profile, seed=seed)
    robot = SimRecordingRobot(renderer, noise_std=noise_std, seed=seed,
                              target_pose=sampler.target_pose)  # fmt: skip
    pipe = ImagePipeline(PipelineConfig.for_target(sampler.target), sampler.intrinsics)
    return robot, pipe, sampler


def udp_recorder(remote, target="pin", camera="d415-640x480", frames="sim",
                 profile="clean", seed=0, *, speed: float = 1.0, framed: bool = False,
                 state: str = "q,qd", local="127.0.0.1:0", rate_hz: float = 30.0,
                 connect_timeout_s: float = 2.0, state_timeout_s: float = 0.5,
                 ) -> tuple[UDPRecordingRobot, ImagePipeline, PoseSampler]:  # fmt: skip
    """The UDP robot, pipeline (tracking) and sampler of ``dataset record --robot udp://..``.

    ``frames`` is the camera spec (``sim``: the renderer with ``profile`` at the pose the
    controller reports); ``speed`` runs the adapter's clock that many times real time (it must
    match the controller's, e.g. ``robot-server --speed``); ``state_timeout_s`` (loop time)
    is the longest wait for the controller's answer to a command before the recording stops.
    """
    from momentvs.io.udp import SimClock
    from momentvs.io.udp_robot import UDPRobot

    sampler = PoseSampler(target, camera)
    udp = UDPRobot(remote, local=local, command="joint", framed=framed, state=state,
                   clock=SimClock(speed), state_timeout_s=state_timeout_s)  # fmt: skip
    try:
        robot = UDPRecordingRobot(
            udp, frames, rate_hz=rate_hz, connect_timeout_s=connect_timeout_s,
            camera_kw={"intrinsics": sampler.intrinsics, "target": sampler.target,
                       "profile": profile, "seed": seed},
        )  # fmt: skip
    except BaseException:
        udp.close()
        raise
    K = robot.intrinsics or sampler.intrinsics
    pipe = ImagePipeline(PipelineConfig.for_target(sampler.target), K)
    return robot, pipe, sampler
