"""``demobridge bench tasks``: the paper's Table 2 on seeded noisy synthetic demonstrations.

For each task and each demo seed, every method retargets the same noisy demonstration in the
task's env; the executed rollout is then judged by :func:`retarget.stages.rollout_stages`
(the same simulator-only criteria for every method). ``ours`` is the coordinator; the
baselines get the true grasp and release frames, as in the paper.

Demo seeds are ``seed * 1000 + i`` for ``i < demos``, so benchmark seeds never overlap the
small seeds the tests use.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make
from retarget.baselines.common import BaselineInput
from retarget.baselines.robowheel import run_robowheel
from retarget.baselines.yoto import run_yoto
from retarget.coordinator.coordinator import Coordinator
from retarget.coordinator.demo_targets import initial_object_poses
from retarget.coordinator.report import STAGES
from retarget.events.filtering import filter_demo
from retarget.rollout import Rollout
from retarget.stages import rollout_stages
from tasks.registry import RETARGET_ENV_KWARGS, TASK_ENV_IDS
from tasks.synthetic.demos import TASKS, GroundTruth, noisy_synthetic_demo

JSON_FORMAT_VERSION = 1
METHODS: tuple[str, ...] = ("ours", "yoto", "robowheel")
ENV_KWARGS: dict[str, Any] = RETARGET_ENV_KWARGS


class InvalidBenchArgumentError(DemoBridgeError, ValueError):
    pass


def parse_choices(text: str, valid: Sequence[str], what: str) -> list[str]:
    """``"all"`` or a comma-separated subset of ``valid``; errors name the valid choices."""
    if text == "all":
        return list(valid)
    chosen = [t.strip() for t in text.split(",") if t.strip()]
    bad = [c for c in chosen if c not in valid]
    if bad or not chosen:
        raise InvalidBenchArgumentError(
            f"unknown {what} {bad or text!r}; valid: {', '.join(valid)} (or all)"
        )
    return chosen


@dataclass(frozen=True)
class DemoResult:
    task: str
    method: str
    demo_seed: int
    stages: dict[str, bool]
    reason: str
    retarget_time_s: float
    event_frame_error: float | None  # mean |detected - true| over grasp and release; ours
    infeasible_grasp: bool


def task_env(task: str) -> DemoBridgeEnv:
    return make(TASK_ENV_IDS[task], **ENV_KWARGS).unwrapped  # type: ignore[return-value]


def _reset_options(env: DemoBridgeEnv, truth: GroundTruth, demo: Any) -> dict[str, Any]:
    graspable = tuple(o.name for o in env.compiled.spec.objects if o.graspable)
    first = dict(truth.grasp_frame)
    poses = initial_object_poses(filter_demo(demo), graspable, first)
    return {"object_poses": {n: p.as_array().tolist() for n, p in poses.items()}}


def run_one(
    task: str,
    method: str,
    demo_seed: int,
    env: DemoBridgeEnv,
    judge_env: DemoBridgeEnv,
    coordinator: Coordinator | None,
) -> tuple[DemoResult, Rollout]:
    demo, truth = noisy_synthetic_demo(task, demo_seed)
    held = truth.held_object
    env_id = TASK_ENV_IDS[task]
    start = time.perf_counter()
    event_error = None
    if method == "ours":
        if coordinator is None:
            raise DemoBridgeError("method 'ours' needs a coordinator")
        coordinator.seed = demo_seed
        result = coordinator.run(demo)
        rollout = result.rollout
        holds = result.report.events.get("holds", [])
        if holds:
            h = holds[0]
            event_error = 0.5 * (
                abs(h["grasp_frame"] - truth.grasp_frame[held])
                + abs(h["release_frame"] - truth.release_frame[held])
            )
    else:
        data = BaselineInput(demo, truth.grasp_frame[held], truth.release_frame[held])
        options = _reset_options(env, truth, demo)
        runner = run_yoto if method == "yoto" else run_robowheel
        rollout = runner(env, env_id, ENV_KWARGS, demo_seed, options, data)
    elapsed = time.perf_counter() - start
    judged = rollout_stages(rollout, judge_env, held, truth.T_world_object_target)
    return (
        DemoResult(
            task, method, demo_seed, judged.reached, judged.reason, elapsed, event_error,
            truth.infeasible_grasp,
        ),
        rollout,
    )  # fmt: skip


def run_task_bench(
    tasks: Sequence[str],
    methods: Sequence[str],
    demos: int,
    seed: int,
    progress: Callable[[str], None] | None = None,
) -> list[DemoResult]:
    results = []
    for task in tasks:
        env, judge_env = task_env(task), task_env(task)
        coordinator = Coordinator(env, TASK_ENV_IDS[task], env_kwargs=ENV_KWARGS)
        for i in range(demos):
            demo_seed = seed * 1000 + i
            for method in methods:
                result, _ = run_one(task, method, demo_seed, env, judge_env, coordinator)
                results.append(result)
                if progress is not None:
                    progress(f"{task} {method} demo {i + 1}/{demos}: {result.reason or 'place'}")
        env.close()
        judge_env.close()
    return results


def aggregate(results: Sequence[DemoResult]) -> dict[str, dict[str, dict[str, Any]]]:
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for r in results:
        out.setdefault(r.task, {}).setdefault(r.method, {"rows": []})["rows"].append(r)
    for methods in out.values():
        for name, cell in methods.items():
            rows: list[DemoResult] = cell.pop("rows")
            errors = [r.event_frame_error for r in rows if r.event_frame_error is not None]
            methods[name] = {
                "n": len(rows),
                **{s: sum(r.stages[s] for r in rows) for s in STAGES},
                # the baselines are given the true frames, so their event error is 0
                "event_frame_error_median": float(np.median(errors)) if errors else 0.0,
                "retarget_time_median_s": float(np.median([r.retarget_time_s for r in rows])),
            }
    return out


def json_summary(results: Sequence[DemoResult], seed: int) -> dict[str, Any]:
    return {"format_version": JSON_FORMAT_VERSION, "seed": seed, "results": aggregate(results)}


def format_table(results: Sequence[DemoResult]) -> str:
    agg = aggregate(results)
    head = (
        f"{'Task':<14s}{'Method':<11s}"
        + "".join(f"{s.capitalize():>11s}" for s in STAGES)
        + f"{'time s':>9s}{'event err':>11s}"
    )
    lines = [head, "-" * len(head)]
    for task, methods in agg.items():
        for method in sorted(methods, key=lambda m: METHODS.index(m) if m in METHODS else 99):
            c = methods[method]
            cells = "".join(f"{f'{c[s]}/{c["n"]}':>11s}" for s in STAGES)
            err = f"{c['event_frame_error_median']:.1f}" if method == "ours" else "(true)"
            lines.append(
                f"{task:<14s}{method:<11s}{cells}{c['retarget_time_median_s']:>9.1f}{err:>11s}"
            )
    lines.append(
        "Cumulative stages (reach, grasp, transport, place) out of N demos; time: median wall "
        "time per demo; event err: median |detected - true| grasp/release frame at 30 fps."
    )
    return "\n".join(lines)


def plot_results(results: Sequence[DemoResult], path: Path) -> Path:
    agg = aggregate(results)
    fig = Figure(figsize=(4.0 * len(agg), 3.2))
    axes = fig.subplots(1, len(agg), squeeze=False)[0]
    for ax, (task, methods) in zip(axes, agg.items(), strict=True):
        x = np.arange(len(STAGES))
        names = [m for m in METHODS if m in methods]
        width = 0.8 / max(len(names), 1)
        for j, method in enumerate(names):
            c = methods[method]
            ax.bar(x + j * width, [c[s] / c["n"] for s in STAGES], width, label=method)
        ax.set_xticks(x + 0.4 - width / 2, [s.capitalize() for s in STAGES])
        ax.set_ylim(0, 1.05)
        ax.set_title(task)
        ax.set_ylabel("fraction of demos")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def parse_tasks(text: str) -> list[str]:
    return parse_choices(text, TASKS, "task")
