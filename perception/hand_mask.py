"""The hand's silhouette in the left image, drawn from its 2D landmarks.

The hand covers the object it holds, and its depth points lie on, around and in front of the
object: left in, they pull the object's fit towards the hand (a held cup read centimetres too
high). The 2D landmarks are the most precise thing known about the hand (a pixel or two,
against centimetres for a keypoint's stereo depth at 0.7 m), so the pixels to drop are drawn
in the image: a thick line along each bone, the filled palm, and the forearm, which runs from
the wrist away from the knuckles. Widths scale with the hand's size in the image (its knuckle
span is about 7 cm on an adult hand), so no depth is needed.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.hands.interface import BONES

PALM = (0, 1, 2, 5, 9, 13, 17)
KNUCKLE_SPAN_M = 0.07
FINGER_RADIUS_M = 0.0115  # a finger's half width, with the silhouette's blur and a margin
FOREARM_RADIUS_M = 0.042
FOREARM_LENGTH = 3.0  # the forearm drawn this many wrist-to-knuckle lengths long
DILATE_PX = 3


def hand_silhouette(
    uv: NDArray[np.float64], shape: tuple[int, int], forearm: bool = True
) -> NDArray[np.bool_]:
    """Pixels ``(H, W)`` the hand (and its forearm) covers, from landmarks ``(21, 2)`` px;
    all False when the landmarks are missing."""
    mask: NDArray[np.uint8] = np.zeros(shape, np.uint8)
    if not np.isfinite(uv).all():
        return mask.astype(bool)
    span_px = float(np.linalg.norm(uv[5] - uv[17]))
    palm_len_px = float(np.linalg.norm(uv[9] - uv[0]))
    px_per_m = max(span_px / KNUCKLE_SPAN_M, palm_len_px / 0.09, 1.0)
    finger = max(round(2 * FINGER_RADIUS_M * px_per_m), 2)
    pts = np.round(uv).astype(np.int32)
    for a, b in BONES:
        cv2.line(mask, tuple(pts[a]), tuple(pts[b]), 1, finger, cv2.LINE_8)
    cv2.fillConvexPoly(mask, cv2.convexHull(pts[list(PALM)]), 1)
    for k in range(21):
        cv2.circle(mask, tuple(pts[k]), finger // 2 + 1, 1, -1)
    if forearm:
        back = uv[0] - uv[9]
        norm = float(np.linalg.norm(back))
        if norm > 1.0:
            end = uv[0] + FOREARM_LENGTH * back
            width = max(round(2 * FOREARM_RADIUS_M * px_per_m), 2)
            cv2.line(mask, tuple(pts[0]), tuple(np.round(end).astype(np.int32)), 1, width)
    if DILATE_PX:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * DILATE_PX + 1,) * 2)
        mask = np.asarray(cv2.dilate(mask, kernel), np.uint8)
    return mask.astype(bool)
