"""How many variants of a task's demonstrations the coordinator validates, and why not.

    summary = measure("cup_stack", demos, variants=10, seed=0)

Every variant is retargeted in-process: variants that need no env kwargs share one env and
coordinator (as ``demobridge generate`` does); one with kwargs (a moved plate, distractors)
gets its own env. The source demo is retargeted too, so a variant's failure can be read
against its source's.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from typing import Any, cast

from demobridge_env.demo import Demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.registration import make
from retarget.augment.options import AugmentOptions
from retarget.augment.variants import Augmenter
from retarget.coordinator.coordinator import Coordinator, RetargetResult
from tasks.registry import RETARGET_ENV_KWARGS, task_env_id

MEASURE_FORMAT_VERSION = 1


def measure(
    task: str,
    demos: Sequence[Demo],
    variants: int = 10,
    seed: int = 0,
    options: AugmentOptions | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Retarget ``variants`` variants of each of ``demos`` in built-in ``task``.

    Demo ``i``'s variants are drawn with seed ``seed * 1000 + i`` (the rest of ``options``
    as given) and retargeted with coordinator seed ``seed * 1000 + i``. Returns a JSON-able
    summary: per source demo, the source's own result, validated / total and the failure
    reasons (counted, and per variant)."""
    env_id = task_env_id(task)
    base = options or AugmentOptions()
    shared = _coordinator(env_id, {})
    rows = []
    try:
        for i, demo in enumerate(demos):
            demo_seed = seed * 1000 + i
            augmenter = Augmenter(task, demo, replace(base, variants=variants, seed=demo_seed))
            source = _run(shared, demo, demo_seed)
            results = []
            for k in range(variants):
                variant = augmenter.variant(k)
                if variant.env_kwargs:
                    own = _coordinator(env_id, variant.env_kwargs)
                    try:
                        result = _run(own, variant.demo, demo_seed)
                    finally:
                        own.env.close()
                else:
                    result = _run(shared, variant.demo, demo_seed)
                results.append({"index": k, "variant_seed": variant.seed, **result,
                                "params": variant.params})  # fmt: skip
                if progress is not None:
                    progress(f"{task} demo {i} variant {k}: {result['failure'] or 'validated'}")
            rows.append(_demo_row(demo, source, results))
    finally:
        shared.env.close()
    validated = sum(r["validated"] for r in rows)
    total = sum(r["total"] for r in rows)
    return {
        "format_version": MEASURE_FORMAT_VERSION,
        "task": task,
        "seed": seed,
        "variants_per_demo": variants,
        "options": {k: _jsonable(v) for k, v in asdict(base).items()},
        "validated": validated,
        "total": total,
        "rate": validated / total if total else 0.0,
        "demos": rows,
    }


def _coordinator(env_id: str, env_kwargs: dict[str, Any]) -> Coordinator:
    kwargs = {**RETARGET_ENV_KWARGS, **env_kwargs}
    env = cast(DemoBridgeEnv, make(env_id, **kwargs).unwrapped)
    return Coordinator(env, env_id, env_kwargs=kwargs)


def _run(coordinator: Coordinator, demo: Demo, seed: int) -> dict[str, Any]:
    coordinator.seed = seed
    start = time.perf_counter()
    result: RetargetResult = coordinator.run(demo)
    report = result.report
    return {
        "success": report.success,
        "stage": report.stage,
        "failure": report.failure,
        "attempts": len(report.attempts),
        "time_s": round(time.perf_counter() - start, 3),
    }


def _demo_row(demo: Demo, source: dict[str, Any], results: list[dict[str, Any]]
              ) -> dict[str, Any]:  # fmt: skip
    failures = Counter(r["failure"] for r in results if not r["success"])
    stages = Counter(str(r["stage"]) for r in results if not r["success"])
    return {
        "source": demo.source,
        "source_result": source,
        "validated": sum(r["success"] for r in results),
        "total": len(results),
        "failures": dict(failures.most_common()),
        "failed_at_stage": dict(stages.most_common()),
        "variants": results,
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, int | float | str | bool) or value is None:
        return value
    return str(value)
