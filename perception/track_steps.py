"""The steps of object tracking (``perception.tracking``): which depth points may belong to
the object, one frame's ICP from a predicted pose and its gate, and the re-detection of a
lost object from yaw hypotheses."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from perception.config import TrackingConfig
from perception.geometry.fit import resting_pose, standing_pose
from perception.geometry.icp import Dofs, IcpResult, ObjectModel, icp, score, truncated_cost

MAX_POINTS = 1000
_REDETECT_YAWS = 12
AMBIGUITY_MARGIN = 0.15
DISTINCT_M = 0.01
NEAR_M = 0.02  # a tracked frame takes the points this far beyond the object's reach
STILL_M = 0.002  # a standing fit this close to where it stood ...
STILL_DEG = 1.5  # ... and turned less than this has not moved
JUMP_M, JUMP_DEG = 0.003, 3.0  # an untouched standing object's fit moving more is refused
LIFT_MARGIN = 0.7  # a touched object's free fit wins only at this share of the standing cost
ON_TABLE_M = 0.002  # ... while the prediction stands this near the table


Others = Callable[[int], Sequence[tuple[ObjectModel, NDArray[np.float64]]]]


def select_points(
    points_world: NDArray[np.float64],
    centre: NDArray[np.float64],
    radius_m: float,
    hand_world: NDArray[np.float64] | None,
    config: TrackingConfig,
    table_inlier_m: float,
    rng: np.random.Generator,
    others: Sequence[tuple[ObjectModel, NDArray[np.float64]]] = (),
    below: bool = False,
) -> NDArray[np.float64]:
    """The depth points that may belong to the object near ``centre``; with ``below``, also
    those under that ball down to the table (a lost object may have been set down)."""
    offset = points_world - centre
    near = np.linalg.norm(offset, axis=1) < radius_m
    if below:
        near |= (np.linalg.norm(offset[:, :2], axis=1) < radius_m) & (offset[:, 2] < 0.0)
    pts = points_world[near & (points_world[:, 2] > table_inlier_m)]
    if hand_world is not None and len(pts):
        hand = hand_world[np.isfinite(hand_world).all(axis=1)]
        if len(hand):
            d, _ = cKDTree(hand).query(pts)
            pts = pts[d > config.hand_clearance_m]
    for model, T in others:  # drop the points on the other objects
        if len(pts):
            d, _ = model.tree.query((pts - T[:3, 3]) @ T[:3, :3], distance_upper_bound=0.01)
            pts = pts[~np.isfinite(d)]
    if len(pts) > MAX_POINTS:
        pts = pts[rng.choice(len(pts), MAX_POINTS, replace=False)]
    return pts


def rotation_prior(config: TrackingConfig) -> float:
    return float((config.point_sigma_m / np.radians(config.rotation_sigma_deg)) ** 2)


def refine(
    model: ObjectModel, pts: NDArray, T0: NDArray, config: TrackingConfig, prior: bool = True
) -> IcpResult:
    lam = rotation_prior(config) if prior else 0.0
    wide = icp(model, pts, T0, 5, 3.0 * config.max_correspondence_m, rotation_prior_m2=lam)
    return icp(
        model,
        pts,
        wide.T_world_object,
        config.icp_iterations,
        config.max_correspondence_m,
        rotation_prior_m2=lam,
    )


def turn_deg(T_a: NDArray, T_b: NDArray) -> float:
    cos = (np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def passes(result: IcpResult, n_points: int, config: TrackingConfig) -> bool:
    return (
        n_points >= config.min_points
        and result.fitness >= config.min_fitness
        and result.residual_m <= config.max_residual_m
    )


def shape_moved_m(model: ObjectModel, T_a: NDArray, T_b: NDArray) -> float:
    """How far the shape moves between two poses: the 95th percentile distance of the model's
    points at ``T_b`` to its surface at ``T_a`` (about 0 for a symmetry; a handle's
    displacement for a mug turned about its axis, which a mean would dilute)."""
    pts = model.points @ (T_a[:3, :3].T @ T_b[:3, :3]).T + T_a[:3, :3].T @ (T_b[:3, 3] - T_a[:3, 3])
    d, _ = model.tree.query(pts)
    return float(np.percentile(d, 95))


def redetect(
    model: ObjectModel,
    pts: NDArray,
    last: NDArray,
    config: TrackingConfig,
    seeds: Sequence[NDArray] = (),
    penalty: Callable[[NDArray], float] | None = None,
    standing: bool = False,
) -> IcpResult | None:
    """The best of the ``seeds`` (refined with the rotation prior; the pose the hand's motion
    predicts, say) and yaw hypotheses about ``last`` (and, when ``last`` is not standing on
    the table, the object standing upright under the points at each yaw: a carried object
    lost on its way down has been set down since; with ``standing``, only the object
    standing where ``last`` stands, at each yaw), or None when two hypotheses that pass
    the gate explain the points about as well (within ``AMBIGUITY_MARGIN`` of the cost) but
    put the object's shape in different places (``shape_moved_m`` over ``DISTINCT_M``): the
    yaw of a round body whose handle is hidden, say. A true symmetry (the shape does not move)
    is not ambiguous: its hypotheses are the same shape. ``penalty(T)`` is added to a
    hypothesis's cost (``inf`` rejects it): the free-space violation, say."""
    centroid = model.points.mean(axis=0)
    below = (last[:3, :3] @ centroid + last[:3, 3])[:2]  # right below where it was lost
    if standing:
        hypotheses: list[IcpResult] = []
        standing_at = [below]
    else:
        hypotheses = [refine(model, pts, seed, config) for seed in seeds]
        hypotheses.append(refine(model, pts, last, config, prior=False))
        standing_at = []
        if resting_pose(model, last, config.rest_tolerance_m) is None:
            # lost in the air, it may have been set down since: try it standing under the
            # points that are no higher than it is, and right below where it was lost
            low = pts[pts[:, 2] < float(np.ptp(model.points[:, 2])) + DISTINCT_M]
            if len(low) >= config.min_points:
                standing_at = [np.median(low[:, :2], axis=0), below]
    centre = np.median(pts, axis=0) - last[:3, :3] @ centroid
    c, iterations = config.max_correspondence_m, config.icp_iterations
    for yaw in np.linspace(0.0, 2 * np.pi, _REDETECT_YAWS, endpoint=False):
        if not standing:
            T0 = last.copy()
            T0[:3, :3] = Rotation.from_euler("z", yaw).as_matrix() @ last[:3, :3]
            T0[:3, 3] = centre
            hypotheses.append(refine(model, pts, T0, config, prior=False))
        for xy in standing_at:
            S = standing_pose(model, float(yaw), xy)
            wide = icp(model, pts, S, 5, 3.0 * c, dofs="resting")
            hypotheses.append(icp(model, pts, wide.T_world_object, iterations, c, dofs="resting"))
    # each is gated, as a tracked frame is, on the points around it (the search region holds
    # the hand's and arm's points too, which no pose of the object explains) and costed on
    # the points around any that pass: one set for all, so the costs compare
    reach = float(np.max(np.linalg.norm(model.points - centroid, axis=1))) + NEAR_M
    passing, around = [], np.zeros(len(pts), bool)
    for h in hypotheses:
        T = h.T_world_object
        near = np.linalg.norm(pts - (T[:3, :3] @ centroid + T[:3, 3]), axis=1) < reach
        h = score(model, pts[near], T, c)
        if passes(h, int(near.sum()), config):
            passing.append(h)
            around |= near
    scored = []
    for h in passing:
        cost = truncated_cost(model, pts[around], h.T_world_object, c)
        cost += penalty(h.T_world_object) if penalty is not None else 0.0
        if np.isfinite(cost):
            scored.append((cost, h))
    if not scored:
        return None
    best_cost, best = min(scored, key=lambda x: x[0])
    for cost, h in scored:
        close = cost <= best_cost * (1.0 + AMBIGUITY_MARGIN) + 1e-9
        if close and shape_moved_m(model, best.T_world_object, h.T_world_object) > DISTINCT_M:
            return None
    return best


def touched(model: ObjectModel, T: NDArray, hand_world: NDArray | None, touch_m: float) -> bool:
    if hand_world is None:
        return False
    hand = hand_world[np.isfinite(hand_world).all(axis=1)]
    if not len(hand):
        return False
    d, _ = model.tree.query((hand - T[:3, 3]) @ T[:3, :3])
    return bool(d.min() < touch_m)


def _away(hand_world: NDArray | None) -> bool:
    """Whether the hand is seen at all (then ``touched`` False means it is away)."""
    return hand_world is not None and bool(np.isfinite(hand_world).all())


def moved_m(T_a: NDArray, T_b: NDArray) -> float:
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))


def step(
    model: ObjectModel,
    pts: NDArray,
    pred: NDArray,
    hand_world: NDArray | None,
    config: TrackingConfig,
    reference: NDArray | None = None,
) -> list[tuple[IcpResult, float]]:
    """The fits of one prediction that pass the gate (fitness, residual, point count, and a
    turn of at most ``max_rotation_step_deg`` from ``reference``, the last pose known, or
    else from ``pred``: a hand frame's prediction can be turned wrongly itself), each with
    the weight its cost is taken at.

    An object standing within ``rest_tolerance_m`` of the table is refined standing on it,
    touched or not: a hand resting on a mug does not lift it. Untouched, its yaw and
    horizontal position are refined; touched, only its position (a yaw the points hardly
    observe under the hand would wander; the hand's own motion is a second prediction, so a
    hand that turns the object turns it). When that moves it less than ``STILL_M`` and
    ``STILL_DEG``, it did not move: an object at rest stays at rest without evidence, so
    noise does not random-walk it. With the hand seen away from it, only the standing fit is
    tried, and one that jumps by more than ``JUMP_M`` or ``JUMP_DEG`` is refused (no fit: the
    tracker keeps it where it stood): something else's points pulled it, since nothing moved
    it.

    With no hand information at all (``hand_world`` None), an object that still stands is
    done. Otherwise it is also refined freely: a hand the detector missed in this frame (NaN
    keypoints) may be lifting it, and a lift that only the standing fit's failure reveals is
    found centimetres late. When
    the prediction stands on the table (within ``ON_TABLE_M``), the standing fit's cost is
    weighed at ``LIFT_MARGIN``: the free fit wins only when it explains the points clearly
    better (the object is being lifted). A prediction in the air gets no such preference, so
    a descending object is not snapped down early. A free fit of an untouched object that
    ends near the table is refined standing again."""
    lam = rotation_prior(config)
    c, iterations = config.max_correspondence_m, config.icp_iterations
    is_touched = touched(model, pred, hand_world, config.touch_m)
    out: list[tuple[IcpResult, float]] = []
    rest = resting_pose(model, pred, config.rest_tolerance_m)
    if rest is not None:
        dofs: Dofs = "sliding" if is_touched else "resting"
        fit = icp(model, pts, rest, iterations, c, dofs=dofs, rotation_prior_m2=lam)
        if _away(hand_world) and not is_touched:  # nothing moves it: it stands, or no fit
            jumped = (
                moved_m(rest, fit.T_world_object) > JUMP_M
                or turn_deg(rest, fit.T_world_object) > JUMP_DEG
            )
            if jumped or not passes(fit, len(pts), config):
                return []
            if moved_m(rest, fit.T_world_object) < STILL_M:
                if turn_deg(rest, fit.T_world_object) < STILL_DEG:
                    fit = score(model, pts, rest, c)
            return [(fit, 1.0)]
        if passes(fit, len(pts), config):
            still = moved_m(rest, fit.T_world_object) < STILL_M
            if still and turn_deg(rest, fit.T_world_object) < STILL_DEG:
                fit = score(model, pts, rest, c)
            if hand_world is None and turn_deg(pred, fit.T_world_object) < 1:
                return [(fit, 1.0)]  # no hand to lift it, still where it stood: the cheap path
            on_table = abs(pred[2, 3] + model.z_min_m) < ON_TABLE_M
            out.append((fit, LIFT_MARGIN if on_table else 1.0))
    result = refine(model, pts, pred, config)
    if not passes(result, len(pts), config):
        return out
    since = pred if reference is None else reference
    if turn_deg(since, result.T_world_object) > config.max_rotation_step_deg:
        return out
    out.append((result, 1.0))
    if is_touched or touched(model, result.T_world_object, hand_world, config.touch_m):
        return out
    rest = resting_pose(model, result.T_world_object, config.rest_tolerance_m)
    if rest is not None:
        fit = icp(model, pts, rest, iterations, c, dofs="resting", rotation_prior_m2=lam)
        if passes(fit, len(pts), config):
            out.append((fit, LIFT_MARGIN))
    return out
