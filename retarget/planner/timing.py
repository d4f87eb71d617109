"""Time parameterisation: the uniform knot spacing that keeps a path within joint limits."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

from demobridge_env.robot import panda_constants as pc

MIN_DT_S = 0.01


def uniform_dt(
    q: NDArray[np.float64], velocity_scale: float = 1.0, acceleration_scale: float = 1.0
) -> float:
    """The smallest knot spacing ``dt`` at which finite-difference velocities and
    accelerations of ``q (T, 7)`` stay within the scaled Panda limits."""
    vel = np.abs(np.diff(q, axis=0)) / (pc.DQ_MAX * velocity_scale)
    acc = np.abs(np.diff(q, n=2, axis=0)) / (pc.DDQ_MAX * acceleration_scale)
    dt_v = float(vel.max(initial=0.0))
    dt_a = float(np.sqrt(acc.max(initial=0.0)))
    return max(dt_v, dt_a, MIN_DT_S)


def limits_ok(q: NDArray[np.float64], dt: float, tol: float = 1e-6) -> bool:
    """Whether ``q (T, 7)`` sampled every ``dt`` respects position, velocity, acceleration."""
    vel = np.abs(np.diff(q, axis=0)) / dt
    acc = np.abs(np.diff(q, n=2, axis=0)) / dt**2
    return bool(
        np.all(q >= pc.Q_MIN - tol)
        and np.all(q <= pc.Q_MAX + tol)
        and np.all(vel <= pc.DQ_MAX * (1 + tol))
        and np.all(acc <= pc.DDQ_MAX * (1 + tol))
    )


def knot_times(
    q: NDArray[np.float64], velocity_scale: float = 1.0, acceleration_scale: float = 1.0
) -> NDArray[np.float64]:
    """Times ``(T,)`` of the knots of ``q (T, 7)``: each interval as short as the scaled
    velocity limits allow, lengthened where the acceleration limits need it, and spread over
    its neighbours so that speeds change smoothly. Slow stretches of a path are no longer
    run at the pace of its fastest one, as a uniform ``dt`` would."""
    dq = np.abs(np.diff(q, axis=0))  # (T-1, 7)
    dt = (dq / (pc.DQ_MAX * velocity_scale)).max(axis=1)
    ddq = np.abs(np.diff(q, n=2, axis=0)) / (pc.DDQ_MAX * acceleration_scale)
    dt_acc = np.sqrt(ddq.max(axis=1))  # the knot between intervals i and i+1
    dt[:-1] = np.maximum(dt[:-1], dt_acc)
    dt[1:] = np.maximum(dt[1:], dt_acc)
    dt = np.maximum(dt, MIN_DT_S)
    padded = np.pad(dt, 1, mode="edge")  # a moving max over three intervals
    dt = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
    return np.concatenate([[0.0], np.cumsum(dt)])


@contextmanager
def timed(times: dict[str, float], stage: str) -> Iterator[None]:
    """Add the wall time of the block to ``times[stage]``."""
    start = time.perf_counter()
    try:
        yield
    finally:
        times[stage] = times.get(stage, 0.0) + time.perf_counter() - start
