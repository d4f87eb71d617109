"""A lazily created MuJoCo renderer, one GL context per image size.

Nothing touches OpenGL until the first frame is asked for, so envs can be built in a parent
process and shipped to AsyncVectorEnv workers. Set ``MUJOCO_GL=egl`` for headless rendering.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray


class LazyRenderer:
    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def _get(self, height: int, width: int) -> mujoco.Renderer:
        key = (height, width)
        if key not in self._renderers:
            vis = self._model.vis.global_
            vis.offwidth = max(int(vis.offwidth), width)
            vis.offheight = max(int(vis.offheight), height)
            self._renderers[key] = mujoco.Renderer(self._model, height=height, width=width)
        return self._renderers[key]

    def render(
        self, data: mujoco.MjData, camera: str, size: tuple[int, int], depth: bool = False
    ) -> NDArray[Any]:
        """An HxWx3 uint8 image (or HxW float32 depth in metres) from ``camera``."""
        renderer = self._get(*size)
        if depth:
            renderer.enable_depth_rendering()
        renderer.update_scene(data, camera=camera)
        frame = renderer.render()
        if depth:
            renderer.disable_depth_rendering()
            return frame.astype(np.float32)
        return frame

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __getstate__(self) -> dict[str, Any]:
        return {"model": self._model}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["model"])  # type: ignore[misc]
