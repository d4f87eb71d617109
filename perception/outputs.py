"""The perception results as project files: the scene spec and the demonstration.

Frames: the world frame is the table frame (``perception.table``). The demo header's
``camera_pose`` is the rectified left camera with OpenCV axes (x right, y down, z forward),
the frame the hand and object tracks were measured in. The scene's stereo camera follows
MuJoCo's convention (looking along -z, +y up) and is placed at the pair's centre, half a
baseline to the right of the left camera; its vertical field of view comes from the
rectified focal length, so a rendered view matches the real one up to the principal point.
An RGB-D recording's camera is its colour camera: the demo's ``camera_pose``, and a ``mono``
scene camera there (``mono_camera``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.demo_import import estimate_wrist_pose
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import scene_from_dict
from demobridge_env.scene.spec import CameraSpec, ObjectSpec, RobotSpec, SceneSpec, TableSpec
from demobridge_env.scene.writer import scene_to_dict
from perception.cache import write_atomic
from perception.calibration import RectifiedGeometry

_CV_TO_MUJOCO = Pose(quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]))  # 180 degrees about x


@dataclass(frozen=True)
class SceneParts:
    name: str
    table_size_xy_m: tuple[float, float]
    objects: tuple[ObjectSpec, ...]
    robot_base: Pose | None
    table_center_xy_m: tuple[float, float] = (0.0, 0.0)


TABLE_MARGIN_M = 0.15


def table_extent(
    size_xy_m: tuple[float, float], positions: NDArray[np.float64]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """(size, centre) of a table of at least ``size_xy_m`` about the origin that also holds
    every object position ``(N, 3)`` with ``TABLE_MARGIN_M`` to spare: an object seen near the
    camera would otherwise stand past the table's edge in the scene and fall."""
    half = np.asarray(size_xy_m, np.float64) / 2
    lo, hi = -half, half.copy()
    xy = positions[np.isfinite(positions).all(axis=1), :2]
    if len(xy):
        lo = np.minimum(lo, xy.min(axis=0) - TABLE_MARGIN_M)
        hi = np.maximum(hi, xy.max(axis=0) + TABLE_MARGIN_M)
    size, centre = hi - lo, (hi + lo) / 2
    return (float(size[0]), float(size[1])), (float(centre[0]), float(centre[1]))


def stereo_camera(T_world_cam: Pose, geometry: RectifiedGeometry) -> CameraSpec:
    half = Pose(np.array([geometry.baseline_m / 2, 0.0, 0.0]))
    w, h = geometry.size
    fovy = math.degrees(2.0 * math.atan(h / (2.0 * geometry.focal_px)))
    return CameraSpec(
        name="stereo",
        T_world_camera=T_world_cam @ half @ _CV_TO_MUJOCO,
        fovy_deg=fovy,
        width=w,
        height=h,
        kind="stereo",
        baseline_m=geometry.baseline_m,
    )


def mono_camera(
    T_world_cam: Pose, K: NDArray[np.float64], size: tuple[int, int], name: str = "rgbd"
) -> CameraSpec:
    """The RGB-D camera (its colour view) as a scene camera: MuJoCo axes, fovy from fy."""
    w, h = size
    fovy = math.degrees(2.0 * math.atan(h / (2.0 * float(K[1, 1]))))
    return CameraSpec(
        name=name, T_world_camera=T_world_cam @ _CV_TO_MUJOCO, fovy_deg=fovy, width=w, height=h
    )


def write_scene(parts: SceneParts, camera: CameraSpec, path: Path) -> SceneSpec:
    """Write the scene YAML (atomically) and return it as loaded back, checked."""
    robot = RobotSpec(parts.robot_base) if parts.robot_base is not None else RobotSpec()
    spec = SceneSpec(
        name=parts.name,
        table=TableSpec(
            size_xy_m=parts.table_size_xy_m, height_m=0.0, center_xy_m=parts.table_center_xy_m
        ),
        robot=robot,
        objects=parts.objects,
        cameras=(camera,),
    )
    data = scene_to_dict(spec, base_dir=path.parent)
    if parts.robot_base is None:
        del data["robot"]  # unplaced: `retarget --place-robot auto` chooses the base
    scene = scene_from_dict(data, str(path), path.parent)
    write_atomic(path, yaml.safe_dump(data, sort_keys=False).encode())
    return scene


def build_demo(
    fps: float,
    keypoints_cam: NDArray[np.float64],
    hand_valid: NDArray[np.bool_],
    object_T_world: dict[str, NDArray[np.float64]],
    object_valid: dict[str, NDArray[np.bool_]],
    T_world_cam: Pose,
    source: str,
) -> Demo:
    """A world-frame demo from camera-frame hand joints and world-frame object poses."""
    n = len(keypoints_cam)
    kp = T_world_cam.transform_points(np.nan_to_num(keypoints_cam).reshape(-1, 3)).reshape(n, 21, 3)
    wrist, ok = estimate_wrist_pose(kp)
    poses = {
        name: np.stack([Pose.from_matrix(T).as_array() for T in Ts])
        for name, Ts in object_T_world.items()
    }
    return Demo(
        t=np.arange(n) / fps,
        hand_keypoints=kp,
        wrist_pose=wrist,
        object_poses=poses,
        hand_valid=hand_valid & ok,
        object_valid=dict(object_valid),
        T_world_camera=T_world_cam,
        source=source,
        fps=fps,
    )
