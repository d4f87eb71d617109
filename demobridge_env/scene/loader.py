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
file's folder; ``save_scene`` writes them relative to the new file when they lie under it.

Every problem is reported at once, in one ``InvalidSceneError`` whose lines name the file and
the key path, e.g. ``scene.yaml: objects[2].mass_kg: must be > 0, got -1``. A spec built in
code is checked by the same rules with ``validate_scene`` (``compile_scene`` calls it).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.scene.checks import CameraName, LocatedObject, check_scene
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


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that rejects duplicate mapping keys instead of keeping the last one."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r}",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_scene(path: str | Path) -> SceneSpec:
    """Read and validate a scene YAML file; raises ``InvalidSceneError`` listing every problem."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidSceneError(source, [f"{source}: cannot read the file: {exc}"]) from exc
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise InvalidSceneError(source, [_yaml_problem(source, exc)]) from exc
    return scene_from_dict(data, source, base_dir=path.resolve().parent)


def _yaml_problem(source: str, exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
    problem = getattr(exc, "problem", None) or str(exc)
    return f"{where}: YAML syntax error: {problem}"


def scene_from_dict(
    data: Any, source: str = "<memory>", base_dir: str | Path | None = None
) -> SceneSpec:
    """Validate parsed YAML data and build a ``SceneSpec``.

    Relative mesh paths resolve against ``base_dir`` (default: the current directory).
    """
    reader = FieldReader(source)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    top = reader.mapping(data, "", _TOP_KEYS, required=("format_version", "name"))
    if top is None:
        raise InvalidSceneError(source, reader.problems)
    version = top.get("format_version")
    if "format_version" in top and (
        isinstance(version, bool) or version not in SUPPORTED_FORMAT_VERSIONS
    ):
        supported = ", ".join(str(v) for v in SUPPORTED_FORMAT_VERSIONS)
        reader.error("format_version", f"unsupported version {version!r}; supported: {supported}")
    name = reader.name(top.get("name"), "name") if "name" in top else None
    table = _table(reader, top.get("table", {}))
    robot = _robot(reader, top.get("robot", {}))
    # Names are collected even from entries with other problems, so clashes are all reported.
    object_names: list[tuple[str, str]] = []
    camera_names: list[CameraName] = []
    objects = [
        obj
        for i, raw in enumerate(reader.sequence(top.get("objects", []), "objects"))
        if (obj := _object(reader, raw, f"objects[{i}]", base, object_names)) is not None
    ]
    cameras = [
        cam
        for i, raw in enumerate(reader.sequence(top.get("cameras", []), "cameras"))
        if (cam := _camera(reader, raw, f"cameras[{i}]", camera_names)) is not None
    ]
    check_scene(reader, table, robot, objects, object_names, camera_names)
    if reader.problems or name is None or table is None or robot is None:
        raise InvalidSceneError(source, reader.problems)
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
        reader.error(f"{path}.type", f"unknown type {kind!r}; valid types: {', '.join(PART_KINDS)}")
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
        reader.error(f"{path}.kind", f"unknown kind {kind!r}; valid kinds: {valid}")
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
    path.write_text(text, encoding="utf-8")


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
