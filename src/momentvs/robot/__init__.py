"""Robot kinematics (eqs. 2.1-2.3), IK, velocity conversion (eq. 3.2) and simulated arms."""

from momentvs.robot.dh import DHRobot, dh_transform
from momentvs.robot.free_camera import FreeCamera
from momentvs.robot.ik import (
    IKResult,
    UnreachableError,
    ik,
    ik_dls,
    pose_error,
    pose_error_of,
    solve_ik,
)
from momentvs.robot.models import (
    CAMERA_MOUNT,
    TARGET_XYZ,
    camera_mount,
    vp6242,
    vp6242_table_3_1,
    world_base,
)
from momentvs.robot.sim_arm import ArmState, SimArm
from momentvs.robot.velocity import camera_to_joint_velocity, damped_inverse, scale_to_limits

__all__ = [
    "CAMERA_MOUNT",
    "TARGET_XYZ",
    "ArmState",
    "DHRobot",
    "FreeCamera",
    "IKResult",
    "SimArm",
    "UnreachableError",
    "camera_mount",
    "camera_to_joint_velocity",
    "damped_inverse",
    "dh_transform",
    "ik",
    "ik_dls",
    "pose_error",
    "pose_error_of",
    "scale_to_limits",
    "solve_ik",
    "vp6242",
    "vp6242_table_3_1",
    "world_base",
]
