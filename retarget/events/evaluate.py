"""Event timing error against ground truth, and its figure on noisy synthetic demos.

``hold_errors(demo, true_holds)`` extracts the events of one demonstration and scores them
with ``scoring.score_holds``: per true hold (several per object allowed) the grasp and
release frame errors of the detected hold matched to it by overlap, in frames at 30 fps, and
the detected holds that match none. ``synthetic_event_errors(task, seeds)`` runs it on the
task demos (``tasks.synthetic.demos.noisy_synthetic_demo``), ``pattern_event_errors(pattern,
seeds)`` on the pattern demos (``tasks.synthetic.patterns.pattern_demo``), both under the
default single-view ``NoiseModel``.

    python -m retarget.events.evaluate --seeds 0-19 [--task mug_on_plate] [--clean]
    python -m retarget.events.evaluate --patterns all --seeds 0-19 [--verbose]

prints per task or pattern the median, p90 and max frame error of the matched holds (grasp
and release errors pooled, frames at 30 fps), the missed and spurious holds, and the
fraction of seeds with every true hold found and no extra one ("exact").
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.phases import Events, extract_events
from retarget.events.scoring import EventError, score_holds
from tasks.synthetic.demos import TASKS, GroundTruth, noisy_synthetic_demo, synthetic_demo
from tasks.synthetic.motion import TrueHold
from tasks.synthetic.noise import NoiseModel
from tasks.synthetic.patterns import PATTERNS, pattern_demo


@dataclass(frozen=True)
class DemoEventErrors:
    source: str
    errors: tuple[EventError, ...]  # one per true hold
    spurious_holds: int  # detected holds matching no true hold
    failure: str | None = None  # why extraction raised, if it did


def event_frame_errors(
    events: Events, grasp_frame: Mapping[str, int], release_frame: Mapping[str, int]
) -> tuple[tuple[EventError, ...], int]:
    """Per truly held object (one hold each), the grasp and release frame errors of
    ``events``, and the number of detected holds that match no true hold."""
    true = [TrueHold(name, g, release_frame[name]) for name, g in grasp_frame.items()]
    errors, _, extra = score_holds(events.holds, true)
    return errors, extra


def hold_errors(demo: Demo, true: Sequence[TrueHold]) -> DemoEventErrors:
    """Extract the events of ``demo`` and score them against its ``true`` holds (errors in
    frames at 30 fps); a failed extraction misses every hold."""
    try:
        events = extract_events(demo)
    except DemoBridgeError as error:
        missed = tuple(EventError(h.object_name, math.inf, math.inf) for h in true)
        return DemoEventErrors(demo.source, missed, 0, str(error))
    errors, _, extra = score_holds(events.holds, true, demo.fps)
    return DemoEventErrors(demo.source, errors, extra)


def demo_event_errors(demo: Demo, truth: GroundTruth) -> DemoEventErrors:
    """``hold_errors`` of a task's synthetic demo."""
    true = [TrueHold(n, g, truth.release_frame[n]) for n, g in truth.grasp_frame.items()]
    return hold_errors(demo, true)


def pattern_event_errors(pattern: str, seeds: Sequence[int], clean: bool = False
                         ) -> list[DemoEventErrors]:  # fmt: skip
    """Scores of ``pattern_demo(pattern, seed)`` for ``seeds``, noisy unless ``clean``."""
    results = []
    for seed in seeds:
        d = pattern_demo(pattern, seed)
        results.append(hold_errors(d.clean if clean else d.demo, d.holds))
    return results


def synthetic_event_errors(
    task: str, seeds: Sequence[int], noise: NoiseModel | None = None, clean: bool = False
) -> list[DemoEventErrors]:
    """Scores of ``task``'s synthetic demos for ``seeds``, noisy unless ``clean``."""
    results = []
    for seed in seeds:
        if clean:
            demo, truth = synthetic_demo(task, seed)
        else:
            demo, truth = noisy_synthetic_demo(task, seed, noise)
        results.append(demo_event_errors(demo, truth))
    return results


def pooled_frame_errors(results: Sequence[DemoEventErrors]) -> np.ndarray:
    """Every grasp and release error of ``results`` in one array (frames)."""
    return np.array(
        [v for r in results for e in r.errors for v in (e.grasp_frames, e.release_frames)]
    )


def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"3"`` or ``"0,4,7-9"`` as a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.partition("-")
            seeds += range(int(low), int(high or low) + 1)
    except ValueError:
        raise DemoBridgeError(f"seeds must look like 0-19 or 0,4,7-9, got {text!r}") from None
    if not seeds:
        raise DemoBridgeError(f"seeds {text!r} name no seed")
    return seeds


def _summary(name: str, results: Sequence[DemoEventErrors]) -> str:
    errors = pooled_frame_errors(results)
    finite = errors[np.isfinite(errors)]
    missed = sum(1 for r in results for e in r.errors if math.isinf(e.grasp_frames))
    spurious = sum(r.spurious_holds for r in results)
    exact = np.mean([not r.spurious_holds and np.isfinite(pooled_frame_errors([r])).all()
                     for r in results])  # fmt: skip
    if not len(finite):
        finite = np.array([math.inf])
    return (
        f"{name:<14}{np.median(finite):>8.1f}{np.percentile(finite, 90, method='higher'):>8.1f}"
        f"{finite.max():>8.1f}{missed:>8d}{spurious:>10d}{exact:>10.2f}"
    )


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0-19", help="e.g. 0-19 or 0,4,7-9")
    parser.add_argument("--task", choices=(*TASKS, "all"), default="all")
    parser.add_argument(
        "--patterns", default=None, help=f"'all' or a comma list of: {', '.join(PATTERNS)}"
    )
    parser.add_argument("--clean", action="store_true", help="score the noise-free demos")
    parser.add_argument("--verbose", action="store_true", help="one line per demo")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    run: Callable[[str], list[DemoEventErrors]]
    if args.patterns is None:
        names = TASKS if args.task == "all" else (args.task,)
        run = lambda name: synthetic_event_errors(name, seeds, clean=args.clean)  # noqa: E731
    else:
        names = PATTERNS if args.patterns == "all" else tuple(args.patterns.split(","))
        unknown = [n for n in names if n not in PATTERNS]
        if unknown:
            parser.error(f"unknown patterns {', '.join(unknown)}; valid: {', '.join(PATTERNS)}")
        run = lambda name: pattern_event_errors(name, seeds, clean=args.clean)  # noqa: E731
    print(f"event frame error (frames at 30 fps), seeds {args.seeds}, "
          f"{'clean' if args.clean else 'default noise model'}")  # fmt: skip
    print(f"{'demo':<14}{'median':>8}{'p90':>8}{'max':>8}{'missed':>8}{'spurious':>10}"
          f"{'exact':>10}")  # fmt: skip
    for name in names:
        results = run(name)
        print(_summary(name, results))
        if args.verbose:
            for r in results:
                cells = ", ".join(f"{e.grasp_frames:g}/{e.release_frames:g}" for e in r.errors)
                note = f" ({r.failure})" if r.failure else ""
                print(f"    {r.source}: {cells} spurious={r.spurious_holds}{note}")


if __name__ == "__main__":
    main()
