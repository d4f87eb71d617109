"""Rewards: the sparse 0/1 success, or a staged dense reward in [0, 1].

The dense reward follows ManiSkill's staged pick-and-place rewards, with stages the task names
through ``Task.dense_goal`` (the object to handle and its distance to the goal)::

    reach   = 1 - tanh(REACH_SCALE_PER_M * |TCP - object's centre of mass|)
    grasped = 1 while both fingers touch the object, or once it is at its goal (distance 0),
              so letting go where success wants it costs nothing
    place   = 1 - tanh(PLACE_SCALE_PER_M * goal distance)          (0 for a task with no goal)
    reward  = (reach + grasped + place) / STAGES, and 1 once the task succeeds

so the reward only reaches 1 on success, and every stage before it is worth at most 1/4.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from demobridge_env.scene_view import SceneView
from demobridge_env.task import Task

REWARD_TYPES: tuple[str, ...] = ("sparse", "dense")
REACH_SCALE_PER_M = 5.0
PLACE_SCALE_PER_M = 5.0
STAGES = 4  # reach, grasped, place, success


@dataclass(frozen=True)
class RewardTerms:
    """The dense reward's stages, each in [0, 1] (``info["reward_terms"]``)."""

    reach: float
    grasped: float
    place: float
    success: float

    @property
    def total(self) -> float:
        if self.success:
            return 1.0
        return (self.reach + self.grasped + self.place) / STAGES

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def dense_terms(task: Task, view: SceneView, success: bool) -> RewardTerms:
    """The stages at the current state (``success``: the env's timed success)."""
    goal = task.dense_goal(view)
    if goal is None:
        return RewardTerms(0.0, 0.0, 0.0, float(success))
    body = view.compiled.object_body_ids[goal.object_name]
    reach_m = float(np.linalg.norm(view.tcp_pose().position - view.data.xipos[body]))
    at_goal = goal.goal_distance_m is not None and goal.goal_distance_m <= 0.0
    place = 0.0
    if goal.goal_distance_m is not None:
        place = 1.0 - float(np.tanh(PLACE_SCALE_PER_M * max(goal.goal_distance_m, 0.0)))
    return RewardTerms(
        reach=1.0 - float(np.tanh(REACH_SCALE_PER_M * reach_m)),
        grasped=float(at_goal or view.is_grasped(goal.object_name)),
        place=place,
        success=float(success),
    )
