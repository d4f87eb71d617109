"""Demonstrated paths made reproducible, and how much that changed them.

Two documented rules alter a demonstrated object path before the robot follows it:

1. **Touch-downs.** A person may set the object down while still holding it (a touch-down
   inside one hold). The robot carries it through instead: between the path's first rise
   above and last return below ``floor + TOUCHDOWN_CLEARANCE_M`` (the floor is the lower of
   its start and place heights), no nearly upright pose goes lower than that.
2. **Out of reach.** A pose whose grasp point (the TCP) lies outside the arm's reachable
   shell (``demobridge_env.robot.reach``: ``REACH_MIN_M``..``REACH_MAX_M`` from the
   shoulder) is replaced by the nearest pose on that shell along the ray from the shoulder,
   keeping the demonstrated orientation. If the planner still cannot follow, the
   coordinator's looser options take over (goal-only routes, a pause raised or tilted less,
   and last the pause left out), and ``path_fidelity`` says so.

``path_fidelity`` compares the executed object path with the demonstrated one: nDTW
(``retarget.metrics.ndtw``) against the demonstration and against its reachable version (the
rules above applied: what physics allows, so the gap between the two is the rules' share),
the largest deviation, the share of demonstrated poses the rules altered and by how much, the
demonstrated vs executed peak tilt, and the time stretch (the robot's carry over the person's,
the arm being slower than a hand).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.robot.reach import reach_offsets
from retarget.coordinator.checks import path_deviation_m, peak_tilt_rad
from retarget.coordinator.paths import thin
from retarget.metrics import ndtw
from tasks.poses import tilts_rad

TOUCHDOWN_CLEARANCE_M = 0.03
TOUCHDOWN_MAX_TILT_RAD = np.deg2rad(20.0)  # only a nearly upright object is set down
FIDELITY_POINTS = 200  # both paths are thinned to at most this many points for nDTW


def lift_touchdowns(path: NDArray[np.float64], floor_z: float) -> NDArray[np.float64]:
    """Rule 1: ``path (N, 7)`` with its nearly upright middle poses kept
    ``TOUCHDOWN_CLEARANCE_M`` above the floor (a tilted object's origin may dip lower
    without touching anything: a pour turns about the spout)."""
    level = floor_z + TOUCHDOWN_CLEARANCE_M
    above = np.flatnonzero(path[:, 2] >= level)
    out = path.copy()
    if len(above) >= 2:
        middle = np.zeros(len(path), dtype=bool)
        middle[int(above[0]) : int(above[-1]) + 1] = True
        low = middle & (path[:, 2] < level) & (tilts_rad(path) < TOUCHDOWN_MAX_TILT_RAD)
        out[low, 2] = level
    return out


def reachable_object_path(
    object_path: NDArray[np.float64], T_object_tcp: Pose, T_world_base: Pose
) -> NDArray[np.float64]:
    """The object path with rule 2 applied at its grasp point (orientations kept)."""
    R = np.array([Pose(quat_wxyz=q).rotation_matrix() for q in object_path[:, 3:]])
    tcp = object_path[:, :3] + R @ T_object_tcp.position
    out = object_path.copy()
    out[:, :3] += reach_offsets(tcp, T_world_base)
    return out


@dataclass(frozen=True)
class PathFidelity:
    ndtw: float
    ndtw_reachable: float  # against the demonstrated path after the rules above
    max_deviation_m: float  # the farthest demonstrated point from the executed path
    altered_fraction: float  # of demonstrated poses moved by the rules above
    max_alteration_m: float
    demo_peak_tilt_deg: float
    executed_peak_tilt_deg: float
    followed_demo: bool  # False: the goal-only route carried the object
    time_stretch: float | None = None  # executed carry duration / demonstrated hold

    def to_dict(self) -> dict[str, float | bool | None]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def path_fidelity(
    demonstrated: NDArray[np.float64],
    altered: NDArray[np.float64],
    executed: NDArray[np.float64],
    followed_demo: bool,
    demonstrated_s: float | None = None,
    executed_s: float | None = None,
) -> PathFidelity:
    """Object paths ``(N, 7)`` as demonstrated, as altered and ``(M, 7)`` as executed, and
    how long the person held the object and the robot carried it (both or neither)."""
    moved = np.linalg.norm(altered[:, :3] - demonstrated[:, :3], axis=1)
    ref, got = thin(demonstrated[:, :3], FIDELITY_POINTS), thin(executed[:, :3], FIDELITY_POINTS)
    stretch = None
    if demonstrated_s and executed_s is not None and demonstrated_s > 0:
        stretch = float(executed_s / demonstrated_s)
    return PathFidelity(
        ndtw=ndtw(ref, got),
        ndtw_reachable=ndtw(thin(altered[:, :3], FIDELITY_POINTS), got),
        max_deviation_m=path_deviation_m(ref, got),
        altered_fraction=float(np.mean(moved > 1e-4)),
        max_alteration_m=float(moved.max()),
        demo_peak_tilt_deg=float(np.rad2deg(peak_tilt_rad(demonstrated[:, 3:]))),
        executed_peak_tilt_deg=float(np.rad2deg(peak_tilt_rad(executed[:, 3:]))),
        followed_demo=followed_demo,
        time_stretch=stretch,
    )
