"""``demobridge retarget --scene SCENE.yaml --demo DEMO.npz``: any scene, the demo's own goal.

The run folder is the one ``--task`` writes (``retarget_run``), plus the inputs it was made
from, so that the rollout can be rebuilt, rendered and exported without them::

    scene.yaml   the scene spec as retargeted (with the robot base --place-robot chose)
    demo.npz     a copy of the demonstration

The rollout's env is ``demobridge/Scene-v0`` with ``scene=`` and ``demo=`` pointing at these
two files (absolute paths), so its ``is_success`` is ``tasks.demo_goal.DemoGoal``'s.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from demobridge.retarget_run import RunFiles, atomic_write, retarget_in, write_run
from demobridge_env.demo import Demo
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import load_scene, save_scene
from demobridge_env.scene.spec import SceneSpec
from demobridge_env.yaml_safe import read_yaml
from retarget.coordinator.coordinator import RetargetResult
from retarget.placement import auto_base
from tasks.demo_goal import DemoGoal, with_robot_base
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID

PLACE_ROBOT_CHOICES = ("scene", "auto")


def scene_places_robot(path: Path) -> bool:
    """Whether the scene file itself says where the robot's base is (``robot.base``)."""
    try:
        raw = read_yaml(path, "max_scene_file_bytes", "scene spec", DemoBridgeError)
    except DemoBridgeError:
        return False  # load_scene reports the problem
    robot = raw.get("robot") if isinstance(raw, dict) else None
    return isinstance(robot, dict) and "base" in robot


def _pose_dict(pose: Pose) -> dict[str, list[float]]:
    return {
        "position": [round(float(v), 4) for v in pose.position],
        "quat_wxyz": [round(float(v), 6) for v in pose.quat_wxyz],
    }


def prepare_scene(
    scene_path: Path, demo: Demo, place_robot: str, confine_paths: bool = False
) -> tuple[SceneSpec, DemoGoal, dict[str, Any]]:
    """The scene (robot placed), its demo goal (checks the demo against the scene) and a
    record of how the robot was placed."""
    if place_robot not in PLACE_ROBOT_CHOICES:
        raise DemoBridgeError(
            f"unknown --place-robot {place_robot!r}; valid: {', '.join(PLACE_ROBOT_CHOICES)}"
        )
    spec = load_scene(scene_path, allow_outside_paths=not confine_paths)
    goal = DemoGoal.from_demo(spec, demo)
    placed = scene_places_robot(scene_path)
    if place_robot == "auto" and not placed:
        placement = auto_base(spec, demo, [g.name for g in goal.goals])
        spec = with_robot_base(spec, placement.T_world_base)
        goal = DemoGoal.from_demo(spec, demo)
        return spec, goal, placement.to_dict()
    mode = "scene" if placed else "default"
    return spec, goal, {"mode": mode, "base": _pose_dict(spec.robot.T_world_base)}


def run_retarget_scene(
    scene_path: Path,
    demo_path: Path,
    run_dir: Path,
    seed: int = 0,
    place_robot: str = "scene",
    video: bool = True,
    timeout_s: float | None = None,
    confine_paths: bool = False,
) -> tuple[RetargetResult, RunFiles]:
    demo = load_demo(demo_path)
    spec, _, placement = prepare_scene(scene_path, demo, place_robot, confine_paths)
    run_dir.mkdir(parents=True, exist_ok=True)
    scene_copy, demo_copy = run_dir / "scene.yaml", run_dir / "demo.npz"
    atomic_write(scene_copy, lambda tmp: save_scene(spec, tmp))
    if demo_path.resolve() != demo_copy.resolve():
        atomic_write(demo_copy, lambda tmp: shutil.copyfile(demo_path, tmp))
    env_kwargs = {
        "scene": str(scene_copy.resolve()),
        "demo": str(demo_copy.resolve()),
        **RETARGET_ENV_KWARGS,
    }
    result = retarget_in(SCENE_ENV_ID, env_kwargs, demo, seed, label=spec.name, timeout_s=timeout_s)
    result.report.robot_base = placement
    return result, write_run(result, run_dir, video=video)
