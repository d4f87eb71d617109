"""MotionBenchMaker (MBM) Panda problems: MoveIt scene and request YAMLs as our types.

A problem folder ``<root>/<scenario>_panda/`` holds ``sceneNNNN.yaml`` (a MoveIt planning
scene: collision objects made of boxes, cylinders and spheres with poses, the robot base at
the world origin) and ``requestNNNN.yaml`` (a start joint state and a goal of joint
constraints, by joint name, for the ``panda_arm`` group).

MoveIt's primitive sizes become MuJoCo's: a box's full dimensions become half-sizes, a
cylinder's ``[height, radius]`` becomes ``(radius, half_height)``, a sphere stays
``(radius,)``. MoveIt orientations are ``xyzw``; :class:`Pose` is ``wxyz``. Every problem a
file has is listed in one :class:`InvalidMbmFileError`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.yaml_safe import cap_problems, read_yaml, shorten
from retarget.planner import Primitive

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
# The position limits of the URDF MBM validates against (its <limit> tags; its
# safety_controller soft limits are Franka's datasheet limits, pc.Q_MIN/Q_MAX). A few MBM
# goals lie between the two (table_under_pick/0003: joint 4 at -0.0428).
MBM_JOINT_LIMITS = (
    np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671]),
    np.array([2.9671, 1.8326, 2.9671, 0.0873, 2.9671, 3.8223, 2.9671]),
)
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
SCENARIO_SUFFIX = "_panda"
_SIZE_ARITY = {"box": 3, "cylinder": 2, "sphere": 1}


class InvalidMbmFileError(DemoBridgeError, ValueError):
    """An MBM scene or request file is malformed. Lists every problem found."""


@dataclass(frozen=True)
class MbmProblem:
    """One MBM planning problem; joint vectors in ``panda_joint1..7`` order (rad)."""

    scenario: str  # "cage", "table_pick", ...
    index: int  # the NNNN of sceneNNNN.yaml
    obstacles: tuple[tuple[str, Primitive], ...]  # (MoveIt object id, exact shape), world frame
    q_start: NDArray[np.float64] = field(repr=False)  # (7,)
    q_goal: NDArray[np.float64] = field(repr=False)  # (7,)
    finger_joint_m: float  # each finger's joint in the start state (MBM: 0.065)

    @property
    def name(self) -> str:
        return f"{self.scenario}/{self.index:04d}"


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _vector(value: Any, n: int, where: str, problems: list[str]) -> list[float] | None:
    if not isinstance(value, list) or len(value) != n or not all(_number(v) for v in value):
        problems.append(f"{where}: expected {n} finite numbers, got {shorten(value)}")
        return None
    return [float(v) for v in value]


def _primitive(
    kind: Any, dims: list[float] | None, pose: Any, where: str, problems: list[str]
) -> Primitive | None:
    if not isinstance(pose, dict):
        problems.append(f"{where}.primitive_poses[0]: expected a mapping, got {shorten(pose)}")
        return None
    position = _vector(pose.get("position"), 3, f"{where}.primitive_poses[0].position", problems)
    xyzw = _vector(pose.get("orientation"), 4, f"{where}.primitive_poses[0].orientation", problems)
    if dims is None or position is None or xyzw is None:
        return None
    if min(dims) <= 0:
        problems.append(f"{where}.dimensions: must be positive, got {dims}")
        return None
    norm = math.sqrt(sum(v * v for v in xyzw))
    if abs(norm - 1.0) > 1e-3:
        problems.append(f"{where}: orientation must be a unit quaternion, got norm {norm:.6f}")
        return None
    quat_wxyz = np.array([xyzw[3], *xyzw[:3]]) / norm
    size: tuple[float, ...]
    if kind == "box":
        size = tuple(d / 2 for d in dims)
    elif kind == "cylinder":
        size = (dims[1], dims[0] / 2)
    else:
        size = (dims[0],)
    return Primitive(kind, size, Pose(np.array(position), quat_wxyz))


def parse_scene(raw: Any, source: str) -> tuple[tuple[str, Primitive], ...]:
    """The collision objects of a parsed MoveIt scene, as ``(id, Primitive)`` pairs."""
    problems: list[str] = []
    world = raw.get("world") if isinstance(raw, dict) else None
    objects = world.get("collision_objects") if isinstance(world, dict) else None
    if not isinstance(objects, list):
        raise InvalidMbmFileError(f"{source}: expected world.collision_objects to be a list")
    out: list[tuple[str, Primitive]] = []
    for i, obj in enumerate(objects):
        where = f"world.collision_objects[{i}]"
        if not isinstance(obj, dict):
            problems.append(f"{where}: expected a mapping, got {shorten(obj)}")
            continue
        name = str(obj.get("id", f"object{i}"))
        prims, poses = obj.get("primitives"), obj.get("primitive_poses")
        if not isinstance(prims, list) or not isinstance(poses, list) or len(prims) != len(poses):
            problems.append(
                f"{where} ({name}): primitives and primitive_poses must be lists of equal length"
            )
            continue
        for k, (prim, pose) in enumerate(zip(prims, poses, strict=True)):
            here = f"{where}.primitives[{k}] ({name})"
            kind = prim.get("type") if isinstance(prim, dict) else None
            if kind not in _SIZE_ARITY:
                problems.append(
                    f"{here}: type must be one of {list(_SIZE_ARITY)}, got {shorten(kind)}"
                )
                continue
            dims = _vector(
                prim.get("dimensions"), _SIZE_ARITY[kind], f"{here}.dimensions", problems
            )
            shape = _primitive(kind, dims, pose, here, problems)
            if shape is not None:
                out.append((name if len(prims) == 1 else f"{name}/{k}", shape))
    if problems:
        raise _error(source, problems)
    return tuple(out)


def _joint_values(names: Any, values: Any, where: str, problems: list[str]) -> dict[str, float]:
    if not isinstance(names, list) or not isinstance(values, list) or len(names) != len(values):
        problems.append(f"{where}: name and position must be lists of equal length")
        return {}
    bad = [str(n) for n, v in zip(names, values, strict=True) if not _number(v)]
    if bad:
        problems.append(f"{where}: non-numeric positions for {bad}")
    return {str(n): float(v) for n, v in zip(names, values, strict=True) if _number(v)}


def _in_arm_order(values: dict[str, float], where: str, problems: list[str]) -> NDArray[np.float64]:
    missing = [j for j in ARM_JOINTS if j not in values]
    if missing:
        problems.append(
            f"{where}: missing joints {missing}; the panda_arm group is {list(ARM_JOINTS)}"
        )
        return np.zeros(7)
    return np.array([values[j] for j in ARM_JOINTS])


def parse_request(raw: Any, source: str) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """``(q_start, q_goal, finger_joint_m)`` of a parsed MoveIt motion plan request."""
    if not isinstance(raw, dict):
        raise InvalidMbmFileError(f"{source}: expected a mapping, got {shorten(raw)}")
    problems: list[str] = []
    state = raw.get("start_state")
    joints = state.get("joint_state") if isinstance(state, dict) else None
    if not isinstance(joints, dict):
        joints = {}
        problems.append("start_state.joint_state: expected a mapping with name and position")
    start = _joint_values(
        joints.get("name"), joints.get("position"), "start_state.joint_state", problems
    )
    q_start = _in_arm_order(start, "start_state.joint_state", problems)
    fingers = {start[j] for j in FINGER_JOINTS if j in start}
    if len(fingers) > 1:
        problems.append(
            f"start_state: the finger joints differ ({sorted(fingers)}); they are coupled"
        )
    goals = raw.get("goal_constraints")
    constraints = (
        goals[0].get("joint_constraints")
        if isinstance(goals, list) and len(goals) == 1 and isinstance(goals[0], dict)
        else None
    )
    goal: dict[str, float] = {}
    if not isinstance(constraints, list):
        problems.append("goal_constraints: expected one entry with a list of joint_constraints")
    else:
        for i, c in enumerate(constraints):
            if not isinstance(c, dict) or not _number(c.get("position")):
                problems.append(
                    f"goal_constraints[0].joint_constraints[{i}]: "
                    "expected joint_name and a numeric position"
                )
            else:
                goal[str(c.get("joint_name"))] = float(c["position"])
    q_goal = _in_arm_order(goal, "goal_constraints[0].joint_constraints", problems)
    if problems:
        raise _error(source, problems)
    return q_start, q_goal, fingers.pop() if fingers else 0.0


def _error(source: str, problems: list[str]) -> InvalidMbmFileError:
    lines = "\n".join(f"  - {p}" for p in cap_problems(problems))
    return InvalidMbmFileError(f"invalid MBM file {source}: {len(problems)} problem(s)\n{lines}")


def _read(path: Path) -> Any:
    return read_yaml(path, "max_scene_file_bytes", "the MBM file", InvalidMbmFileError)


def load_problem(folder: Path, index: int) -> MbmProblem:
    """Problem ``index`` of a ``<scenario>_panda`` folder."""
    scene_path, request_path = (
        folder / f"scene{index:04d}.yaml",
        folder / f"request{index:04d}.yaml",
    )
    obstacles = parse_scene(_read(scene_path), str(scene_path))
    q_start, q_goal, finger = parse_request(_read(request_path), str(request_path))
    scenario = folder.name.removesuffix(SCENARIO_SUFFIX)
    return MbmProblem(scenario, index, obstacles, q_start, q_goal, finger)


def scenario_folders(root: Path) -> dict[str, Path]:
    """``{scenario: folder}`` for every ``*_panda`` folder of ``root``, sorted by name."""
    folders = sorted(p for p in Path(root).glob(f"*{SCENARIO_SUFFIX}") if p.is_dir())
    return {p.name.removesuffix(SCENARIO_SUFFIX): p for p in folders}


def problem_indices(folder: Path) -> list[int]:
    """The NNNN of every sceneNNNN.yaml in ``folder`` that has its request, ascending."""
    found = (re.fullmatch(r"scene(\d{4})\.yaml", p.name) for p in folder.iterdir())
    return sorted(
        int(m.group(1)) for m in found if m and (folder / f"request{m.group(1)}.yaml").is_file()
    )
