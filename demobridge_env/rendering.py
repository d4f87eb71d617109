"""A lazily created MuJoCo renderer, one GL context per image size.

Nothing touches OpenGL until the first frame is asked for, so envs can be built in a parent
process and shipped to AsyncVectorEnv workers. Set ``MUJOCO_GL=egl`` for headless rendering.

A process forked after it created a GL context cannot render: the GL driver's state (EGL and
OSMesa alike) does not survive ``fork``, and a renderer made in the child, new or inherited,
hangs on its first frame. So the first frame asked for in such a child raises
:class:`ForkedRendererError` instead, which tells to start workers with ``context="spawn"``
(or ``"forkserver"``). The inherited renderers are never closed or freed in the child: that
too would call into the dead GL state.
"""

from __future__ import annotations

import os
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError

_gl_pid: int | None = None  # the process that created this process's first GL context
_abandoned: list[mujoco.Renderer] = []  # a forked child's inherited renderers, never freed


class ForkedRendererError(DemoBridgeError):
    """Rendering in a process forked after its parent created a GL context."""


def _check_not_forked() -> None:
    if _gl_pid is not None and _gl_pid != os.getpid():
        raise ForkedRendererError(
            f"cannot render in process {os.getpid()}: it was forked from process {_gl_pid} "
            "after that process had created an OpenGL context, and MuJoCo's renderer hangs in "
            "such a child. Start the workers with a fresh interpreter instead: "
            "gym.vector.AsyncVectorEnv(env_fns, context='spawn') (or 'forkserver'), or "
            "multiprocessing.get_context('spawn')"
        )


class LazyRenderer:
    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._pid = os.getpid()  # the process whose GL contexts _renderers hold

    def _get(self, height: int, width: int) -> mujoco.Renderer:
        global _gl_pid
        self._drop_if_forked()
        _check_not_forked()
        key = (height, width)
        if key not in self._renderers:
            vis = self._model.vis.global_
            vis.offwidth = max(int(vis.offwidth), width)
            vis.offheight = max(int(vis.offheight), height)
            self._renderers[key] = mujoco.Renderer(self._model, height=height, width=width)
            if _gl_pid is None:
                _gl_pid = os.getpid()
        return self._renderers[key]

    def _drop_if_forked(self) -> None:
        if self._pid != os.getpid():
            _abandoned.extend(self._renderers.values())
            self._renderers = {}
            self._pid = os.getpid()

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
        self._drop_if_forked()
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __getstate__(self) -> dict[str, Any]:
        return {"model": self._model}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["model"])  # type: ignore[misc]
