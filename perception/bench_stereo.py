"""Stereo depth accuracy on real Middlebury pairs with ground truth.

``python -m perception.bench_stereo [--data ../shared/data] [--json]`` prints, per pair, the
bad-pixel rate at 2 px over the pixels with a ground truth and an estimate (``bad2_valid``),
the same counting missing estimates as bad (``bad2_all``), and the density (the fraction of
ground-truth pixels that got an estimate). Pairs: Middlebury 2006 *Aloe* at full size (from
OpenCV's samples) and Middlebury 2014 *Motorcycle* at quarter size (scikit-image, if installed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.config import DepthConfig, PerceptionConfig
from perception.depth import make_depth_backend
from perception.recording import read_image

BAD_THRESHOLD_PX = 2.0


def disparity_errors(
    estimate: NDArray[np.float32],
    truth: NDArray[np.float32],
    threshold_px: float = BAD_THRESHOLD_PX,
) -> dict[str, float]:
    """Bad-pixel rates and density of ``estimate`` against ``truth`` (NaN = no value)."""
    has_truth = np.isfinite(truth)
    has_both = has_truth & np.isfinite(estimate)
    bad = np.abs(estimate[has_both] - truth[has_both]) > threshold_px
    n_truth, n_both = int(has_truth.sum()), int(has_both.sum())
    return {
        "bad2_valid": float(bad.mean()) if n_both else float("nan"),
        "bad2_all": float((bad.sum() + n_truth - n_both) / n_truth) if n_truth else float("nan"),
        "density": n_both / n_truth if n_truth else 0.0,
    }


def aloe_pair(data: Path) -> tuple[NDArray, NDArray, NDArray] | None:
    folder = data / "stereo" / "opencv"
    if not (folder / "aloeGT.png").is_file():
        return None
    left = read_image(folder / "aloeL.jpg")
    right = read_image(folder / "aloeR.jpg")
    gt = np.asarray(cv2.imread(str(folder / "aloeGT.png"), cv2.IMREAD_UNCHANGED), np.float32)
    gt[gt == 0] = np.nan  # 0 marks unknown ground truth
    return np.ascontiguousarray(left), np.ascontiguousarray(right), gt


def motorcycle_pair() -> tuple[NDArray, NDArray, NDArray] | None:
    try:
        from skimage import data as skdata
    except ImportError:
        return None
    left, right, disp = skdata.stereo_motorcycle()
    gt = np.asarray(disp, dtype=np.float32).copy()
    gt[~np.isfinite(gt)] = np.nan
    return left, right, gt


def run(data: Path, config: DepthConfig | None = None) -> dict[str, dict[str, float]]:
    base = config or PerceptionConfig.load().depth
    pairs = {
        "aloe": (aloe_pair(data), 256),  # full-size Aloe needs a 256 px search range
        "motorcycle": (motorcycle_pair(), 128),
    }
    results: dict[str, dict[str, float]] = {}
    for name, (pair, num_disp) in pairs.items():
        if pair is None:
            continue
        left, right, gt = pair
        backend = make_depth_backend(dataclasses.replace(base, num_disparities=num_disp))
        start = time.perf_counter()
        disp = backend.disparity(left, right)
        row = disparity_errors(disp, gt)
        row["time_s"] = time.perf_counter() - start
        row["size"] = f"{left.shape[1]}x{left.shape[0]}"  # type: ignore[assignment]
        results[name] = row
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m perception.bench_stereo")
    parser.add_argument("--data", default="../shared/data", help="the shared data folder")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    results = run(Path(args.data))
    if not results:
        print(f"no stereo pairs with ground truth under {args.data}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(results))
        return 0
    print(f"{'pair':<12}{'size':>10}{'bad2 valid':>12}{'bad2 all':>10}{'density':>9}{'time':>8}")
    for name, r in results.items():
        print(
            f"{name:<12}{r['size']:>10}{100 * r['bad2_valid']:>11.1f}%{100 * r['bad2_all']:>9.1f}%"
            f"{100 * r['density']:>8.1f}%{r['time_s']:>7.2f}s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
