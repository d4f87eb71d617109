"""The global route: a collision-aware sweep of a reference path, or OMPL RRT-Connect.

RRT-Connect runs on our sphere model. Its motion validator checks a whole edge in one batched
call: it samples the edge, and certifies each gap between samples when the clearances at its
two ends together exceed the largest distance any robot point can travel across it (a
conservative bound from per-joint lever arms); uncertified gaps are split until they are
certified or a sample collides. The same certificate checks a finished plan between its knots
(``segments_valid``).

Budgets are counts, not seconds: RRT-Connect stops after ``route.max_checks`` configuration
checks, so a seeded plan is the same on a loaded and an idle machine. ``route.time_budget_s``
is only an outer cap against pathological cases.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from demobridge_env.robot import panda_constants as pc
from retarget.planner.collision import fast_motion
from retarget.planner.collision.compiled import CHECK_CAP_M
from retarget.planner.collision.distance import Clearances, CollisionModel
from retarget.planner.config import PlannerConfig
from retarget.planner.ik import CollisionAwareIk

ou.setLogLevel(ou.LogLevel.LOG_WARN)

SWEEP_ITERATIONS = 6  # IK steps per reference frame (warm-started from the previous one)
RRT_RANGE_RAD = 0.5
SHORTCUT_TRIES = 30
INITIAL_SAMPLE_TRAVEL_M = 0.04  # first pass of the motion check: one sample per 4 cm
MAX_SPLITS = 16
CERTIFY_THRESHOLD_M = -1e-4  # float slack of the between-knots certificate
ZONE_RADIUS_RAD = 0.3  # a joint goal's contact allowance fades out this far from it
FIRST_TRY_SHARE = 0.15  # of the check budget, spent keeping the request's full clearances
RELAXED_MARGIN_M = 0.0  # the contact-free retry: the sphere model is already conservative


def _seed_ompl(seed: int) -> None:
    """Re-seed OMPL's seed generator so the next planner samples deterministically.

    OMPL warns when re-seeding after sampling has begun; the new seed still applies to
    every sampler created afterwards, which is what each plan does.
    """
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed + 1)  # 0 means "random" to OMPL
    ou.setLogLevel(level)


def lever_arms(collision: CollisionModel) -> NDArray[np.float64]:
    """Per joint, an upper bound on how far any sphere surface point that the joint moves
    lies from the joint's axis, for every configuration.

    Joint j turns link frame j+1 about its z axis through its origin; a sphere on frame P >= j+1
    is at most the chain's origin-to-origin lengths from j+1 to P (|a| + |d| of each DH row),
    plus its own offset in frame P and its radius, from that origin. Exact kinematics, no
    sampling: a point moves at most sum_j lever_j |dq_j| along a joint-space segment."""
    robot = collision.robot
    idx, local, radii = robot.live()
    parent = robot.parent[idx]
    step = np.abs(pc.DH_A[:7]) + np.abs(pc.DH_D[:7])  # origin(L) - origin(L-1), L = 1..7
    own = np.linalg.norm(local, axis=1) + radii
    levers = np.zeros(7)
    for j in range(7):
        moved = parent >= j + 1
        if not moved.any():
            continue
        chain = np.array([step[j + 1 : P].sum() for P in parent[moved]])  # frames j+2 .. P
        levers[j] = float((chain + own[moved]).max())
    return levers


def resample_path(path: NDArray[np.float64], knots: int) -> NDArray[np.float64]:
    """Resample a joint path ``(N, 7)`` to ``knots`` points evenly spaced in arc length."""
    if len(path) == 1:
        return np.repeat(path, knots, axis=0)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-12:
        return np.repeat(path[:1], knots, axis=0)
    t = np.linspace(0.0, s[-1], knots)
    return np.stack([np.interp(t, s, path[:, j]) for j in range(7)], axis=1)


@dataclass(frozen=True)
class GoalZone:
    """Near a joint goal the taper groups may be as close as the goal itself is.

    The goal may overlap what it grasps in the sphere model (which is inflated over the real
    robot), by ``floor_m < 0``. Only configurations within ``radius_rad`` (largest joint
    difference) of a goal get that allowance, falling linearly to the usual clearance at the
    radius, so a route never dips that deep anywhere else."""

    goals: NDArray[np.float64]  # (K, 7)
    floor_m: float
    radius_rad: float = ZONE_RADIUS_RAD

    def taper(self, Q: NDArray[np.float64], base_m: float) -> NDArray[np.float64]:
        d = np.abs(np.atleast_2d(Q)[:, None] - self.goals[None]).max(axis=2).min(axis=1)
        t = np.minimum(d / self.radius_rad, 1.0)
        return self.floor_m + (max(base_m, self.floor_m) - self.floor_m) * t


class _BatchMotionValidator(ob.MotionValidator):
    def __init__(self, si: ob.SpaceInformation, router: Router) -> None:
        super().__init__(si)
        self.router = router

    def checkMotion(self, s1: ob.State, s2: ob.State, *args: object) -> bool:
        a = np.array([s1[i] for i in range(7)])
        b = np.array([s2[i] for i in range(7)])
        return self.router.motion_valid(a, b)


class Router:
    def __init__(
        self,
        collision: CollisionModel,
        config: PlannerConfig,
        joint_limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> None:
        """``joint_limits`` (lower, upper), RRT-Connect's bounds, default to Franka's."""
        self.collision = collision
        self.config = config
        self.ik = CollisionAwareIk(collision, config, joint_limits)
        lo, hi = joint_limits or (pc.Q_MIN, pc.Q_MAX)
        self.q_min, self.q_max = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        self._levers: NDArray[np.float64] = np.zeros(7)
        self._levers_version = -1
        self._threshold = 0.0
        self._check = collision.checker(Clearances(0.0, 0.0))
        self._base = 0.0
        self.validity_calls = 0
        self.zone: GoalZone | None = None  # a joint goal's contact allowance, when planning one

    @property
    def levers(self) -> NDArray[np.float64]:
        """The lever-arm bound for the robot as it is now: the fingers' opening and a carried
        object move its spheres, so it is recomputed (about a millisecond) when they change."""
        version = self.collision.robot.version
        if version != self._levers_version:
            self._levers, self._levers_version = lever_arms(self.collision), version
        return self._levers

    # ------------------------------------------------------------------ validity
    def _use(self, clear: Clearances, threshold: float) -> None:
        """Check against ``clear``, valid where the clearance is at least ``threshold``.
        Inside a goal zone, the taper groups' clearance falls from ``clear``'s obstacle
        clearance to the zone's floor."""
        self._check = self.collision.checker(clear)
        self._threshold = threshold
        self._base = clear.obstacle_m

    def _clearance(self, Q: NDArray[np.float64], stop_below: float) -> NDArray[np.float64]:
        taper = None if self.zone is None else self.zone.taper(Q, self._base)
        return self._check(Q, stop_below, taper)

    def clearance_under(self, clear: Clearances, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The clearance of each row of ``Q`` against ``clear`` (inside the zone, if any)."""
        self._use(clear, 0.0)
        return self._clearance(np.atleast_2d(Q), -np.inf)

    def _margin(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Clearance above the route's threshold for each row of ``q`` (>= 0: valid)."""
        Q = np.atleast_2d(q)
        self.validity_calls += len(Q)
        return self._clearance(Q, self._threshold) - self._threshold

    def motion_valid(
        self, a: NDArray[np.float64], b: NDArray[np.float64], resolution_m: float | None = None
    ) -> bool:
        """Whether the straight joint motion a -> b keeps the threshold: samples, and gaps
        between them certified by the lever-arm bound, or shorter than ``resolution_m``
        (default ``route.motion_resolution_m``)."""
        resolution = self.config.route.motion_resolution_m if resolution_m is None else resolution_m
        if self._check.packed is not None:
            zone = self.zone
            ok, checks = fast_motion.motion_valid(
                self._check.packed,
                a,
                b,
                self.levers,
                self._threshold,
                resolution,
                INITIAL_SAMPLE_TRAVEL_M,
                None if zone is None else (zone.goals, zone.floor_m, zone.radius_rad, self._base),
                self._check.taper0,
                CHECK_CAP_M,
            )
            self.validity_calls += checks
            return ok
        travel = float(self.levers @ np.abs(b - a))
        n = max(2, int(np.ceil(travel / INITIAL_SAMPLE_TRAVEL_M)) + 1)
        s = np.linspace(0.0, 1.0, n)
        for _ in range(MAX_SPLITS):
            c = self._margin(a + s[:, None] * (b - a))
            if np.any(c < 0):
                return False
            gap_travel = travel * np.diff(s)
            bad = np.flatnonzero(c[:-1] + c[1:] < gap_travel)
            bad = bad[gap_travel[bad] > resolution]
            if len(bad) == 0:
                return True
            s = np.unique(np.concatenate([s, (s[bad] + s[bad + 1]) / 2]))
        return False

    def path_valid(
        self, path: NDArray[np.float64], clear: Clearances, slack_m: float = 0.0
    ) -> bool:
        """Whether every straight segment of ``path`` is collision-free, allowing a shortfall
        against ``clear`` of the path's own deepest knot plus ``slack_m``."""
        deepest = float(self.collision.clearance(path, clear).min())
        return self.segments_valid(path, clear, min(0.0, deepest) - slack_m - 1e-4)

    def segments_valid(
        self, path: NDArray[np.float64], clear: Clearances, threshold: float | NDArray
    ) -> bool:
        """Whether the clearance stays >= ``threshold`` all along the piecewise-linear
        ``path``, certified between samples (not only at the knots) down to
        ``route.motion_resolution_m`` of travel: the resolution routes are checked at, so a
        route (and any resampling of it) always passes. ``threshold`` may be one value per
        segment."""
        limits = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (len(path) - 1,))
        self._use(clear, float(limits[0]) if len(limits) else 0.0)
        for k, (a, b) in enumerate(itertools.pairwise(path)):
            self._threshold = float(limits[k])
            if not self.motion_valid(a, b):
                return False
        return True

    # ------------------------------------------------------------------ RRT-Connect
    def rrt_connect(
        self,
        q_start: NDArray[np.float64],
        q_goal: NDArray[np.float64],
        clear: Clearances,
        seed: int = 0,
    ) -> NDArray[np.float64] | None:
        """A collision-free joint path from start to goal ``(N, 7)``, or None.

        First with the request's clearances, on ``FIRST_TRY_SHARE`` of the check budget; if
        that finds nothing, with contact-free clearances (zero, plus ``RELAXED_MARGIN_M``) on
        the rest: tight scenes (shelves, cages) have no route that keeps the full clearance,
        and refinement then pushes the route out where it can."""
        cfg = self.config.route
        relaxed = Clearances(
            0.0,
            0.0,
            clear.self_m,
            clear.taper_group,
            None if clear.taper_m is None else np.minimum(clear.taper_m, 0.0),
            clear.taper_attached_only,
        )
        ladder = ((clear, cfg.validity_margin_m, FIRST_TRY_SHARE), (relaxed, RELAXED_MARGIN_M, 1.0))
        for k, (c, margin, share) in enumerate(ladder):
            self._use(c, 0.0)
            ends = self._clearance(np.stack([q_start, q_goal]), -np.inf)
            # Start or goal may sit in light contact (a grasp); never demand more than they have.
            self._use(c, min(margin, float(ends.min()) - 1e-4))
            if self.motion_valid(q_start, q_goal):
                return np.stack([q_start, q_goal])
            budget = int(cfg.max_checks * (share if k == 0 else 1.0 - FIRST_TRY_SHARE))
            path = self._ompl(q_start, q_goal, seed, budget)
            if path is not None:
                return self.shortcut(path, np.random.default_rng(seed)) if cfg.simplify else path
        return None

    def _ompl(
        self, q_start: NDArray[np.float64], q_goal: NDArray[np.float64], seed: int, budget: int
    ) -> NDArray[np.float64] | None:
        """OMPL RRT-Connect under the current validity settings, within ``budget`` checks."""
        _seed_ompl(seed)
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for j in range(7):
            bounds.setLow(j, float(self.q_min[j]))
            bounds.setHigh(j, float(self.q_max[j]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(
            lambda s: bool(self._margin(np.array([s[i] for i in range(7)]))[0] >= 0)
        )
        si = ss.getSpaceInformation()
        validator = _BatchMotionValidator(si, self)
        si.setMotionValidator(validator)
        start, goal = space.allocState(), space.allocState()
        for j in range(7):
            start[j], goal[j] = float(q_start[j]), float(q_goal[j])
        ss.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        planner.setRange(RRT_RANGE_RAD)
        ss.setPlanner(planner)
        budget_end = self.validity_calls + budget
        ptc = ob.plannerOrTerminationCondition(
            ob.PlannerTerminationCondition(lambda: self.validity_calls >= budget_end),
            ob.timedPlannerTerminationCondition(self.config.route.time_budget_s),
        )
        solved = ss.solve(ptc)
        self._validator = validator  # OMPL holds it only by reference
        if not solved or not ss.haveExactSolutionPath():
            return None
        path = ss.getSolutionPath()
        return np.array(
            [[path.getState(i)[j] for j in range(7)] for i in range(path.getStateCount())]
        )

    def shortcut(self, path: NDArray[np.float64], rng: np.random.Generator) -> NDArray:
        """Deterministic random shortcutting: join two waypoints when the straight motion
        between them is valid, dropping the ones in between."""
        path = path.copy()
        for _ in range(SHORTCUT_TRIES):
            if len(path) <= 2:
                break
            i, j = sorted(rng.choice(len(path), size=2, replace=False))
            if j - i < 2:
                continue
            if self.motion_valid(path[i], path[j]):
                path = np.concatenate([path[: i + 1], path[j:]])
        return path

    # ------------------------------------------------------------------ reference sweep
    def sweep(
        self,
        q_start: NDArray[np.float64],
        T_refs: NDArray[np.float64],
        clear_per_knot: list[Clearances],
    ) -> NDArray[np.float64]:
        """IK along reference TCP poses ``(T, 4, 4)``, warm-started frame to frame."""
        Q = np.empty((len(T_refs), 7))
        Q[0] = q = q_start
        for t in range(1, len(T_refs)):
            for _ in range(SWEEP_ITERATIONS):
                q, e = self.ik.step(q, T_refs[t], clear_per_knot[t], max_step=0.1)
                if np.linalg.norm(e[:3]) < 1e-3 and np.linalg.norm(e[3:]) < 1e-2:
                    break
            Q[t] = q
        return Q
