"""Per-scene metrics of the planner benchmark (Table 1) and their aggregation.

Path fidelity is normalised dynamic time warping (nDTW, Ilharco et al. 2019, "General
Evaluation for Instruction Conditioned Navigation using Dynamic Time Warping"): the classic DTW
between the executed and the reference TCP paths, normalised by the reference length and a
distance threshold, ``exp(-DTW(R, Q) / (len(R) * d_th))``. It is 1 for identical paths and falls
towards 0 as they part.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from demobridge_env.errors import DemoBridgeError

DEFAULT_D_TH_M = 0.05
"""nDTW's threshold distance (m): the success threshold of Ilharco et al. that scales DTW.

A path that stays a steady ``d_th`` from the reference scores ``exp(-1) ~ 0.37``.
"""

SUCCESS_THRESHOLD_M = 0.005
"""A scene succeeds when the executed TCP ends closer than this (m) to the goal."""

SPLITS: tuple[str, ...] = ("base", "attach")
SETTINGS: tuple[str, ...] = ("goal", "reference")
METHOD_ORDER: tuple[str, ...] = ("trajopt", "trajopt-seg", "single", "multi")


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


@dataclass(frozen=True)
class SceneResult:
    """One method on one benchmark scene.

    ``endpoint_*``, ``collided`` and ``max_penetration_m`` are measured on the rollout executed
    in the env; the ``plan_*`` twins on the planned trajectory itself. nDTW is against the
    reference path and is ``None`` in the goal setting. A scene that was not planned carries
    its ``failure`` and may hold NaN errors (nothing was executed).
    """

    split: str  # "base" or "attach"
    setting: str  # "goal" or "reference"
    method: str
    index: int
    planned: bool
    failure: str | None
    plan_time_s: float
    endpoint_error_m: float
    orientation_error_rad: float
    plan_endpoint_error_m: float
    plan_orientation_error_rad: float
    collided: bool
    max_penetration_m: float
    plan_collided: bool
    plan_max_penetration_m: float
    ndtw: float | None
    plan_ndtw: float | None

    def __post_init__(self) -> None:
        problems = []
        if self.split not in SPLITS:
            problems.append(f"split must be one of {SPLITS}, got {self.split!r}")
        if self.setting not in SETTINGS:
            problems.append(f"setting must be one of {SETTINGS}, got {self.setting!r}")
        if not self.method:
            problems.append("method must be a non-empty name")
        if self.index < 0:
            problems.append(f"index must be >= 0, got {self.index}")
        if not self.planned and not self.failure:
            problems.append("a scene that was not planned must name its failure")
        if not (np.isfinite(self.plan_time_s) and self.plan_time_s >= 0):
            problems.append(f"plan_time_s must be finite and >= 0, got {self.plan_time_s}")
        for name in ("max_penetration_m", "plan_max_penetration_m"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("ndtw", "plan_ndtw"):
            value = getattr(self, name)
            if self.setting == "goal" and value is not None:
                problems.append(f"{name} must be None in the goal setting, got {value}")
            elif value is not None and not 0 <= value <= 1:
                problems.append(f"{name} must be in [0, 1], got {value}")
        if problems:
            raise InvalidMetricInputError(
                f"invalid scene result ({self.split}/{self.setting}/{self.method} "
                f"#{self.index}): " + "; ".join(problems)
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _mean(values: list[float]) -> float:
    """Mean over the finite values; NaN when there are none."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _mean_or_none(values: list[float | None]) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def _summarise(group: list[SceneResult]) -> dict[str, Any]:
    plan_times = np.array([r.plan_time_s for r in group])
    return {
        "n": len(group),
        "success_rate": float(np.mean([r.endpoint_error_m < SUCCESS_THRESHOLD_M for r in group])),
        "collisions": sum(r.collided for r in group),
        "endpoint_error_mm": _mean([r.endpoint_error_m * 1e3 for r in group]),
        "orientation_error_deg": _mean([np.degrees(r.orientation_error_rad) for r in group]),
        "ndtw": _mean_or_none([r.ndtw for r in group]),
        "plan_time_median_s": float(np.median(plan_times)),
        "plan_time_p90_s": float(np.percentile(plan_times, 90)),
        "plan": {
            "success_rate": float(
                np.mean([r.plan_endpoint_error_m < SUCCESS_THRESHOLD_M for r in group])
            ),
            "collisions": sum(r.plan_collided for r in group),
            "endpoint_error_mm": _mean([r.plan_endpoint_error_m * 1e3 for r in group]),
            "ndtw": _mean_or_none([r.plan_ndtw for r in group]),
        },
        "planning_failures": sum(not r.planned for r in group),
    }


def method_sort_key(method: str) -> tuple[int, str]:
    """Table order: the known methods first, in ``METHOD_ORDER``, then the rest by name."""
    known = method in METHOD_ORDER
    return (METHOD_ORDER.index(method) if known else len(METHOD_ORDER), method)


def aggregate(results: list[SceneResult]) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """Group by split, setting and method: ``{split: {setting: {method: summary}}}``.

    Every scene counts in ``n``, the success rate (a NaN error is a failure), the collision
    counts and the planning times (failed attempts included). The mean errors and nDTW are over
    the scenes with a finite value (NaN when none; nDTW ``None`` when none, as in the goal
    setting). ``plan`` holds the same measures on the planned trajectories.
    """
    groups: dict[tuple[str, str, str], list[SceneResult]] = {}
    for r in results:
        groups.setdefault((r.split, r.setting, r.method), []).append(r)
    out: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    for split in SPLITS:
        for setting in SETTINGS:
            methods = sorted(
                {m for s, t, m in groups if (s, t) == (split, setting)}, key=method_sort_key
            )
            for method in methods:
                summary = _summarise(groups[split, setting, method])
                out.setdefault(split, {}).setdefault(setting, {})[method] = summary
    return out
