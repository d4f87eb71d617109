"""``demobridge bench planner-speed``: wall time per planner stage on cluttered scenes.

Each scene has a reachable top-down goal and up to ``n_obstacles`` clutter spheres kept at
least 5 cm from the robot at its start and goal configurations, so the start and the seated
goal are free but the way between them usually is not. Goal-only multi-stage plans.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.bench.checks import check_speed
from retarget.planner import (
    Clearances,
    CollisionAwareIk,
    CollisionModel,
    MotionPlanner,
    PlannerConfig,
    PlanRequest,
    RobotSpheres,
    WorldPool,
)

CLUTTER_KEEP_OUT_M = 0.05
WORKSPACE_LO = np.array([0.2, -0.55, 0.0])
WORKSPACE_HI = np.array([0.8, 0.55, 0.6])
STAGES = ("seat_ik", "route_rrt", "refine", "certify")


@dataclass(frozen=True)
class SpeedScene:
    q_start: NDArray[np.float64]
    goal: Pose
    obstacle_centers: NDArray[np.float64]
    obstacle_radii: NDArray[np.float64]


def top_down(position: NDArray[np.float64], yaw: float) -> Pose:
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0, 0, 1]])
    R = R @ np.diag([1.0, -1.0, -1.0])  # z down
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, position
    return Pose.from_matrix(T)


def generate_scene(
    seed: int, n_obstacles: int = 120, config: PlannerConfig | None = None
) -> SpeedScene:
    rng = np.random.default_rng(seed)
    config = config or PlannerConfig.load()
    empty = WorldPool.build(None, None, table_z=0.0)
    robot = RobotSpheres(Pose())
    model = CollisionModel(robot, empty)
    ik = CollisionAwareIk(model, config)
    clear = Clearances(config.clearance_m, config.table_standoff_m)
    for _ in range(50):
        q_start = np.clip(pc.Q_HOME + rng.normal(0.0, 0.15, 7), pc.Q_MIN, pc.Q_MAX)
        target = rng.uniform([0.35, -0.45, 0.08], [0.7, 0.45, 0.4])
        goal = top_down(target, rng.uniform(-np.pi / 2, np.pi / 2))
        seat = ik.seat(goal.as_matrix(), [q_start, pc.Q_HOME], clear)
        if (
            seat is not None
            and seat.position_error_m < 1e-3
            and model.clearance(q_start, clear)[0] > 0
        ):
            break
    else:
        raise DemoBridgeError(f"could not draw a reachable goal for seed {seed}")
    keep = robot.evaluate(np.stack([q_start, seat.q]), with_jacobians=False)
    centers = rng.uniform(WORKSPACE_LO, WORKSPACE_HI, size=(4 * n_obstacles, 3))
    radii = rng.uniform(0.02, 0.04, size=len(centers))
    gap = np.linalg.norm(centers[:, None, None] - keep.centers[None], axis=-1)
    gap -= radii[:, None, None] + keep.radii[None, None]
    ok = gap.min(axis=(1, 2)) > CLUTTER_KEEP_OUT_M
    centers, radii = centers[ok][:n_obstacles], radii[ok][:n_obstacles]
    return SpeedScene(q_start, goal, centers, radii)


def run_speed_bench(scenes: int = 20, seed: int = 0, n_obstacles: int = 120) -> dict[str, Any]:
    config = PlannerConfig.load()
    rows: list[dict[str, Any]] = []
    checks: dict[str, Any] = {}
    for i in tqdm(range(scenes), desc="planner-speed", unit="scene"):
        scene = generate_scene(seed * 100_003 + i, n_obstacles, config)
        world = WorldPool.build(scene.obstacle_centers, scene.obstacle_radii, table_z=0.0)
        planner = MotionPlanner(world, Pose(), config)  # built once per scene
        if i == 0:
            checks = check_speed(planner.collision, seed=seed)
        start = time.perf_counter()
        try:
            plan = planner.plan(PlanRequest(q_start=scene.q_start, goal=scene.goal, seed=i))
            total = time.perf_counter() - start
            rows.append(
                {
                    "ok": plan.endpoint_position_error_m < 0.005,
                    "total_s": total,
                    "iterations": plan.iterations,
                    "error_mm": plan.endpoint_position_error_m * 1e3,
                    **{s: plan.stage_times_s.get(s, 0.0) for s in STAGES},
                }
            )
        except DemoBridgeError as exc:
            rows.append(
                {
                    "ok": False,
                    "total_s": time.perf_counter() - start,
                    "failed": str(exc),
                    "iterations": 0,
                    "error_mm": float("nan"),
                    **{s: 0.0 for s in STAGES},
                }
            )

    solved = [r for r in rows if "failed" not in r] or [{k: float("nan") for k in rows[0]}]

    def stats(key: str) -> dict[str, float]:
        v = np.array([r[key] for r in solved])  # over the scenes that were planned
        return {"median_s": float(np.median(v)), "p90_s": float(np.percentile(v, 90))}

    per_iter = np.array([r["refine"] / r["iterations"] for r in rows if r["iterations"]])
    return {
        "format_version": 1,
        "seed": seed,
        "scenes": scenes,
        "obstacles_per_scene": n_obstacles,
        "knots": config.knots,
        "success_rate": float(np.mean([r["ok"] for r in rows])),
        "planned": len([r for r in rows if "failed" not in r]),
        "stages": {s: stats(s) for s in (*STAGES, "total_s")},
        "sqp_iteration_median_s": float(np.median(per_iter)) if len(per_iter) else None,
        "failures": [r["failed"] for r in rows if "failed" in r],
        "validity_checks": checks,
    }


def format_speed_report(r: dict[str, Any]) -> str:
    lines = [
        f"planner speed: {r['scenes']} scenes, {r['obstacles_per_scene']} clutter spheres, "
        f"T={r['knots']}, seed {r['seed']}; goal-only multi-stage",
        f"  success (<5 mm)      : {r['success_rate'] * 100:.0f}%",
        f"  {'stage (planned: ' + str(r['planned']) + ')':<20} {'median':>9} {'p90':>9}",
    ]
    for stage, s in r["stages"].items():
        lines.append(f"  {stage:<20} {s['median_s'] * 1e3:7.1f}ms {s['p90_s'] * 1e3:7.1f}ms")
    if r["sqp_iteration_median_s"] is not None:
        lines.append(
            f"  one SQP iteration    : {r['sqp_iteration_median_s'] * 1e3:.1f} ms (median)"
        )
    checks = r.get("validity_checks", {})
    for path in ("compiled", "numpy"):
        if path in checks:
            c = checks[path]
            lines.append(
                f"  checks ({path:8s})  : {c['batched_per_s'] / 1e3:7.0f}k configs/s batched, "
                f"{c['single_us']:6.1f} us single ({c['valid_fraction'] * 100:.0f}% valid)"
            )
    for failure in r["failures"]:
        lines.append(f"  failed: {failure}")
    return "\n".join(lines)
