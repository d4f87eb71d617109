"""How far a rollout got, judged on the simulator alone (the same for every method).

The stages are cumulative (the paper's Table 2): **reach** (when the gripper first closes,
the TCP is inside the held object's hull or within ``reach_m`` of it, and no other object
was knocked away), **grasp** (within ``lift_window_s`` after closing the object is held and
has risen ``lift_m`` off where it started), **transport** (when the gripper opens again the
object is still held, within ``place_xy_m`` horizontally of where the demonstration put it
down), **place** (the task's success predicate held at some step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from retarget.coordinator.report import STAGES
from retarget.planner import object_hull
from retarget.rollout import Rollout

CLOSED = 0.5  # gripper commands above this close the gripper


@dataclass(frozen=True)
class StageConfig:
    reach_m: float = 0.02
    neighbour_moved_m: float = 0.03
    lift_m: float = 0.02
    lift_window_s: float = 3.0
    place_xy_m: float = 0.04


@dataclass(frozen=True)
class StageResult:
    reached: dict[str, bool]
    reason: str  # why the first missed stage was missed ("" when all were reached)

    @property
    def stage(self) -> str | None:
        got = [s for s in STAGES if self.reached[s]]
        return got[-1] if got else None


def _hull_gap(hull: trimesh.Trimesh, point: np.ndarray) -> float:
    """How far ``point`` lies outside a convex hull by its farthest face plane (<= 0 inside).

    Outside, this is a lower bound on the true distance, exact when a face is nearest."""
    normals = hull.face_normals
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0])
    return float((normals @ point - offsets).max())


def rollout_stages(
    rollout: Rollout,
    env: DemoBridgeEnv,
    held: str,
    T_world_object_place: Pose,
    config: StageConfig | None = None,
) -> StageResult:
    """Judge ``rollout`` (replayed state by state in ``env``, a fresh env of its scene)."""
    cfg = config or StageConfig()
    reached = dict.fromkeys(STAGES, False)
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    view = env.view
    names = list(rollout.object_names)
    k = names.index(held)

    def positions(i: int) -> np.ndarray:
        return rollout.environment_state[i].reshape(-1, 7)[:, :3]

    def at(i: int) -> None:
        env.set_state(rollout.state(i))

    closed = rollout.actions[:, 7] > CLOSED
    close_steps = np.flatnonzero(closed)
    result = StageResult(reached, "the gripper never closed")
    if not len(close_steps):
        return result
    c = int(close_steps[0])
    at(c)
    tcp_in_object = (
        view.object_pose(held).inverse().transform_points(view.tcp_pose().position[None])
    )
    gap = _hull_gap(object_hull(env.compiled, held), tcp_in_object[0])
    start = positions(0)
    others = [j for j in range(len(names)) if j != k]
    knocked = [
        names[j]
        for j in others
        if np.linalg.norm(positions(c)[j] - start[j]) > cfg.neighbour_moved_m
    ]
    if gap > cfg.reach_m or knocked:
        why = f"knocked {knocked}" if knocked else f"TCP {gap * 1e3:.0f} mm off the {held}"
        return StageResult(reached, f"reach: {why}")
    reached["reach"] = True
    window = round(cfg.lift_window_s / rollout.control_dt)
    lifted = False
    for i in range(c + 1, min(c + 1 + window, rollout.num_steps + 1)):
        if positions(i)[k, 2] - start[k, 2] >= cfg.lift_m:
            at(i)
            if view.is_grasped(held):
                lifted = True
                break
    if not lifted:
        return StageResult(reached, f"grasp: the {held} was not lifted while held")
    reached["grasp"] = True
    opened = np.flatnonzero(~closed[c:])
    if not len(opened):
        return StageResult(reached, "transport: the gripper never opened")
    o = c + int(opened[0])  # state before the opening command acts
    at(o)
    off = float(np.linalg.norm(positions(o)[k, :2] - T_world_object_place.position[:2]))
    if not view.is_grasped(held) or off > cfg.place_xy_m:
        why = "not held" if not view.is_grasped(held) else f"{off * 1e3:.0f} mm from the place"
        return StageResult(reached, f"transport: at release the {held} was {why}")
    reached["transport"] = True
    if not rollout.success:
        return StageResult(reached, "place: the task's success never held")
    reached["place"] = True
    return StageResult(reached, "")
