"""``python -m retarget.planner.warm`` compiles every kernel a plan runs, ahead of it."""

from __future__ import annotations

import numpy as np
import pytest

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner import MotionPlanner, PlanRequest, Primitive, WorldPool
from retarget.planner.collision import fast, fast_active, fast_motion
from retarget.planner.warm import warm

numba = pytest.importorskip("numba")


def _compiled() -> dict[str, int]:
    out = {}
    for module in (fast, fast_active, fast_motion):
        for name, value in vars(module).items():
            if isinstance(value, numba.core.dispatcher.Dispatcher):
                out[f"{module.__name__}.{name}"] = len(value.signatures)
    return out


def test_a_plan_after_the_warm_up_compiles_nothing_new() -> None:
    assert warm() > 0
    before = _compiled()
    assert sum(before.values()) > 0, before
    shelf = Primitive("box", (0.2, 0.1, 0.01), Pose(np.array([0.5, 0.1, 0.35])))
    world = WorldPool.build(table_z=0.0, primitives=[("shelf", shelf)])
    planner = MotionPlanner(world, Pose())
    down = np.array([0.0, 1.0, 0.0, 0.0])
    planner.plan(PlanRequest(pc.Q_HOME.copy(), Pose(np.array([0.45, -0.2, 0.2]), down)))
    assert _compiled() == before
