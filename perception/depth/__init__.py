"""Stereo depth backends: a rectified pair in, a disparity map out.

A backend is any object with ``disparity(left, right) -> (H, W) float32`` pixels, NaN where
it has no match (the ``DepthBackend`` protocol). ``make_depth_backend`` builds the one that
``configs/perception.yaml``'s ``depth.backend`` names, from ``DEPTH_BACKENDS``: ``sgbm``
(OpenCV) or ``mccnn`` (a learned MC-CNN matching cost with semi-global matching; its module
imports onnxruntime and the ``mccnn`` weights only when it is built, and names the ``stereo``
extra when they are missing). Another learned matcher (FoundationStereo, RAFT-Stereo) plugs
in the same way. ``depth_from_disparity`` turns disparity into metric depth.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from perception.config import DepthConfig
from perception.errors import PerceptionError


class DepthBackend(Protocol):
    def disparity(
        self, left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> NDArray[np.float32]: ...


def _sgbm(config: DepthConfig) -> DepthBackend:
    from perception.depth.sgbm import SgbmBackend

    return SgbmBackend(config)


def _mccnn(config: DepthConfig) -> DepthBackend:
    from perception.depth.mccnn import MccnnBackend

    return MccnnBackend(config)


DEPTH_BACKENDS: dict[str, Callable[[DepthConfig], DepthBackend]] = {
    "sgbm": _sgbm,
    "mccnn": _mccnn,
}


def make_depth_backend(config: DepthConfig) -> DepthBackend:
    if config.backend not in DEPTH_BACKENDS:
        raise PerceptionError(
            f"unknown depth backend {config.backend!r}; valid: {', '.join(DEPTH_BACKENDS)}"
        )
    return DEPTH_BACKENDS[config.backend](config)


def depth_from_disparity(
    disparity: NDArray[np.float32],
    focal_px: float,
    baseline_m: float,
    min_depth_m: float = 0.0,
    max_depth_m: float = np.inf,
) -> NDArray[np.float32]:
    """Metric depth ``f * B / d`` (m), NaN where the disparity is missing or out of range."""
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (focal_px * baseline_m) / disparity
    depth[~np.isfinite(depth) | (depth < min_depth_m) | (depth > max_depth_m)] = np.nan
    return depth.astype(np.float32)


def backproject(
    depth: NDArray[np.float32], K: NDArray[np.float64], mask: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Camera-frame points ``(N, 3)`` of the finite depth pixels (inside ``mask`` if given)."""
    ok = np.isfinite(depth)
    if mask is not None:
        ok &= mask
    v, u = np.nonzero(ok)
    z = depth[v, u].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1)
