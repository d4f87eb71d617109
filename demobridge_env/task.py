"""The task interface: a scene, a seeded randomisation of initial poses, and a success predicate.

Concrete tasks live in the ``tasks`` package. The env only sees this interface, so
``demobridge_env`` never imports ``tasks``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import SceneSpec
from demobridge_env.scene_view import SceneView


@dataclass(frozen=True)
class TaskInfo:
    """Static facts about a task that the env and its registration need."""

    name: str  # snake_case, e.g. "mug_on_plate"
    description: str  # natural-language instruction, used as the LeRobot task string
    success_hold_s: float = 0.0  # the success condition must hold this long, continuously


@dataclass(frozen=True)
class DenseGoal:
    """What the staged dense reward measures now: the object to reach and grasp, and how far
    it is from where success wants it (m; 0 once it is there; None: the task has no goal)."""

    object_name: str
    goal_distance_m: float | None = None


class Task(ABC):
    """A manipulation task over one scene."""

    info: TaskInfo

    @abstractmethod
    def scene(self) -> SceneSpec:
        """The nominal scene. Object poses in it are the mean of the randomisation."""

    @abstractmethod
    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        """World poses for the graspable objects at reset, drawn from ``rng``."""

    @abstractmethod
    def success_condition(self, view: SceneView) -> bool:
        """Whether the goal condition holds in this instant (the env times ``success_hold_s``)."""

    def dense_goal(self, view: SceneView) -> DenseGoal | None:
        """The object ``reward_type="dense"`` shapes towards, and its distance to the goal.

        The default: the scene's first graspable object, with no goal distance (a task without
        a goal); None when nothing is graspable.
        """
        name = next((o.name for o in view.compiled.spec.objects if o.graspable), None)
        return None if name is None else DenseGoal(name)

    def goal_pose(self, name: str) -> Pose | None:
        """Where object ``name`` must end up, when the task defines one pose for it (a demo's
        goal does; a predicate over relations, such as "on the plate", does not)."""
        return None

    def default_reset_options(self) -> dict[str, Any]:
        """Reset options this task always wants (a caller's own options override them)."""
        return {}

    # Episode memory, for predicates over the episode's history (e.g. "held a pose in the
    # air for a while"). The env calls ``observe`` before each ``success_condition`` and
    # keeps ``memory()`` in its snapshots, so backtracking restores it.
    def reset_memory(self) -> None:  # noqa: B027 (optional hook)
        """Forget the episode so far (the env calls this at reset)."""

    def observe(self, view: SceneView, dt: float) -> None:  # noqa: B027 (optional hook)
        """See the state after a control step of ``dt`` seconds (and once at reset, dt 0)."""

    def memory(self) -> tuple[float, ...]:
        """The episode memory as numbers (empty for a task that keeps none)."""
        return ()

    def restore_memory(self, memory: tuple[float, ...]) -> None:
        """Restore ``memory()``'s output; an empty tuple means a fresh episode."""
        if memory:
            raise ValueError(f"task {self.info.name!r} keeps no episode memory, got {memory}")


class SceneOnlyTask(Task):
    """A task for an arbitrary scene spec: objects start where the spec puts them, no goal."""

    def __init__(self, spec: SceneSpec) -> None:
        self._spec = spec
        self.info = TaskInfo(
            name=spec.name,
            description=f"Manipulate the objects in scene '{spec.name}'.",
        )

    def scene(self) -> SceneSpec:
        return self._spec

    def sample_initial_poses(self, rng: np.random.Generator) -> dict[str, Pose]:
        return {o.name: o.T_world_object for o in self._spec.objects if o.graspable}

    def success_condition(self, view: SceneView) -> bool:
        return False
