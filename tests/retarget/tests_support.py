"""Geometry builders for planner tests."""

from __future__ import annotations

import numpy as np

WALL_RADIUS_M = 0.02


def wall_centers() -> np.ndarray:
    # Wide and tall enough that the only way across is over the top.
    xs, zs = np.arange(0.15, 0.951, 0.04), np.arange(0.02, 0.501, 0.04)
    return np.array([[x, 0.0, z] for x in xs for z in zs])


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
