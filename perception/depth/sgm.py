"""Semi-global matching (Hirschmüller 2008) over a given matching-cost volume, in numpy.

The volume is ``(H, W, D)`` float32, ``cost[y, x, d]`` the cost of matching left pixel
``(y, x)`` with right pixel ``(y, x - d)``. Each path ``r`` accumulates

    L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d±1) + P1, min_k L_r(p-r, k) + P2)
                - min_k L_r(p-r, k)

and the paths' sum is the aggregated volume. Paths are vectorised by sweeping whole rows (the
vertical and diagonal paths, all at once) and whole columns (the horizontal ones), so the
Python loop runs ``H + W`` times whatever the disparity range. The disparity is the
winner-take-all of the sum, kept where the right view's winner (read from the same volume)
agrees within ``lr_max_diff_px``, refined to sub-pixel by a parabola through the winner and
its two neighbours.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

PATHS = (4, 8)


def _step(
    cost: NDArray[np.float32],
    prev: NDArray[np.float32],
    p1: float,
    p2: float,
    out: NDArray[np.float32],
) -> None:
    """One SGM recursion along the last-but-one axis: ``out = cost + min(...) - min(prev)``.

    ``prev`` holds the previous pixel of each path (zeros where a path starts, which gives
    ``out = cost`` there); disparities are the last axis. ``out`` must not alias ``prev``.
    """
    low = prev.min(axis=-1, keepdims=True)
    np.minimum(prev, low + p2, out=out)
    np.minimum(out[..., 1:], prev[..., :-1] + p1, out=out[..., 1:])
    np.minimum(out[..., :-1], prev[..., 1:] + p1, out=out[..., :-1])
    out -= low
    out += cost


def _sweep_rows(
    cost: NDArray[np.float32], total: NDArray[np.float32], p1: float, p2: float, diagonal: bool
) -> None:
    """Add the vertical paths (and, with ``diagonal``, the four diagonal ones) to ``total``.

    Downward paths run rows 0..H-1 and upward ones H-1..0 in the same loop; per direction,
    path 0 comes from straight above/below, 1 from the column to the left, 2 from the right.
    """
    h, w, d = cost.shape
    n = 3 if diagonal else 1
    last = np.zeros((2, n, w, d), np.float32)
    prev = np.zeros_like(last)
    cur = np.empty((2, 1, w, d), np.float32)
    for i in range(h):
        down, up = i, h - 1 - i
        prev[:, 0] = last[:, 0]
        if diagonal:
            prev[:, 1, 1:] = last[:, 1, :-1]  # from (y -/+ 1, x - 1); column 0 starts a path
            prev[:, 2, :-1] = last[:, 2, 1:]  # from (y -/+ 1, x + 1); column W-1 starts one
        cur[0, 0], cur[1, 0] = cost[down], cost[up]
        _step(cur, prev, p1, p2, out=last)
        total[down] += last[0].sum(axis=0)
        total[up] += last[1].sum(axis=0)


def _sweep_columns(
    cost: NDArray[np.float32], total: NDArray[np.float32], p1: float, p2: float
) -> None:
    """Add the left-to-right and right-to-left paths to ``total``."""
    h, w, d = cost.shape
    last = np.zeros((2, h, d), np.float32)
    prev = np.empty_like(last)
    cur = np.empty_like(last)
    for i in range(w):
        right, left = i, w - 1 - i
        prev[...] = last
        cur[0], cur[1] = cost[:, right], cost[:, left]
        _step(cur, prev, p1, p2, out=last)
        total[:, right] += last[0]
        total[:, left] += last[1]


def aggregate(
    cost: NDArray[np.float32], p1: float, p2: float, paths: int = 8
) -> NDArray[np.float32]:
    """The sum over ``paths`` (4: horizontal and vertical; 8: and diagonal) of SGM path costs."""
    if paths not in PATHS:
        raise ValueError(f"paths must be one of {PATHS}, got {paths}")
    if not 0 < p1 <= p2:
        raise ValueError(f"need 0 < P1 <= P2, got P1={p1}, P2={p2}")
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    total = np.zeros_like(cost)
    _sweep_rows(cost, total, p1, p2, diagonal=paths == 8)
    _sweep_columns(cost, total, p1, p2)
    return total


def right_winner(volume: NDArray[np.float32]) -> NDArray[np.intp]:
    """The right view's winner-take-all disparity: ``argmin_d volume[y, xr + d, d]``."""
    h, w, d_count = volume.shape
    best = np.full((h, w), np.inf, np.float32)
    winner = np.zeros((h, w), np.intp)
    better = np.empty((h, w), np.bool_)
    for d in range(d_count):
        values = volume[:, d:, d]
        mask = better[:, : w - d]
        np.less(values, best[:, : w - d], out=mask)
        np.copyto(best[:, : w - d], values, where=mask)
        np.copyto(winner[:, : w - d], d, where=mask)
    return winner


def consistent(
    left: NDArray[np.intp], right: NDArray[np.intp], max_diff_px: int
) -> NDArray[np.bool_]:
    """Left-right check: ``left[y, x]`` within ``max_diff_px`` of ``right[y, x - left[y, x]]``."""
    h, w = left.shape
    x = np.arange(w)[None, :] - left
    inside = x >= 0
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    back = right[rows, np.clip(x, 0, w - 1)]
    return inside & (np.abs(left - back) <= max_diff_px)


def subpixel(volume: NDArray[np.float32], winner: NDArray[np.intp]) -> NDArray[np.float32]:
    """``winner`` plus the parabola offset through its two neighbours (0 at the range ends)."""
    d_count = volume.shape[2]
    lo = np.clip(winner - 1, 0, d_count - 1)[..., None]
    hi = np.clip(winner + 1, 0, d_count - 1)[..., None]
    c_lo = np.take_along_axis(volume, lo, axis=2)[..., 0]
    c_0 = np.take_along_axis(volume, winner[..., None], axis=2)[..., 0]
    c_hi = np.take_along_axis(volume, hi, axis=2)[..., 0]
    curvature = c_lo - 2.0 * c_0 + c_hi
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(curvature > 0, (c_lo - c_hi) / (2.0 * curvature), 0.0)
    interior = (winner > 0) & (winner < d_count - 1)
    offset = np.where(interior, np.clip(offset, -0.5, 0.5), 0.0)
    return (winner + offset).astype(np.float32)


def sgm_disparity(
    cost: NDArray[np.float32],
    p1: float,
    p2: float,
    paths: int = 8,
    lr_max_diff_px: int = 1,
) -> NDArray[np.float32]:
    """Sub-pixel disparity (px) of a cost volume after SGM; NaN where the left-right check fails."""
    volume = aggregate(cost, p1, p2, paths)
    left = np.argmin(volume, axis=2)
    ok = consistent(left, right_winner(volume), lr_max_diff_px)
    disparity = subpixel(volume, left)
    disparity[~ok] = np.nan
    return disparity
