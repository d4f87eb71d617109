"""SGBM against the learned ``mccnn`` backend on real Middlebury pairs with ground truth.

``python -m perception.depth.bench [--data ../shared/data] [--json]`` prints, per pair and
backend: the bad-pixel rate at 2 px over the ground-truth pixels that got an estimate
(``bad2_valid``) and over all ground-truth pixels, holes counted bad (``bad2_all``); the
density (the fraction of ground-truth pixels with an estimate); and the seconds per pair,
the median of ``--runs`` runs (3). Each backend runs with ``configs/perception.yaml``'s
depth settings (``depth.min_texture`` 4 there); ``*_no_texture`` repeats the accuracy with
the texture threshold off. Pairs: Middlebury 2006 *Aloe* at full size (256 px search range),
the same pair at half size cropped to 640x480 (128 px; the timing pair of the default rule),
and Middlebury 2014 *Motorcycle* at quarter size (scikit-image; 128 px).

``mccnn``'s penalties (``depth.mccnn_p1``/``mccnn_p2``) were chosen on Motorcycle: Aloe is the
held-out pair. The rule for making ``mccnn`` the default: lower ``bad2_valid`` and
``bad2_all`` than SGBM on both Aloe and Motorcycle, at most 3x SGBM's time at 640x480;
``verdict`` says whether it holds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Literal, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.bench_stereo import aloe_pair, disparity_errors, motorcycle_pair
from perception.config import DepthConfig, PerceptionConfig
from perception.depth import make_depth_backend
from perception.errors import PerceptionError

Pair = tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float32]]
BackendName = Literal["sgbm", "mccnn"]
BACKENDS = ("sgbm", "mccnn")
TUNED_ON = "motorcycle"
HELD_OUT = ("aloe", "aloe_640x480")
TIME_PAIR = "aloe_640x480"
MAX_TIME_RATIO = 3.0


def half_crop(pair: Pair, width: int = 640, height: int = 480) -> Pair:
    """The pair at half size, centre-cropped to ``width`` x ``height``; disparities halved."""
    left, right, gt = pair
    size = (left.shape[1] // 2, left.shape[0] // 2)
    small = [cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in (left, right)]
    truth = gt[: 2 * size[1] : 2, : 2 * size[0] : 2] / 2.0  # nearest sample: no NaN smearing
    if size[0] < width or size[1] < height:
        raise ValueError(f"pair too small for {width}x{height} at half size: {size}")
    y0, x0 = (size[1] - height) // 2, (size[0] - width) // 2
    rows, cols = slice(y0, y0 + height), slice(x0, x0 + width)
    return (
        np.ascontiguousarray(small[0][rows, cols]),
        np.ascontiguousarray(small[1][rows, cols]),
        np.ascontiguousarray(truth[rows, cols], dtype=np.float32),
    )


def pairs(data: Path) -> dict[str, tuple[Pair, int]]:
    """The benchmark pairs that are available, each with its search range (px)."""
    out: dict[str, tuple[Pair, int]] = {}
    aloe = aloe_pair(data)
    if aloe is not None:
        out["aloe"] = (aloe, 256)  # full-size Aloe needs a 256 px search range
        out["aloe_640x480"] = (half_crop(aloe), 128)
    motorcycle = motorcycle_pair()
    if motorcycle is not None:
        out["motorcycle"] = (motorcycle, 128)
    return out


def measure(config: DepthConfig, pair: Pair, runs: int) -> dict[str, Any]:
    """Accuracy of ``config``'s backend on ``pair``, seconds per pair (median of ``runs``)."""
    left, right, gt = pair
    backend = make_depth_backend(config)
    times, disp = [], None
    for _ in range(runs):
        start = time.perf_counter()
        disp = backend.disparity(left, right)
        times.append(time.perf_counter() - start)
    assert disp is not None
    row: dict[str, Any] = dict(disparity_errors(disp, gt))
    row["density_all_px"] = float(np.isfinite(disp).mean())
    del backend  # one network session (and its memory arena) at a time
    plain = make_depth_backend(dataclasses.replace(config, min_texture=0.0))
    for key, value in disparity_errors(plain.disparity(left, right), gt).items():
        row[f"{key}_no_texture"] = value
    row["time_s"] = statistics.median(times)
    row["times_s"] = times
    row["size"] = f"{left.shape[1]}x{left.shape[0]}"
    row["num_disparities"] = config.num_disparities
    return row


def verdict(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Whether ``mccnn`` meets the rule for becoming the default (see the module docstring)."""
    out: dict[str, Any] = {"tuned_on": TUNED_ON, "held_out": list(HELD_OUT)}
    wins = {}
    for name in ("aloe", "motorcycle"):
        rows = results.get(name, {})
        if "sgbm" not in rows or "mccnn" not in rows:
            return out | {"mccnn_default": None, "why": f"no {name} result for both backends"}
        s, m = rows["sgbm"], rows["mccnn"]
        wins[name] = m["bad2_valid"] < s["bad2_valid"] and m["bad2_all"] < s["bad2_all"]
    timing = results.get(TIME_PAIR, {})
    if "sgbm" not in timing or "mccnn" not in timing:
        return out | {"mccnn_default": None, "why": f"no {TIME_PAIR} timing for both backends"}
    ratio = timing["mccnn"]["time_s"] / timing["sgbm"]["time_s"]
    ok = all(wins.values()) and ratio <= MAX_TIME_RATIO
    return out | {
        "mccnn_more_accurate": wins,
        f"time_ratio_{TIME_PAIR}": ratio,
        "mccnn_default": ok,
        "why": (
            "more accurate on both pairs within 3x SGBM's time"
            if ok
            else f"accuracy wins {wins}, {ratio:.1f}x SGBM's time at 640x480 (limit 3x)"
        ),
    }


def run(
    data: Path, backends: tuple[str, ...] = BACKENDS, runs: int = 3
) -> dict[str, dict[str, Any]]:
    base = PerceptionConfig.load().depth
    results: dict[str, dict[str, Any]] = {}
    for name, (pair, num_disp) in pairs(data).items():
        results[name] = {}
        for backend in backends:
            config = dataclasses.replace(
                base, backend=cast(BackendName, backend), num_disparities=num_disp
            )
            try:
                results[name][backend] = measure(config, pair, runs)
            except PerceptionError as exc:  # mccnn without its extra: say so, keep going
                results[name][backend] = {"error": str(exc)}
            print(f"{name} {backend}: done", file=sys.stderr, flush=True)
    return results


def _table(results: dict[str, dict[str, Any]]) -> str:
    lines = [
        f"{'pair':<14}{'backend':<8}{'size':>10}{'bad2 valid':>12}{'bad2 all':>10}"
        f"{'density':>9}{'s/pair':>8}   no texture threshold: bad2 valid / all / density"
    ]
    for name, rows in results.items():
        for backend, r in rows.items():
            if "error" in r:
                lines.append(f"{name:<14}{backend:<8}  {r['error']}")
                continue
            lines.append(
                f"{name:<14}{backend:<8}{r['size']:>10}{100 * r['bad2_valid']:>11.1f}%"
                f"{100 * r['bad2_all']:>9.1f}%{100 * r['density']:>8.1f}%{r['time_s']:>8.2f}"
                f"   {100 * r['bad2_valid_no_texture']:.1f}%"
                f" / {100 * r['bad2_all_no_texture']:.1f}%"
                f" / {100 * r['density_no_texture']:.1f}%"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m perception.depth.bench")
    parser.add_argument("--data", default="../shared/data", help="the shared data folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=3, help="timed runs per pair (median)")
    parser.add_argument("--backends", default=",".join(BACKENDS), help="comma-separated")
    args = parser.parse_args(argv)
    backends = tuple(b for b in args.backends.split(",") if b)
    unknown = sorted(set(backends) - set(BACKENDS))
    if unknown:
        parser.error(f"unknown backend(s) {', '.join(unknown)}; valid: {', '.join(BACKENDS)}")
    results = run(Path(args.data), backends, max(1, args.runs))
    if not results:
        print(f"no stereo pairs with ground truth under {args.data}", file=sys.stderr)
        return 1
    summary = verdict(results)
    if args.json:
        print(json.dumps({"pairs": results, "verdict": summary}))
    else:
        print(_table(results))
        print(
            f"mccnn as default: {summary['mccnn_default']} ({summary['why']}); "
            f"penalties tuned on {TUNED_ON}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
