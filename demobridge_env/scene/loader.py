"""Scene spec files: YAML (``format_version: 1``) to ``SceneSpec`` and back, fully validated.

Layout (lengths in metres, masses in kilograms; every key not marked required is optional)::

    format_version: 1                      # required; supported: 1
    name: mug_on_plate                     # required
    table: {size_xy_m: [1.2, 0.8], height_m: 0.0, center_xy_m: [0.45, 0.0],
            thickness_m: 0.05, friction: 1.0}
    robot:
      base: {position: [0, 0, 0], quat_wxyz: [1, 0, 0, 0]}
      q_init: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # 7 arm joints, within limits
    objects:
      - name: mug                          # required; letters, digits, _ . -
        shape: {type: cylinder, size: [0.04, 0.05]}   # exactly one of shape / parts
        parts:                             # several parts, each posed in the object frame
          - {type: box, size: [0.01, 0.02, 0.03], pose: {position: [..], quat_wxyz: [..]},
             rgba: [1, 0, 0, 1]}
          - {type: mesh, mesh: meshes/mug.obj, collision_mesh: meshes/mug_collision.obj,
             scale: 1.0}                   # scale: a number or [sx, sy, sz]
        pose: {position: [x, y, z], quat_wxyz: [w, x, y, z]}   # required
        mass_kg: 0.3                       # required for graspable objects
        friction: 1.0
        graspable: true                    # false: static, fixed to the world
        rgba: [0.8, 0.8, 0.8, 1.0]
    cameras:
      - {name: front, kind: mono, pose: {position: [..], quat_wxyz: [..]}, fovy_deg: 45,
         width: 224, height: 224}
      - {name: stereo, kind: stereo, baseline_m: 0.12,
         pose: {position: [..], lookat: [..]}}

Primitive sizes follow MuJoCo: box half extents (3), cylinder and capsule (radius,
half-length) (2), sphere (radius,) (1). A ``pose`` needs ``position``; ``quat_wxyz`` defaults to
identity. A camera pose may give a world point ``lookat`` instead of ``quat_wxyz``: the camera's
-z axis points at it with world +z up (+y up when looking straight down). A stereo camera
expands to ``<name>_left`` and ``<name>_right``. Relative mesh paths resolve against the YAML
file's folder (``load_scene(..., allow_outside_paths=False)`` keeps them inside it);
``save_scene`` writes them relative to the new file when they lie under it.

Bounds: every number is finite and within ±1e4 (``fields.MAX_MAGNITUDE``); sizes, scales,
masses and frictions are at least 1e-6 (``fields.MIN_POSITIVE``); names have at most 200
characters; ``format_version`` is the integer 1. The file, its YAML aliases and nesting, the
objects (and cameras), parts, mesh vertices and camera pixels stay within
``demobridge_env.limits`` or raise ``ResourceLimitError``.

Every problem is reported at once, in one ``InvalidSceneError`` whose lines name the file and
the key path, e.g. ``scene.yaml: objects[2].mass_kg: must be > 0, got -1`` (the first
``max_problems_listed``, then how many more). A spec built in code is checked by the same
rules with ``validate_scene`` (``compile_scene`` calls it).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.scene.checks import (
    CameraName,
    LocatedObject,
    check_camera_pixels,
    check_count,
    check_offscreen_pixels,
    check_scene,
    problems_error,
)
from demobridge_env.scene.fields import FieldReader
from demobridge_env.scene.spec import (
    CAMERA_KINDS,
    PART_KINDS,
    PRIMITIVE_KINDS,
    PRIMITIVE_SIZE_LEN,
    SCENE_FORMAT_VERSION,
    CameraSpec,
    ObjectSpec,
    PartSpec,
    RobotSpec,
    SceneSpec,
    TableSpec,
)
from demobridge_env.scene.writer import save_scene, scene_to_dict
from demobridge_env.yaml_safe import FILE_ERRORS, read_yaml, shorten, shorten_text

__all__ = ["load_scene", "save_scene", "scene_from_dict", "scene_to_dict", "validate_scene"]

SUPPORTED_FORMAT_VERSIONS: tuple[int, ...] = (SCENE_FORMAT_VERSION,)

_TOP_KEYS = ("format_version", "name", "table", "robot", "objects", "cameras")
_TABLE_KEYS = ("size_xy_m", "height_m", "center_xy_m", "thickness_m", "friction")
_ROBOT_KEYS = ("base", "q_init")
_OBJECT_KEYS = ("name", "shape", "parts", "pose", "mass_kg", "friction", "graspable", "rgba")
_PART_COMMON_KEYS = ("type", "pose", "rgba")
_PRIMITIVE_KEYS = (*_PART_COMMON_KEYS, "size")
_MESH_KEYS = (*_PART_COMMON_KEYS, "mesh", "collision_mesh", "scale")
_ANY_PART_KEYS = (*_PRIMITIVE_KEYS, *_MESH_KEYS[len(_PART_COMMON_KEYS) :])
_CAMERA_KEYS = ("name", "kind", "pose", "fovy_deg", "width", "height", "baseline_m")
_SIZE_MEANING = {"box": "half extents x, y, z", "cylinder": "radius, half-length",
                 "capsule": "radius, half-length", "sphere": "radius"}  # fmt: skip


def load_scene(path: str | Path, allow_outside_paths: bool = True) -> SceneSpec:
    """Read and validate a scene YAML file; raises ``InvalidSceneError`` listing every problem.

    The file is read within the limits of ``demobridge_env.limits`` (size, YAML aliases and
    nesting, objects, parts, mesh vertices, camera pixels); past one it raises
    ``ResourceLimitError``. With ``allow_outside_paths=False`` a mesh path that resolves
    (symlinks followed) outside the scene file's folder is a problem, so a scene from an
    untrusted source can only read meshes that came with it.
    """
    path = Path(path)
    source = str(path)

    def error(message: str) -> InvalidSceneError:
        return InvalidSceneError(source, [message])

    data = read_yaml(path, "max_scene_file_bytes", "the scene file", error)
    try:
        base = path.resolve().parent
        return scene_from_dict(data, source, base, allow_outside_paths=allow_outside_paths)
    except FILE_ERRORS as exc:  # mesh reads in the checks; a last line of defence
        raise error(f"{source}: cannot read the scene: {type(exc).__name__}: "
                    f"{shorten_text(str(exc))}") from exc  # fmt: skip


def scene_from_dict(
    data: Any,
    source: str = "<memory>",
    base_dir: str | Path | None = None,
    allow_outside_paths: bool = True,
) -> SceneSpec:
    """Validate parsed YAML data and build a ``SceneSpec``.

    Relative mesh paths resolve against ``base_dir`` (default: the current directory); unless
    ``allow_outside_paths``, they must resolve inside it.
    """
    reader = FieldReader(source, allow_outside_paths)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    top = reader.mapping(data, "", _TOP_KEYS, required=("format_version", "name"))
    if top is None:
        raise problems_error(reader)
    version = top.get("format_version")
    if "format_version" in top and (
        type(version) is not int or version not in SUPPORTED_FORMAT_VERSIONS
    ):
        supported = ", ".join(str(v) for v in SUPPORTED_FORMAT_VERSIONS)
        reader.error("format_version", f"unsupported version {shorten(version)}; "
                                       f"supported: {supported} (an integer)")  # fmt: skip
    name = reader.name(top.get("name"), "name") if "name" in top else None
    table = _table(reader, top.get("table", {}))
    robot = _robot(reader, top.get("robot", {}))
    # Names are collected even from entries with other problems, so clashes are all reported.
    object_names: list[tuple[str, str]] = []
    camera_names: list[CameraName] = []
    raw_objects = reader.sequence(top.get("objects", []), "objects")
    raw_cameras = reader.sequence(top.get("cameras", []), "cameras")
    check_count(source, "objects", len(raw_objects), "max_objects")
    check_count(source, "cameras", len(raw_cameras), "max_objects")
    objects = [
        obj
        for i, raw in enumerate(raw_objects)
        if (obj := _object(reader, raw, f"objects[{i}]", base, object_names)) is not None
    ]
    cameras = [
        cam
        for i, raw in enumerate(raw_cameras)
        if (cam := _camera(reader, raw, f"cameras[{i}]", camera_names)) is not None
    ]
    check_offscreen_pixels(source, cameras)
    check_scene(reader, table, robot, objects, object_names, camera_names)
    if reader.problems or reader.omitted or name is None or table is None or robot is None:
        raise problems_error(reader)
    return SceneSpec(
        name=name,
        table=table,
        robot=robot,
        objects=tuple(obj.spec for obj in objects),
        cameras=tuple(cameras),
        source=source,
        format_version=SCENE_FORMAT_VERSION,
    )


def validate_scene(spec: SceneSpec) -> None:
    """Check a ``SceneSpec`` built in code with the same rules as a file; raises on problems."""
    scene_from_dict(scene_to_dict(spec), spec.source)


def _table(reader: FieldReader, raw: Any) -> TableSpec | None:
    table = reader.mapping(raw, "table", _TABLE_KEYS)
    if table is None:
        return None
    default = TableSpec()
    size_xy = reader.vector(table.get("size_xy_m", default.size_xy_m), "table.size_xy_m", 2,
                            positive=True)  # fmt: skip
    height = reader.number(table.get("height_m", default.height_m), "table.height_m")
    center_xy = reader.vector(table.get("center_xy_m", default.center_xy_m), "table.center_xy_m", 2)
    thickness = reader.number(table.get("thickness_m", default.thickness_m), "table.thickness_m",
                              positive=True)  # fmt: skip
    friction = reader.number(table.get("friction", default.friction), "table.friction",
                             positive=True)  # fmt: skip
    if size_xy is None or height is None or center_xy is None:
        return None
    if thickness is None or friction is None:
        return None
    return TableSpec(
        size_xy_m=(size_xy[0], size_xy[1]),
        height_m=height,
        center_xy_m=(center_xy[0], center_xy[1]),
        thickness_m=thickness,
        friction=friction,
    )


def _robot(reader: FieldReader, raw: Any) -> RobotSpec | None:
    robot = reader.mapping(raw, "robot", _ROBOT_KEYS)
    if robot is None:
        return None
    base = reader.pose(robot["base"], "robot.base") if "base" in robot else Pose()
    q_init = None
    if robot.get("q_init") is not None:
        q_init = reader.vector(robot["q_init"], "robot.q_init", None)
        if q_init is None:
            return None
    return None if base is None else RobotSpec(T_world_base=base, q_init=q_init)


def _object(
    reader: FieldReader, raw: Any, path: str, base: Path, names: list[tuple[str, str]]
) -> LocatedObject | None:
    obj = reader.mapping(raw, path, _OBJECT_KEYS, required=("name", "pose"))
    if obj is None:
        return None
    graspable = reader.boolean(obj.get("graspable", True), f"{path}.graspable")
    name = reader.name(obj["name"], f"{path}.name") if "name" in obj else None
    if name is not None:
        names.append((f"{path}.name", name))
    part_paths, parts = _object_parts(reader, obj, path, base)
    pose = reader.pose(obj["pose"], f"{path}.pose") if "pose" in obj else None
    if "mass_kg" in obj:
        mass = reader.number(obj["mass_kg"], f"{path}.mass_kg", positive=True)
    elif graspable is False:
        mass = 1.0  # a static object's mass never enters the dynamics
    else:
        reader.error(f"{path}.mass_kg", "missing required key (graspable objects need a mass)")
        mass = None
    friction = reader.number(obj.get("friction", 1.0), f"{path}.friction", positive=True)
    rgba = reader.rgba(obj.get("rgba", ObjectSpec.rgba), f"{path}.rgba")
    if name is None or parts is None or pose is None or graspable is None:
        return None
    if mass is None or friction is None or rgba is None:
        return None
    spec = ObjectSpec(
        name=name,
        parts=parts,
        T_world_object=pose,
        mass_kg=mass,
        friction=friction,
        graspable=graspable,
        rgba=rgba,
    )
    return LocatedObject(path, spec, part_paths)


def _object_parts(
    reader: FieldReader, obj: Mapping[str, Any], path: str, base: Path
) -> tuple[tuple[str, ...], tuple[PartSpec, ...] | None]:
    """The key paths of an object's parts and the parts (``None`` if any is invalid)."""
    if "shape" in obj and "parts" in obj:
        reader.error(path, "give either 'shape' (one part) or 'parts' (a list), not both")
        return (), None
    part_paths: tuple[str, ...]
    if "shape" in obj:
        raw_parts, part_paths = [obj["shape"]], (f"{path}.shape",)
    elif "parts" in obj:
        raw_parts = reader.sequence(obj["parts"], f"{path}.parts", nonempty=True)
        check_count(reader.source, f"{path}.parts", len(raw_parts), "max_parts")
        part_paths = tuple(f"{path}.parts[{j}]" for j in range(len(raw_parts)))
    else:
        reader.error(path, "missing its geometry: give 'shape' (one part) or 'parts' (a list)")
        return (), None
    built = [_part(reader, p, q, base) for p, q in zip(raw_parts, part_paths, strict=True)]
    parts = tuple(p for p in built if p is not None)
    return part_paths, parts if parts and len(parts) == len(built) else None


def _part(reader: FieldReader, raw: Any, path: str, base: Path) -> PartSpec | None:
    if not isinstance(raw, Mapping) or "type" not in raw:
        reader.mapping(raw, path, _ANY_PART_KEYS, required=("type",))
        return None
    kind = raw["type"]
    if kind not in PART_KINDS:
        valid = ", ".join(PART_KINDS)
        reader.error(f"{path}.type", f"unknown type {shorten(kind)}; valid types: {valid}")
        reader.mapping(raw, path, _ANY_PART_KEYS)
        return None
    is_primitive = kind in PRIMITIVE_KINDS
    part = reader.mapping(
        raw,
        path,
        _PRIMITIVE_KEYS if is_primitive else _MESH_KEYS,
        required=("size",) if is_primitive else ("mesh",),
    )
    if part is None:
        return None
    pose = reader.pose(part["pose"], f"{path}.pose") if "pose" in part else Pose()
    rgba = None
    if part.get("rgba") is not None:
        rgba = reader.rgba(part["rgba"], f"{path}.rgba")
        if rgba is None:
            return None
    if is_primitive:
        if "size" not in part:
            return None
        n = PRIMITIVE_SIZE_LEN[kind]
        size = reader.vector(part["size"], f"{path}.size", n, positive=True,
                             meaning=f"a {kind} needs {n} ({_SIZE_MEANING[kind]})")  # fmt: skip
        if pose is None or size is None:
            return None
        return PartSpec(kind=kind, size=size, T_object_part=pose, rgba=rgba)
    mesh = reader.mesh_path(part["mesh"], f"{path}.mesh", base) if "mesh" in part else None
    collision = None
    if part.get("collision_mesh") is not None:
        collision = reader.mesh_path(part["collision_mesh"], f"{path}.collision_mesh", base)
        if collision is None:
            return None
    scale = reader.scale(part.get("scale", 1.0), f"{path}.scale")
    if pose is None or mesh is None or scale is None:
        return None
    return PartSpec(kind="mesh", mesh=mesh, collision_mesh=collision, scale=scale,
                    T_object_part=pose, rgba=rgba)  # fmt: skip


def _camera(reader: FieldReader, raw: Any, path: str, names: list[CameraName]) -> CameraSpec | None:
    cam = reader.mapping(raw, path, _CAMERA_KEYS, required=("name", "pose"))
    if cam is None:
        return None
    name = reader.name(cam["name"], f"{path}.name") if "name" in cam else None
    kind = cam.get("kind", "mono")
    if kind not in CAMERA_KINDS:
        valid = ", ".join(CAMERA_KINDS)
        reader.error(f"{path}.kind", f"unknown kind {shorten(kind)}; valid kinds: {valid}")
        kind = None
    if name is not None and kind is not None:
        expanded = CameraSpec(name=name, T_world_camera=Pose(), kind=kind).mujoco_names()
        names.append(CameraName(f"{path}.name", name, expanded))
    pose = reader.pose(cam["pose"], f"{path}.pose", allow_lookat=True) if "pose" in cam else None
    fovy = reader.number(cam.get("fovy_deg", 45.0), f"{path}.fovy_deg", positive=True)
    if fovy is not None and fovy >= 180.0:
        reader.error(f"{path}.fovy_deg", f"must be < 180, got {fovy:g}")
        fovy = None
    width = reader.integer(cam.get("width", 224), f"{path}.width", positive=True)
    height = reader.integer(cam.get("height", 224), f"{path}.height", positive=True)
    if width is not None and height is not None:
        check_camera_pixels(reader.source, f"{path}.width x height", width, height)
    baseline = None
    if cam.get("baseline_m") is not None:
        baseline = reader.number(cam["baseline_m"], f"{path}.baseline_m", positive=True)
        if kind == "mono":
            reader.error(f"{path}.baseline_m", "only a stereo camera has a baseline")
    elif kind == "stereo":
        reader.error(f"{path}.baseline_m", "missing required key (a stereo camera needs one)")
    if name is None or kind is None or pose is None or fovy is None:
        return None
    if width is None or height is None or (kind == "stereo" and baseline is None):
        return None
    return CameraSpec(
        name=name,
        T_world_camera=pose,
        fovy_deg=fovy,
        width=width,
        height=height,
        kind=kind,
        baseline_m=baseline,
    )
