"""Optional RoboDK adapter: drive a RoboDK station's robot and camera (thesis 3.4, 5.6).

The thesis simulated the Denso and a D415-like camera in RoboDK. For users with RoboDK and its
Python API (``pip install robodk``), :class:`RoboDKRobot` is a
:class:`~momentvs.servo.loop.RobotAdapter` that integrates eq. 3.2's joint rates over each
period and moves the station's robot there (``setJoints``, degrees at this edge), and
:class:`RoboDKCamera` is a frame source taking snapshots of a simulated 2D camera attached to
the robot's tool (``Cam2D_Add`` / ``Cam2D_Snapshot``). The station's robot must use the joint
convention of :func:`~momentvs.robot.vp6242` (Denso's own); poses are computed with that
model. Without the package or a running RoboDK, a clear :class:`~momentvs.errors.InputError`.
"""

from __future__ import annotations

import math

import numpy as np

from momentvs.errors import InputError
from momentvs.io.udp import SimClock
from momentvs.servo.loop import Frame, RobotState, StopReason

__all__ = ["RoboDKCamera", "RoboDKRobot", "connect_robodk"]


def connect_robodk():
    """``(robolink module, Robolink())``, or InputError when RoboDK is not available."""
    try:
        from robodk import robolink
    except ImportError:
        raise InputError(
            "the RoboDK adapter needs RoboDK's Python API, which is not installed "
            "(pip install robodk, and a RoboDK installation)"
        ) from None
    try:
        rdk = robolink.Robolink()
    except Exception as exc:  # the API raises plain Exceptions when RoboDK is not running
        raise InputError(f"cannot connect to RoboDK (is it running?): {exc}") from None
    return robolink, rdk


class RoboDKRobot:
    """A RoboDK station's robot, joint-position driven (see the module docstring).

    Parameters
    ----------
    name : str, optional
        The robot item's name (default: the station's first robot).
    model : DHRobot, optional
        Kinematics for eq. 3.2 (default :func:`~momentvs.robot.vp6242`).
    """

    def __init__(self, name: str | None = None, model=None, *, rdk=None, robolink=None):
        from momentvs.robot import vp6242

        if rdk is None:
            robolink, rdk = connect_robodk()
        self.rdk = rdk
        kind = robolink.ITEM_TYPE_ROBOT
        self.item = rdk.Item(name or "", kind)
        if not self.item.Valid():
            raise InputError(f"no robot {name!r} in the RoboDK station" if name
                             else "no robot in the RoboDK station")  # fmt: skip
        self.model = model if model is not None else vp6242()
        self.t = 0.0
        self.q = self._read()

    def _read(self) -> np.ndarray:
        q = np.radians(np.asarray(self.item.Joints().list(), dtype=float)[: self.model.n])
        if q.shape != (self.model.n,):
            raise InputError(f"the RoboDK robot has {q.size} joints, the model {self.model.n}")
        return q

    def state(self, fault=None, detail: str = "") -> RobotState:
        return RobotState(self.t, self.model.fkine(self.q), self.q.copy(),
                          np.zeros(self.model.n), fault, detail)  # fmt: skip

    def step(self, v_cam, dt: float) -> RobotState:
        from momentvs.robot import camera_to_joint_velocity

        try:
            qd = camera_to_joint_velocity(self.model, self.q, v_cam)
        except InputError as exc:
            return self.state(StopReason.NON_FINITE, str(exc))
        q_next = self.q + qd * dt
        if not np.all(self.model.within_limits(q_next)):
            return self.state(StopReason.JOINT_LIMIT, "the step would pass a joint limit")
        self.item.setJoints(np.degrees(q_next).tolist())
        self.q = self._read()
        self.t += dt
        return RobotState(self.t, self.model.fkine(self.q), self.q.copy(), qd)

    def stop(self) -> RobotState:
        return self.state()  # position-driven: the robot holds where it is


class RoboDKCamera:
    """Snapshots of a RoboDK 2D camera on the robot's tool, as RGB frames.

    ``params`` is RoboDK's camera string; the default mimics the D415 at 640x480
    (facts.md: fx = 612.4, FOV about 42.5 deg vertically).
    """

    def __init__(self, robot: RoboDKRobot, intrinsics, clock=None, params: str | None = None):
        self.rdk, self.intrinsics = robot.rdk, intrinsics
        K = intrinsics
        fov = math.degrees(2 * math.atan(K.height / (2 * K.fy)))
        params = params or f"FOCAL_LENGTH=3.0 FOV={fov:.2f} SNAPSHOT={K.width}x{K.height} NEAR=10"
        self.cam = self.rdk.Cam2D_Add(robot.item.getLink(), params)
        self.clock = clock if clock is not None else SimClock(1.0)

    def __call__(self) -> Frame | None:
        import cv2

        data = self.rdk.Cam2D_Snapshot("", self.cam)
        if not data:
            return None
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            return None
        return Frame(self.clock(), image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))

    def close(self) -> None:
        try:
            self.rdk.Cam2D_Close(self.cam)
        except Exception:  # RoboDK gone already
            pass
