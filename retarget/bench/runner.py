"""``demobridge bench planner``: the synthetic benchmark of the paper's Table 1, as env rollouts.

For every scene: one MotionPlanner (shared by all methods), one env and one MuJoCo audit.
Each method plans; the plan is executed in the env with joint position control; metrics are
computed on the executed rollout and on the plan.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.bench.env import PlannerBenchTask
from retarget.bench.methods import BenchProblem, Method
from retarget.bench.metrics import SceneResult, aggregate
from retarget.bench.report import format_table, json_summary, plot_results
from retarget.bench.rollout import execute
from retarget.bench.scenes import SHORT_SIDE_M, BenchScene, SceneGenerator
from retarget.metrics import DEFAULT_D_TH_M, endpoint_errors, ndtw
from retarget.planner import (
    Attachment,
    CollisionAudit,
    MotionPlanner,
    PlannerConfig,
    PlanRequest,
    Primitive,
)

RESULTS_FORMAT_VERSION = 1


def _audit(scene: BenchScene) -> CollisionAudit:
    obstacles = [
        Primitive("sphere", (float(r),), Pose(c))
        for c, r in zip(scene.clutter_centers, scene.clutter_radii, strict=True)
    ]
    target = Primitive(scene.target.kind, scene.target.size, scene.T_world_object)
    if scene.split == "attach":
        carried = [Primitive(scene.target.kind, scene.target.size, scene.target.T_tcp_object)]
        return CollisionAudit(obstacles, Pose(), carried=carried, finger_opening_m=SHORT_SIDE_M)
    return CollisionAudit([*obstacles, target], Pose())


def _request(scene: BenchScene, setting: str) -> PlanRequest:
    attach = scene.split == "attach"
    return PlanRequest(
        q_start=scene.q_start,
        goal=scene.T_world_goal,
        reference=scene.reference if setting == "reference" else None,
        attach=Attachment("target", scene.target.T_tcp_object) if attach else None,
        taper_target=None if attach else "target",
        finger_opening_m=SHORT_SIDE_M if attach else pc.GRIPPER_MAX_OPENING_M,
        seed=scene.index,
    )


def evaluate_method(
    method: Method,
    scene: BenchScene,
    setting: str,
    planner: MotionPlanner,
    env: DemoBridgeEnv,
    audit: CollisionAudit,
    d_th_m: float,
) -> SceneResult:
    request = _request(scene, setting)
    start = time.perf_counter()
    failure = None
    try:
        plan = method.plan(BenchProblem(scene, setting, request, planner))
        q_plan, dt = np.asarray(plan.q, dtype=np.float64), float(plan.dt)
    except DemoBridgeError as exc:  # PlanningFailed and friends: the arm stays where it is
        failure = str(exc)
        q_plan, dt = scene.q_start[None].repeat(2, axis=0), 0.1
    plan_time = time.perf_counter() - start
    T_goal = scene.T_world_goal.as_matrix()
    ref = scene.reference[:, :3]

    T_plan, _ = planner.robot.tcp(q_plan)
    plan_pos, plan_rot = endpoint_errors(T_plan[-1], T_goal)
    plan_audit = audit.check(q_plan)
    executed = execute(env, q_plan, dt, gripper=1.0 if scene.split == "attach" else 0.0)
    pos, rot = endpoint_errors(executed.tcp[-1], T_goal)
    exec_audit = audit.check(executed.q)
    with_ref = setting == "reference"
    return SceneResult(
        split=scene.split,
        setting=setting,
        method=method.name,
        index=scene.index,
        planned=failure is None,
        failure=failure,
        plan_time_s=plan_time,
        endpoint_error_m=pos,
        orientation_error_rad=rot,
        plan_endpoint_error_m=plan_pos,
        plan_orientation_error_rad=plan_rot,
        collided=exec_audit.collides(),
        max_penetration_m=exec_audit.max_penetration_m,
        plan_collided=plan_audit.collides(),
        plan_max_penetration_m=plan_audit.max_penetration_m,
        ndtw=ndtw(ref, executed.tcp[:, :3, 3], d_th_m) if with_ref else None,
        plan_ndtw=ndtw(ref, T_plan[:, :3, 3], d_th_m) if with_ref else None,
    )


def run_planner_bench(
    splits: list[str],
    settings: list[str],
    methods: list[Method],
    scenes: int,
    seed: int,
    out_dir: Path | None = None,
    d_th_m: float = DEFAULT_D_TH_M,
) -> dict[str, Any]:
    config = PlannerConfig.load()
    generator = SceneGenerator(config)
    results: list[SceneResult] = []
    jobs = sum(len([m for m in methods if s in m.settings]) for s in settings)
    started = time.perf_counter()
    with tqdm(total=len(splits) * scenes * jobs, desc="bench planner", unit="plan") as bar:
        for split in splits:
            for index in range(scenes):
                scene = generator.generate(seed, index, split)
                planner = MotionPlanner(scene.world(), Pose(), config)
                env = DemoBridgeEnv(PlannerBenchTask(scene), terminate_on_success=False)
                audit = _audit(scene)
                for setting in settings:
                    for method in methods:
                        if setting not in method.settings:
                            continue
                        results.append(
                            evaluate_method(method, scene, setting, planner, env, audit, d_th_m)
                        )
                        bar.update(1)
                env.close()
    agg = aggregate(results)
    report = {
        "format_version": RESULTS_FORMAT_VERSION,
        "seed": seed,
        "scenes": scenes,
        "d_th_m": d_th_m,
        "wall_time_s": time.perf_counter() - started,
        "config": asdict(config),
        "aggregate": agg,
        "per_scene": [r.to_dict() for r in results],
    }
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "results.json").write_text(json.dumps(report, indent=2, default=float))
        plot_results(agg, out_dir / "planner_bench.png")
    return report


def summary(report: dict[str, Any]) -> dict[str, Any]:
    return json_summary(report["aggregate"], report["seed"], report["scenes"], report["d_th_m"])


def table(report: dict[str, Any]) -> str:
    return format_table(report["aggregate"], report["d_th_m"])
