"""Path-fidelity metrics: DTW, nDTW and endpoint errors between TCP paths and poses.

Used by the coordinator (whether a plan followed the demonstration) and by the benchmarks
(Table 1, the demo benchmark), so it sits below both.

nDTW is normalised dynamic time warping (Ilharco et al. 2019, "General Evaluation for
Instruction Conditioned Navigation using Dynamic Time Warping"): the classic DTW between the
executed and the reference TCP paths, normalised by the reference length and a distance
threshold, ``exp(-DTW(R, Q) / (len(R) * d_th))``. It is 1 for identical paths and falls towards
0 as they part.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from demobridge_env.errors import DemoBridgeError

DEFAULT_D_TH_M = 0.05
"""nDTW's threshold distance (m): the success threshold of Ilharco et al. that scales DTW.

A path that stays a steady ``d_th`` from the reference scores ``exp(-1) ~ 0.37``.
"""


class InvalidMetricInputError(DemoBridgeError, ValueError):
    """A path, transform, threshold or scene result with the wrong shape or value."""


def _as_path(points: ArrayLike, name: str, problems: list[str]) -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        problems.append(f"{name} must have shape (N>=1, 3), got {arr.shape}")
    elif not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1)).tolist()
        problems.append(f"{name} has non-finite rows {bad[:10]}")
    return arr


def _check_paths(
    R: ArrayLike, Q: ArrayLike, problems: list[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    R_arr, Q_arr = _as_path(R, "R", problems), _as_path(Q, "Q", problems)
    if problems:
        raise InvalidMetricInputError("invalid DTW input: " + "; ".join(problems))
    return R_arr, Q_arr


def _dtw(R: NDArray[np.float64], Q: NDArray[np.float64]) -> float:
    """DTW of checked paths, one numpy pass per row of the cost matrix.

    With ``D`` the cumulative cost and ``c`` the point cost, row ``i`` is
    ``D[i, j] = c[i, j] + min(D[i-1, j], D[i-1, j-1], D[i, j-1])``. Taking
    ``t[j] = c[i, j] + min(D[i-1, j], D[i-1, j-1])`` first, the left dependence unrolls to
    ``D[i, j] = min_{k<=j} (t[k] + c[i, k+1] + ... + c[i, j])``, which is
    ``S[j] + cummin(t - S)[j]`` with ``S`` the running sum of ``c[i]``.
    """
    cost = np.linalg.norm(R[:, None, :] - Q[None, :, :], axis=-1)  # (N, M)
    prefix = np.cumsum(cost, axis=1)
    row = prefix[0].copy()  # first row: only steps (0, 1)
    diag_or_up = np.empty_like(row)
    for i in range(1, len(R)):
        diag_or_up[0] = row[0]
        np.minimum(row[1:], row[:-1], out=diag_or_up[1:])
        t = cost[i] + diag_or_up
        row = prefix[i] + np.minimum.accumulate(t - prefix[i])
    return float(row[-1])


def dtw_distance(R: ArrayLike, Q: ArrayLike) -> float:
    """Classic DTW between point paths ``R (N, 3)`` and ``Q (M, 3)`` (m).

    The sum of Euclidean point distances along the cheapest monotone alignment from
    ``(0, 0)`` to ``(N-1, M-1)`` with steps (1, 0), (0, 1) and (1, 1).
    """
    R_arr, Q_arr = _check_paths(R, Q, [])
    return _dtw(R_arr, Q_arr)


def ndtw(R: ArrayLike, Q: ArrayLike, d_th_m: float = DEFAULT_D_TH_M) -> float:
    """Normalised DTW of ``Q`` against the reference ``R``: ``exp(-DTW / (len(R) * d_th_m))``."""
    problems = []
    if not (np.isfinite(d_th_m) and d_th_m > 0):
        problems.append(f"d_th_m must be finite and > 0, got {d_th_m}")
    R_arr, Q_arr = _check_paths(R, Q, problems)
    return float(np.exp(-_dtw(R_arr, Q_arr) / (len(R_arr) * d_th_m)))


def endpoint_errors(T_final: ArrayLike, T_target: ArrayLike) -> tuple[float, float]:
    """Position error (m) and rotation angle error (rad, in [0, pi]) between two 4x4 poses."""
    problems = []
    mats = []
    for name, T in (("T_final", T_final), ("T_target", T_target)):
        mat = np.asarray(T, dtype=np.float64)
        if mat.shape != (4, 4):
            problems.append(f"{name} must have shape (4, 4), got {mat.shape}")
        elif not np.all(np.isfinite(mat)):
            problems.append(f"{name} must be finite")
        mats.append(mat)
    if problems:
        raise InvalidMetricInputError("invalid endpoint poses: " + "; ".join(problems))
    T_a, T_b = mats
    position_error = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    R_err = T_a[:3, :3].T @ T_b[:3, :3]
    # atan2 of sin and cos is accurate near 0 and pi, where arccos of the trace is not.
    skew = R_err - R_err.T  # 2 sin(angle) [axis]_x
    sin = 0.5 * float(np.linalg.norm([skew[2, 1], skew[0, 2], skew[1, 0]]))
    cos = 0.5 * (float(np.trace(R_err)) - 1.0)
    return position_error, float(np.arctan2(sin, cos))
