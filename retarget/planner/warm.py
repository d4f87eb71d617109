"""Compile the planner's numba kernels into numba's on-disk cache, ahead of the first plan.

``python -m retarget.planner.warm`` (run by ``make setup``, and by ``demobridge demo`` beside
perception) plans a few small problems that reach every kernel: the clearance checks, the
routing edge checks, the refinement's active set and the between-knots certificate, with and
without a held object.
Numba then loads the compiled kernels from ``__pycache__`` instead of compiling them in the
user's first retarget. Without numba (the ``fast`` extra) there is nothing to compile.
"""

from __future__ import annotations

import time

import numpy as np

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner.audit import Primitive
from retarget.planner.collision.fast import available
from retarget.planner.collision.world import ObjectSpheres, WorldPool
from retarget.planner.motion import MotionPlanner
from retarget.planner.types import Attachment, PlanningFailed, PlanRequest


def warm() -> float:
    """Plan the warm-up problems; returns the seconds it took (compiling included)."""
    start = time.perf_counter()
    down = Pose(np.zeros(3), np.array([0.0, 1.0, 0.0, 0.0]))  # TCP pointing down
    box = Primitive("box", (0.05, 0.05, 0.05), Pose(np.array([0.45, 0.25, 0.05])))
    can = ObjectSpheres(np.zeros((1, 3)), np.array([0.03]), Pose(np.array([0.5, -0.2, 0.05])))
    world = WorldPool.build(table_z=0.0, primitives=[("box", box)], objects={"can": can})
    planner = MotionPlanner(world, Pose())
    goal = Pose(np.array([0.5, 0.0, 0.3]), down.quat_wxyz)
    grasp = Attachment("can", Pose(np.array([0.0, 0.0, 0.05])))
    requests = [
        PlanRequest(pc.Q_HOME.copy(), goal),
        PlanRequest(pc.Q_HOME.copy(), goal, attach=grasp),
        PlanRequest(pc.Q_HOME.copy(), goal_q=pc.Q_HOME + 0.3),
    ]
    for request in requests:
        try:
            plan = planner.plan(request)
            up = Pose(goal.position + np.array([0.0, 0.0, 0.05]), goal.quat_wxyz)
            planner.straight(PlanRequest(plan.q[-1], up))
        except PlanningFailed:
            pass  # a failed warm-up plan has still compiled what it ran
    return time.perf_counter() - start


def main() -> None:
    if not available():
        print("numba is not installed: the planner runs its numpy kernels, nothing to compile")
        return
    print(f"planner kernels compiled and cached in {warm():.1f} s")


if __name__ == "__main__":
    main()
