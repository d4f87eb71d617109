"""The demonstration's own goal as a task: put every moved object where the person left it.

``DemoGoal.from_demo(scene, demo)`` reads the goal off the tracks, with no task script:

- An object **moved** when it went more than ``moved_m`` from where it started. Its goal is a
  robust pose (``tasks.poses.resting_pose``) over the frames after its last release: the
  caller's release frame (``release_frames``, e.g. the event detector's) or, without one,
  the frames after the last one on which the object was away from its final resting place.
- A hold whose essence is a pose in the air (a pour: a long pause with the object tilted
  more than ``air_min_tilt_rad``, off its support) adds an **air goal**: that pose, held for
  ``air_fraction`` of the demonstrated pause, at some time in the episode. An air pose
  beyond the arm's reach from the scene's robot base (``demobridge_env.robot.reach``; a
  drink raised to the face) is recorded but not required.

Success, at one instant: every moved object at rest, within ``position_m`` of its goal, its
up axis within ``up_axis_rad`` of the goal's (and, for an object that is not symmetric about
that axis, its heading within ``yaw_rad``), not touched by the fingers; every air goal met
earlier in the episode; every object the demo did not move still within ``still_m`` of where
it started. The episode memory (the air goals' progress) is kept in the env's snapshots.

Objects start where the demo shows them (``sample_initial_poses``), so the scene and the demo
must agree: ``from_demo`` raises ``InvalidDemoError`` for a tracked object the scene lacks, a
moved object the scene makes static, an object that starts more than ``max_start_offset_m``
from the scene's pose or below the table, and a demo in which nothing moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.demo_io import check_objects, validate_demo
from demobridge_env.errors import InvalidDemoError
from demobridge_env.pose import Pose
from demobridge_env.robot.reach import in_reach
from demobridge_env.scene.spec import SceneSpec
from demobridge_env.scene_view import SceneView
from demobridge_env.task import DenseGoal, Task, TaskInfo
from tasks import common
from tasks.demo_goal_types import AirGoal, DemoGoalTolerances, ObjectGoal
from tasks.goal_geometry import describe_goals, heading_error_rad, symmetric_about_z
from tasks.poses import find_dwell, resting_pose, robust_pose, tilts_rad

START_WINDOW_S = 0.5  # the start pose is read over this long before the object first moves
REST_WINDOW_S = 0.5  # ... and the goal over at most this long after its last release


@dataclass
class _Progress:
    held_s: list[float] = field(default_factory=list)  # per air goal: the current streak
    done: list[bool] = field(default_factory=list)


def _first_last(mask: NDArray[np.bool_]) -> tuple[int, int]:
    idx = np.flatnonzero(mask)
    return int(idx[0]), int(idx[-1])


def _motion(
    poses: NDArray[np.float64], valid: NDArray[np.bool_], fps: float, tol: DemoGoalTolerances
) -> tuple[Pose, float, int, int]:
    """The start pose, the largest excursion from it, the first frame away from it and the
    last frame away from the final rest (all over the valid frames)."""
    frames = np.flatnonzero(valid)
    if len(frames) == 0:
        raise ValueError("no valid frame")
    p = poses[frames, :3]
    n = max(3, round(START_WINDOW_S * fps))
    start_p = np.median(p[:n], axis=0)
    away = np.linalg.norm(p - start_p, axis=1) > tol.moved_m
    excursion = float(np.linalg.norm(p - start_p, axis=1).max())
    start = resting_pose(poses[frames[: max(1, min(n, int(np.argmax(away)) or n))]])
    if not away.any():
        return start, excursion, len(poses) - 1, len(poses) - 1
    end_p = np.median(p[-n:], axis=0)
    off_end = np.linalg.norm(p - end_p, axis=1) > tol.away_m
    last = int(frames[_first_last(off_end)[1]]) if off_end.any() else int(frames[0])
    return start, excursion, int(frames[int(np.argmax(away))]), last


def _air_goal(
    poses: NDArray[np.float64], start: Pose, first: int, last: int, fps: float,
    tol: DemoGoalTolerances, T_world_base: Pose,
) -> AirGoal | None:  # fmt: skip
    path = poses[first : last + 1]
    dwell = find_dwell(path, fps)
    if dwell is None:
        return None
    pause = path[dwell[0] : dwell[1] + 1]
    pose = robust_pose(pause)
    if np.median(tilts_rad(pause)) < tol.air_min_tilt_rad:
        return None
    if pose.position[2] - start.position[2] < tol.air_min_height_m:
        return None
    seconds = (dwell[1] - dwell[0]) / fps
    reachable = bool(in_reach(pose.position[None], T_world_base)[0])
    return AirGoal(pose, tol.air_fraction * seconds, seconds, required=reachable)


class DemoGoal(Task):
    """Success is the demonstration's own end state (see the module docstring)."""

    def __init__(
        self,
        spec: SceneSpec,
        goals: tuple[ObjectGoal, ...],
        starts: dict[str, Pose],
        tolerances: DemoGoalTolerances | None = None,
        source: str = "<memory>",
    ) -> None:
        self._spec = spec
        self.goals = goals
        self.starts = dict(starts)
        self.tolerances = tolerances or DemoGoalTolerances()
        self.source = source
        moved = {g.name for g in goals}
        self.unmoved = tuple(n for n in starts if n not in moved)
        self.info = TaskInfo(name=f"{spec.name}_demo_goal", description=describe_goals(goals))
        self._progress = _Progress()
        self.reset_memory()

    @classmethod
    def from_demo(
        cls,
        spec: SceneSpec,
        demo: Demo,
        tolerances: DemoGoalTolerances | None = None,
        release_frames: dict[str, int] | None = None,
    ) -> DemoGoal:
        tol = tolerances or DemoGoalTolerances()
        validate_demo(demo)
        check_objects(demo, [o.name for o in spec.objects])
        table_z = spec.table.height_m
        problems: list[str] = []
        starts: dict[str, Pose] = {}
        goals: list[ObjectGoal] = []
        for obj in spec.objects:
            if obj.name not in demo.object_poses:
                if obj.graspable:
                    starts[obj.name] = obj.T_world_object
                continue
            poses, valid = demo.object_poses[obj.name], demo.object_valid[obj.name]
            if not valid.any():
                problems.append(f"object {obj.name!r} is never tracked (no valid frame)")
                continue
            start, excursion, first, last = _motion(poses, valid, demo.fps, tol)
            offset = float(np.linalg.norm(start.position - obj.T_world_object.position))
            where = np.round(start.position, 3).tolist()
            scene_at = np.round(obj.T_world_object.position, 3).tolist()
            if offset > tol.max_start_offset_m:
                problems.append(
                    f"object {obj.name!r} starts at {where} m in the demo, {offset * 100:.1f} cm "
                    f"from where the scene puts it ({scene_at} m; at most "
                    f"{tol.max_start_offset_m * 100:.0f} cm): is the demo in the scene's frame?"
                )
            if start.position[2] < table_z - tol.max_start_offset_m:
                problems.append(
                    f"object {obj.name!r} starts at z={start.position[2]:.3f} m, below the "
                    f"table top (z={table_z:.3f} m)"
                )
            moved = excursion > tol.moved_m
            if moved and not obj.graspable:
                problems.append(
                    f"object {obj.name!r} moves {excursion * 100:.0f} cm in the demo but is "
                    "static in the scene (graspable: false)"
                )
                continue
            if not obj.graspable:
                continue
            starts[obj.name] = start
            if not moved:
                continue
            release = (release_frames or {}).get(obj.name, last)
            n = max(3, round(REST_WINDOW_S * demo.fps))
            after = np.flatnonzero(valid[release + 1 : release + 1 + n]) + release + 1
            if len(after) < 3:
                after = np.flatnonzero(valid)[-n:]
            goals.append(
                ObjectGoal(
                    name=obj.name,
                    T_world_start=start,
                    T_world_goal=resting_pose(poses[after]),
                    symmetric=symmetric_about_z(obj),
                    last_release_frame=int(release),
                    first_motion_frame=first,
                    air=_air_goal(
                        poses, start, first, release, demo.fps, tol, spec.robot.T_world_base
                    ),
                )
            )
        if not problems and not goals:
            problems.append(
                f"nothing moves in the demo: no tracked object "
                f"({', '.join(demo.object_poses) or 'none'}) goes more than "
                f"{tol.moved_m * 100:.0f} cm from where it starts"
            )
        if problems:
            raise InvalidDemoError(demo.source, [f"{demo.source}: {p}" for p in problems])
        goals.sort(key=lambda g: g.first_motion_frame)
        return cls(spec, tuple(goals), starts, tol, demo.source)

    # ------------------------------------------------------------------ Task
    def scene(self) -> SceneSpec:
        return self._spec

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        return dict(self.starts)

    def goal_pose(self, name: str) -> Pose | None:
        """Where ``name`` must end up, or None if the demo does not move it."""
        return next((g.T_world_goal for g in self.goals if g.name == name), None)

    def dense_goal(self, view: SceneView) -> DenseGoal | None:
        """The first moved object (in the demo's order) still outside ``position_m`` of its
        goal, and that distance; the last one (at distance 0) once all are in place. Air goals
        are not shaped."""
        if not self.goals:
            return None
        for goal in self.goals:
            off = np.linalg.norm(view.object_position(goal.name) - goal.T_world_goal.position)
            if off > self.tolerances.position_m:
                return DenseGoal(goal.name, float(off - self.tolerances.position_m))
        return DenseGoal(self.goals[-1].name, 0.0)

    def object_met(self, view: SceneView, goal: ObjectGoal) -> bool:
        """The end-state conditions for one moved object (not the air goal)."""
        tol = self.tolerances
        pose = view.object_pose(goal.name)
        if np.linalg.norm(pose.position - goal.T_world_goal.position) > tol.position_m:
            return False
        z, z_goal = pose.rotation_matrix()[:, 2], goal.T_world_goal.rotation_matrix()[:, 2]
        if np.arccos(np.clip(z @ z_goal, -1.0, 1.0)) > tol.up_axis_rad:
            return False
        if not goal.symmetric and heading_error_rad(pose, goal.T_world_goal) > tol.yaw_rad:
            return False
        return common.at_rest(
            view, goal.name, tol.max_speed_mps, tol.max_ang_speed_radps
        ) and not view.fingers_touch(goal.name)

    def success_condition(self, view: SceneView) -> bool:
        tol = self.tolerances
        if not all(self._progress.done):
            return False
        for name in self.unmoved:
            moved = np.linalg.norm(view.object_position(name) - self.starts[name].position)
            if moved > tol.still_m:
                return False
        return all(self.object_met(view, g) for g in self.goals)

    # ------------------------------------------------------------------ episode memory
    def _air_goals(self) -> list[tuple[str, AirGoal]]:
        return [(g.name, g.air) for g in self.goals if g.air is not None and g.air.required]

    def reset_memory(self) -> None:
        n = len(self._air_goals())
        self._progress = _Progress([-1.0] * n, [False] * n)  # -1: not near now

    def observe(self, view: SceneView, dt: float) -> None:
        tol = self.tolerances
        for i, (name, air) in enumerate(self._air_goals()):
            if self._progress.done[i]:
                continue
            pose = view.object_pose(name)
            z, z_goal = pose.rotation_matrix()[:, 2], air.T_world_object.rotation_matrix()[:, 2]
            near = (
                np.linalg.norm(pose.position - air.T_world_object.position) <= tol.air_position_m
                and np.arccos(np.clip(z @ z_goal, -1.0, 1.0)) <= tol.air_up_axis_rad
            )
            prev = self._progress.held_s[i]
            held = (0.0 if prev < 0 else prev + dt) if near else -1.0
            self._progress.held_s[i] = held
            self._progress.done[i] = bool(near and held >= air.hold_s - 1e-9)

    def memory(self) -> tuple[float, ...]:
        return (*self._progress.held_s, *(float(d) for d in self._progress.done))

    def restore_memory(self, memory: tuple[float, ...]) -> None:
        n = len(self._air_goals())
        if len(memory) != 2 * n:
            raise ValueError(f"this demo goal keeps {2 * n} numbers of memory, got {len(memory)}")
        self._progress = _Progress(list(memory[:n]), [bool(d) for d in memory[n:]])

    def air_goals_met(self) -> bool:
        return all(self._progress.done)


def with_robot_base(spec: SceneSpec, T_world_base: Pose) -> SceneSpec:
    """``spec`` with the robot's base moved (the initial joint angles kept)."""
    return replace(spec, robot=replace(spec.robot, T_world_base=T_world_base))
