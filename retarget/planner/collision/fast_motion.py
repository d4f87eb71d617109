"""The compiled motion check: a whole straight joint motion certified in one call.

Semantics of ``Router.motion_valid`` (the numpy path stays the reference): sample the motion
one ``initial_m`` of travel apart; every sample must keep the threshold; a gap between two
samples is certified when their margins together exceed the farthest any robot point can
travel across it (per-joint lever arms), passes when its travel is under ``resolution_m``,
and is split otherwise. Here the splitting runs inside numba, so an edge costs one Python
call instead of one per split level.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from retarget.planner.collision import fast

MAX_EVALUATIONS = 20_000  # per motion; past this the motion counts as invalid


def motion_valid(
    packed: fast.Packed,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    levers: NDArray[np.float64],
    threshold: float,
    resolution_m: float,
    initial_m: float,
    zone: tuple[NDArray[np.float64], float, float, float] | None,
    taper: float,
    cap: float,
) -> tuple[bool, int]:
    """(valid, configurations checked). ``zone``: goals ``(K, 7)``, floor, radius, base."""
    goals, floor, radius, base = zone if zone is not None else (np.zeros((0, 7)), 0.0, 1.0, 0.0)
    out = np.zeros(2, dtype=np.int64)
    _MOTION(
        np.ascontiguousarray(a, dtype=np.float64),
        np.ascontiguousarray(b, dtype=np.float64),
        np.ascontiguousarray(levers, dtype=np.float64),
        threshold,
        resolution_m,
        initial_m,
        np.ascontiguousarray(goals, dtype=np.float64),
        floor,
        radius,
        base,
        taper,
        cap,
        out,
        *packed.arrays,
    )
    return bool(out[0]), int(out[1])


def _clearance_at_py(s, a, b, goals, floor, radius, base, taper, thr, cap, row, tv, one, arrays):
    """The clearance at ``a + s (b - a)`` (``row``, ``tv``, ``one``: scratch)."""
    for j in range(7):
        row[0, j] = a[j] + s * (b[j] - a[j])
    if goals.shape[0] > 0:  # a joint goal's contact zone: the taper falls towards the goal
        d = 1e18
        for k in range(goals.shape[0]):
            m = 0.0
            for j in range(7):
                m = max(m, abs(row[0, j] - goals[k, j]))
            d = min(d, m)
        t = min(d / radius, 1.0)
        tv[0] = floor + (max(base, floor) - floor) * t
    else:
        tv[0] = taper
    fast.KERNEL(row, tv, thr, cap, one, *arrays)
    return one[0]


def _motion_py(
    a, b, levers, thr, resolution, initial, goals, floor, radius, base, taper, cap, out,
    base_T, dh, robot, world, chunks, prims, pairs, sc, groups, pgroups, planes,
):  # fmt: skip
    arrays = (base_T, dh, robot, world, chunks, prims, pairs, sc, groups, pgroups, planes)
    row = np.empty((1, 7))
    tv = np.empty(1)
    one = np.empty(1)
    travel = 0.0
    for j in range(7):
        travel += levers[j] * abs(b[j] - a[j])
    n = max(2, math.ceil(travel / initial) + 1)
    lo = np.empty(MAX_EVALUATIONS)
    hi = np.empty(MAX_EVALUATIONS)
    c_lo = np.empty(MAX_EVALUATIONS)
    c_hi = np.empty(MAX_EVALUATIONS)
    evals = 0
    top = 0
    prev_s, prev_c = 0.0, 0.0
    for i in range(n):
        s = i / (n - 1)
        c = _clearance_at(
            s, a, b, goals, floor, radius, base, taper, thr, cap, row, tv, one, arrays
        )  # fmt: skip
        evals += 1
        if c < thr:
            out[0], out[1] = 0, evals
            return
        if i > 0:
            lo[top], hi[top], c_lo[top], c_hi[top] = prev_s, s, prev_c, c
            top += 1
        prev_s, prev_c = s, c
    while top > 0:
        top -= 1
        s0, s1, ca, cb = lo[top], hi[top], c_lo[top], c_hi[top]
        gap = travel * (s1 - s0)
        if (ca - thr) + (cb - thr) >= gap or gap <= resolution:
            continue
        if evals >= MAX_EVALUATIONS or top + 2 > MAX_EVALUATIONS:
            out[0], out[1] = 0, evals
            return
        sm = 0.5 * (s0 + s1)
        cm = _clearance_at(
            sm, a, b, goals, floor, radius, base, taper, thr, cap, row, tv, one, arrays
        )  # fmt: skip
        evals += 1
        if cm < thr:
            out[0], out[1] = 0, evals
            return
        lo[top], hi[top], c_lo[top], c_hi[top] = s0, sm, ca, cm
        lo[top + 1], hi[top + 1], c_lo[top + 1], c_hi[top + 1] = sm, s1, cm, cb
        top += 2
    out[0], out[1] = 1, evals


_clearance_at = fast.jit(_clearance_at_py)
_MOTION = fast.jit(_motion_py)
