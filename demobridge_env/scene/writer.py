"""SceneSpec to the scene YAML layout (``format_version: 1``) and to a file.

``save_scene`` writes atomically (a temporary file renamed into place), so a reader never sees
a half-written scene and a failed write leaves the old file as it was.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import (
    SCENE_FORMAT_VERSION,
    CameraSpec,
    ObjectSpec,
    PartSpec,
    SceneSpec,
)


def scene_to_dict(spec: SceneSpec, base_dir: str | Path | None = None) -> dict[str, Any]:
    """The YAML layout of ``spec``. Mesh paths under ``base_dir`` are written relative to it."""
    base = Path(base_dir).resolve() if base_dir is not None else None
    table = spec.table
    data: dict[str, Any] = {
        "format_version": SCENE_FORMAT_VERSION,
        "name": spec.name,
        "table": {
            "size_xy_m": _floats(table.size_xy_m),
            "height_m": float(table.height_m),
            "center_xy_m": _floats(table.center_xy_m),
            "thickness_m": float(table.thickness_m),
            "friction": float(table.friction),
        },
        "robot": {"base": _pose_dict(spec.robot.T_world_base)},
        "objects": [_object_dict(obj, base) for obj in spec.objects],
        "cameras": [_camera_dict(cam) for cam in spec.cameras],
    }
    if spec.robot.q_init is not None:
        data["robot"]["q_init"] = _floats(spec.robot.q_init)
    return data


def save_scene(spec: SceneSpec, path: str | Path) -> None:
    """Write ``spec`` as a YAML scene file that ``load_scene`` reads back to an equal spec."""
    path = Path(path)
    data = scene_to_dict(spec, base_dir=path.resolve().parent)
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would hide the scene from other users
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def _pose_dict(pose: Pose) -> dict[str, list[float]]:
    return {"position": _floats(pose.position), "quat_wxyz": _floats(pose.quat_wxyz)}


def _path_str(path: Path, base: Path | None) -> str:
    resolved = Path(path).expanduser().resolve()
    if base is not None and resolved.is_relative_to(base):
        return resolved.relative_to(base).as_posix()
    return str(resolved)


def _part_dict(part: PartSpec, base: Path | None) -> dict[str, Any]:
    data: dict[str, Any] = {"type": part.kind}
    if part.kind == "mesh":
        if part.mesh is not None:
            data["mesh"] = _path_str(part.mesh, base)
        if part.collision_mesh is not None:
            data["collision_mesh"] = _path_str(part.collision_mesh, base)
        scale = _floats(part.scale)
        data["scale"] = scale[0] if len(set(scale)) == 1 else scale
    else:
        data["size"] = _floats(part.size)
    identity = Pose()
    if not (
        np.array_equal(part.T_object_part.position, identity.position)
        and np.array_equal(part.T_object_part.quat_wxyz, identity.quat_wxyz)
    ):
        data["pose"] = _pose_dict(part.T_object_part)
    if part.rgba is not None:
        data["rgba"] = _floats(part.rgba)
    return data


def _object_dict(obj: ObjectSpec, base: Path | None) -> dict[str, Any]:
    data: dict[str, Any] = {"name": obj.name}
    if len(obj.parts) == 1:
        data["shape"] = _part_dict(obj.parts[0], base)
    else:
        data["parts"] = [_part_dict(p, base) for p in obj.parts]
    data.update(
        pose=_pose_dict(obj.T_world_object),
        mass_kg=float(obj.mass_kg),
        friction=float(obj.friction),
        graspable=bool(obj.graspable),
        rgba=_floats(obj.rgba),
    )
    return data


def _camera_dict(cam: CameraSpec) -> dict[str, Any]:
    data: dict[str, Any] = {
        "name": cam.name,
        "kind": cam.kind,
        "pose": _pose_dict(cam.T_world_camera),
        "fovy_deg": float(cam.fovy_deg),
        "width": int(cam.width),
        "height": int(cam.height),
    }
    if cam.baseline_m is not None:
        data["baseline_m"] = float(cam.baseline_m)
    return data
