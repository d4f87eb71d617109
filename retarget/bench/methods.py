"""The planners the benchmark compares, behind one small interface.

A method has a ``name``, the ``settings`` it applies to ("goal", "reference") and
``plan(problem) -> Plan``. Our ``multi`` and ``single`` modes and the two trajectory-
optimisation baselines all use the scene's one ``MotionPlanner`` (the same collision model,
costs and OSQP problem). To benchmark your own planner, write a class with those three
members (use ``problem.scene`` and ``problem.request``; return any object with ``q (T, 7)``
and ``dt``, e.g. a ``retarget.planner.types.Plan``) and pass ``--methods your.module:YourClass``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace
from typing import Protocol, cast

import numpy as np

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from retarget.bench.scenes import BenchScene
from retarget.planner import IGNORE_SCENE, MotionPlanner, Plan, PlanRequest, uniform_dt

SEGMENTS = 4  # coarse reference waypoints chained by trajopt-seg


@dataclass(frozen=True)
class BenchProblem:
    scene: BenchScene
    setting: str  # "goal" or "reference"
    request: PlanRequest
    planner: MotionPlanner


class Method(Protocol):
    name: str
    settings: tuple[str, ...]

    def plan(self, problem: BenchProblem) -> Plan: ...


class MultiStage:
    name = "multi"
    settings = ("goal", "reference")

    def plan(self, problem: BenchProblem) -> Plan:
        return problem.planner.plan(replace(problem.request, mode="multi"))


class SingleStage:
    name = "single"
    settings = ("goal", "reference")

    def plan(self, problem: BenchProblem) -> Plan:
        return problem.planner.plan(replace(problem.request, mode="single"))


def _straight_refine(planner: MotionPlanner, request: PlanRequest) -> Plan:
    """Trajectory optimisation seeded by a straight joint line to a plain IK goal."""
    q_goal = planner.ik.solve(request.q_start, request.pose_goal.as_matrix(), IGNORE_SCENE).q
    T = planner.config.knots
    seed = np.linspace(request.q_start, q_goal, T, dtype=np.float64)
    dt = max(1.3 * uniform_dt(seed, 0.6, 0.6), 2.0 / (T - 1))
    return planner.refine_from(request, seed, dt)


class Trajopt:
    """Goal-only trajectory optimisation: it does not use a reference even when given one."""

    name = "trajopt"
    settings = ("goal", "reference")

    def plan(self, problem: BenchProblem) -> Plan:
        return _straight_refine(problem.planner, replace(problem.request, reference=None))


class TrajoptSegmented:
    """Chains trajopt through coarse waypoints of the reference."""

    name = "trajopt-seg"
    settings = ("reference",)

    def plan(self, problem: BenchProblem) -> Plan:
        request = problem.request
        if request.reference is None:
            raise DemoBridgeError("trajopt-seg needs a reference path")
        ref = request.reference
        marks = np.linspace(0, len(ref) - 1, SEGMENTS + 1).round().astype(int)[1:]
        q = request.q_start
        pieces, dts, stage = [], [], 0.0
        for k, i in enumerate(marks):
            last = k == len(marks) - 1
            goal = request.pose_goal if last else Pose.from_array(ref[i])
            seg = replace(
                request,
                q_start=q,
                goal=goal,
                reference=None,
                taper_target=request.taper_target if last else None,
            )
            plan = _straight_refine(problem.planner, seg)
            pieces.append(plan.q if k == 0 else plan.q[1:])
            dts.append(plan.dt)
            stage += plan.total_time_s
            q = plan.q[-1]
        return replace(plan, q=np.concatenate(pieces), dt=max(dts), stage_times_s={"refine": stage})


METHODS: dict[str, type] = {
    "trajopt": Trajopt,
    "trajopt-seg": TrajoptSegmented,
    "single": SingleStage,
    "multi": MultiStage,
}


def make_method(spec: str) -> Method:
    """A registered method name, or ``package.module:ClassName`` for your own planner."""
    if spec in METHODS:
        return METHODS[spec]()
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            cls = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError, ValueError) as exc:
            raise DemoBridgeError(f"cannot load method {spec!r}: {exc}") from exc
        if not isinstance(cls, type):
            raise DemoBridgeError(
                f"method {spec!r} is a {type(cls).__name__}, not a class with name, settings "
                "and plan (see retarget.bench.methods.Method)"
            )
        try:
            method = cls()
        except Exception as exc:  # a user's class: any failure to build it is its own
            raise DemoBridgeError(f"cannot build method {spec!r}: {exc}") from exc
        missing = [m for m in ("name", "settings", "plan") if not hasattr(method, m)]
        if missing or not callable(getattr(method, "plan", None)):
            raise DemoBridgeError(
                f"method {spec!r} has no {', '.join(missing) or 'callable plan'} "
                "(see retarget.bench.methods.Method)"
            )
        return cast(Method, method)
    raise DemoBridgeError(
        f"unknown method {spec!r}; built in: {', '.join(METHODS)}, or give module:Class"
    )
