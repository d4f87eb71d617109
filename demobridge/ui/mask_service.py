"""The prompt page's segmentation worker: a long-lived process that holds one reference frame.

``python -m demobridge.ui.mask_service --left L --right R --calib C --frame N --out DIR``
rectifies frame ``N`` of the stereo recording, computes its depth and fits the table, the
same stages ``perceive`` runs on its reference frame (``perception.stages``), writes the
rectified left image as ``DIR/reference.png`` and prints one JSON line ``{"ready": ...}``.
Then, for each JSON line on stdin (``{"name": "mug", "box": [x0, y0, x1, y1]}`` or
``{"name": "mug", "click": [x, y]}``), it runs the configured mask backend
(``perception.masks``) and answers one JSON line: ``{"ok": true, "name", "pixels", "bbox",
"file"}`` with the mask written as ``DIR/masks/NAME.png`` (colour where the object is,
transparent elsewhere), or ``{"ok": false, "error"}``. So the web server never loads an
image model itself, and a click costs one mask, not a re-run of depth.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from perception.calibration import Rectifier, load_calibration
from perception.config import PerceptionConfig
from perception.depth import backproject, depth_from_disparity, make_depth_backend
from perception.errors import CalibrationError, PromptError
from perception.masks import check_prompts, make_mask_backend, parse_prompt_arg
from perception.recording import open_recording
from perception.table import fit_table_plane, world_from_table

MASK_RGBA = (255, 40, 200, 150)
MAX_LINE_CHARS = 4096


class ReferenceFrame:
    """Frame ``frame`` of a recording, rectified, with its depth and above-table pixels."""

    def __init__(
        self, left: str, right: str, calib: Path, frame: int, config: PerceptionConfig
    ) -> None:
        recording = open_recording(left, right)
        calibration = load_calibration(calib)
        if recording.size != calibration.size:
            (cw, ch), (w, h) = calibration.size, recording.size
            raise CalibrationError(
                f"{calib} is for {cw}x{ch} px images, but the recording's frames are {w}x{h} px"
            )
        if not 0 <= frame < recording.num_frames:
            raise PromptError(
                f"the reference frame {frame} is not in the recording "
                f"(frames 0..{recording.num_frames - 1})"
            )
        pairs = recording.pairs()
        for _ in range(frame):
            next(pairs)
        rectifier = Rectifier(calibration)
        self.image, right_image = rectifier.rectify(*next(pairs))
        geo = rectifier.geometry
        disparity = make_depth_backend(config.depth).disparity(self.image, right_image)
        self.depth = depth_from_disparity(
            disparity, geo.focal_px, geo.baseline_m, config.depth.min_depth_m,
            config.depth.max_depth_m,
        )  # fmt: skip
        plane = fit_table_plane(backproject(self.depth, geo.K), config.table)
        T_world_cam = world_from_table(plane, geo.K)
        ok = np.isfinite(self.depth)
        z = T_world_cam.transform_points(backproject(self.depth, geo.K))[:, 2]
        self.above_table = np.zeros(self.depth.shape, bool)
        self.above_table[ok] = z > 2 * config.table.inlier_m
        self.frames = recording.num_frames
        self.backend = make_mask_backend(config.masks)

    @property
    def size(self) -> tuple[int, int]:
        h, w = self.image.shape[:2]
        return w, h

    def mask(self, request: dict[str, Any]) -> NDArray[np.bool_]:
        name = request.get("name")
        kinds = [k for k in ("box", "click") if k in request]
        if not isinstance(name, str) or len(kinds) != 1:
            raise PromptError('a mask request is {"name": N, "box": [x0, y0, x1, y1]} or a click')
        values = request[kinds[0]]
        if not isinstance(values, list) or not all(isinstance(v, int | float) for v in values):
            raise PromptError(f"{kinds[0]}: expected a list of numbers, got {str(values)[:60]}")
        prompt = parse_prompt_arg(f"{name}={kinds[0]}:{','.join(str(v) for v in values)}")
        check_prompts([prompt], self.size)
        return self.backend.mask(self.image, self.depth, self.above_table, prompt)


def mask_png(mask: NDArray[np.bool_], path: Path) -> None:
    rgba = np.zeros((*mask.shape, 4), np.uint8)
    r, g, b, a = MASK_RGBA
    rgba[mask] = (b, g, r, a)  # OpenCV writes BGRA
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"tmp-{path.name}")
    cv2.imwrite(str(tmp), rgba)
    tmp.replace(path)


def _answer(ref: ReferenceFrame, out: Path, line: str) -> dict[str, Any]:
    start = time.perf_counter()
    if len(line) > MAX_LINE_CHARS:
        return {"ok": False, "error": "request line too long"}
    try:
        request = json.loads(line)
        if not isinstance(request, dict):
            raise PromptError("a mask request is a JSON object")
        mask = ref.mask(request)
    except (json.JSONDecodeError, DemoBridgeError) as exc:
        return {"ok": False, "error": str(exc)}
    ys, xs = np.nonzero(mask)
    name = str(request["name"])
    mask_png(mask, out / "masks" / f"{name}.png")
    return {
        "ok": True,
        "name": name,
        "pixels": int(mask.sum()),
        "bbox": [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())],
        "file": f"masks/{name}.png",
        "time_s": round(time.perf_counter() - start, 3),
    }


def _say(message: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demobridge.ui.mask_service", description=__doc__)
    parser.add_argument("--left", required=True)
    parser.add_argument("--right", required=True)
    parser.add_argument("--calib", required=True, type=Path)
    parser.add_argument("--frame", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--config", type=Path, default=None, help="perception YAML config")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        config = PerceptionConfig.load(args.config)
        ref = ReferenceFrame(args.left, args.right, args.calib, args.frame, config)
    except DemoBridgeError as exc:
        _say({"ready": False, "error": str(exc)})
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out / "reference.png"), ref.image[:, :, ::-1])
    w, h = ref.size
    _say({
        "ready": True, "width": w, "height": h, "frame": args.frame, "frames": ref.frames,
        "file": "reference.png", "time_s": round(time.perf_counter() - start, 3),
    })  # fmt: skip
    for line in sys.stdin:
        if line.strip():
            _say(_answer(ref, args.out, line.strip()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
