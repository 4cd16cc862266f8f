"""Robot kinematics (eqs. 2.1-2.3), IK, velocity conversion (eq. 3.2) and simulated arms."""

from .dh import DHRobot, dh_transform
from .free_camera import FreeCamera
from .ik import IKResult, UnreachableError, ik, ik_dls, pose_error, pose_error_of, solve_ik
from .models import CAMERA_MOUNT, TARGET_XYZ, camera_mount, vp6242, vp6242_table_3_1, world_base
from .sim_arm import ArmState, SimArm
from .velocity import camera_to_joint_velocity, damped_inverse, scale_to_limits
from .workspace import sample_workspace_poses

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
    "sample_workspace_poses",
    "scale_to_limits",
    "solve_ik",
    "vp6242",
    "vp6242_table_3_1",
    "world_base",
]
