"""The servo loop (servo/loop.py): convergence through the loop, safe stops, the log."""

import numpy as np
import pytest

from momentvs.geometry import adjoint, invert, pose_from_thesis, se3_exp
from momentvs.moments import Moments
from momentvs.robot import solve_ik, vp6242
from momentvs.servo.adapters import (
    ExactFrameSource,
    FreeCameraAdapter,
    RenderFrameSource,
    SimDensoAdapter,
    transform_screw,
)
from momentvs.servo.feature_sets import get_feature_set
from momentvs.servo.interface import View
from momentvs.servo.law import IBVSLaw
from momentvs.servo.loop import Frame, RobotState, ServoLoop, StopReason
from momentvs.servo.metrics import converged
from momentvs.setup.lab import desired_pose
from momentvs.sim.render import Renderer
from momentvs.sim.targets import load_target
from momentvs.sim.truth import camera_from_target, exact_moments
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

TARGET = load_target("pin")
T_DESIRED = desired_pose()
DESIRED_MM_DEG = np.array([307.5, 0.0, 300.0, 180.0, 0.0, 0.0])
OFFSET = np.array([20.0, -20.0, 20.0, 5.0, -5.0, 5.0])


def _reference(fs):
    T = camera_from_target(T_DESIRED)
    view = exact_moments(T, TARGET)
    return fs.reference(View(view.moments, view.plane, T_cam_target=T))


def _loop(name, robot, source=None, rate=15.0, pipeline=None, gains=None, **kw):
    fs = get_feature_set(name, object_points=TARGET.outline_points())
    ref = _reference(fs)
    gains = fs.gains if gains is None else gains
    law = IBVSLaw(gains, fs.interaction, angles=fs.angles, max_linear=0.1, max_angular=0.5)
    source = ExactFrameSource(robot, TARGET) if source is None else source
    return ServoLoop(source, fs, ref, law, robot, pipeline, rate_hz=rate, T_desired=T_DESIRED, **kw)


def _start(offset=OFFSET):
    return pose_from_thesis(*(DESIRED_MM_DEG + offset))


# measured through the loop at 15 Hz, free camera, exact moments: time to 1 mm / 0.1 deg
# liu 58 s (the thesis lab's slow rates), tahri/chaumette/pbvs ~ 16 s (the control-law tests
# count 30 Hz steps)
@pytest.mark.parametrize("name, duration", [("liu", 75), ("tahri", 22), ("chaumette", 22),
                                            ("pbvs", 22)])  # fmt: skip
def test_loop_converges_from_small_offset(name, duration):
    log = _loop(name, FreeCameraAdapter(_start())).run(duration)
    assert log.stop_reason is StopReason.DURATION
    assert converged(log.pose_error_mm_deg[-1], tol_mm=1.0, tol_deg=0.1), log.pose_error_mm_deg[-1]
    n = log.iterations
    assert n == round(duration * 15) and len(log.t) == n + 1
    assert np.allclose(np.diff(log.t), 1 / 15)
    assert np.all(log.verdict[:-1] == "ok") and log.verdict[-1] == "stop"
    assert np.all(log.velocity[-1] == 0)


def test_loop_drives_the_simulated_denso():
    T0 = _start()
    robot = vp6242()
    log = _loop("tahri", SimDensoAdapter(robot, solve_ik(robot, T0).q)).run(22)
    assert log.stop_reason is StopReason.DURATION
    assert converged(log.pose_error_mm_deg[-1], tol_mm=1.0, tol_deg=0.2)
    assert np.all(np.isfinite(log.q)) and log.q.shape == (len(log.t), 6)
    # the logged camera pose is the arm's forward kinematics
    assert np.allclose(robot.fkine(log.q[-1]), log.T_world_cam[-1], atol=1e-9)


def test_loop_on_rendered_frames():
    T0 = _start(OFFSET / 2)
    cam = FreeCameraAdapter(T0)
    renderer = Renderer(TARGET, "d415-640x480", "clean", seed=0)
    pipe = ImagePipeline(PipelineConfig.for_target(TARGET), "d415-640x480")
    # liu's features through the pipeline, at faster gains than its slow defaults (12 s)
    loop = _loop(
        "liu",
        cam,
        RenderFrameSource(cam, renderer),
        pipeline=pipe,
        gains=(0.9, 0.9, 1.0, 1.0, 1.0, 0.3),
    )
    # the reference from a rendered desired view, measured like the run's frames
    ref_view = pipe.process(renderer.render(camera_from_target(T_DESIRED)))
    plane = exact_moments(camera_from_target(T_DESIRED), TARGET).plane
    loop.reference = loop.feature_set.reference(View(ref_view.moments, plane))
    pipe.reset()
    log = loop.run(12)
    e0, e1 = np.abs(log.pose_error_mm_deg[0]), np.abs(log.pose_error_mm_deg[-1])
    assert log.stop_reason is StopReason.DURATION
    # measured: (0.8, 1.2, 0.0 mm, 0.2, 0.1, 0.0 deg) left, the pixel moments' bias
    assert np.all(e1[:3] < 3.0) and np.all(e1[3:] < 1.0) and np.all(e1 < e0)
    assert np.all(np.isfinite(log.centroid[:-1]))  # the stop row measures nothing


class _Kicked(FreeCameraAdapter):
    """A free camera shoved 0.4 m sideways at t_kick (the target leaves the view)."""

    def __init__(self, T, t_kick):
        super().__init__(T)
        self.t_kick = t_kick
        self.kicked = False

    def step(self, v_cam, dt):
        super().step(v_cam, dt)
        if not self.kicked and self.t >= self.t_kick - 1e-9:
            self.kicked = True
            self.camera.T = self.camera.T @ se3_exp(np.array([0.4, 0, 0, 0, 0, 0]))
        return self.state()


def test_safe_stop_when_target_leaves_view_exact_path():
    cam = _Kicked(_start(), 1.0)
    log = _loop("liu", cam).run(10)
    assert log.stop_reason is StopReason.TARGET_LOST
    assert log.verdict[-1] in ("at_border", "target_lost")
    assert abs(log.t[-1] - 1.0) < 0.1 and np.all(log.velocity[-1] == 0)


def test_safe_stop_when_target_leaves_view_pipeline():
    cam = FreeCameraAdapter(_start())
    blank = np.full((480, 640, 3), 70, np.uint8)  # the table only
    exact = ExactFrameSource(cam, TARGET)
    renderer = Renderer(TARGET, "d415-640x480", "clean", seed=0)
    rendered = RenderFrameSource(cam, renderer)

    def source():
        f = exact() if cam.t < 0.5 else rendered()
        return f if cam.t < 1.0 else Frame(cam.t, image=blank)

    pipe = ImagePipeline(PipelineConfig.for_target(TARGET), "d415-640x480")
    log = _loop("chaumette", cam, source, pipeline=pipe).run(5)
    assert log.stop_reason is StopReason.TARGET_LOST and log.verdict[-1] == "target_lost"
    assert "pipeline" in log.stop_detail and abs(log.t[-1] - 1.0) < 0.1
    # tolerating a few invalid frames: zero velocity meanwhile, then the stop
    blanks = (Frame(k / 15, image=blank) for k in range(100))
    log = _loop("chaumette", FreeCameraAdapter(_start()), blanks, pipeline=pipe,
                max_invalid_frames=3).run(5)  # fmt: skip
    assert log.stop_reason is StopReason.TARGET_LOST and log.iterations == 3
    assert np.all(log.velocity == 0)


def test_safe_stop_on_nan_feature():
    cam = FreeCameraAdapter(_start())
    exact = ExactFrameSource(cam, TARGET)

    def source():
        f = exact()
        if cam.t >= 1.0:
            m = f.moments
            return Frame(f.t, moments=Moments(m.m * np.nan, m.mu * np.nan, m.order))
        return f

    log = _loop("liu", cam, source).run(5)
    assert log.stop_reason is StopReason.NON_FINITE, log.stop_detail
    assert abs(log.t[-1] - 1.0) < 0.1 and np.all(log.velocity[-1] == 0)
    assert np.all(np.isfinite(log.velocity))


def test_stalled_source_stops():
    cam = FreeCameraAdapter(_start())
    exact = ExactFrameSource(cam, TARGET)
    frozen = []

    def source():  # the camera freezes at 1 s: the same frame (same time stamp) again
        if cam.t < 1.0 or not frozen:
            f = exact()
            if cam.t >= 1.0:
                frozen.append(f)
            return f
        return frozen[0]

    log = _loop("tahri", cam, source, stall_timeout_s=0.4).run(10)
    assert log.stop_reason is StopReason.STALLED
    assert 1.3 < log.t[-1] < 1.5 and "no new frame" in log.stop_detail
    assert np.all(log.velocity[log.verdict == "no_frame"] == 0)
    # a source that returns None stalls too; an iterator that ends is SOURCE_ENDED
    log = _loop("tahri", FreeCameraAdapter(_start()), lambda: None, stall_timeout_s=0.2).run(2)
    assert log.stop_reason is StopReason.STALLED and log.iterations == 2
    cam = FreeCameraAdapter(_start())
    src = ExactFrameSource(cam, TARGET)
    log = _loop("tahri", cam, (src() for _ in range(5))).run(2)
    assert log.stop_reason is StopReason.SOURCE_ENDED and log.iterations == 5


def test_joint_limit_stops():
    robot = vp6242()
    T0 = _start()
    q0 = solve_ik(robot, T0).q
    tight = robot.__class__(
        robot.d, robot.a, robot.alpha, robot.offset, np.c_[q0 - 0.02, q0 + 0.02], robot.qd_max,
        robot.base, robot.tool, "tight", q0,
    )  # fmt: skip
    adapter = SimDensoAdapter(tight, q0, limit_margin=0.005)
    log = _loop("pbvs", adapter).run(10)
    assert log.stop_reason is StopReason.JOINT_LIMIT and "limit" in log.stop_detail
    assert np.all(tight.within_limits(log.q)) and np.all(log.velocity[-1] == 0)


def test_realtime_pacing_and_log_csv(tmp_path):
    import time

    cam = FreeCameraAdapter(_start())
    t0 = time.perf_counter()
    log = _loop("tahri", cam, rate=50.0, realtime=True).run(0.3)
    assert time.perf_counter() - t0 >= 0.28 and log.iterations == 15
    path = log.to_csv(tmp_path / "log.csv")
    lines = path.read_text().splitlines()
    assert len(lines) == len(log.t) + 1 and lines[0].startswith("t_s,x_mm")
    assert lines[-1].endswith("stop")


def test_transform_screw_and_protocol():
    from momentvs.servo.loop import RobotAdapter

    T = pose_from_thesis(10, 20, 30, 10, 20, 30)
    v = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    assert np.allclose(transform_screw(v, T), adjoint(T) @ v)
    assert np.allclose(transform_screw(transform_screw(v, T), invert(T)), v)
    assert isinstance(FreeCameraAdapter(np.eye(4)), RobotAdapter)
    assert isinstance(RobotState(0.0, np.eye(4)).T_world_cam, np.ndarray)


def test_a_pose_estimator_handed_in_drives_the_loop_straight():
    """The loop takes any FeatureSet: a learned pose set on an injected estimator (here an
    oracle: the free camera's own pose) servoes like PBVS, on a straight line (eq. 2.7 with
    L = blockdiag(R, L_theta-u), s* = 0)."""
    from momentvs.servo.metrics import path_length_ratio
    from momentvs.servo.pose_sets import LearnedPoseFeatureSet

    cam = FreeCameraAdapter(_start())

    class Oracle:
        calls = 0

        def pose(self, moments):
            Oracle.calls += 1
            return cam.camera.T.copy()

    fs = LearnedPoseFeatureSet("oracle", (0.5,) * 6, Oracle())
    view = exact_moments(camera_from_target(T_DESIRED), TARGET)
    T_star = cam.camera.T.copy()
    cam.camera.T = T_DESIRED.copy()  # the reference is the estimate at the desired pose
    ref = fs.reference(View(view.moments, view.plane))
    cam.camera.T = T_star
    law = IBVSLaw(fs.gains, fs.interaction, angles=fs.angles, max_linear=0.1, max_angular=0.5)
    log = ServoLoop(ExactFrameSource(cam, TARGET), fs, ref, law, cam, rate_hz=15.0,
                    T_desired=T_DESIRED).run(22)  # fmt: skip
    assert Oracle.calls == 1 + log.iterations
    assert converged(log.pose_error_mm_deg[-1], tol_mm=1e-3, tol_deg=1e-4)
    assert path_length_ratio(log.positions, T_DESIRED[:3, 3]) < 1.0 + 1e-6
    with pytest.raises(Exception, match="not a FeatureSet"):
        ServoLoop(ExactFrameSource(cam, TARGET), object(), ref, law, cam)
