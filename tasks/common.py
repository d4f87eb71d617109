"""Pieces every task shares: the table, the robot placement, cameras and pose sampling."""

from __future__ import annotations

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import CameraSpec, TableSpec
from demobridge_env.scene_view import SceneView

TABLE = TableSpec(size_xy_m=(1.2, 0.9), height_m=0.0, center_xy_m=(0.45, 0.0))


def look_at(eye: np.ndarray, target: np.ndarray) -> Pose:
    """A MuJoCo camera pose at ``eye`` looking at ``target`` (camera -z forward, +y up)."""
    forward = target - eye
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right)
    up = np.cross(right, forward)
    R = np.column_stack([right, up, -forward])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = eye
    return Pose.from_matrix(T)


def default_cameras(target: np.ndarray) -> tuple[CameraSpec, ...]:
    """A front camera facing the robot and the stereo pair the demonstration is recorded with."""
    return (
        CameraSpec(
            name="front",
            T_world_camera=look_at(np.array([1.45, 0.0, 0.85]), target + [-0.1, 0.0, 0.15]),
            fovy_deg=55.0,
            width=224,
            height=224,
        ),
        CameraSpec(
            name="stereo",
            kind="stereo",
            baseline_m=0.12,
            T_world_camera=look_at(np.array([0.55, -0.95, 0.6]), target),
            fovy_deg=55.0,
            width=320,
            height=240,
        ),
    )


def yaw_pose(x: float, y: float, z: float, yaw_rad: float) -> Pose:
    return Pose(np.array([x, y, z]), np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)]))


def jitter(rng: np.random.Generator, nominal: Pose, xy_m: float, yaw_rad: float) -> Pose:
    """Perturb a z-up pose by a uniform planar offset and yaw."""
    dx, dy = rng.uniform(-xy_m, xy_m, size=2)
    dyaw = rng.uniform(-yaw_rad, yaw_rad)
    quat = np.array([np.cos(dyaw / 2), 0.0, 0.0, np.sin(dyaw / 2)])
    return Pose(
        nominal.position + np.array([dx, dy, 0.0]), (Pose(quat_wxyz=quat) @ nominal).quat_wxyz
    )


def tilt_rad(view: SceneView, name: str) -> float:
    """Angle between an object's +z axis and the world's +z axis."""
    return float(np.arccos(np.clip(view.object_z_axis(name)[2], -1.0, 1.0)))


def at_rest(view: SceneView, name: str, lin_mps: float, ang_radps: float) -> bool:
    lin, ang = view.object_speed(name)
    return lin < lin_mps and ang < ang_radps
