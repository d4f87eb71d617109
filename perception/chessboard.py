"""Stereo calibration from chessboard pairs with OpenCV (``cv2.stereoCalibrate``).

Each camera is calibrated alone first (``cv2.calibrateCamera``), then the pair is refined
together with the intrinsics as the initial guess, as OpenCV's ``stereo_calib`` sample does.
Pairs where either view misses the board are dropped; fewer than ``MIN_PAIRS`` left is an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.calibration import StereoCalibration
from perception.errors import CalibrationError, RecordingError
from perception.recording import decode_image, image_paths

MIN_PAIRS = 3
_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


@dataclass(frozen=True)
class CalibrationResult:
    calibration: StereoCalibration
    rms_px: float  # stereo reprojection RMS
    pairs_used: int
    pairs_found: int

    def summary(self) -> dict[str, float | int]:
        return {
            "rms_px": float(self.rms_px),
            "pairs_used": int(self.pairs_used),
            "baseline_m": self.calibration.baseline_m,
        }


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` (inner corners per row x per column) to ``(9, 6)``."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise CalibrationError(
            f"--board must be COLSxROWS of inner corners, e.g. 9x6, got {text!r}"
        )
    cols, rows = int(parts[0]), int(parts[1])
    if cols < 2 or rows < 2:
        raise CalibrationError(f"--board needs at least 2x2 inner corners, got {text!r}")
    return cols, rows


def _corners(gray: NDArray[np.uint8], board: tuple[int, int]) -> NDArray[np.float32] | None:
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    if not found:
        return None
    return np.asarray(cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), _SUBPIX), np.float32)


def _gray(path: Path) -> NDArray[np.uint8]:
    return np.asarray(decode_image(path, cv2.IMREAD_GRAYSCALE), dtype=np.uint8)


def calibrate_stereo(
    left: str, right: str, board: tuple[int, int], square_m: float
) -> CalibrationResult:
    """Calibrate a stereo pair from chessboard images (two folders or globs, sorted pairs)."""
    if not square_m > 0:
        raise CalibrationError(f"the square size must be > 0, got {square_m} m")
    lpaths, rpaths = image_paths(left), image_paths(right)
    if len(lpaths) != len(rpaths):
        raise RecordingError(f"{left} has {len(lpaths)} images but {right} has {len(rpaths)}")
    grid = np.zeros((board[0] * board[1], 3), np.float32)
    grid[:, :2] = np.mgrid[0 : board[0], 0 : board[1]].T.reshape(-1, 2) * square_m
    obj, img_l, img_r = [], [], []
    size: tuple[int, int] | None = None
    for lp, rp in zip(lpaths, rpaths, strict=True):
        gl, gr = _gray(lp), _gray(rp)
        if gl.shape != gr.shape:
            raise RecordingError(f"{lp} is {gl.shape[::-1]} px but {rp} is {gr.shape[::-1]} px")
        this = (gl.shape[1], gl.shape[0])
        if size is not None and this != size:
            raise RecordingError(f"{lp} is {this} px, earlier images are {size} px")
        size = this
        cl, cr = _corners(gl, board), _corners(gr, board)
        if cl is None or cr is None:
            continue
        obj.append(grid)
        img_l.append(cl)
        img_r.append(cr)
    if size is None or len(obj) < MIN_PAIRS:
        raise CalibrationError(
            f"the {board[0]}x{board[1]} board was found in both views of {len(obj)} of "
            f"{len(lpaths)} pairs; at least {MIN_PAIRS} are needed (check --board)"
        )
    _, K1, D1, _, _ = cv2.calibrateCamera(obj, img_l, size, np.eye(3), np.zeros(5))
    _, K2, D2, _, _ = cv2.calibrateCamera(obj, img_r, size, np.eye(3), np.zeros(5))
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        obj,
        img_l,
        img_r,
        K1,
        D1,
        K2,
        D2,
        size,
        flags=cv2.CALIB_USE_INTRINSIC_GUESS,
        criteria=criteria,
    )
    calib = StereoCalibration(
        np.asarray(K1, float),
        np.asarray(D1, float).reshape(-1),
        np.asarray(K2, float),
        np.asarray(D2, float).reshape(-1),
        np.asarray(R, float),
        np.asarray(T, float).reshape(3),
        size,
    )
    return CalibrationResult(calib, float(rms), len(obj), len(obj))
