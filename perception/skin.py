"""The hand's colour, learnt from the recording itself, for the frames the detector misses.

A hand detector misses the hand most often where it matters: behind the object it holds,
turned edge-on, or blurred by a fast pour. Without landmarks there is no silhouette
(``perception.hand_mask``) to take out of the object's depth points, and the hand's own
points, on and in front of the object, pull the fit centimetres off or fail its gate.

The frames where the detector does find the hand show what this person's skin looks like
under this recording's light. ``fit_skin_model`` samples up to ``MAX_FRAMES`` of them: the
pixels well inside the silhouette (eroded, and without the forearm, whose extent is guessed)
are the hand's, those well outside it are not. The model is a histogram ratio on the chroma
(Cr, Cb of YCrCb, ``BINS`` per axis, so brightness changes matter less): a chroma is skin when
it is ``MIN_RATIO`` times likelier on the hand than off it, and at least ``MIN_SHARE`` of the
hand's pixels have it (a colour seen nowhere is nobody's). An object is never taken for the
hand: while it is tracked, a chroma is skin only if it is also ``MIN_RATIO`` times likelier on
the hand than on the object's own pixels on the reference frame (its prompted mask), and an
object that shows colours holding more than ``MAX_SHARED`` of the hand's pixels is left to
the landmarks alone: a red mug, whose inside in shadow is the hand's colour, gets no help
from the model and loses nothing to it.
``SkinModel.mask`` cleans the per-pixel answer (an opening removes specks, small pieces are
dropped) and dilates it over the hand's blurred edge.

With fewer than ``MIN_SKIN_PIXELS`` hand pixels seen (a recording where the hand is never
detected), there is no model, and the tracker works as before.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.hand_mask import hand_silhouette

BINS = 32
MAX_FRAMES = 40
MIN_SKIN_PIXELS = 2000
MIN_RATIO = 2.0  # a chroma this much likelier on the hand than off it is skin ...
MIN_SHARE = 1e-4  # ... and that many of the hand's pixels have (a colour never seen is not)
MAX_SHARED = 0.05  # an object showing more of the hand's colours than this gets no model
ERODE_PX = 4  # the silhouette shrunk this much gives pixels surely on the hand
CLEAR_PX = 15  # ... and grown this much, pixels surely off it
MIN_AREA_PX = 60  # a skin piece smaller than this is a speck
DILATE_PX = 4  # the mask grown over the hand's blurred edge


def _chroma_bins(image_bgr: NDArray[np.uint8]) -> NDArray[np.intp]:
    """Per pixel, the index of its (Cr, Cb) bin: ``(H, W)`` in ``[0, BINS**2)``."""
    ycc = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2YCrCb)
    shift = 8 - int(np.log2(BINS))
    return (ycc[..., 1].astype(np.intp) >> shift) * BINS + (ycc[..., 2].astype(np.intp) >> shift)


def _disc(radius: int) -> NDArray[np.uint8]:
    return np.asarray(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2))


@dataclass(frozen=True)
class SkinModel:
    is_skin: NDArray[np.bool_]  # (BINS * BINS,) per chroma bin
    owned: Mapping[str, NDArray[np.bool_]]  # per object, the chroma bins it shows
    frames: int  # frames sampled
    skin_pixels: int  # hand pixels seen

    def mask(self, image_bgr: NDArray[np.uint8], obj: str | None = None) -> NDArray[np.bool_]:
        """The pixels ``(H, W)`` of ``image_bgr`` the hand covers, by colour; with ``obj``,
        none of the colours that object shows."""
        skin = self.is_skin
        if obj is not None and obj in self.owned:
            skin = skin & ~self.owned[obj]
        if not skin.any():  # an object too like the hand: nothing to look for
            return np.zeros(image_bgr.shape[:2], bool)
        raw = np.asarray(
            cv2.morphologyEx(
                skin[_chroma_bins(image_bgr)].astype(np.uint8), cv2.MORPH_OPEN, _disc(1)
            )
        )
        n, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
        keep = np.zeros(n, bool)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= MIN_AREA_PX
        out = keep[labels].astype(np.uint8)
        return np.asarray(cv2.dilate(out, _disc(DILATE_PX)), bool)

    def summary(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "skin_pixels": self.skin_pixels,
            "skin_colours": {n: int((self.is_skin & ~o).sum()) for n, o in self.owned.items()},
        }


def fit_skin_model(
    images: Sequence[NDArray[np.uint8]],
    landmarks: Callable[[int], NDArray[np.float64] | None],
    object_masks: Mapping[str, NDArray[np.bool_]],
    reference_frame: int,
) -> SkinModel | None:
    """The hand's colour model from the frames of ``images`` (BGR) where ``landmarks(i)``
    gives the hand's 2D landmarks ``(21, 2)``; None with too few hand pixels seen."""
    found = [(i, uv) for i in range(len(images)) if (uv := landmarks(i)) is not None]
    if not found:
        return None
    spaced = np.linspace(0, len(found) - 1, min(MAX_FRAMES, len(found))).astype(int)
    picks = [found[k] for k in spaced]
    on, off = np.zeros(BINS * BINS), np.zeros(BINS * BINS)
    for i, uv in picks:
        image = images[i]
        shape = image.shape[:2]
        palm = hand_silhouette(uv, shape, forearm=False).astype(np.uint8)
        hand = cv2.erode(palm, _disc(ERODE_PX))
        near = cv2.dilate(hand_silhouette(uv, shape).astype(np.uint8), _disc(CLEAR_PX))
        bins = _chroma_bins(image)
        on += np.bincount(bins[hand.astype(bool)], minlength=BINS * BINS)
        off += np.bincount(bins[~near.astype(bool)], minlength=BINS * BINS)
    if on.sum() < MIN_SKIN_PIXELS:
        return None
    p_on = (on + 1.0) / (on.sum() + BINS * BINS)
    p_off = (off + 1.0) / (off.sum() + BINS * BINS)
    is_skin = (p_on > MIN_RATIO * p_off) & (on >= MIN_SHARE * on.sum())
    ref_bins = _chroma_bins(images[reference_frame])
    owned = {}  # per object, the skin chromas no likelier on the hand than on it
    for name, mask in object_masks.items():
        inner = cv2.erode(mask.astype(np.uint8), _disc(2)).astype(bool)
        count = np.bincount(ref_bins[inner], minlength=BINS * BINS)
        owned[name] = p_on <= MIN_RATIO * (count + 1.0) / (count.sum() + BINS * BINS)
        if on[is_skin & owned[name]].sum() > MAX_SHARED * on[is_skin].sum():
            owned[name] = np.ones(BINS * BINS, bool)  # too like the hand to tell apart
    return SkinModel(is_skin, owned, len(picks), int(on.sum()))
