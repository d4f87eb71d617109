"""The first pose of an object on the table: a coarse yaw search, then point-to-plane ICP.

Tabletop objects stand on the table, so the global alignment searches only yaw: for each of
``yaw_steps`` headings the model stands upright on ``z = 0`` (world frame) below the observed
points' footprint centre and a few upright ICP steps pull it in. The hypotheses are ranked by
``truncated_cost`` at the configured correspondence distance (not by fitness at the wide
coarse distance, where every hypothesis scores about 1), and the best is refined by a full
6-DoF ICP.

If that refined pose is upright (tilt under ``REST_TILT_RAD``) with its lowest point within
``geometry.rest_tolerance_m`` of the table, the object is standing on the table, and the
final refinement keeps it there (``resting``: yaw and horizontal translation only). Up to
``MAYBE_REST_M`` above the table it is standing too unless the free fit explains the points
clearly better (``FREE_MARGIN``): the reference frame shows objects at rest, and a plain cup's
biased depth lifted its free fit 13 mm (a yellow scan, whose rim SGBM fills in). Stereo
depth on a weakly textured object is biased (SGBM interpolates across the plain inside of a
cup, which reads centimetres nearer the camera), and a free fit follows that bias off the
table; contact with the table is a constraint the depth cannot override.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from perception.config import GeometryConfig
from perception.errors import GeometryError
from perception.geometry.icp import IcpResult, ObjectModel, icp, truncated_cost

MIN_POINTS = 30
REST_TILT_RAD = np.deg2rad(10.0)
_COARSE_ITERATIONS = 6
MAYBE_REST_M = 0.04  # a first fit up to this far above the table may be standing on it ...
FREE_MARGIN = 0.7  # ... unless the free fit's cost is under this share of the standing one


def _upright(yaw: float, xy: NDArray[np.float64], z_m: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = [xy[0], xy[1], z_m]
    return T


def standing_pose(
    model: ObjectModel, yaw: float, centre_xy: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The model standing upright on ``z = 0`` at ``yaw``, its centroid above ``centre_xy``."""
    T = _upright(yaw, np.zeros(2), -model.z_min_m)
    T[:2, 3] = centre_xy - (T[:3, :3] @ model.points.mean(axis=0))[:2]
    return T


def resting_pose(
    model: ObjectModel, T_world_object: NDArray[np.float64], tolerance_m: float
) -> NDArray[np.float64] | None:
    """``T_world_object`` set upright on ``z = 0`` (same yaw and x, y), or None when the pose
    is tilted or its lowest point is more than ``tolerance_m`` from the table."""
    R = T_world_object[:3, :3]
    if np.arccos(np.clip(R[2, 2], -1.0, 1.0)) > REST_TILT_RAD:
        return None
    if abs(T_world_object[2, 3] + model.z_min_m) > tolerance_m:
        return None
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return _upright(yaw, T_world_object[:2, 3], -model.z_min_m)


def fit_on_table(
    model: ObjectModel,
    observed_world: NDArray[np.float64],
    config: GeometryConfig,
    name: str,
    centre_xy: NDArray[np.float64] | None = None,
    penalty: Callable[[NDArray[np.float64]], float] | None = None,
) -> IcpResult:
    """``T_world_object`` of ``model`` best explaining ``observed_world`` (N, 3).

    ``penalty(T)`` is added to a pose's cost when the standing and the free fit compete:
    the free-space test of ``perception.visibility``, which a fit lifted by biased depth
    fails (the camera sees the table through where it puts the object's bottom)."""
    if len(observed_world) < MIN_POINTS:
        raise GeometryError(
            f"{name}: {len(observed_world)} depth points in its mask, at least {MIN_POINTS} "
            "are needed to fit its pose"
        )
    if config.yaw_steps < 1:
        raise GeometryError(f"{name}: no yaw hypothesis (geometry.yaw_steps is 0)")
    xy = centre_xy if centre_xy is not None else np.median(observed_world[:, :2], axis=0)
    z = -model.z_min_m + max(0.0, float(np.percentile(observed_world[:, 2], 1)))
    corr = 2.5 * config.max_correspondence_m
    hypotheses = []
    for yaw in np.linspace(0.0, 2 * np.pi, config.yaw_steps, endpoint=False):
        T0 = _upright(float(yaw), xy, z)
        result = icp(model, observed_world, T0, _COARSE_ITERATIONS, corr, dofs="upright")
        cost = truncated_cost(
            model, observed_world, result.T_world_object, config.max_correspondence_m
        )
        hypotheses.append((cost, result))
    best = min(hypotheses, key=lambda h: h[0])[1]
    refined = icp(
        model,
        observed_world,
        best.T_world_object,
        config.icp_iterations,
        config.max_correspondence_m,
    )
    rest = resting_pose(model, refined.T_world_object, max(config.rest_tolerance_m, MAYBE_REST_M))
    if rest is None:
        return refined
    standing = icp(
        model,
        observed_world,
        rest,
        config.icp_iterations,
        config.max_correspondence_m,
        dofs="resting",
    )
    if resting_pose(model, refined.T_world_object, config.rest_tolerance_m) is not None:
        return standing
    c = config.max_correspondence_m
    extra = penalty if penalty is not None else (lambda T: 0.0)
    free = truncated_cost(model, observed_world, refined.T_world_object, c)
    stand = FREE_MARGIN * truncated_cost(model, observed_world, standing.T_world_object, c)
    if free + extra(refined.T_world_object) < stand + extra(standing.T_world_object):
        return refined  # it explains the points clearly better: held up, not standing
    return standing
