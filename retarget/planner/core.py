"""``PlannerCore``: the machinery one ``MotionPlanner`` builds per scene, and what every kind
of plan shares: the request's masks and clearances, the between-knots certificate, the straight
pre-approach and the plan's figures.

``MotionPlanner`` (``motion.py``) adds the pose-goal and straight-line planning on top, and
``goals.py`` the joint-goal planning; both take this class, so neither imports the other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.collision.distance import SELF_GROUP, TABLE_GROUP, Clearances, CollisionModel
from retarget.planner.collision.robot import RobotSpheres
from retarget.planner.collision.world import WorldPool
from retarget.planner.config import PlannerConfig
from retarget.planner.ik import CollisionAwareIk
from retarget.planner.route import CERTIFY_THRESHOLD_M, ZONE_RADIUS_RAD, Router
from retarget.planner.se3 import pose_error
from retarget.planner.timing import timed, uniform_dt
from retarget.planner.trajopt import TrajectoryOptimizer
from retarget.planner.types import TABLE, InvalidRequestError, Plan, PlanningFailed, PlanRequest

APPROACH_M = 0.08  # goal-only routes end with a straight approach of this length
APPROACH_SLACK_M = 0.002
LIMIT_ROUNDOFF_RAD = 1e-4  # past a joint limit by less than this is solver round-off: clipped
# The sphere model sticks out past the real robot (1.1 mm at least, up to ~20 mm on the arm's
# links, 8 mm on the gripper), so a goal that is clear for the real robot can overlap what it
# grasps or passes in the model. A goal may overlap this deep; the planner allows that depth
# only near the goal (``retarget.planner.route.GoalZone``).
GOAL_OVERLAP_M = 0.015


def goal_contacts(
    collision: CollisionModel, goals: NDArray[np.float64], config: PlannerConfig
) -> tuple[NDArray[np.bool_], tuple[int, ...], float]:
    """Which goal configurations are usable (overlap nothing deeper than contact), the groups
    (world group ids, or ``TABLE_GROUP``) that the usable ones come within the planner's
    clearance of, and the clearance the taper must end at. PlanningFailed if none is usable."""
    goals = np.atleast_2d(goals)
    state = collision.robot.evaluate(goals, with_jacobians=False)
    cand = collision.candidates(state, Clearances(0.0, 0.0, 0.0))
    world = cand.group != SELF_GROUP
    d_world = np.where(world, cand.distance, np.inf)
    usable = d_world.min(axis=1) >= -GOAL_OVERLAP_M
    if not usable.any():
        worst = int(np.argmax(d_world.min(axis=1)))
        g = int(cand.group[worst, np.argmin(d_world[worst])])
        name = "the table" if g == TABLE_GROUP else repr(collision.world.groups[g])
        raise PlanningFailed(
            "goal",
            f"every joint goal ({len(goals)}) overlaps the world in the planner's sphere "
            f"model; the best overlaps {name} by {-d_world[worst].min() * 1e3:.1f} mm "
            f"(at most {GOAL_OVERLAP_M * 1e3:.0f} mm counts as contact)",
        )
    near: list[int] = []
    deepest = np.inf
    for g in np.unique(cand.group[usable]):
        if g == SELF_GROUP:
            continue
        d = float(cand.distance[usable][cand.group[usable] == g].min())
        limit = config.table_standoff_m if g == TABLE_GROUP else config.clearance_m
        if d < limit:
            near.append(int(g))
            deepest = min(deepest, d)
    end = min(config.grasp_clearance_m, deepest - 1e-4)
    return usable, tuple(near), float(end)


class PlannerCore:
    """The collision model, IK, router and optimiser for one robot base in one world."""

    def __init__(
        self,
        world: WorldPool,
        T_world_base: Pose,
        config: PlannerConfig | None = None,
        joint_limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
        max_finger_opening_m: float = pc.GRIPPER_MAX_OPENING_M,
    ) -> None:
        """``joint_limits`` (lower, upper) and ``max_finger_opening_m`` default to Franka's
        Panda; a benchmark whose robot model differs (MotionBenchMaker's URDF: wider joint
        limits, fingers 130 mm apart) passes its own."""
        self.max_finger_opening_m = max_finger_opening_m
        self.config = config or PlannerConfig.load()
        self.world = world
        lo, hi = joint_limits or (pc.Q_MIN, pc.Q_MAX)
        self.q_min, self.q_max = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
        if self.q_min.shape != (7,) or self.q_max.shape != (7,) or np.any(self.q_min >= self.q_max):
            raise ValueError(f"joint_limits must be two (7,) arrays, lower < upper: {joint_limits}")
        self.robot = RobotSpheres(T_world_base)
        self.collision = CollisionModel(self.robot, world)
        limits = (self.q_min, self.q_max)
        self.ik = CollisionAwareIk(self.collision, self.config, limits)
        self.router = Router(self.collision, self.config, limits)
        self.trajopt = TrajectoryOptimizer(self.collision, self.config, limits)

    # ------------------------------------------------------------------ request set-up
    def configure(self, request: PlanRequest) -> None:
        """Masks for this request: the carried object moves from the world to the hand."""
        self.world.group_active[:] = True
        if request.finger_opening_m > self.max_finger_opening_m:
            raise InvalidRequestError(
                f"finger_opening_m {request.finger_opening_m} exceeds this planner's gripper "
                f"({self.max_finger_opening_m} m)"
            )
        self.robot.set_finger_opening(request.finger_opening_m)
        if request.attach is None:
            self.robot.detach()
            return
        name = request.attach.object_name
        self.world.set_active(name, False)
        obj = self.world.objects[name]
        centers_tcp = request.attach.T_tcp_object.transform_points(obj.centers_local)
        self.robot.attach(centers_tcp, obj.radii)

    def clearances(
        self,
        request: PlanRequest,
        contacts: tuple[tuple[int, ...], float] | None = None,
    ) -> Clearances:
        """The request's clearances. For a joint goal, the taper ends at the goal's own
        contact: ``contacts`` (groups, end) from ``goal_contacts``, computed when not given."""
        cfg = self.config
        T, tau = cfg.knots, cfg.taper_knots
        end = cfg.grasp_clearance_m
        group: int | tuple[int, ...] | None = None
        if request.taper_target == TABLE:
            group = TABLE_GROUP
        elif request.taper_target is not None:
            group = self.world.group_index(request.taper_target)
        if request.goal_q is not None:
            if contacts is None:
                _, near, end = goal_contacts(self.collision, request.goal_q, cfg)
            else:
                near, end = contacts
            if request.taper_target is None:
                group = near
        taper = np.full(T, cfg.clearance_m)
        taper[T - tau :] = np.linspace(cfg.clearance_m, end, tau)
        return Clearances(
            obstacle_m=cfg.clearance_m,
            table_m=cfg.table_standoff_m,
            self_m=cfg.self_clearance_m,
            taper_group=group,
            taper_m=taper,
            taper_attached_only=request.attach is not None,
        )

    @staticmethod
    def at_knot(clear: Clearances, t: int) -> Clearances:
        taper = None if clear.taper_m is None else clear.taper_m[t : t + 1]
        return Clearances(
            clear.obstacle_m,
            clear.table_m,
            clear.self_m,
            clear.taper_group,
            taper,
            clear.taper_attached_only,
        )

    @staticmethod
    def floor(clear: Clearances) -> Clearances:
        """What a certified plan keeps: no penetration; the taper groups as deep as the goal
        (or a joint goal's zone) allows."""
        return Clearances(0.0, 0.0, clear.self_m, clear.taper_group, np.zeros(1))

    # ------------------------------------------------------------------ certification and figures
    def certified(
        self,
        Q: NDArray[np.float64],
        Q_route: NDArray[np.float64],
        clear: Clearances,
        times: dict[str, float],
    ) -> NDArray[np.float64]:
        """``Q`` if nothing penetrates anywhere between its knots, else the route it was
        refined from. The start is where the robot already is, and may overlap (light
        contact, or a sphere model fatter than the robot): that depth is allowed near it
        only, fading out within ``ZONE_RADIUS_RAD``; likewise a pose goal's depth near the
        goal (a joint goal's is the router's zone)."""
        with timed(times, "certify"):
            floor = self.floor(clear)
            for path in (Q, Q_route):
                if self.router.segments_valid(path, floor, self.allowances(path, floor)):
                    return path
        raise PlanningFailed(
            "certify",
            "neither the refined trajectory nor its route is collision-free between knots",
            times,
        )

    def allowances(self, path: NDArray[np.float64], floor: Clearances) -> NDArray[np.float64]:
        """Per segment of ``path``, the clearance it must keep (<= 0 near deep ends)."""
        anchors = path[:1] if self.router.zone is not None else path[[0, -1]]
        depth = np.minimum(self.router.clearance_under(floor, anchors), 0.0)
        near = np.abs(path[:, None] - anchors[None]).max(axis=2)  # (K, anchors)
        fade = np.clip(1.0 - near / ZONE_RADIUS_RAD, 0.0, 1.0)
        knot = (fade * depth[None]).min(axis=1)
        return np.minimum(knot[:-1], knot[1:]) + CERTIFY_THRESHOLD_M

    def approach(
        self, q_seat: NDArray[np.float64], T_goal: NDArray[np.float64], clear: Clearances
    ) -> NDArray[np.float64] | None:
        """A straight retreat from the seat back along the approach axis, reversed.

        Routing to the end of this pre-approach instead of to the seat itself keeps RRT out
        of the narrow space around a grasp. None when the retreat is not collision-free.
        """
        path = [q_seat]
        q = q_seat
        axis = T_goal[:3, 2]
        for s in np.linspace(0.0, APPROACH_M, 9)[1:]:
            T = T_goal.copy()
            T[:3, 3] = T_goal[:3, 3] - s * axis
            q = self.ik.solve(q, T, clear, max_iterations=8).q
            path.append(q)
        out = np.array(path[::-1])
        if self.collision.clearance(out[0], clear)[0] <= 0:
            return None
        # The refinement enforces the taper; here, contact within the audit's 2 mm is fine.
        return out if self.router.path_valid(out, clear, slack_m=APPROACH_SLACK_M) else None

    def finish(
        self,
        request: PlanRequest,
        Q: NDArray[np.float64],
        iterations: int,
        clear: Clearances,
        times: dict[str, float],
        strict: bool = False,
    ) -> Plan:
        """The plan's figures; ``strict``: PlanningFailed unless it ends within tolerance
        and stays inside the joint limits (solver round-off past a limit is clipped)."""
        over = float(np.max(np.maximum(Q - self.q_max, self.q_min - Q)))
        if over > LIMIT_ROUNDOFF_RAD and strict:
            raise PlanningFailed(
                "limits", f"the trajectory leaves a joint limit by {over:.2e} rad", times
            )
        Q = np.clip(Q, self.q_min, self.q_max)
        tc = self.config.timing
        dt = uniform_dt(Q, tc.velocity_scale, tc.acceleration_scale)
        T_tcp, _ = self.robot.tcp(Q[-1:])
        e = pose_error(request.pose_goal.as_matrix()[None], T_tcp)[0]
        e_pos, e_rot = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if strict and (
            e_pos > request.position_tolerance_m or e_rot > request.orientation_tolerance_rad
        ):
            raise PlanningFailed(
                "goal",
                f"the plan ends {e_pos * 1e3:.1f} mm and {np.rad2deg(e_rot):.1f} deg off its "
                f"goal (tolerance {request.position_tolerance_m * 1e3:.1f} mm, "
                f"{np.rad2deg(request.orientation_tolerance_rad):.1f} deg)",
                times,
            )
        shortfall = -self.collision.clearance(Q, clear)
        tapered = clear.taper_groups
        obstacle_groups = tuple(g for g in range(len(self.world.groups)) if g not in tapered)
        groups = obstacle_groups if TABLE_GROUP in tapered else (*obstacle_groups, TABLE_GROUP)
        min_clear = float(self.collision.min_distance(Q, groups).min())
        return Plan(
            q=Q,
            dt=dt,
            mode=request.mode,
            endpoint_position_error_m=e_pos,
            endpoint_orientation_error_rad=e_rot,
            min_clearance_m=min_clear,
            max_violation_m=float(max(shortfall.max(), 0.0)),
            stage_times_s=times,
            iterations=iterations,
        )
