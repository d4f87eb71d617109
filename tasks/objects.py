"""Objects the project builds from primitives: a mug, a cup, a plate and a milk carton.

Each builder returns the parts of an object in its own frame, whose origin is the centre of
the object's bottom face and whose +z axis points up.
"""

from __future__ import annotations

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import PartSpec


def _yaw(theta: float) -> np.ndarray:
    return np.array([np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)])


def cup_parts(
    radius_m: float, height_m: float, wall_m: float = 0.005, n_staves: int = 16
) -> tuple[PartSpec, ...]:
    """An open-top cylindrical shell: a bottom disc and a ring of box staves."""
    bottom_half = 0.004
    ring_radius = radius_m - wall_m / 2
    # Staves slightly wider than the chord so neighbours overlap and the wall has no gaps.
    half_width = 1.1 * ring_radius * np.tan(np.pi / n_staves)
    wall_half_height = (height_m - 2 * bottom_half) / 2
    parts = [
        PartSpec(
            kind="cylinder",
            size=(radius_m, bottom_half),
            T_object_part=Pose(np.array([0.0, 0.0, bottom_half])),
        )
    ]
    for i in range(n_staves):
        theta = 2 * np.pi * i / n_staves
        center = np.array(
            [ring_radius * np.cos(theta), ring_radius * np.sin(theta), height_m - wall_half_height]
        )
        parts.append(
            PartSpec(
                kind="box",
                size=(wall_m / 2, half_width, wall_half_height),
                T_object_part=Pose(center, _yaw(theta)),
            )
        )
    return tuple(parts)


def mug_parts(radius_m: float = 0.035, height_m: float = 0.09) -> tuple[PartSpec, ...]:
    """A cup with a loop handle on its +x side."""
    reach = 0.022  # how far the handle stands off the wall
    bar = PartSpec(
        kind="box",
        size=(0.004, 0.006, 0.024),
        T_object_part=Pose(np.array([radius_m + reach, 0.0, height_m / 2])),
    )
    spokes = tuple(
        PartSpec(
            kind="box",
            size=(reach / 2 + 0.002, 0.006, 0.004),
            T_object_part=Pose(np.array([radius_m + reach / 2, 0.0, height_m / 2 + dz])),
        )
        for dz in (-0.024, 0.024)
    )
    return (*cup_parts(radius_m, height_m), bar, *spokes)


def plate_parts(radius_m: float = 0.11, thickness_m: float = 0.012) -> tuple[PartSpec, ...]:
    return (
        PartSpec(
            kind="cylinder",
            size=(radius_m, thickness_m / 2),
            T_object_part=Pose(np.array([0.0, 0.0, thickness_m / 2])),
        ),
    )


def carton_parts(half_xy_m: float = 0.03, height_m: float = 0.18) -> tuple[PartSpec, ...]:
    """A milk carton: a square box (the 60 mm side fits the 80 mm gripper)."""
    return (
        PartSpec(
            kind="box",
            size=(half_xy_m, half_xy_m, height_m / 2),
            T_object_part=Pose(np.array([0.0, 0.0, height_m / 2])),
        ),
    )
