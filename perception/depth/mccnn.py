"""MC-CNN matching cost (Zbontar & LeCun 2016) with semi-global matching: ``depth.backend: mccnn``.

The network is the pretrained *fast* MC-CNN that the ``mccnn`` wheel (CNES) ships as ONNX
files, run with onnxruntime on the CPU: nothing is downloaded at run time and torch is not
needed. It maps a grey image to a unit 64-vector per pixel (an 11x11 receptive field); the
cost of matching left ``(y, x)`` with right ``(y, x - d)`` is ``1 - cos`` of their features,
in ``[0, 2]`` (1 where ``x - d`` is outside the image). ``perception.depth.sgm`` aggregates
it (``depth.mccnn_p1``/``mccnn_p2`` on that scale, ``depth.mccnn_paths``), checks left
against right (``depth.lr_max_diff_px``) and refines to sub-pixel; the speckle filter
(``depth.speckle_window_px``/``speckle_range_px``) and the texture threshold
(``depth.min_texture``) then drop pixels as they do for SGBM.

Both heavy dependencies are imported when the backend is built, so the core never needs
them; without them the error names the extra to install.
"""

from __future__ import annotations

import importlib
import os
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.config import DepthConfig
from perception.depth.sgbm import texture
from perception.depth.sgm import sgm_disparity
from perception.errors import PerceptionError

INSTALL_HINT = "pip install 'demobridge[stereo]'"
# depth.mccnn_model -> the name mc_cnn.weights.get_weights knows the ONNX file by
MODELS = {"fast_dw": "onnx_fast_dw", "fast_int8": "onnx_fast_int8"}
MARGIN_PX = 5  # the network's receptive field is 11x11: it trims 5 px off each side


def _load_runtime() -> tuple[Any, Any]:
    """``(onnxruntime, mc_cnn.weights.get_weights)``, or a PerceptionError naming the extra."""
    modules: dict[str, Any] = {}
    missing: list[str] = []
    for name, what in (("onnxruntime", "onnxruntime"), ("mc_cnn.weights", "mccnn")):
        try:
            with warnings.catch_warnings():  # mccnn 1.4.1 imports the deprecated importlib.abc
                warnings.simplefilter("ignore", DeprecationWarning)
                modules[name] = importlib.import_module(name)
        except ImportError:
            missing.append(what)
    if missing:
        raise PerceptionError(
            f"depth.backend 'mccnn' needs the optional stereo extra ({' and '.join(missing)} "
            f"not installed): {INSTALL_HINT}, or set depth.backend: sgbm"
        )
    return modules["onnxruntime"], modules["mc_cnn.weights"].get_weights


def grey(image: NDArray[np.uint8]) -> NDArray[np.float32]:
    """The image as float32 grey levels (RGB or single channel in)."""
    g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    return np.asarray(g, np.float32)


def cost_volume(
    left: NDArray[np.float32], right: NDArray[np.float32], num_disparities: int
) -> NDArray[np.float32]:
    """``1 - <left[y, x], right[y, x - d]>`` of unit features ``(H, W, C)``, as ``(H, W, D)``."""
    h, w, _ = left.shape
    cost = np.ones((h, w, num_disparities), np.float32)
    for d in range(min(num_disparities, w)):
        cost[:, d:, d] -= np.einsum("hwc,hwc->hw", left[:, d:], right[:, : w - d])
    return cost


class MccnnBackend:
    def __init__(self, config: DepthConfig) -> None:
        ort, get_weights = _load_runtime()
        self.config = config
        path = Path(
            str(get_weights(arch=MODELS[config.mccnn_model], training_dataset="middlebury"))
        )
        if not path.is_file():
            raise PerceptionError(
                f"the mccnn package has no {path.name} (expected at {path}); reinstall it: "
                f"{INSTALL_HINT}"
            )
        options = ort.SessionOptions()
        options.intra_op_num_threads = os.cpu_count() or 1
        self._session = ort.InferenceSession(
            str(path), sess_options=options, providers=["CPUExecutionProvider"]
        )
        self._input = self._session.get_inputs()[0].name

    def features(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Unit MC-CNN features ``(H, W, 64)``; the image is normalised as in training."""
        g = grey(image)
        g = (g - g.mean()) / max(float(g.std()), 1e-6)
        m = MARGIN_PX
        padded = cv2.copyMakeBorder(g, m, m, m, m, cv2.BORDER_REFLECT_101)
        out = self._session.run(None, {self._input: np.ascontiguousarray(padded)})[0]
        return np.ascontiguousarray(np.asarray(out, np.float32).transpose(1, 2, 0))

    def disparity(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Disparity (px, float32) of the rectified pair; NaN where rejected."""
        if left.shape[:2] != right.shape[:2]:
            raise PerceptionError(f"stereo views differ in size: {left.shape} vs {right.shape}")
        c = self.config
        cost = cost_volume(self.features(left), self.features(right), c.num_disparities)
        disp = sgm_disparity(cost, c.mccnn_p1, c.mccnn_p2, c.mccnn_paths, c.lr_max_diff_px)
        del cost
        if c.speckle_window_px > 0:
            disp = self._despeckle(disp)
        disp[disp <= 0] = np.nan  # SGBM's convention: zero disparity is no match
        if c.min_texture > 0:
            disp[texture(left, c.block_size) < c.min_texture] = np.nan
        return disp

    def _despeckle(self, disp: NDArray[np.float32]) -> NDArray[np.float32]:
        """OpenCV's speckle filter on 1/16 px fixed point, as SGBM applies it."""
        fixed = np.where(np.isfinite(disp), np.round(disp * 16.0), -16).astype(np.int16)
        cv2.filterSpeckles(
            fixed, -16, self.config.speckle_window_px, 16 * self.config.speckle_range_px
        )
        out = fixed.astype(np.float32) / 16.0
        out[fixed < 0] = np.nan
        return out
