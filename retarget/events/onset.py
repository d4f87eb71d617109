"""Motion onset of a point track, to a fraction of a frame, by a fit of a smooth start.

A body set in motion from rest by a hand leaves it smoothly: velocity and acceleration both
start at zero, so its displacement grows as ``(t - t0)^3`` at first (the leading term of a
minimum-jerk profile, a standard model of human reaching). Around a coarse onset ``hint``,
``p(k) = p0 + c (k - k0)^3`` for ``k > k0`` and ``p0`` before is fitted by linear least
squares (``p0, c`` in R^3) at every ``k0`` on a grid of ``1 / ONSET_STEPS_PER_S`` s, and the
``k0`` of least residual is the onset. Its windows are times, so it reads the same onset at
15 fps as at 240 fps. Only valid (tracked) samples take part, so gaps and
their interpolation do not bias it. The end of a motion is the onset of the reversed track.

The cubic is only the leading term: fitted up to 2 cm into a 10 cm minimum-jerk move, it
dates the onset early (and the end late) by about 0.05 of the move's duration, i.e. 0.75,
1.5 and 2 frames for moves of 0.5, 1 and 1.5 s at 30 fps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from retarget.events.frames import frames

ONSET_STEPS_PER_S = 120  # the grid of candidate onsets
MIN_FIT_SAMPLES = 8
GAP_S = 0.1  # a tracking gap longer than this just before the fit's last sample ...
MIN_MOVING_S = 0.2  # ... has the fit take in this long of valid samples after it
STILL_MARGIN_S = 2 / 30  # ... and seeks the onset from this long before the last still one


def motion_onset(
    positions: NDArray[np.float64],
    valid: NDArray[np.bool_],
    hint: int,
    earliest: int,
    fit_until_m: float = 0.02,
    lookback_frames: int = 30,
    fps: float = 30.0,
) -> float:
    """Fractional frame, not before ``earliest``, where ``positions (T, 3)`` leave rest.

    ``hint`` is a frame at which the motion has just begun. The fit spans ``lookback_frames``
    before it (not before ``earliest``) up to the first valid frame after it that is
    ``fit_until_m`` from the resting position, where the cubic start still describes the
    motion. When a tracking gap covers the onset (it ends at that frame), the onset is sought
    inside the gap and the fit takes in ``MIN_MOVING_S`` of valid frames after it. With
    too few valid samples, ``hint``. ``fps`` is the rate of the track.
    """
    n = len(positions)
    lo = max(earliest, hint - lookback_frames)
    rest = valid[lo:hint]
    if rest.sum() < 2:
        return float(hint)
    p_rest = np.median(positions[lo:hint][rest], axis=0)
    distance = np.linalg.norm(positions - p_rest, axis=1)
    index = np.arange(n)
    after = np.flatnonzero((index > hint) & valid)
    far = np.flatnonzero((index > hint) & valid & (distance > fit_until_m))
    hi = int(far[0]) if len(far) else n - 1
    first_k0 = lo
    seen = lo + np.flatnonzero(valid[lo:hi])
    if len(seen) and hi - seen[-1] > frames(GAP_S, fps):
        # A tracking gap hides the start: the motion began after the object was last seen
        # near rest, and the shape of the motion after the gap dates it within the gap.
        still = seen[distance[seen] < fit_until_m / 4]
        first_k0 = max(lo, int(still[-1]) - frames(STILL_MARGIN_S, fps)) if len(still) else lo
        after = after[after >= hi]
        hi = int(after[min(len(after), frames(MIN_MOVING_S, fps)) - 1])
    ks = index[lo : hi + 1][valid[lo : hi + 1]]
    if len(ks) < MIN_FIT_SAMPLES:
        return float(hint)
    y = positions[ks]
    best_k0, best_residual = float(hint), np.inf
    for k0 in np.arange(first_k0, hi - 1, fps / ONSET_STEPS_PER_S):
        design = np.column_stack([np.ones(len(ks)), np.clip(ks - k0, 0.0, None) ** 3])
        coef = np.linalg.lstsq(design, y, rcond=None)[0]
        residual = float(np.sum((design @ coef - y) ** 2))
        if residual < best_residual:
            best_k0, best_residual = float(k0), residual
    return best_k0


def motion_end(
    positions: NDArray[np.float64],
    valid: NDArray[np.bool_],
    hint: int,
    latest: int,
    fit_until_m: float = 0.02,
    lookback_frames: int = 30,
    fps: float = 30.0,
) -> float:
    """Fractional frame, not after ``latest``, where ``positions`` come to rest (``hint``: a
    frame just before): the onset of the reversed track."""
    last = len(positions) - 1
    k = motion_onset(
        positions[::-1], valid[::-1], last - hint, last - latest, fit_until_m, lookback_frames, fps
    )
    return last - k
