"""``MotionPlanner``: seat IK, global route and trajectory refinement on one collision model.

Build it once per scene; every request reuses its collision model, IK, router and the OSQP
problem of the optimiser (whose sparsity never changes between requests or phases).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.collision.distance import Clearances
from retarget.planner.core import APPROACH_SLACK_M, PlannerCore
from retarget.planner.goals import plan_joint_goal
from retarget.planner.ik import IkResult
from retarget.planner.route import resample_path
from retarget.planner.se3 import poses_to_matrices
from retarget.planner.timing import timed, uniform_dt
from retarget.planner.trajopt import TrackingTargets
from retarget.planner.types import TABLE, Plan, PlanningFailed, PlanRequest

SEAT_MAX_POSITION_ERROR_M = 0.02
SEAT_MAX_ORIENTATION_ERROR_RAD = 0.2
SINGLE_STAGE_SPEED_MPS = 0.2  # nominal TCP speed used to size a single-stage trajectory
SWEEP_GOAL_TOLERANCE_M = 0.01  # a reference sweep ending farther than this gets an RRT tail
MAX_ROUTED_SEATS = 3  # RRT-Connect tries this many distinct seats before giving up


class MotionPlanner(PlannerCore):
    """Plans to a pose goal (along a demonstrated reference, or goal-only), to joint goals, or
    along a straight line; see ``plan`` and ``straight``."""

    # ------------------------------------------------------------------ request set-up
    def _targets(self, request: PlanRequest) -> TrackingTargets:
        cfg, w = self.config, self.config.weights
        T = cfg.knots
        T_goal = request.pose_goal.as_matrix()
        w_pos, w_rot = np.zeros(T), np.zeros(T)
        if request.reference is not None:
            T_ref = _resample_poses(request.reference, T)
            w_pos[1:], w_rot[1:] = w.track_position, w.track_orientation
        else:
            T_ref = np.repeat(T_goal[None], T, axis=0)
        T_ref[-1] = T_goal
        w_pos[-1], w_rot[-1] = w.terminal_position, w.terminal_orientation
        return TrackingTargets(T_ref, w_pos, w_rot)

    # ------------------------------------------------------------------ planning
    def refine_from(self, request: PlanRequest, Q_seed: NDArray[np.float64], dt: float) -> Plan:
        """Refinement alone from a caller's seed ``(T, 7)`` (baselines plug in here)."""
        times: dict[str, float] = {}
        self.configure(request)
        clear = self.clearances(request)
        with timed(times, "refine"):
            result = self.trajopt.optimize(Q_seed, self._targets(request), clear, dt)
        return self.finish(request, result.q, result.iterations, clear, times)

    def plan(self, request: PlanRequest) -> Plan:
        """A plan that ends within the request's tolerance of its goal, inside the joint
        limits, and collision-free between its knots too; else PlanningFailed.

        ``mode="single"`` is the ablation (refinement alone from a still start): it returns
        what refinement reaches, endpoint error and all, for the benchmark to judge."""
        times: dict[str, float] = {}
        self.configure(request)
        if request.goal_q is not None:
            return plan_joint_goal(self, request, times)
        clear = self.clearances(request)
        targets = self._targets(request)
        T = self.config.knots
        q0 = request.q_start
        if request.mode == "single":
            Q_seed = np.repeat(q0[None], T, axis=0)
            tcp0, _ = self.robot.tcp(q0[None])
            dist = float(np.linalg.norm(tcp0[0, :3, 3] - request.pose_goal.position))
            dt = max(2.0, dist / SINGLE_STAGE_SPEED_MPS) / (T - 1)
        else:
            Q_seed, dt = self._global_stage(request, clear, targets, times)
        near = request.goal_near_q is not None and request.mode == "multi"
        with timed(times, "refine"):  # near a configuration: the seat nearest it is kept
            result = self.trajopt.optimize(Q_seed, targets, clear, dt, fix_end=near)
        if request.mode == "single":  # the ablation: what refinement alone reaches, as is
            return self.finish(request, result.q, result.iterations, clear, times)
        Q = self.certified(result.q, Q_seed, clear, times)
        return self.finish(request, Q, result.iterations, clear, times, strict=True)

    def straight(
        self,
        request: PlanRequest,
        ignore: tuple[str, ...] = (),
        steps: int = 16,
        max_error_m: float = 0.01,
    ) -> Plan:
        """A straight TCP move to ``request.goal`` (approach, lift, place, retreat).

        Collision-aware IK along the line, warm-started point to point. The objects named in
        ``ignore`` are left out (the one being grasped, or the support being placed on;
        ``"obstacles"`` for the static ones); the table stand-off is kept unless ``"table"``
        is in ``ignore``. Raises
        ``PlanningFailed('straight')`` when the line ends off the goal or collides.
        """
        times: dict[str, float] = {}
        self.configure(request)
        for name in ignore:
            if name != TABLE:
                self.world.set_active(name, False)
        cfg = self.config
        clear = Clearances(
            obstacle_m=0.0,
            table_m=-1.0 if TABLE in ignore else 0.0,
            self_m=cfg.self_clearance_m,
        )
        with timed(times, "straight"):
            T_start, _ = self.robot.tcp(request.q_start[None])
            start = Pose.from_matrix(T_start[0])
            path = [request.q_start]
            q = request.q_start
            for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
                q = self.ik.solve(q, start.interpolate(request.pose_goal, s).as_matrix(), clear).q
                path.append(q)
        Q = np.array(path)
        plan = self.finish(request, Q, steps, clear, times)
        worst = float(self.collision.clearance(Q, clear).min())
        if plan.endpoint_position_error_m > max_error_m or worst < -APPROACH_SLACK_M:
            raise PlanningFailed(
                "straight",
                f"the straight move ends {plan.endpoint_position_error_m * 1e3:.1f} mm off the "
                f"goal with clearance {worst * 1e3:.1f} mm",
                times,
            )
        return plan

    def _global_stage(
        self,
        request: PlanRequest,
        clear: Clearances,
        targets: TrackingTargets,
        times: dict[str, float],
    ) -> tuple[NDArray[np.float64], float]:
        T = self.config.knots
        q0 = request.q_start
        final = self.at_knot(clear, T - 1)
        T_goal = request.pose_goal.as_matrix()
        Q_sweep = None
        with timed(times, "route_sweep"):
            if request.reference is not None:
                per_knot = [self.at_knot(clear, t) for t in range(T)]
                Q_sweep = self.router.sweep(q0, targets.T_world_tcp, per_knot)
        with timed(times, "seat_ik"):
            rng = np.random.default_rng(request.seed)
            seeds = [q0] if Q_sweep is None else [Q_sweep[-1], q0]
            if request.goal_near_q is not None:
                seeds.insert(0, request.goal_near_q)
            seeds.append(pc.Q_HOME)
            seeds += list(
                rng.uniform(self.q_min, self.q_max, (self.config.seat_ik.random_seeds, 7))
            )
            seats = self.ik.seat_candidates(T_goal, seeds, final)
        seat = seats[0] if seats else None
        if seat is None:
            raise PlanningFailed(
                "seat_ik",
                f"no collision-free configuration near the goal from {len(seeds)} seeds",
                times,
            )
        if (
            seat.position_error_m > SEAT_MAX_POSITION_ERROR_M
            or seat.orientation_error_rad > SEAT_MAX_ORIENTATION_ERROR_RAD
        ):
            raise PlanningFailed(
                "seat_ik",
                f"goal unreachable without collision: the best seat is "
                f"{seat.position_error_m * 1e3:.1f} mm and "
                f"{np.rad2deg(seat.orientation_error_rad):.1f} deg away",
                times,
            )
        if Q_sweep is not None:
            Q0 = Q_sweep
            T_end, _ = self.robot.tcp(Q_sweep[-1:])
            if np.linalg.norm(T_end[0, :3, 3] - T_goal[:3, 3]) > SWEEP_GOAL_TOLERANCE_M:
                # The sweep stalled short of the goal (an obstacle across the demonstrated
                # path): finish the route from where it stopped with RRT-Connect to a seat.
                with timed(times, "route_rrt"):
                    tail, _ = self._route_to_seats(
                        Q_sweep[-1], seats, T_goal, final, request.seed, request.goal_near_q
                    )
                if tail is not None:
                    Q0 = resample_path(np.concatenate([Q_sweep, tail[1:]]), T)
        else:
            with timed(times, "route_rrt"):
                path, tried = self._route_to_seats(
                    q0, seats, T_goal, final, request.seed, request.goal_near_q
                )
            if path is None:
                raise PlanningFailed(
                    "route",
                    f"RRT-Connect found no collision-free path to any of {tried} seat(s) "
                    f"within {self.config.route.max_checks} checks each",
                    times,
                )
            Q0 = resample_path(path, T)
        tc = self.config.timing
        dt = 1.3 * uniform_dt(Q0, tc.velocity_scale, tc.acceleration_scale)
        return Q0, max(dt, 2.0 / (T - 1))

    def _route_to_seats(
        self,
        q0: NDArray[np.float64],
        seats: list[IkResult],
        T_goal: NDArray[np.float64],
        clear: Clearances,
        seed: int,
        near_q: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64] | None, int]:
        """RRT-Connect to the best seats in turn (closest to ``near_q``, else to the start,
        first), each ending in a straight approach when one is free. Returns the path and
        how many seats were tried."""
        best = seats[0].position_error_m
        good = [s for s in seats if s.position_error_m <= best + 1e-3]
        ref = q0 if near_q is None else near_q
        good.sort(key=lambda s: float(np.abs(s.q - ref).sum()))
        tried = 0
        for seat in good[:MAX_ROUTED_SEATS]:
            tried += 1
            approach = self.approach(seat.q, T_goal, clear)
            goal_q = approach[0] if approach is not None else seat.q
            path = self.router.rrt_connect(q0, goal_q, clear, seed=seed)
            if path is not None:
                return (path if approach is None else np.concatenate([path, approach[1:]])), tried
        return None, tried


def _resample_poses(poses: NDArray[np.float64], knots: int) -> NDArray[np.float64]:
    """Resample ``(K, 7)`` pose rows to ``knots`` transforms, evenly in path length."""
    seg = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s = s / s[-1] if s[-1] > 1e-9 else np.linspace(0.0, 1.0, len(poses))
    u = np.linspace(0.0, 1.0, knots)
    pos = np.stack([np.interp(u, s, poses[:, j]) for j in range(3)], axis=1)
    quats = poses[:, 3:].copy()
    for i in range(1, len(quats)):  # keep neighbours in the same hemisphere
        if quats[i] @ quats[i - 1] < 0:
            quats[i] = -quats[i]
    quat = np.stack([np.interp(u, s, quats[:, j]) for j in range(4)], axis=1)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return poses_to_matrices(np.concatenate([pos, quat], axis=1))
