"""Free spots on the table: footprints (circles) that keep a gap from every other one."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from retarget.augment.region import ReachRegion

SPOT_TRIES = 64  # draws from the region per object before the placement starts over


@dataclass(frozen=True)
class Footprint:
    name: str
    xy: NDArray[np.float64]
    radius_m: float


def clear_of(
    xy: NDArray[np.float64], radius_m: float, others: Sequence[Footprint], gap_m: float
) -> bool:
    """Whether a footprint at ``xy`` keeps ``gap_m`` from every one of ``others``."""
    if not others:
        return True
    centers = np.array([o.xy for o in others])
    radii = np.array([o.radius_m for o in others])
    return bool(np.all(np.hypot(*(centers - xy).T) >= radius_m + radii + gap_m))


def free_spot(
    rng: np.random.Generator,
    region: ReachRegion,
    radius_m: float,
    others: Sequence[Footprint],
    gap_m: float,
) -> NDArray[np.float64] | None:
    """A spot of ``region`` clear of ``others``, or None after ``SPOT_TRIES`` draws."""
    for _ in range(SPOT_TRIES):
        xy = region.sample(rng, SPOT_TRIES)
        if xy is not None and clear_of(xy, radius_m, others, gap_m):
            return xy
    return None


def moved_pose(T_world_object: Pose, xy: NDArray[np.float64], z: float, yaw_rad: float) -> Pose:
    """The pose moved to ``(xy, z)`` and turned by ``yaw_rad`` about the vertical."""
    turn = np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])
    turned = Pose(quat_wxyz=turn) @ T_world_object
    return Pose(np.array([xy[0], xy[1], z]), turned.quat_wxyz)
