"""Object 6D tracking over the recording, through the hand's grasp.

Each frame starts from predictions of the object's pose: its last good pose moved on at its
last velocity and, while a hand touches it, the pose the hand's own motion carries it to (the
object's pose in the hand frame, ``perception.hand_motion``, kept from the last good frame).
The depth points near the prediction are taken, minus the table, the points on other
objects, the pixels the hand's silhouette covers (``perception.hand_mask``, drawn from its
2D landmarks) and the points within ``hand_clearance_m`` of a hand keypoint. A carried
object is refined from both predictions (a detector's hand frame can be centimetres off),
and a hand prediction that would move it faster than ``MAX_SPEED_M_S`` is a misdetection,
dropped. Every ``AUDIT_S`` the yaw of a standing object is re-examined (``_audit_yaw``): a
first fit made while the hand hid a mug's handle is turned round once the handle shows. ICP
refines each prediction (``track_steps.step``); a refinement passes the gate on its fitness,
residual, point count and turn, and then on the free-space test (``perception.visibility``):
a pose whose camera-facing surface the camera sees through (depth farther than the model)
by more than ``max_violation`` is rejected (when at least ``MIN_CHECKED`` of its points
could be checked; fewer weigh in proportionally). The pass with the lowest truncated cost
plus ``violation_weight`` times its violation beyond ``VIOLATION_SLACK`` is the frame's pose
(below the slack, a near pose's silhouette edges and depth noise decide nothing). For a
carried object it is fused with the hand's prediction, the fit on ``n`` points weighing ``n / (n +
FUSE_POINTS)``: a cup 60% covered, with depth on a few dozen points of its plain side, is
placed mostly by the hand.

A frame where no prediction passes is bridged when the cause is plain: an object that no
hand touches and that stands on the table stays where it stands (for as long as it is
hidden: nothing moves it), and a held object follows the hand for at most ``bridge_s``
seconds; the frame is valid and marked bridged. Past that,
or with nothing to follow, the frame is invalid, the pose is held, and every ``lost_after``
invalid frames in a row the object is re-detected around the hand's prediction and the last
good pose (``track_steps.redetect``). Spans bridged or lost are reported per object.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from perception.config import TrackingConfig
from perception.geometry.fit import resting_pose
from perception.geometry.icp import IcpResult, ObjectModel, truncated_cost
from perception.track_steps import Others, moved_m, redetect, select_points, step, touched
from perception.visibility import VIOLATION_SLACK, FrameView, visibility


@dataclass(frozen=True)
class ObjectTrack:
    T_world_object: NDArray[np.float64]  # (T, 4, 4); held through invalid frames
    valid: NDArray[np.bool_]  # (T,)
    fitness: NDArray[np.float64]  # (T,)
    residual_m: NDArray[np.float64]  # (T,)
    bridged: NDArray[np.bool_] | None = None  # (T,) valid, but predicted, not measured

    def lost_spans(self) -> list[list[int]]:
        """``[first, last]`` frame ranges where the track was not valid."""
        return _spans(~self.valid)

    def bridged_spans(self) -> list[list[int]]:
        return _spans(self.bridged) if self.bridged is not None else []


def _spans(mask: NDArray[np.bool_]) -> list[list[int]]:
    spans: list[list[int]] = []
    for i, on in enumerate(mask):
        if not on:
            continue
        if spans and spans[-1][1] == i - 1:
            spans[-1][1] = i
        else:
            spans.append([i, i])
    return spans


HOLD_BLEND = 0.15
HAND_DOUBT = 1.3  # a standing object follows the touching hand at this share of the cost
MIN_CHECKED = 40  # the free-space test rejects a pose only on this many checked points
FUSE_POINTS = 150  # a carried object's fit on n points counts n / (n + this) against the hand's
BELOW_TABLE_M = 0.005  # a pose sinking deeper into the table is not a pose
AUDIT_S = 0.5  # a standing object's yaw is re-examined this often
AUDIT_MARGIN = 0.7  # ... and turned only to a yaw explaining the points this much better
MAX_SPEED_M_S = 2.5  # faster than a hand carries anything: a hand prediction this far is wrong


def _blend(T_a: NDArray, T_b: NDArray, s: float) -> NDArray[np.float64]:
    """``T_a`` moved a share ``s`` of the way to ``T_b``."""
    return (Pose.from_matrix(T_a).interpolate(Pose.from_matrix(T_b), s)).as_matrix()


@dataclass
class _State:
    last: NDArray[np.float64]
    velocity: NDArray[np.float64]
    T_hand_object: NDArray[np.float64] | None = None
    misses: int = 0
    bridged: int = 0


class _Frame:
    """One frame's inputs to the tracker."""

    def __init__(
        self,
        model: ObjectModel,
        config: TrackingConfig,
        hand: NDArray | None,
        hand_T: NDArray | None,
        view: FrameView | None,
    ) -> None:
        self.model, self.config, self.hand, self.view = model, config, hand, view
        self.hand_T = hand_T if hand_T is not None and np.isfinite(hand_T).all() else None

    def penalty(self, T: NDArray) -> float:
        """The free-space violation, weighted; ``inf`` for a pose the camera sees through
        too much or that sinks into the table."""
        low = float((self.model.points[::10] @ T[2, :3] + T[2, 3]).min())
        if low < -BELOW_TABLE_M:
            return float("inf")
        if self.view is None:
            return 0.0
        vis = visibility(self.model, T, self.view)
        evidence = min(1.0, vis.checked / MIN_CHECKED)  # few checked points prove little
        if vis.violation > self.config.max_violation and evidence == 1.0:
            return float("inf")
        excess = max(0.0, vis.violation - VIOLATION_SLACK)  # edges and noise cost nothing
        return self.config.violation_weight * excess * evidence

    def hand_prediction(self, state: _State) -> NDArray | None:
        if self.hand_T is None or state.T_hand_object is None:
            return None
        return np.asarray(self.hand_T @ state.T_hand_object)


def _bridge(frame: _Frame, state: _State, by_hand: NDArray | None) -> NDArray | None:
    """The pose of a frame no fit explains: where the hand carries it, or (standing on the
    table) where it stood, whichever the camera's view contradicts less; None when the view
    rules both out, or when nothing suggests either."""
    options = [] if by_hand is None else [by_hand]
    cfg = frame.config
    if resting_pose(frame.model, state.last, cfg.rest_tolerance_m) is not None:
        options.append(state.last)
    scored = [(frame.penalty(T), k, T) for k, T in enumerate(options)]
    scored = [x for x in scored if np.isfinite(x[0])]
    return min(scored, key=lambda x: (x[0], x[1]))[2] if scored else None


def _audit_yaw(frame: _Frame, pts: NDArray, T: NDArray) -> NDArray[np.float64]:
    """``T``, or the yaw of the standing object that explains the points clearly better (at
    most ``AUDIT_MARGIN`` of the cost) and without ambiguity: a first fit made while the hand
    hid the handle is turned round once the handle shows."""
    c = frame.config.max_correspondence_m
    found = redetect(frame.model, pts, T, frame.config, penalty=frame.penalty, standing=True)
    if found is None:
        return T
    new = truncated_cost(frame.model, pts, found.T_world_object, c)
    if new + frame.penalty(found.T_world_object) < AUDIT_MARGIN * truncated_cost(
        frame.model, pts, T, c
    ):
        return np.asarray(found.T_world_object)
    return T


def _best(
    frame: _Frame,
    pts: NDArray,
    predictions: list[NDArray],
    doubt: float = 1.0,
    reference: NDArray | None = None,
) -> IcpResult | None:
    """The passing fit with the lowest weighted truncated cost plus free-space penalty; the
    fits of every prediction after the first have their cost weighed by ``doubt``."""
    c = frame.config.max_correspondence_m
    best: tuple[float, IcpResult] | None = None
    for k, pred in enumerate(predictions):
        for result, weight in step(frame.model, pts, pred, frame.hand, frame.config, reference):
            weight *= doubt if k else 1.0
            cost = weight * truncated_cost(frame.model, pts, result.T_world_object, c)
            cost += frame.penalty(result.T_world_object)
            if np.isfinite(cost) and (best is None or cost < best[0]):
                best = (cost, result)
    return best[1] if best is not None else None


def track_object(
    model: ObjectModel,
    T_world_object0: NDArray[np.float64],
    reference_frame: int,
    num_frames: int,
    points_at: Callable[[int], NDArray[np.float64]],
    hand_at: Callable[[int], NDArray[np.float64] | None],
    config: TrackingConfig,
    table_inlier_m: float,
    progress: Callable[[], None] | None = None,
    others: Others | None = None,
    view_at: Callable[[int], FrameView | None] | None = None,
    hand_frames: NDArray[np.float64] | None = None,
    fps: float = 30.0,
) -> ObjectTrack:
    """Track from ``reference_frame`` forwards to the end and backwards to frame 0.

    ``others(i)`` gives the other objects' models and poses at frame ``i``; depth points on
    them are dropped, so a neighbouring object does not pull the fit or fail the gate.
    ``view_at(i)`` gives the frame's depth map as the camera saw it (for the free-space
    test) and ``hand_frames`` the world-from-hand transforms ``(T, 4, 4)`` (NaN where
    unknown; for the held-object prediction); either may be None.
    """
    poses = np.tile(T_world_object0, (num_frames, 1, 1))
    valid = np.zeros(num_frames, bool)
    bridged = np.zeros(num_frames, bool)
    fitness, residual = np.zeros(num_frames), np.full(num_frames, np.inf)
    reach = float(np.max(np.linalg.norm(model.points - model.points.mean(axis=0), axis=1)))
    rng = np.random.default_rng(0)
    max_bridge = round(config.bridge_s * fps)
    audit_every = max(1, round(AUDIT_S * fps))
    for order in (range(reference_frame, num_frames), range(reference_frame - 1, -1, -1)):
        state = _State(T_world_object0.copy(), np.zeros(3))
        for i in order:
            hand = hand_at(i)
            frame = _Frame(
                model,
                config,
                hand,
                hand_frames[i] if hand_frames is not None else None,
                view_at(i) if view_at is not None else None,
            )
            pred = state.last.copy()
            pred[:3, 3] += state.velocity
            held = touched(model, pred, hand, config.touch_m)
            by_hand = frame.hand_prediction(state) if held else None
            if (
                by_hand is not None
                and moved_m(by_hand, state.last) > MAX_SPEED_M_S * (state.misses + 1) / fps
            ):  # a hand frame this far off is a bad detection, not the hand
                by_hand = None
            standing = resting_pose(model, pred, config.rest_tolerance_m) is not None
            if by_hand is None:
                predictions = [pred]
            elif standing:
                predictions = [pred, by_hand]
            else:  # carried: the hand's motion predicts it, its own motion too (a detector's
                predictions = [by_hand, pred]  # hand frame can be centimetres off); points refine
            redetecting = state.misses > 0 and state.misses % config.lost_after == 0
            centres = [p[:3, :3] @ model.points.mean(axis=0) + p[:3, 3] for p in predictions]
            spread = float(np.linalg.norm(centres[-1] - centres[0]))
            radius = reach + spread + (config.search_radius_m if redetecting else 0.02)
            near = others(i) if others is not None else ()
            pts = select_points(
                points_at(i),
                (centres[0] + centres[-1]) / 2,
                radius,
                hand,
                config,
                table_inlier_m,
                rng,
                near,
                below=redetecting,
            )
            result: IcpResult | None = None
            if len(pts) >= config.min_points:
                # a standing object moves with a hand that touches it only on clear evidence
                doubt = HAND_DOUBT if standing else 1.0
                result = _best(frame, pts, predictions, doubt, state.last)
                if redetecting and result is None:
                    seeds = [by_hand] if by_hand is not None else []
                    result = redetect(model, pts, state.last, config, seeds, frame.penalty)
            if result is not None:
                T = result.T_world_object
                if by_hand is not None and not standing:  # fuse with the hand's prediction
                    T = _blend(by_hand, T, len(pts) / (len(pts) + FUSE_POINTS))
                elif standing and (i - reference_frame) % audit_every == 0:
                    T = _audit_yaw(frame, pts, T)
                state.velocity = T[:3, 3] - state.last[:3, 3]
                state.last, state.misses, state.bridged = T, 0, 0
                valid[i] = True
                fitness[i], residual[i] = result.fitness, result.residual_m
            elif (
                state.misses == 0
                and (bridge := _bridge(frame, state, by_hand)) is not None
                and (state.bridged < max_bridge or (bridge is state.last and not held))
            ):  # the hand carries it for at most bridge_s; untouched, it stands where it stood
                state.velocity = bridge[:3, 3] - state.last[:3, 3]
                state.last = bridge
                state.bridged += 1
                valid[i] = bridged[i] = True
            else:
                state.misses += 1
                state.velocity = np.zeros(3)
            if (
                valid[i]
                and frame.hand_T is not None
                and touched(model, state.last, hand, config.touch_m)
            ):
                seen = np.linalg.inv(frame.hand_T) @ state.last
                lifted = resting_pose(model, state.last, config.rest_tolerance_m) is None
                if state.T_hand_object is None or not lifted:
                    state.T_hand_object = seen  # (re)grasping: the latest relation holds
                elif not bridged[i]:  # held: a slow average, so one poor fit cannot turn it
                    state.T_hand_object = _blend(state.T_hand_object, seen, HOLD_BLEND)
            elif not held and hand is not None and np.isfinite(hand).all():
                state.T_hand_object = None  # the hand is seen, away from the object
            poses[i] = state.last
            if progress is not None:
                progress()
    return ObjectTrack(poses, valid, fitness, residual, bridged)
