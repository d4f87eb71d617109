"""``--place-robot auto``: where on the table's edge the Panda's base best reaches the demo.

A recording's world is the camera's or the table's, so a scene made from one may not say
where the robot stands. Candidates are base poses along all four table edges, every
``EDGE_STEP_M``, ``EDGE_INSET_M`` inside the edge on the table top, facing across the table
(the base's x axis along the inward normal). Each is scored on the demonstrated object
positions (every valid frame of every object the demo moves, thinned): the share of them
whose distance from the shoulder lies in the comfortable shell ``COMFORT_MIN_M`` ..
``COMFORT_MAX_M``; the start and goal poses count ``ENDPOINT_WEIGHT`` times more, because
they must be reached. A candidate closer than ``BASE_CLEARANCE_M`` (in the table plane) to
any object's start or goal is dropped. Ties go to the candidate nearest the paths' centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot.reach import SHOULDER_M
from demobridge_env.scene.spec import SceneSpec
from tasks.common import yaw_pose

EDGE_STEP_M = 0.025
EDGE_INSET_M = 0.12
COMFORT_MIN_M = 0.3
COMFORT_MAX_M = 0.7
ENDPOINT_WEIGHT = 10.0
BASE_CLEARANCE_M = 0.22
MAX_POINTS = 400


@dataclass(frozen=True)
class Placement:
    T_world_base: Pose
    score: float  # weighted share of demonstrated positions in the comfortable shell
    candidates: int

    def to_dict(self) -> dict[str, object]:
        return {
            "mode": "auto",
            "base": {
                "position": np.round(self.T_world_base.position, 4).tolist(),
                "quat_wxyz": np.round(self.T_world_base.quat_wxyz, 6).tolist(),
            },
            "score": round(self.score, 4),
            "candidates": self.candidates,
        }


def _edge_candidates(spec: SceneSpec) -> list[Pose]:
    cx, cy = spec.table.center_xy_m
    hx, hy = (s / 2 - EDGE_INSET_M for s in spec.table.size_xy_m)
    z = spec.table.height_m
    out = []
    for sign in (-1.0, 1.0):
        for y in np.arange(-hy, hy + 1e-9, EDGE_STEP_M):  # the edges at x = cx -/+ hx
            out.append(yaw_pose(cx + sign * hx, float(cy + y), z, 0.0 if sign < 0 else np.pi))
        for x in np.arange(-hx, hx + 1e-9, EDGE_STEP_M):  # the edges at y = cy -/+ hy
            out.append(
                yaw_pose(float(cx + x), cy + sign * hy, z, np.pi / 2 if sign < 0 else -np.pi / 2)
            )
    return out


def _demo_points(demo: Demo, moved: list[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Thinned path positions and the start and end positions of the moved objects."""
    paths, ends = [], []
    for name in moved:
        p = demo.object_poses[name][demo.object_valid[name], :3]
        paths.append(p[:: max(1, len(p) * len(moved) // MAX_POINTS)])
        ends += [np.median(p[:10], axis=0), np.median(p[-10:], axis=0)]
    return np.concatenate(paths), np.array(ends)


def _comfortable(p: NDArray[np.float64], shoulder: NDArray[np.float64]) -> NDArray[np.bool_]:
    r = np.linalg.norm(p - shoulder, axis=1)
    return np.asarray((r >= COMFORT_MIN_M) & (r <= COMFORT_MAX_M))


def auto_base(spec: SceneSpec, demo: Demo, moved: list[str]) -> Placement:
    """The best base pose on the table's edge for the demonstrated paths of ``moved``."""
    if not moved:
        raise DemoBridgeError("--place-robot auto needs a demo in which an object moves")
    path, ends = _demo_points(demo, moved)
    keep_out = np.concatenate(
        [ends[:, :2], np.array([o.T_world_object.position[:2] for o in spec.objects])]
    )
    centroid = path.mean(axis=0)
    best: tuple[float, float, Pose] | None = None
    candidates = _edge_candidates(spec)
    for base in candidates:
        if np.min(np.linalg.norm(keep_out - base.position[:2], axis=1)) < BASE_CLEARANCE_M:
            continue
        shoulder = base.position + np.array([0.0, 0.0, SHOULDER_M])

        score = (
            _comfortable(path, shoulder).sum()
            + ENDPOINT_WEIGHT * _comfortable(ends, shoulder).sum()
        ) / (len(path) + ENDPOINT_WEIGHT * len(ends))
        tie = -float(np.linalg.norm(centroid[:2] - base.position[:2]))
        if best is None or (score, tie) > (best[0], best[1]):
            best = (float(score), tie, base)
    if best is None:
        raise DemoBridgeError(
            f"--place-robot auto: no place on the table's edge keeps {BASE_CLEARANCE_M:.2f} m "
            "from every object; place the robot in the scene spec (robot.base)"
        )
    return Placement(best[2], best[0], len(candidates))
