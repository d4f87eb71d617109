"""Stereo calibration files and rectification.

Two file layouts are read (OpenCV ``FileStorage`` YAML or XML, or plain YAML):

- **full**: ``K1, D1, K2, D2`` (intrinsics, distortion), ``R, T`` (the right camera from the
  left: ``x_right = R x_left + T``, metres) and the image size as ``size: [width, height]``
  or ``image_width``/``image_height``. OpenCV's sample names ``M1``/``M2`` are accepted for
  ``K1``/``K2``.
- **rectified**: ``focal_px, cx_px, cy_px, baseline_m, image_width, image_height`` for a
  pair that is already rectified (no distortion, same intrinsics, right camera at +x).

``save_calibration`` writes the full layout as OpenCV YAML, atomically. ``Rectifier`` maps the
raw views to a rectified pair (``cv2.stereoRectify`` and ``cv2.initUndistortRectifyMap``); a
pair that is already rectified is passed through untouched.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge_env.yaml_safe import parse_yaml, read_text, shorten
from perception.errors import CalibrationError

_REQUIRED = ("K1", "D1", "K2", "D2", "R", "T")
_RECTIFIED = ("focal_px", "cx_px", "cy_px", "baseline_m", "image_width", "image_height")


@dataclass(frozen=True)
class StereoCalibration:
    """Intrinsics of both cameras and the right camera's pose in the left camera's frame."""

    K1: NDArray[np.float64]  # (3, 3)
    D1: NDArray[np.float64]  # (k,)
    K2: NDArray[np.float64]
    D2: NDArray[np.float64]
    R: NDArray[np.float64]  # (3, 3) x_right = R x_left + T
    T: NDArray[np.float64]  # (3,) metres
    size: tuple[int, int]  # (width, height) px

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T))

    def is_rectified(self, tol: float = 1e-6) -> bool:
        """True when the pair needs no remapping (no distortion, same K, pure x baseline)."""
        return bool(
            np.abs(self.D1).max(initial=0.0) < tol
            and np.abs(self.D2).max(initial=0.0) < tol
            and np.allclose(self.K1, self.K2, atol=tol)
            and np.allclose(self.R, np.eye(3), atol=tol)
            and abs(self.T[1]) < tol
            and abs(self.T[2]) < tol
            and self.T[0] < 0
        )

    @classmethod
    def rectified(
        cls, focal_px: float, cx_px: float, cy_px: float, baseline_m: float, size: tuple[int, int]
    ) -> StereoCalibration:
        K = np.array([[focal_px, 0.0, cx_px], [0.0, focal_px, cy_px], [0.0, 0.0, 1.0]])
        return cls(
            K,
            np.zeros(5),
            K.copy(),
            np.zeros(5),
            np.eye(3),
            np.array([-baseline_m, 0.0, 0.0]),
            size,
        )


def _read_opencv(path: Path) -> dict[str, object]:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise CalibrationError(f"{path}: not a readable OpenCV YAML/XML file")
        out: dict[str, object] = {}
        for key in fs.root().keys():
            node = fs.getNode(key)
            if node.isReal() or node.isInt():
                out[key] = node.real()
            elif node.isSeq():
                out[key] = [node.at(i).real() for i in range(node.size())]
            else:
                mat = node.mat()
                if mat is not None:
                    out[key] = mat
        return out
    finally:
        fs.release()


def _read_raw(path: Path) -> dict[str, object]:
    if not path.is_file():
        raise CalibrationError(f"{path}: no such calibration file")
    # bounded: at most max_config_file_bytes, no alias bombs, no deep nesting
    text = read_text(path, "max_config_file_bytes", "a calibration file", CalibrationError)
    if text.lstrip().startswith(("%YAML", "<?xml", "<opencv_storage")):
        return _read_opencv(path)
    data = parse_yaml(text, str(path), CalibrationError)
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: expected a mapping of calibration keys")
    return data


def _matrix(data: dict[str, object], key: str, shape: tuple[int, ...], problems: list[str]):
    try:
        arr = np.asarray(data[key], dtype=np.float64)
        return arr.reshape(shape) if shape != (-1,) else arr.reshape(-1)
    except (ValueError, TypeError, OverflowError):
        problems.append(f"{key}: expected {shape} numbers, got {shorten(data[key])}")
        return None


def _size(raw: object, problems: list[str]) -> tuple[int, int] | None:
    """(width, height) from two whole, finite pixel counts, else a problem."""
    try:
        arr = np.asarray(raw, dtype=np.float64).reshape(-1)
    except (ValueError, TypeError, OverflowError):
        arr = np.zeros(0)
    if arr.shape != (2,) or not np.isfinite(arr).all() or np.any(arr != np.round(arr)):
        problems.append(f"size must be [width, height] in whole pixels, got {shorten(raw)}")
        return None
    return int(arr[0]), int(arr[1])


def load_calibration(path: str | Path) -> StereoCalibration:
    """Read a full or rectified calibration file; ``CalibrationError`` lists what is wrong."""
    path = Path(path)
    data = _read_raw(path)
    data = {("K" + k[1:] if k in ("M1", "M2") else k): v for k, v in data.items()}
    problems: list[str] = []
    if all(k in data for k in _RECTIFIED):
        vals = {k: _matrix(data, k, (1,), problems) for k in _RECTIFIED}
        size = _size([data["image_width"], data["image_height"]], problems)
        if problems or size is None:
            raise CalibrationError(f"{path}: " + "; ".join(problems))
        v = {k: float(a[0]) for k, a in vals.items() if a is not None}
        calib = StereoCalibration.rectified(
            v["focal_px"], v["cx_px"], v["cy_px"], v["baseline_m"], size
        )
    else:
        missing = [k for k in _REQUIRED if k not in data]
        if "size" not in data and not ("image_width" in data and "image_height" in data):
            missing.append("size (or image_width and image_height)")
        if missing:
            raise CalibrationError(
                f"{path}: missing {', '.join(missing)}; a calibration has K1, D1, K2, D2, R, T "
                f"and the image size, or {', '.join(_RECTIFIED)} for a rectified pair"
            )
        K1, K2 = (_matrix(data, k, (3, 3), problems) for k in ("K1", "K2"))
        D1, D2 = (_matrix(data, k, (-1,), problems) for k in ("D1", "D2"))
        R = _matrix(data, "R", (3, 3), problems)
        T = _matrix(data, "T", (3,), problems)
        raw_size = data["size"] if "size" in data else [data["image_width"], data["image_height"]]
        size = _size(raw_size, problems)
        if problems or K1 is None or K2 is None or D1 is None or D2 is None or R is None:
            raise CalibrationError(f"{path}: " + "; ".join(problems))
        if T is None or size is None:
            raise CalibrationError(f"{path}: T must be 3 numbers and size [width, height]")
        calib = StereoCalibration(K1, D1, K2, D2, R, T, size)
    _check(calib, path)
    return calib


def _check(calib: StereoCalibration, path: Path) -> None:
    problems = []
    arrays = (calib.K1, calib.K2, calib.D1, calib.D2, calib.R, calib.T)
    if not all(np.isfinite(a).all() for a in arrays):
        problems.append("non-finite values")
    if min(calib.size) < 16:
        problems.append(f"image size must be at least 16x16 px, got {calib.size}")
    for name, K in (("K1", calib.K1), ("K2", calib.K2)):
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            problems.append(f"{name}: focal lengths must be > 0, got {K[0, 0]}, {K[1, 1]}")
    if not 1e-3 <= calib.baseline_m <= 5.0:
        problems.append(f"baseline must be in [0.001, 5] m, got {calib.baseline_m:.4g} m")
    if abs(np.linalg.det(calib.R) - 1.0) > 1e-3:
        problems.append("R is not a rotation matrix")
    if problems:
        raise CalibrationError(f"{path}: " + "; ".join(problems))


def save_calibration(
    calib: StereoCalibration, path: str | Path, rms_px: float | None = None
) -> None:
    """Write ``calib`` as OpenCV YAML (temp file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:32]}.", suffix=".yaml")
    os.close(fd)
    try:
        fs = cv2.FileStorage(tmp, cv2.FILE_STORAGE_WRITE)
        for key in _REQUIRED:
            fs.write(
                key,
                np.asarray(getattr(calib, key), dtype=np.float64).reshape(
                    (3, 3) if key in ("K1", "K2", "R") else (-1, 1)
                ),
            )
        fs.write("image_width", int(calib.size[0]))
        fs.write("image_height", int(calib.size[1]))
        if rms_px is not None:
            fs.write("rms_px", float(rms_px))
        fs.release()
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclass(frozen=True)
class RectifiedGeometry:
    """The rectified pair: projection matrices, focal length, principal point, baseline."""

    P_left: NDArray[np.float64]  # (3, 4)
    P_right: NDArray[np.float64]  # (3, 4)
    size: tuple[int, int]

    @property
    def focal_px(self) -> float:
        return float(self.P_left[0, 0])

    @property
    def cx_px(self) -> float:
        return float(self.P_left[0, 2])

    @property
    def cy_px(self) -> float:
        return float(self.P_left[1, 2])

    @property
    def baseline_m(self) -> float:
        return float(-self.P_right[0, 3] / self.P_right[0, 0])

    @property
    def K(self) -> NDArray[np.float64]:
        return np.asarray(self.P_left[:, :3])


class Rectifier:
    """Remaps raw left/right images into the rectified pair of ``calib``."""

    def __init__(self, calib: StereoCalibration) -> None:
        self.calib = calib
        w, h = calib.size
        if calib.is_rectified():
            K = calib.K1
            P1: NDArray[np.float64] = np.hstack([K, np.zeros((3, 1))])
            P2: NDArray[np.float64] = P1.copy()
            P2[0, 3] = K[0, 0] * calib.T[0]
            self._maps = None
        else:
            R1, R2, P1_cv, P2_cv, _Q, _, _ = cv2.stereoRectify(
                calib.K1,
                calib.D1,
                calib.K2,
                calib.D2,
                (w, h),
                calib.R,
                calib.T,
                flags=cv2.CALIB_ZERO_DISPARITY,
                alpha=0,
            )
            P1, P2 = np.asarray(P1_cv, np.float64), np.asarray(P2_cv, np.float64)
            self._maps = (
                cv2.initUndistortRectifyMap(calib.K1, calib.D1, R1, P1, (w, h), cv2.CV_32FC1),
                cv2.initUndistortRectifyMap(calib.K2, calib.D2, R2, P2, (w, h), cv2.CV_32FC1),
            )
        self.geometry = RectifiedGeometry(np.asarray(P1, float), np.asarray(P2, float), (w, h))

    def check_image(self, image: NDArray[np.uint8], what: str) -> None:
        h, w = image.shape[:2]
        if (w, h) != self.calib.size:
            raise CalibrationError(
                f"the calibration is for {self.calib.size[0]}x{self.calib.size[1]} px images, "
                f"but {what} is {w}x{h} px"
            )

    def rectify(
        self, left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        if self._maps is None:
            return left, right
        (lx, ly), (rx, ry) = self._maps
        return (
            np.asarray(cv2.remap(left, lx, ly, cv2.INTER_LINEAR), dtype=np.uint8),
            np.asarray(cv2.remap(right, rx, ry, cv2.INTER_LINEAR), dtype=np.uint8),
        )
