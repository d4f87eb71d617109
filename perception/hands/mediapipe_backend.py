"""MediaPipe Hands as a backend: a client of the hand worker running in ``.venv-hands``.

The worker starts on the first ``detect`` and lives until ``close``, so the model loads once
for both views (each view gets its own tracking state). Which Python runs it: the ``python``
option, else ``$DEMOBRIDGE_HANDS_PYTHON``, else ``.venv-hands/bin/python`` in the checkout.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception.hands.client import HandWorker
from perception.hands.errors import HandTrackingError
from perception.hands.interface import NUM_LANDMARKS, View, check_options

HANDS_VENV = ".venv-hands"
PYTHON_ENV_VAR = "DEMOBRIDGE_HANDS_PYTHON"
REPO_ROOT = Path(__file__).resolve().parents[2]
SETUP_HINT = (
    f"MediaPipe runs in its own venv, {HANDS_VENV}: create it with `make setup` (or "
    f"scripts/setup_hands_venv.sh), or point ${PYTHON_ENV_VAR} at a Python with mediapipe 0.10.21"
)


@dataclass(frozen=True)
class MediaPipeOptions:
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    model_complexity: int = 1  # 0 lite, 1 full
    handedness: str = "any"  # the physical hand to track: any, left, right
    mirrored: bool = False  # True for a selfie camera (MediaPipe's own labelling convention)
    python: str | None = None  # the hands venv's interpreter
    start_timeout_s: float = 120.0
    request_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be in [0, 1], got {getattr(self, name)}"
            for name in ("min_detection_confidence", "min_tracking_confidence")
            if not 0.0 <= getattr(self, name) <= 1.0
        ]
        if self.model_complexity not in (0, 1):
            problems.append(f"model_complexity must be 0 or 1, got {self.model_complexity}")
        if self.handedness not in ("any", "left", "right"):
            problems.append(f"handedness must be any, left or right, got {self.handedness!r}")
        problems += [
            f"{name} must be > 0, got {getattr(self, name)}"
            for name in ("start_timeout_s", "request_timeout_s")
            if not getattr(self, name) > 0
        ]
        if problems:
            raise HandTrackingError("invalid mediapipe hand options: " + "; ".join(problems))

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any]) -> MediaPipeOptions:
        check_options("mediapipe", options, (f.name for f in fields(cls)))
        try:
            return cls(**dict(options))
        except TypeError as exc:  # a value of the wrong type, e.g. a string for a number
            raise HandTrackingError(
                f"invalid mediapipe hand options {dict(options)}: {exc}"
            ) from exc

    def interpreter(self) -> Path:
        if self.python:
            return Path(self.python)
        if os.environ.get(PYTHON_ENV_VAR):
            return Path(os.environ[PYTHON_ENV_VAR])
        return REPO_ROOT / HANDS_VENV / "bin" / "python"


class MediaPipeBackend:
    """``HandBackend`` over the MediaPipe worker; a context manager."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.options = MediaPipeOptions.from_mapping(options)
        self._worker: HandWorker | None = None

    def _started(self) -> HandWorker:
        if self._worker is None:
            o = self.options
            detector_options = {
                "min_detection_confidence": o.min_detection_confidence,
                "min_tracking_confidence": o.min_tracking_confidence,
                "model_complexity": o.model_complexity,
                "handedness": o.handedness,
                "mirrored": o.mirrored,
            }
            self._worker = HandWorker(
                o.interpreter(), "mediapipe", detector_options,
                o.start_timeout_s, o.request_timeout_s, SETUP_HINT,
            )  # fmt: skip
        return self._worker

    def detect(
        self, frames: Iterable[NDArray[np.uint8]], view: View
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        worker = self._started()
        worker.reset(view)
        landmarks: list[NDArray[np.float64]] = []
        for frame in frames:
            uv = worker.detect(view, frame)
            landmarks.append(np.full((NUM_LANDMARKS, 2), np.nan) if uv is None else uv)
        uv_all = np.array(landmarks).reshape(-1, NUM_LANDMARKS, 2)
        return uv_all, np.asarray(~np.isnan(uv_all).any(axis=(1, 2)))

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> MediaPipeBackend:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
