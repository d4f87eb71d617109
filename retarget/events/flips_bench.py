"""How well ``unwrap_flips`` undoes the synthetic tracker's half-turn flips, on fresh seeds.

``python -m retarget.events.flips_bench [--seeds 1000-1019] [--rate 0.1]`` renders each
pattern's clean demo through the tracker noise model (``tasks.synthetic.noise``), which
records where it flipped an object, and reports per pattern: the flipped tracked frames, how
many were turned back (within 30 degrees of the truth), how many other frames were changed,
and the median and p95 orientation error of the filtered track against the truth during
the flips, with and without the unwrapping.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from retarget.events.evaluate import parse_seeds
from retarget.events.filtering import filter_demo
from retarget.events.unwrap import unwrap_flips
from tasks.poses import quat_angle
from tasks.synthetic.noise import NoiseModel, apply_noise_with_events
from tasks.synthetic.patterns import pattern_demo

PATTERNS = ("hand_rests", "tilt130", "regrasp", "two_objects", "touchdowns")


def _deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.rad2deg(quat_angle(a, b))


def run(pattern: str, seeds: list[int], rate: float) -> dict[str, float]:
    flipped = fixed = other = 0
    before: list[np.ndarray] = []
    after: list[np.ndarray] = []
    for seed in seeds:
        clean = pattern_demo(pattern, seed).clean
        model = replace(NoiseModel(), flip_rate_per_s=rate)
        noisy, events = apply_noise_with_events(clean, model, np.random.default_rng((seed, 7)))
        out, _ = unwrap_flips(noisy)
        plain, unwrapped = filter_demo(noisy), filter_demo(out)
        for name, frames in events.flip_frames.items():
            valid = noisy.object_valid[name]
            mask = np.zeros(noisy.num_frames, dtype=bool)
            mask[frames] = True
            truth = clean.object_poses[name][:, 3:]
            err = _deg(out.object_poses[name][:, 3:], truth)
            changed = np.any(out.object_poses[name] != noisy.object_poses[name], axis=1)
            flipped += int((mask & valid).sum())
            fixed += int((mask & valid & (err < 30.0)).sum())
            other += int((changed & valid & ~mask).sum())
            before.append(_deg(plain.object_poses[name][mask, 3:], truth[mask]))
            after.append(_deg(unwrapped.object_poses[name][mask, 3:], truth[mask]))
    b, a = np.concatenate(before), np.concatenate(after)
    return {
        "flipped_frames": flipped,
        "turned_back": fixed,
        "other_frames_changed": other,
        "filtered_error_deg_median_without": float(np.median(b)) if len(b) else 0.0,
        "filtered_error_deg_p95_without": float(np.percentile(b, 95)) if len(b) else 0.0,
        "filtered_error_deg_median_with": float(np.median(a)) if len(a) else 0.0,
        "filtered_error_deg_p95_with": float(np.percentile(a, 95)) if len(a) else 0.0,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000-1019"))
    parser.add_argument("--rate", type=float, default=NoiseModel().flip_rate_per_s)
    parser.add_argument("--patterns", nargs="+", default=list(PATTERNS), choices=PATTERNS)
    args = parser.parse_args(argv)
    print(json.dumps({p: run(p, args.seeds, args.rate) for p in args.patterns}, indent=1))


if __name__ == "__main__":
    main()
