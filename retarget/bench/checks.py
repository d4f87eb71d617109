"""Collision-check throughput: configurations checked per second, batched and one at a time.

The validity check is the router's inner loop. ``check_speed`` times the checker RRT-Connect
uses (the compiled kernel with its cap and early exit) and, for reference, the numpy path,
on random configurations of a cluttered planner-speed scene. Medians over repeats.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from demobridge_env.robot import panda_constants as pc
from retarget.planner import Clearances, CollisionModel

REPEATS = 5


def _median_time(fn: Any, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _time_checker(check: Any, Q: np.ndarray, n_single: int) -> dict[str, float]:
    check(Q[:10], 0.0)  # compile / warm up
    t_batch = _median_time(lambda: check(Q, 0.0))
    rows = [Q[i : i + 1] for i in range(n_single)]

    def singles_loop() -> None:
        for row in rows:
            check(row, 0.0)

    t_single = _median_time(singles_loop)
    return {
        "batched_per_s": len(Q) / t_batch,
        "single_us": 1e6 * t_single / n_single,
        "valid_fraction": float(np.mean(check(Q, 0.0) >= 0)),
    }


def check_speed(
    model: CollisionModel, batch: int = 20_000, singles: int = 2_000, seed: int = 0
) -> dict[str, Any]:
    """Checks per second for ``batch`` configurations at once and microseconds per single
    check, for the compiled checker (when numba is installed) and the numpy path."""
    rng = np.random.default_rng(seed)
    Q = rng.uniform(pc.Q_MIN, pc.Q_MAX, (batch, 7))
    clear = Clearances(0.01, 0.01)
    out: dict[str, Any] = {"batch": batch, "singles": singles, "robot_spheres": model.robot.n_robot}
    compiled = model.compiled
    paths = [("compiled", True)] if compiled else []
    paths.append(("numpy", False))
    try:
        for name, flag in paths:
            model.compiled = flag
            scale = 1 if flag else 20  # the numpy path is slow: fewer samples
            out[name] = _time_checker(model.checker(clear), Q[: batch // scale], singles // scale)
    finally:
        model.compiled = compiled
    return out
