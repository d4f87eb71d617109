"""Per-scene results of the planner benchmark (Table 1) and their aggregation.

The path metrics themselves (DTW, nDTW, endpoint errors) live in ``retarget.metrics``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from retarget.metrics import InvalidMetricInputError

SUCCESS_THRESHOLD_M = 0.005
"""A scene succeeds when the executed TCP ends closer than this (m) to the goal."""

SPLITS: tuple[str, ...] = ("base", "attach")
SETTINGS: tuple[str, ...] = ("goal", "reference")
METHOD_ORDER: tuple[str, ...] = ("trajopt", "trajopt-seg", "single", "multi")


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
