"""``demobridge bench mbm``: our planner on MotionBenchMaker's Panda problems.

Each problem is planned with its own joint goal from its start state, with the scene's
obstacles as exact primitives and no table. Each plan is then audited with exact geometry:
Franka's collision meshes (or our capsule model when none are given) against the exact
obstacles, 32 substeps per knot interval. A problem succeeds when a plan came back, starts at
the start state, ends at the goal within ``GOAL_TOLERANCE_RAD``, stays inside the joint limits
and the audit finds no penetration at all, with the world or between links.

The plan time is the wall time of ``MotionPlanner.plan`` (``time.perf_counter``), for every
attempt: a failure's time is the time it took to give up. The planner is built once per scene
(outside the timing), as the paper's long-lived worker does.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.bench.mbm_problems import (
    MBM_JOINT_LIMITS,
    MbmProblem,
    load_problem,
    problem_indices,
    scenario_folders,
)
from retarget.bench.tasks import InvalidBenchArgumentError
from retarget.planner import CollisionAudit

FORMAT_VERSION = 1
GOAL_TOLERANCE_RAD = 1e-4  # a joint goal is reached exactly; this allows float noise only
LIMIT_TOLERANCE_RAD = 1e-9  # "inside the limits by any amount", up to float noise
PENETRATION_REPORT_M = 0.002
LO, HI = MBM_JOINT_LIMITS


@dataclass(frozen=True)
class MbmOutcome:
    """One problem's result."""

    scenario: str
    index: int
    success: bool
    plan_time_s: float | None  # None when the request was refused before planning
    failure: str | None  # None, or why: "<stage>: <reason>", "goal", "limits", "collision"...
    max_penetration_m: float  # deepest robot/world penetration found by the audit (0 if none)
    max_self_penetration_m: float
    planner_finger_opening_m: float
    audit_finger_opening_m: float


def _judge(
    problem: MbmProblem, q: np.ndarray, audit: CollisionAudit
) -> tuple[str | None, float, float]:
    """(failure, world penetration, self penetration) of the plan ``q (T, 7)``."""
    result = audit.check(q)
    if np.max(np.abs(q[0] - problem.q_start)) > GOAL_TOLERANCE_RAD:
        return (
            "start: the plan does not start at the start state",
            result.max_penetration_m,
            result.max_self_penetration_m,
        )
    error = float(np.max(np.abs(q[-1] - problem.q_goal)))
    failure = None
    if error > GOAL_TOLERANCE_RAD:
        failure = f"goal: ends {error:.2e} rad from the goal"
    elif np.any(q < LO - LIMIT_TOLERANCE_RAD) or np.any(q > HI + LIMIT_TOLERANCE_RAD):
        over = float(np.max(np.maximum(LO - q, q - HI)))
        failure = f"limits: leaves the joint limits by {over:.2e} rad"
    elif result.max_penetration_m > 0:
        failure = f"collision: {result.max_penetration_m * 1e3:.2f} mm into an obstacle"
    elif result.max_self_penetration_m > 0:
        failure = f"self-collision: {result.max_self_penetration_m * 1e3:.2f} mm"
    return failure, result.max_penetration_m, result.max_self_penetration_m


def run_problem(problem: MbmProblem, seed: int, robot_meshes: Path | None) -> MbmOutcome:
    """Plan one problem with a planner built for its scene, and audit the plan."""
    from retarget.planner import (
        InvalidRequestError,
        MotionPlanner,
        PlanningFailed,
        PlanRequest,
        WorldPool,
    )

    audit_opening = 2 * problem.finger_joint_m  # MBM's own finger state (0.13 m apart)
    planner_opening = audit_opening  # plan the robot MBM has: its fingers, its limits
    world = WorldPool.build(primitives=list(problem.obstacles), table_z=None)
    planner = MotionPlanner(
        world,
        T_world_base=Pose(),
        joint_limits=MBM_JOINT_LIMITS,
        max_finger_opening_m=max(audit_opening, pc.GRIPPER_MAX_OPENING_M),
    )
    audit = CollisionAudit(
        [shape for _, shape in problem.obstacles],
        Pose(),
        table_z=None,
        finger_opening_m=audit_opening,
        robot_meshes=robot_meshes,
    )
    try:  # MBM has goals past the Panda's joint limits (table_under_pick/0003: joint 4)
        request = PlanRequest(
            q_start=problem.q_start,
            goal_q=problem.q_goal,
            finger_opening_m=planner_opening,
            seed=seed,
        )
    except InvalidRequestError as exc:
        why = f"request: {exc}"
        return MbmOutcome(
            problem.scenario, problem.index, False, None, why, 0.0, 0.0, planner_opening,
            audit_opening,
        )  # fmt: skip
    start = time.perf_counter()
    try:
        plan = planner.plan(request)
    except InvalidRequestError as exc:
        return MbmOutcome(
            problem.scenario, problem.index, False, None, f"request: {exc}", 0.0, 0.0,
            planner_opening, audit_opening,
        )  # fmt: skip
    except PlanningFailed as exc:
        elapsed = time.perf_counter() - start
        return MbmOutcome(
            problem.scenario,
            problem.index,
            False,
            elapsed,
            f"{exc.stage}: {exc.reason}",
            0.0,
            0.0,
            planner_opening,
            audit_opening,
        )
    elapsed = time.perf_counter() - start
    failure, depth, self_depth = _judge(problem, np.asarray(plan.q), audit)
    return MbmOutcome(
        problem.scenario,
        problem.index,
        failure is None,
        elapsed,
        failure,
        depth,
        self_depth,
        planner_opening,
        audit_opening,
    )


def select_problems(
    root: Path, per_scenario: int, scenarios: Iterable[str] | None = None
) -> list[MbmProblem]:
    """The first ``per_scenario`` problems of each chosen scenario (all found, if None)."""
    folders = scenario_folders(root)
    if not folders:
        raise InvalidBenchArgumentError(f"no <scenario>_panda folders under {root}")
    chosen = list(scenarios) if scenarios is not None else list(folders)
    unknown = [s for s in chosen if s not in folders]
    if unknown:
        raise InvalidBenchArgumentError(
            f"unknown MBM scenario(s) {unknown}; found: {list(folders)}"
        )
    return [
        load_problem(folders[s], i)
        for s in chosen
        for i in problem_indices(folders[s])[:per_scenario]
    ]


def run_mbm_bench(
    problems: list[MbmProblem],
    seed: int = 0,
    robot_meshes: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[MbmOutcome]:
    outcomes = []
    for k, problem in enumerate(problems):
        outcome = run_problem(problem, seed + k, robot_meshes)
        outcomes.append(outcome)
        if progress is not None:
            progress(f"{problem.name} {'ok' if outcome.success else outcome.failure}")
    return outcomes


def _aggregate(outcomes: list[MbmOutcome]) -> dict[str, Any]:
    times = np.array([o.plan_time_s for o in outcomes if o.plan_time_s is not None])
    reasons: dict[str, int] = {}
    for o in outcomes:
        if o.failure is not None:
            key = o.failure.split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
    return {
        "n": len(outcomes),
        "success": sum(o.success for o in outcomes),
        "collisions": sum(o.max_penetration_m > 0 for o in outcomes),
        "collisions_over_2mm": sum(o.max_penetration_m > PENETRATION_REPORT_M for o in outcomes),
        "self_collisions": sum(o.max_self_penetration_m > 0 for o in outcomes),
        "max_penetration_m": float(max((o.max_penetration_m for o in outcomes), default=0.0)),
        "plan_time_median_s": float(np.median(times)) if len(times) else None,
        "plan_time_p90_s": float(np.percentile(times, 90)) if len(times) else None,
        "failures": dict(sorted(reasons.items())),
    }


def summarize(outcomes: list[MbmOutcome], meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``format_version`` 1 summary: per scenario and over all problems."""
    scenarios = list(dict.fromkeys(o.scenario for o in outcomes))
    return {
        "format_version": FORMAT_VERSION,
        **({"meta": meta} if meta else {}),
        "results": {s: _aggregate([o for o in outcomes if o.scenario == s]) for s in scenarios},
        "all": _aggregate(outcomes),
    }


def format_table(summary: dict[str, Any]) -> str:
    cells = ("n", "success", "collide", "> 2 mm", "median s", "p90 s")
    header = f"{'scenario':<18} " + " ".join(f"{c:>9}" for c in cells)
    rows = [header, "-" * len(header)]
    for name, r in [*summary["results"].items(), ("all", summary["all"])]:
        rate = f"{100 * r['success'] / r['n']:.0f}%" if r["n"] else "-"
        med = "-" if r["plan_time_median_s"] is None else f"{r['plan_time_median_s']:.3f}"
        p90 = "-" if r["plan_time_p90_s"] is None else f"{r['plan_time_p90_s']:.3f}"
        values = (r["n"], rate, r["collisions"], r["collisions_over_2mm"], med, p90)
        rows.append(f"{name:<18} " + " ".join(f"{v:>9}" for v in values))
    return "\n".join(rows)


def outcome_rows(outcomes: list[MbmOutcome]) -> list[dict[str, Any]]:
    return [asdict(o) for o in outcomes]
