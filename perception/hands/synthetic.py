"""The synthetic backend: 2D landmarks read from a file instead of seen in the images.

For rendered test recordings, where no realistic hand can be drawn: the renderer projects the
synthetic hand's keypoints into both views (with pixel noise) and writes
``hand_landmarks_2d.npz`` with ``left`` and ``right`` ``(T, 21, 2)`` float px and
``left_valid`` and ``right_valid`` ``(T,)`` bool. Option: ``landmarks_file`` (required).
The frames are still read, to check that the file covers every one of them.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception.hands.errors import HandTrackingError
from perception.hands.interface import NUM_LANDMARKS, View, check_options

KEYS = ("left", "right", "left_valid", "right_valid")


def load_landmarks(path: Path) -> dict[str, NDArray[Any]]:
    """The four arrays of a landmarks file, checked; every problem is listed in one error."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in KEYS if key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise HandTrackingError(f"cannot read hand landmarks file {path}: {exc}") from exc
    problems = [f"missing array {key!r}" for key in KEYS if key not in arrays]
    for view in ("left", "right"):
        uv, valid = arrays.get(view), arrays.get(f"{view}_valid")
        if uv is not None and (uv.ndim != 3 or uv.shape[1:] != (NUM_LANDMARKS, 2)):
            problems.append(f"{view} must have shape (T, {NUM_LANDMARKS}, 2), got {uv.shape}")
            uv = None
        elif uv is not None and not np.issubdtype(uv.dtype, np.floating):
            problems.append(f"{view} must be float pixels, got dtype {uv.dtype}")
            uv = None
        if valid is not None and (valid.ndim != 1 or valid.dtype != np.bool_):
            problems.append(
                f"{view}_valid must be a (T,) bool array, got {valid.dtype} {valid.shape}"
            )
            valid = None
        if uv is None or valid is None:
            continue
        if len(uv) != len(valid):
            problems.append(f"{view} has {len(uv)} frames but {view}_valid has {len(valid)}")
            continue
        bad = np.flatnonzero(valid & ~np.isfinite(uv).all(axis=(1, 2)))
        if len(bad):
            problems.append(
                f"{view}: {len(bad)} frame(s) marked valid have non-finite landmarks "
                f"(first {', '.join(map(str, bad[:5]))})"
            )
    if not problems and len(arrays["left"]) != len(arrays["right"]):
        problems.append(f"left has {len(arrays['left'])} frames, right {len(arrays['right'])}")
    if problems:
        raise HandTrackingError(f"invalid hand landmarks file {path}: " + "; ".join(problems))
    return arrays


class SyntheticBackend:
    """``HandBackend`` replaying a landmarks file."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        check_options("synthetic", options, ("landmarks_file",))
        if "landmarks_file" not in options:
            raise HandTrackingError("the synthetic hand backend needs option 'landmarks_file'")
        self.path = Path(options["landmarks_file"])
        self._arrays = load_landmarks(self.path)

    def detect(
        self, frames: Iterable[NDArray[np.uint8]], view: View
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        count = sum(1 for _ in frames)
        uv, valid = self._arrays[view], self._arrays[f"{view}_valid"]
        if count != len(uv):
            raise HandTrackingError(
                f"hand landmarks file {self.path} has {len(uv)} frames, "
                f"but the {view} view has {count}"
            )
        out = uv.astype(np.float64)
        out[~valid] = np.nan
        return out, valid.copy()

    def close(self) -> None:
        pass
