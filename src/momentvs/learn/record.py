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

A UDP robot plugs in by implementing these three methods (frames from its camera, the pose
from its joint readings and forward kinematics); nothing else in this module knows about it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..camera import plane_coefficients
from ..errors import InputError
from ..geometry import invert, pose_to_thesis
from ..robot.ik import solve_ik
from ..robot.models import vp6242
from ..robot.sim_arm import SimArm
from ..sim.render import DEFAULT_TARGET_POSE, Renderer
from ..vision import ImagePipeline, PipelineConfig, Verdict
from .dataset import FORMAT, ORDER, REASONS, SCHEMA_VERSION, Dataset
from .sampler import PoseSampler

__all__ = [
    "RecordSummary",
    "RecordingRobot",
    "RobotSample",
    "SimRecordingRobot",
    "record",
    "simulated_recorder",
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
        self.target_pose = DEFAULT_TARGET_POSE if target_pose is None else target_pose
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
            from ..robot.ik import UnreachableError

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
