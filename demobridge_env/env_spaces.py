"""The env's observation and action parts: which cameras render, at what size, the observation
space, and the checks on a size and an action."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError, InvalidActionError, ResourceLimitError
from demobridge_env.limits import limit_hint, limits
from demobridge_env.rewards import REWARD_TYPES
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import WRIST_CAMERA
from demobridge_env.scene.compiler import CompiledScene

_CAMERA = mujoco.mjtObj.mjOBJ_CAMERA
OBS_TYPES: tuple[str, ...] = ("state", "pixels_agent_pos")


def available_cameras(compiled: CompiledScene) -> tuple[str, ...]:
    """The scene's cameras, then the robot's own (not in a default camera choice)."""
    return compiled.camera_names + tuple(
        c for c in (WRIST_CAMERA,) if mujoco.mj_name2id(compiled.model, _CAMERA, c) >= 0
    )


def choose_cameras(
    compiled: CompiledScene, obs_type: str, cameras: Sequence[str] | None
) -> tuple[str, ...]:
    """The cameras a pixel observation renders: ``cameras``, else the scene's own."""
    available = available_cameras(compiled)
    listed = ", ".join(available) or "(none)"
    if obs_type == "state":
        if cameras:
            raise DemoBridgeError(
                f"cameras={list(cameras)} needs obs_type='pixels_agent_pos' (obs_type='state' "
                f"renders no images); cameras in scene {compiled.spec.name!r}: {listed}"
            )
        return ()
    chosen = tuple(cameras) if cameras is not None else compiled.camera_names
    unknown = [c for c in chosen if c not in available]
    if unknown or not chosen:
        raise DemoBridgeError(
            f"unknown camera(s) {unknown or '(none chosen)'}; "
            f"cameras in scene {compiled.spec.name!r}: {listed}"
        )
    return chosen


def camera_size(
    model: mujoco.MjModel, name: str, override: tuple[int | None, int | None] | None
) -> tuple[int, int]:
    """(height, width) of a camera's images; ``override`` is (width, height), either None."""
    width, height = (int(v) for v in model.cam_resolution[model.camera(name).id])
    if override is not None:
        width = int(override[0]) if override[0] is not None else width
        height = int(override[1]) if override[1] is not None else height
    return height, width


def observation_space(image_sizes: dict[str, tuple[int, int]], num_objects: int) -> spaces.Dict:
    """The observation Dict: ``agent_pos``, ``environment_state`` and, with cameras, ``pixels``."""
    inf = np.inf
    entries: dict[str, spaces.Space[Any]] = {
        # Unbounded: MuJoCo's joint limits are soft, and random joint targets push joints
        # 0.16 rad past them; the limits themselves are panda_constants.Q_MIN / Q_MAX.
        "agent_pos": spaces.Box(-inf, inf, shape=(pc.NUM_JOINTS + 1,), dtype=np.float32),
        "environment_state": spaces.Box(-inf, inf, shape=(7 * num_objects,), dtype=np.float32),
    }
    if image_sizes:
        entries["pixels"] = spaces.Dict(
            {
                name: spaces.Box(0, 255, shape=(*image_sizes[name], 3), dtype=np.uint8)
                for name in image_sizes
            }
        )
    return spaces.Dict(entries)


def check_action(action: Any, names: Sequence[str], control_mode: str) -> NDArray[np.float64]:
    """``action`` as float64, or InvalidActionError naming its shape or non-finite values."""
    try:
        act = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidActionError(f"action must be numeric, got {action!r}") from exc
    dim = len(names)
    if act.shape != (dim,):
        raise InvalidActionError(
            f"action must have shape ({dim},) for control_mode={control_mode!r} "
            f"({', '.join(names)}), got shape {act.shape}"
        )
    if not np.all(np.isfinite(act)):
        bad = np.flatnonzero(~np.isfinite(act)).tolist()
        raise InvalidActionError(f"action has non-finite values at indices {bad}: {act}")
    return act


def check_size(width: Any, height: Any, what: str) -> tuple[int | None, int | None] | None:
    """(width, height) checked as positive pixel counts within ``max_image_pixels``."""
    if width is None and height is None:
        return None
    for name, value in (("width", width), ("height", height)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1
        ):
            raise DemoBridgeError(f"{what}: {name} must be a positive integer, got {value!r}")
    pixels = (width or 1) * (height or 1)
    if pixels > limits().max_image_pixels:
        raise ResourceLimitError(
            f"{what}: {width} x {height} pixels exceeds the limit of "
            f"{limits().max_image_pixels:,} ({limit_hint('max_image_pixels')})"
        )
    return (None if width is None else int(width), None if height is None else int(height))


def check_options(
    obs_type: str,
    reward_type: str,
    normalize_actions: Any,
    width: Any,
    height: Any,
    image_size: Any,
    render_mode: str | None,
    render_modes: Sequence[str],
) -> tuple[int | None, int | None] | None:
    """The env's constructor options checked, each error naming the valid choices; returns the
    checked render size (width, height), None where unset."""
    if obs_type not in OBS_TYPES:
        raise DemoBridgeError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
    if reward_type not in REWARD_TYPES:
        raise DemoBridgeError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
    if not isinstance(normalize_actions, bool):
        raise DemoBridgeError(f"normalize_actions must be True or False, got {normalize_actions!r}")
    render_size = check_size(width, height, "width/height")
    if image_size is not None:
        if not isinstance(image_size, Sequence) or len(image_size) != 2:
            raise DemoBridgeError(f"image_size must be (width, height), got {image_size!r}")
        check_size(image_size[0], image_size[1], "image_size")
    if render_mode is not None and render_mode not in render_modes:
        raise DemoBridgeError(
            f"render_mode must be one of {list(render_modes)} or None, got {render_mode!r}"
        )
    return render_size
