"""Event timing error against ground truth, and its figure on noisy synthetic demos.

``event_frame_errors(events, grasp_frame, release_frame)`` scores one demonstration: for each
truly held object, how many frames the detected grasp and release are off (the hold of that
object overlapping the true window most is the one scored; none found scores ``inf``).
``synthetic_event_errors(task, seeds)`` runs it on ``synthetic_demo(task, seed)`` under the
default single-view ``NoiseModel`` (``tasks.synthetic.demos.noisy_synthetic_demo``).

    python -m retarget.events.evaluate --seeds 0-19 [--task mug_on_plate] [--clean]

prints the median, p90 and max frame error per task (grasp and release errors pooled).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.phases import Events, extract_events
from tasks.synthetic.demos import TASKS, GroundTruth, noisy_synthetic_demo, synthetic_demo
from tasks.synthetic.noise import NoiseModel


@dataclass(frozen=True)
class EventError:
    """Detected minus true event frames of one held object (``inf`` when it was missed)."""

    object_name: str
    grasp_frames: float  # |detected grasp frame - true grasp frame|
    release_frames: float  # |detected release frame - true release frame|


@dataclass(frozen=True)
class DemoEventErrors:
    source: str
    errors: tuple[EventError, ...]  # one per truly held object
    spurious_holds: int  # detected holds matching no true hold
    failure: str | None = None  # why extraction raised, if it did


def event_frame_errors(
    events: Events, grasp_frame: Mapping[str, int], release_frame: Mapping[str, int]
) -> tuple[tuple[EventError, ...], int]:
    """Per truly held object, the grasp and release frame errors of ``events``, and the
    number of detected holds that match no true hold (wrong object or no overlap)."""
    used: set[int] = set()
    errors = []
    for name, g in grasp_frame.items():
        r = release_frame[name]
        overlaps = [
            (min(h.release_frame, r) - max(h.grasp_frame, g), i)
            for i, h in enumerate(events.holds)
            if h.object_name == name
        ]
        overlaps = [(o, i) for o, i in overlaps if o >= 0]
        if not overlaps:
            errors.append(EventError(name, math.inf, math.inf))
            continue
        best = max(overlaps)[1]
        used.add(best)
        hold = events.holds[best]
        errors.append(EventError(name, abs(hold.grasp_frame - g), abs(hold.release_frame - r)))
    return tuple(errors), len(events.holds) - len(used)


def demo_event_errors(demo: Demo, truth: GroundTruth) -> DemoEventErrors:
    """Extract the events of ``demo`` and score them; a failed extraction scores ``inf``."""
    try:
        events = extract_events(demo)
    except DemoBridgeError as error:
        missed = tuple(EventError(name, math.inf, math.inf) for name in truth.grasp_frame)
        return DemoEventErrors(demo.source, missed, 0, str(error))
    errors, spurious = event_frame_errors(events, truth.grasp_frame, truth.release_frame)
    return DemoEventErrors(demo.source, errors, spurious)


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


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0-19", help="e.g. 0-19 or 0,4,7-9")
    parser.add_argument("--task", choices=(*TASKS, "all"), default="all")
    parser.add_argument("--clean", action="store_true", help="score the noise-free demos")
    parser.add_argument("--verbose", action="store_true", help="one line per demo")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    tasks = TASKS if args.task == "all" else (args.task,)
    print(f"event frame error (frames at 30 fps), seeds {args.seeds}, "
          f"{'clean' if args.clean else 'default noise model'}")  # fmt: skip
    print(f"{'task':<14}{'median':>8}{'p90':>8}{'max':>8}{'missed':>8}{'spurious':>10}")
    for task in tasks:
        results = synthetic_event_errors(task, seeds, clean=args.clean)
        errors = pooled_frame_errors(results)
        missed = sum(1 for r in results for e in r.errors if math.isinf(e.grasp_frames))
        spurious = sum(r.spurious_holds for r in results)
        print(
            f"{task:<14}{np.median(errors):>8.1f}{np.percentile(errors, 90, method='higher'):>8.1f}"
            f"{errors.max():>8.1f}{missed:>8d}{spurious:>10d}"
        )
        if args.verbose:
            for r in results:
                cells = ", ".join(f"{e.grasp_frames:g}/{e.release_frames:g}" for e in r.errors)
                note = f" ({r.failure})" if r.failure else ""
                print(f"    {r.source}: {cells} spurious={r.spurious_holds}{note}")


if __name__ == "__main__":
    main()
