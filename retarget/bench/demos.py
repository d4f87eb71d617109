"""``demobridge bench demos``: open-world retargeting on the synthetic real-track patterns.

Each pattern of ``tasks.synthetic.patterns`` (continuous holds with touch-downs, two-object
sequences, regrasps, out-of-reach lifts, 120 fps, ...; and ``long30``, 30 s of several holds)
is scripted for ``demos`` seeds
(``seed * 1000 + i``) in a scene of its own. Each demo is retargeted into that scene with the
demo's own goal (``tasks.demo_goal.DemoGoal``) as the task, exactly as ``demobridge retarget
--scene`` does, and scored on:

- ``place``: the rollout met the demo goal (every moved object where the person left it);
- the event detector against the script's true holds (``retarget.events.scoring``): the
  median grasp/release frame error at 30 fps over matched holds, missed and extra holds;
- the retargeting wall time, and its ratio to the demo's own duration;
- the path fidelity of the executed object paths (nDTW, largest deviation).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from demobridge_env.env import DemoBridgeEnv
from retarget.coordinator.coordinator import Coordinator
from retarget.events.scoring import score_holds
from tasks.demo_goal import DemoGoal
from tasks.registry import RETARGET_ENV_KWARGS, SCENE_ENV_ID
from tasks.synthetic.motion import TrueHold
from tasks.synthetic.patterns import PATTERNS as SYNTHETIC_PATTERNS
from tasks.synthetic.patterns import PatternDemo, long_demo, pattern_demo

JSON_FORMAT_VERSION = 1
LONG_PATTERN = "long30"  # a 30 s demo of several holds of two objects, some with touch-downs
PATTERNS = (*SYNTHETIC_PATTERNS, LONG_PATTERN)


@dataclass(frozen=True)
class PatternResult:
    pattern: str
    demo_seed: int
    place: bool
    stage: str | None
    failure: str | None
    event_errors: list[float]  # grasp and release frame errors (30 fps) of matched holds
    missed_holds: int
    extra_holds: int
    retarget_time_s: float
    demo_duration_s: float
    ndtw: float | None
    max_deviation_m: float | None


def _case(pattern: str, demo_seed: int) -> PatternDemo:
    if pattern == LONG_PATTERN:
        return long_demo(demo_seed, duration_s=30.0)
    return pattern_demo(pattern, demo_seed)


def run_one(pattern: str, demo_seed: int) -> PatternResult:
    case = _case(pattern, demo_seed)
    env = DemoBridgeEnv(DemoGoal.from_demo(case.scene, case.demo), **RETARGET_ENV_KWARGS)
    t0 = time.perf_counter()
    try:
        coordinator = Coordinator(env, SCENE_ENV_ID, env_kwargs=RETARGET_ENV_KWARGS, seed=demo_seed)
        report = coordinator.run(case.demo).report
    finally:
        env.close()
    elapsed = time.perf_counter() - t0
    detected = [TrueHold(h["object"], h["grasp_frame"], h["release_frame"]) for h in report.holds]
    errors, missed, extra = score_holds(detected, case.holds, case.fps)
    finite = [
        e for err in errors for e in (err.grasp_frames, err.release_frames) if math.isfinite(e)
    ]
    fidelity = report.path_fidelity
    return PatternResult(
        pattern=pattern,
        demo_seed=demo_seed,
        place=report.success,
        stage=report.stage,
        failure=report.failure,
        event_errors=finite,
        missed_holds=missed,
        extra_holds=extra,
        retarget_time_s=elapsed,
        demo_duration_s=float(case.demo.t[-1] - case.demo.t[0]),
        ndtw=fidelity.get("ndtw"),
        max_deviation_m=fidelity.get("max_deviation_m"),
    )


def run_demo_bench(
    patterns: Sequence[str],
    demos: int,
    seed: int,
    progress: Callable[[str], None] | None = None,
) -> list[PatternResult]:
    results = []
    for pattern in patterns:
        for i in range(demos):
            result = run_one(pattern, seed * 1000 + i)
            results.append(result)
            if progress is not None:
                progress(f"{pattern} seed {result.demo_seed}: {result.stage or 'none'}")
    return results


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def aggregate(results: Sequence[PatternResult]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for pattern in dict.fromkeys(r.pattern for r in results):
        rows = [r for r in results if r.pattern == pattern]
        ndtws = [r.ndtw for r in rows if r.ndtw is not None]
        out[pattern] = {
            "n": len(rows),
            "place": sum(r.place for r in rows),
            "event_frame_error_median": _median([e for r in rows for e in r.event_errors]),
            "missed_holds": sum(r.missed_holds for r in rows),
            "extra_holds": sum(r.extra_holds for r in rows),
            "exact_holds_fraction": float(
                np.mean([r.missed_holds == 0 and r.extra_holds == 0 for r in rows])
            ),
            "retarget_time_median_s": _median([r.retarget_time_s for r in rows]),
            "time_per_demo_second_median": _median(
                [r.retarget_time_s / max(r.demo_duration_s, 1e-9) for r in rows]
            ),
            "ndtw_median": _median(ndtws),
        }
    return out


def json_summary(results: Sequence[PatternResult], seed: int) -> dict[str, Any]:
    return {"format_version": JSON_FORMAT_VERSION, "seed": seed, "results": aggregate(results)}


def rows(results: Sequence[PatternResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in results]


def format_table(results: Sequence[PatternResult]) -> str:
    header = (
        f"{'pattern':<14s}{'place':>8s}{'exact holds':>13s}{'missed':>8s}{'extra':>7s}"
        f"{'event err':>11s}{'time s':>8s}{'time/demo s':>13s}{'nDTW':>7s}"
    )
    lines = [header]
    for pattern, c in aggregate(results).items():
        n = c["n"]
        err = c["event_frame_error_median"]
        ndtw = c["ndtw_median"]
        lines.append(
            f"{pattern:<14s}{c['place']:>5d}/{n:<2d}{c['exact_holds_fraction'] * n:>10.0f}/{n:<2d}"
            f"{c['missed_holds']:>8d}{c['extra_holds']:>7d}"
            f"{'-' if err is None else f'{err:.1f}':>11s}{c['retarget_time_median_s']:>8.1f}"
            f"{c['time_per_demo_second_median']:>13.2f}{'-' if ndtw is None else f'{ndtw:.2f}':>7s}"
        )
    lines.append(
        "place: the demo goal met; exact holds: demos with no missed or extra hold; event err: "
        "median |detected - true| grasp/release frame at 30 fps; time: median wall time per "
        "demo; time/demo s: per second of demonstration; nDTW: median executed vs demonstrated "
        "object path."
    )
    return "\n".join(lines)


__all__ = ["PATTERNS", "aggregate", "format_table", "json_summary", "run_demo_bench"]
