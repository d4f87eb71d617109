"""Geometry builders for planner tests."""

from __future__ import annotations

import numpy as np
from conftest import wall_centers


def wall_centers_list() -> list[list[float]]:
    return wall_centers().tolist()


def box_surface_spheres(half: np.ndarray, radius: float, count: int) -> np.ndarray:
    """``count`` sphere centres spread over a box surface, pulled in by ``radius``."""
    rng = np.random.default_rng(0)
    inner = half - radius
    areas = np.array([inner[1] * inner[2], inner[0] * inner[2], inner[0] * inner[1]])
    face = rng.choice(3, size=count, p=areas / areas.sum())
    pts = rng.uniform(-inner, inner, size=(count, 3))
    sign = rng.choice([-1.0, 1.0], size=count)
    pts[np.arange(count), face] = sign * inner[face]
    return pts
