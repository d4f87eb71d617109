"""Scene spec value types: a table, the robot base, objects and cameras.

All lengths are metres, masses kilograms, angles radians unless a name says otherwise
(``fovy_deg``). Primitive ``size`` follows MuJoCo's geom convention: half extents for a box,
(radius, half-length) for a cylinder or capsule, (radius,) for a sphere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose

SCENE_FORMAT_VERSION = 1

PrimitiveKind = Literal["box", "cylinder", "sphere", "capsule"]
PartKind = Literal["box", "cylinder", "sphere", "capsule", "mesh"]
PRIMITIVE_KINDS: tuple[str, ...] = ("box", "cylinder", "sphere", "capsule")
PART_KINDS: tuple[str, ...] = (*PRIMITIVE_KINDS, "mesh")
PRIMITIVE_SIZE_LEN = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2}
CameraKind = Literal["mono", "stereo"]
CAMERA_KINDS: tuple[str, ...] = ("mono", "stereo")


@dataclass(frozen=True)
class PartSpec:
    """One geometric piece of an object, posed in the object's frame.

    A primitive has ``size``; a mesh has ``mesh`` (OBJ/STL/GLB/PLY) and ``scale``, and
    optionally a separate watertight ``collision_mesh``. Concave collision meshes are
    convex-decomposed when compiled; the visual mesh is kept as it is.
    """

    kind: PartKind
    size: tuple[float, ...] = ()
    mesh: Path | None = None
    collision_mesh: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    T_object_part: Pose = field(default_factory=Pose)
    rgba: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object. Graspable objects are free bodies; static ones are fixed to the world."""

    name: str
    parts: tuple[PartSpec, ...]
    T_world_object: Pose
    mass_kg: float
    friction: float = 1.0
    graspable: bool = True
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)


@dataclass(frozen=True)
class TableSpec:
    """A box table whose top surface is at ``height_m``, centred at ``center_xy_m``."""

    size_xy_m: tuple[float, float] = (1.2, 0.8)
    height_m: float = 0.0
    center_xy_m: tuple[float, float] = (0.45, 0.0)
    thickness_m: float = 0.05
    friction: float = 1.0


@dataclass(frozen=True)
class RobotSpec:
    """The Panda's base pose in the world and its initial joint configuration."""

    T_world_base: Pose = field(default_factory=Pose)
    q_init: tuple[float, ...] | None = None


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera (MuJoCo convention: looks along its -z axis, +y up).

    A ``stereo`` camera compiles into two cameras, ``<name>_left`` and ``<name>_right``,
    offset by -/+ ``baseline_m / 2`` along the camera's x axis.
    """

    name: str
    T_world_camera: Pose
    fovy_deg: float = 45.0
    width: int = 224
    height: int = 224
    kind: CameraKind = "mono"
    baseline_m: float | None = None

    def mujoco_names(self) -> tuple[str, ...]:
        """The camera names in the compiled model: ``(name,)``, or the stereo pair's two."""
        if self.kind == "stereo":
            return (f"{self.name}_left", f"{self.name}_right")
        return (self.name,)


@dataclass(frozen=True)
class SceneSpec:
    """Everything needed to compile a tabletop scene into a MuJoCo model."""

    name: str
    table: TableSpec = field(default_factory=TableSpec)
    robot: RobotSpec = field(default_factory=RobotSpec)
    objects: tuple[ObjectSpec, ...] = ()
    cameras: tuple[CameraSpec, ...] = ()
    source: str = "<memory>"
    format_version: int = SCENE_FORMAT_VERSION

    def object(self, name: str) -> ObjectSpec:
        for obj in self.objects:
            if obj.name == name:
                return obj
        names = ", ".join(o.name for o in self.objects) or "(none)"
        raise DemoBridgeError(f"scene {self.name!r} has no object {name!r}; objects: {names}")
