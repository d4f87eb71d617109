"""Scene-wide checks that span fields: joint limits, name clashes, objects sunk into the table,
and the resource limits on objects, parts and camera pixels (``demobridge_env.limits``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from demobridge_env.errors import InvalidSceneError, MeshLoadError, ResourceLimitError
from demobridge_env.limits import limit_hint, limits
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.fields import FieldReader
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import CameraSpec, ObjectSpec, PartSpec, RobotSpec, TableSpec
from demobridge_env.yaml_safe import cap_problems, shorten

TABLE_BODY_NAME = "table"
# Body names the compiled scene already uses; objects may not take them.
RESERVED_BODY_NAMES: tuple[str, ...] = (
    "world",
    TABLE_BODY_NAME,
    *pc.LINK_NAMES,
    *pc.FINGER_BODY_NAMES,
)
# How far an object may start below the table top (m) before it is an error.
BELOW_TABLE_TOL_M = 1e-3
# The smallest offscreen buffer a compiled scene gets (width, height), for rendering views.
MIN_OFFSCREEN_SIZE = (640, 480)


@dataclass(frozen=True)
class LocatedObject:
    """An object with the key paths it came from (``objects[2]``, ``objects[2].parts[0]``)."""

    path: str
    spec: ObjectSpec
    part_paths: tuple[str, ...]


@dataclass(frozen=True)
class CameraName:
    """A camera's name, where it was given, and the model camera names it expands to."""

    path: str
    name: str
    expanded: tuple[str, ...]


def check_scene(
    reader: FieldReader,
    table: TableSpec | None,
    robot: RobotSpec | None,
    objects: Sequence[LocatedObject],
    object_names: Sequence[tuple[str, str]],
    camera_names: Sequence[CameraName],
) -> None:
    """Record, in ``reader``, every problem that involves more than one field.

    ``object_names`` holds ``(key path, name)`` for every object that has a valid name, even
    one with other problems; ``objects`` only the objects that were built.
    """
    if robot is not None:
        _check_q_init(reader, robot)
    _check_object_names(reader, object_names)
    _check_camera_names(reader, camera_names)
    if table is not None:
        for obj in objects:
            _check_above_table(reader, table, obj)


def problems_error(reader: FieldReader) -> InvalidSceneError:
    """The error for every problem ``reader`` found: the first ``max_problems_listed`` listed,
    then how many more there were."""
    total = len(reader.problems) + reader.omitted
    error = InvalidSceneError(reader.source, cap_problems(reader.problems, total))
    if reader.omitted:  # the header counts every problem found, not only those listed
        header, _, rest = str(error).partition("\n")
        header = header.replace(f"{len(error.problems)} problem(s)", f"{total:,} problem(s)")
        error.args = (f"{header}\n{rest}",)
    return error


def check_count(source: str, path: str, count: int, limit_name: str) -> None:
    """Raise ``ResourceLimitError`` if a list holds more entries than the named limit."""
    limit = getattr(limits(), limit_name)
    if count > limit:
        raise ResourceLimitError(
            f"{source}: {path}: {count:,} entries, over the limit of {limit:,} "
            f"({limit_hint(limit_name)})"
        )


def check_camera_pixels(source: str, path: str, width: int, height: int) -> None:
    """Raise ``ResourceLimitError`` if one camera has more than ``max_camera_pixels``."""
    limit = limits().max_camera_pixels
    if width * height > limit:
        raise ResourceLimitError(
            f"{source}: {path}: {shorten(width)} x {shorten(height)} pixels, over the limit "
            f"of {limit:,} ({limit_hint('max_camera_pixels')})"
        )


def check_offscreen_pixels(source: str, cameras: Sequence[CameraSpec]) -> None:
    """The offscreen buffer MuJoCo renders into (the widest by the tallest camera, at least
    ``MIN_OFFSCREEN_SIZE``) within ``max_camera_pixels``."""
    width = max([MIN_OFFSCREEN_SIZE[0], *(c.width for c in cameras)])
    height = max([MIN_OFFSCREEN_SIZE[1], *(c.height for c in cameras)])
    limit = limits().max_camera_pixels
    if width * height > limit:
        raise ResourceLimitError(
            f"{source}: cameras: the offscreen buffer (the widest by the tallest camera) would "
            f"be {width:,} x {height:,} pixels, over the limit of {limit:,} "
            f"({limit_hint('max_camera_pixels')})"
        )


def _check_q_init(reader: FieldReader, robot: RobotSpec) -> None:
    if robot.q_init is None:
        return
    if len(robot.q_init) != pc.NUM_JOINTS:
        reader.error(
            "robot.q_init",
            f"needs {pc.NUM_JOINTS} values (one per arm joint), got {len(robot.q_init)}",
        )
        return
    for i, (q, lo, hi) in enumerate(zip(robot.q_init, pc.Q_MIN, pc.Q_MAX, strict=True)):
        if not lo <= q <= hi:
            reader.error(
                f"robot.q_init[{i}]",
                f"{q:g} rad is outside {pc.JOINT_NAMES[i]}'s limits [{lo:g}, {hi:g}]",
            )


def _check_object_names(reader: FieldReader, names: Sequence[tuple[str, str]]) -> None:
    first: dict[str, str] = {}
    for path, name in names:
        if name in RESERVED_BODY_NAMES:
            reserved = ", ".join(RESERVED_BODY_NAMES)
            reader.error(path, f"{name!r} is taken by the robot or the scene; reserved: {reserved}")
        elif name in first:
            reader.error(path, f"duplicate object name {name!r} (also {first[name]})")
        else:
            first[name] = path


def _check_camera_names(reader: FieldReader, cameras: Sequence[CameraName]) -> None:
    first: dict[str, str] = {}
    for cam in cameras:
        for name in cam.expanded:
            if name in first:
                how = "" if name == cam.name else f" (stereo {cam.name!r} expands to it)"
                reader.error(cam.path, f"duplicate camera name {name!r}{how}; also {first[name]}")
            else:
                first[name] = cam.path


def _check_above_table(reader: FieldReader, table: TableSpec, obj: LocatedObject) -> None:
    T_world_object = obj.spec.T_world_object
    offset_xy = np.abs(T_world_object.position[:2] - np.asarray(table.center_xy_m))
    if np.any(offset_xy > np.asarray(table.size_xy_m) / 2):
        return  # not above the table: it may hang below the top (a shelf, the floor)
    lowest = np.inf
    for part, path in zip(obj.spec.parts, obj.part_paths, strict=True):
        try:
            lowest = min(lowest, lowest_point_z(part, T_world_object @ part.T_object_part))
        except MeshLoadError as exc:
            reader.error(path, f"cannot load its mesh: {exc}")
            return
    depth = table.height_m - lowest
    if depth > BELOW_TABLE_TOL_M:
        reader.error(
            f"{obj.path}.pose.position",
            f"object {obj.spec.name!r} reaches {depth * 1000:.1f} mm below the table top "
            f"(lowest point z = {lowest:.4f} m, table top z = {table.height_m:g} m; "
            f"tolerance {BELOW_TABLE_TOL_M * 1000:g} mm)",
        )


def lowest_point_z(part: PartSpec, T_world_part: Pose) -> float:
    """The lowest world z of a part's geometry (its collision mesh if it has one)."""
    R = T_world_part.rotation_matrix()
    z = float(T_world_part.position[2])
    if part.kind == "box":
        return z - float(np.abs(R[2]) @ np.asarray(part.size))
    if part.kind == "sphere":
        return z - part.size[0]
    if part.kind in ("cylinder", "capsule"):
        radius, half_length = part.size
        axis_z = abs(float(R[2, 2]))  # z component of the part's long axis
        if part.kind == "capsule":
            return z - axis_z * half_length - radius
        return z - axis_z * half_length - radius * float(np.sqrt(max(0.0, 1.0 - axis_z**2)))
    mesh_path = part.collision_mesh if part.collision_mesh is not None else part.mesh
    if mesh_path is None:
        raise MeshLoadError(f"mesh part has no mesh file (kind {part.kind!r})")
    vertices = load_mesh(mesh_path, part.scale).vertices
    return float(T_world_part.transform_points(vertices)[:, 2].min())
