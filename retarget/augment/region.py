"""Where on the table an object may be put so that the Panda can grasp it.

The region is an annulus sector around the robot's base, clipped to the table:

- outer radius: the horizontal radius at which the reachable shell of
  ``demobridge_env.robot.reach`` (distance ``REACH_MIN_M`` .. ``REACH_MAX_M`` from the
  shoulder) meets the plane half-way up the object, where a hand holds it;
- inner radius: the larger of that shell's inner circle on the same plane and the robot's base
  (its ``link0`` and ``link1`` collision spheres, which turn about the base axis) plus the
  object's own footprint radius and the gap;
- the sector: within ``max_azimuth_rad`` of the base's forward (+x) axis, i.e. in front of it;
- the table: the object's whole footprint on the table top.

Both radii are moved inwards by ``reach_margin_m``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.robot.panda import load_sphere_table
from demobridge_env.robot.reach import REACH_MAX_M, REACH_MIN_M, shoulder
from demobridge_env.scene.spec import SceneSpec
from retarget.augment.footprint import Extent

BASE_BODIES = ("link0", "link1")


@cache
def base_radius_m() -> float:
    """How far the robot's base and first link reach out horizontally from the base axis."""
    table = load_sphere_table()
    radii = [
        float(np.max(np.hypot(*table.centers_local[idx, :2].T) + table.radii[idx]))
        for idx in (table.sphere_indices(b) for b in BASE_BODIES)
    ]
    return max(radii)


@dataclass(frozen=True)
class ReachRegion:
    """Spots for one object's origin (world xy): an annulus sector clipped to the table."""

    center_xy: NDArray[np.float64]  # the base axis
    forward_yaw_rad: float  # the base's +x axis
    r_min_m: float
    r_max_m: float
    max_azimuth_rad: float
    xy_min: NDArray[np.float64]  # the table top, shrunk by the object's footprint
    xy_max: NDArray[np.float64]

    @property
    def empty(self) -> bool:
        return bool(self.r_min_m >= self.r_max_m or np.any(self.xy_min >= self.xy_max))

    def contains(self, xy: NDArray[np.float64]) -> bool:
        d = np.asarray(xy, dtype=np.float64) - self.center_xy
        r = float(np.hypot(*d))
        azimuth = _wrap(float(np.arctan2(d[1], d[0])) - self.forward_yaw_rad)
        return bool(
            self.r_min_m <= r <= self.r_max_m
            and abs(azimuth) <= self.max_azimuth_rad
            and np.all(xy >= self.xy_min)
            and np.all(xy <= self.xy_max)
        )

    def sample(self, rng: np.random.Generator, tries: int) -> NDArray[np.float64] | None:
        """A spot drawn uniformly over the region's area, or None after ``tries`` misses."""
        for _ in range(tries):
            r = np.sqrt(rng.uniform(self.r_min_m**2, self.r_max_m**2))
            a = self.forward_yaw_rad + rng.uniform(-self.max_azimuth_rad, self.max_azimuth_rad)
            xy = self.center_xy + r * np.array([np.cos(a), np.sin(a)])
            if np.all(xy >= self.xy_min) and np.all(xy <= self.xy_max):
                return xy
        return None

    def describe(self) -> dict[str, Any]:
        """A JSON-able summary."""
        return {
            "center_xy": np.round(self.center_xy, 4).tolist(),
            "r_min_m": round(self.r_min_m, 4),
            "r_max_m": round(self.r_max_m, 4),
            "max_azimuth_rad": round(self.max_azimuth_rad, 4),
            "xy_min": np.round(self.xy_min, 4).tolist(),
            "xy_max": np.round(self.xy_max, 4).tolist(),
        }


def reach_region(
    spec: SceneSpec, extent: Extent, *, gap_m: float, margin_m: float, max_azimuth_rad: float
) -> ReachRegion:
    """The region for an object of ``extent`` standing on the table of ``spec``."""
    T_world_base = spec.robot.T_world_base
    table = spec.table
    hold_z = table.height_m + extent.bottom_m + 0.5 * extent.height_m
    dz = float(shoulder(T_world_base)[2] - hold_z)
    r_max = float(np.sqrt(max(REACH_MAX_M**2 - dz**2, 0.0)))
    r_shell_min = float(np.sqrt(max(REACH_MIN_M**2 - dz**2, 0.0)))
    r_min = max(r_shell_min, base_radius_m() + extent.radius_m + gap_m)
    R = T_world_base.rotation_matrix()
    half = 0.5 * np.asarray(table.size_xy_m)
    center = np.asarray(table.center_xy_m)
    return ReachRegion(
        center_xy=T_world_base.position[:2].copy(),
        forward_yaw_rad=float(np.arctan2(R[1, 0], R[0, 0])),
        r_min_m=r_min + margin_m,
        r_max_m=r_max - margin_m,
        max_azimuth_rad=max_azimuth_rad,
        xy_min=center - half + extent.radius_m,
        xy_max=center + half - extent.radius_m,
    )


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)
