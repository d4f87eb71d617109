"""A ``perceive`` request and the state of one run of it (its stage cache, progress and
stage times): what ``perception.pipeline``, ``sensors`` and ``stages`` all take, in a module
below them."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from demobridge_env.pose import Pose
from perception.cache import StageCache
from perception.config import PerceptionConfig
from perception.masks import Prompt

Progress = Callable[[str, int], Callable[[], None]]  # (stage, total) -> tick


@dataclass(frozen=True, kw_only=True)
class PerceiveRequest:
    """One recording, either stereo (``left``, ``right``, ``calibration``) or RGB-D (``rgb``,
    ``depth``, ``intrinsics``: ``perception.rgbd``)."""

    prompts: tuple[Prompt, ...]
    out: Path
    left: str | None = None
    right: str | None = None
    calibration: Path | None = None
    rgb: str | None = None
    depth: str | None = None
    intrinsics: Path | None = None
    reference_frame: int = 0
    meshes: Mapping[str, tuple[Path, Path | None]] = field(default_factory=dict)  # visual, coll.
    robot_base: Pose | None = None
    config: PerceptionConfig = field(default_factory=PerceptionConfig)
    fps: float = 30.0
    use_cache: bool = True
    overlay: bool = True


@dataclass
class Run:
    request: PerceiveRequest
    cache: StageCache
    progress: Progress
    times: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        yield
        self.times[name] = round(time.perf_counter() - start, 3)
