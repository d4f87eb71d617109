"""How well a pose explains what the camera sees of the object's camera-facing surface.

ICP scores a pose by the observed points it explains, so a pose that puts part of the object
where the camera sees through to the table (or to a surface behind) costs nothing: a held cup
floating 4 cm above its true place, its visible points fitted to its rim, passes. The fix is
the free-space test of model-based trackers: project the model's camera-facing surface points
into the depth map; where the depth there is *farther* than the model point by more than a
margin, the camera sees through the place the pose says is solid. The share of such points
among those with depth (pixels the hand covers, or without depth, do not count: nearer depth
is an occluder, farther depth is a violation) is the pose's free-space violation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from perception.geometry.icp import ObjectModel

MARGIN_M = 0.012  # stereo noise at 0.7 m is about 3 mm; edges blur over a few pixels
VIOLATION_SLACK = 0.15  # a violation under this is a near pose's blur at the silhouette


@dataclass(frozen=True)
class FrameView:
    """One frame as the left camera saw it."""

    depth: NDArray[np.float32]  # (H, W) m, NaN where unknown
    K: NDArray[np.float64]
    T_cam_world: NDArray[np.float64]  # (4, 4)
    hidden: NDArray[np.bool_] | None = None  # (H, W) pixels an occluder (the hand) covers


@dataclass(frozen=True)
class Visibility:
    violation: float  # share of the checked points the camera sees through
    checked: int  # camera-facing model points inside the image with depth, not hidden
    facing: int  # camera-facing model points inside the image


def visibility(
    model: ObjectModel, T_world_object: NDArray[np.float64], view: FrameView, stride: int = 2
) -> Visibility:
    """The free-space violation of ``T_world_object`` in ``view`` (every ``stride``-th model
    point)."""
    T = view.T_cam_world @ T_world_object
    p = model.points[::stride] @ T[:3, :3].T + T[:3, 3]
    n = model.normals[::stride] @ T[:3, :3].T
    facing = (np.einsum("ij,ij->i", p, n) < 0) & (p[:, 2] > 0.05)
    p = p[facing]
    h, w = view.depth.shape
    u = np.round(view.K[0, 0] * p[:, 0] / p[:, 2] + view.K[0, 2]).astype(np.int64)
    v = np.round(view.K[1, 1] * p[:, 1] / p[:, 2] + view.K[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v, z = u[inside], v[inside], p[inside, 2]
    d = np.asarray(view.depth[v, u], np.float64)
    known = np.isfinite(d)
    if view.hidden is not None:
        known &= ~view.hidden[v, u]
    checked = int(known.sum())
    if not checked:
        return Visibility(0.0, 0, int(inside.sum()))
    behind = d[known] > z[known] + MARGIN_M
    return Visibility(float(behind.mean()), checked, int(inside.sum()))
