"""One unit of batch work and the load-once service that runs it.

A :class:`Job` is what the driver sends to a worker: the scene (env id and kwargs), the demo
itself (its arrays, not a path, so a worker on another machine needs no shared disk), the
seed, the planner and coordinator config as plain dicts, and the export cameras. A
:class:`SceneService` holds what is expensive to build for one scene: the env, the coordinator
with its compiled planner, and a render env for the export cameras. A worker keeps one per
scene it has seen and reuses it for every demo and variant of that scene.

The service returns a :class:`JobResult`: the retarget result and, for a validated rollout,
the export cameras' frames rendered from the rollout's stored physics states, so the dataset
writer only encodes.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np

from demobridge_env.configfile import dataclass_from_mapping
from demobridge_env.demo import Demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.registration import make
from retarget.coordinator.config import CoordinatorConfig
from retarget.coordinator.coordinator import Coordinator, RetargetResult
from retarget.planner import PlannerConfig
from retarget.rollout import Rollout
from tasks.registry import SCENE_ENV_ID

MAX_SCENES_PER_WORKER = 4  # services kept per worker (least recently used goes first)


@dataclass(frozen=True)
class Job:
    run_id: int
    env_id: str
    env_kwargs: dict[str, Any]
    demo: Demo
    seed: int
    config: dict[str, Any]  # {"planner": {...}, "coordinator": {...}}
    cameras: tuple[str, ...] = ()
    image_size: tuple[int, int] = (224, 224)  # (width, height)
    timeout_s: float | None = None
    label: str = ""

    @property
    def scene_key(self) -> str:
        """Jobs with the same key share a service (one compiled planner)."""
        return json.dumps([self.env_id, self.env_kwargs, self.config], sort_keys=True, default=str)

    @property
    def single_use(self) -> bool:
        """An open-world scene job's env has this demo's own goal: its service is not kept."""
        return self.env_id == SCENE_ENV_ID and "demo" in self.env_kwargs

    def make_service(self) -> SceneService:
        return SceneService(self.env_id, self.env_kwargs, self.config)


@dataclass
class JobResult:
    run_id: int
    result: RetargetResult | None
    frames: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> (T, H, W, 3) uint8
    times_s: dict[str, float] = field(default_factory=dict)  # planning, physics, rendering
    worker: str = ""
    value: Any = None  # what a job that is not a retarget run returns (a benchmark row)
    error: str | None = None  # bad input for this job (the batch goes on)
    lost: bool = False  # the worker died and Ray's retries ran out (retry the run later)


def default_config() -> dict[str, Any]:
    from dataclasses import asdict

    return {
        "planner": asdict(PlannerConfig.load()),
        "coordinator": asdict(CoordinatorConfig.load()),
    }


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def render_frames(
    env: DemoBridgeEnv, rollout: Rollout, cameras: tuple[str, ...]
) -> dict[str, np.ndarray]:
    """Every camera at every step of ``rollout``, rendered by ``env`` (built with those
    cameras) from the stored physics states: the frames a dataset stores."""
    frames: dict[str, list[np.ndarray]] = {c: [] for c in cameras}
    for t in range(rollout.num_steps):
        env.set_state(rollout.state(t))
        pixels = env.observe()["pixels"]
        for c in cameras:
            frames[c].append(pixels[c])
    return {c: np.stack(v) for c, v in frames.items()}


class SceneService:
    """The env, coordinator (with its planner) and render env of one scene, built once."""

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], config: dict[str, Any]) -> None:
        self.env_id, self.env_kwargs = env_id, dict(env_kwargs)
        self.planner_config = dataclass_from_mapping(
            PlannerConfig, config["planner"], "the job's planner config"
        )
        self.coordinator_config = dataclass_from_mapping(
            CoordinatorConfig, config["coordinator"], "the job's coordinator config"
        )
        self._coordinator: Coordinator | None = None
        self._render: dict[tuple[tuple[str, ...], tuple[int, int]], DemoBridgeEnv] = {}

    def _coordinator_for(self, seed: int, timeout_s: float | None) -> Coordinator:
        if self._coordinator is None:
            env = cast(DemoBridgeEnv, make(self.env_id, **self.env_kwargs).unwrapped)
            self._coordinator = Coordinator(
                env,
                self.env_id,
                env_kwargs=self.env_kwargs,
                config=self.coordinator_config,
                planner_config=self.planner_config,
            )
        self._coordinator.seed = seed
        self._coordinator.timeout_s = timeout_s
        return self._coordinator

    def run(self, job: Job) -> JobResult:
        start = time.perf_counter()
        try:
            result = self._coordinator_for(job.seed, job.timeout_s).run(job.demo)
        except DemoBridgeError as exc:
            return JobResult(job.run_id, None, error=str(exc), worker=worker_name())
        times = dict(result.report.times_s)
        planning = float(times.get("planning", 0.0))
        out = JobResult(job.run_id, result, worker=worker_name())
        out.times_s = {"planning": planning, "physics": time.perf_counter() - start - planning}
        if result.report.success and job.cameras:
            t0 = time.perf_counter()
            out.frames = self.render(result.rollout, job.cameras, job.image_size)
            out.times_s["rendering"] = time.perf_counter() - t0
        return out

    def render(
        self, rollout: Rollout, cameras: tuple[str, ...], image_size: tuple[int, int]
    ) -> dict[str, np.ndarray]:
        """Every export camera at every step of ``rollout`` (the frames the dataset stores)."""
        key = (tuple(cameras), (int(image_size[0]), int(image_size[1])))
        if key not in self._render:
            env = rollout.make_env(
                obs_type="pixels_agent_pos", cameras=list(cameras), image_size=key[1]
            )
            self._render[key] = cast(DemoBridgeEnv, env.unwrapped)
        return render_frames(self._render[key], rollout, cameras)

    def close(self) -> None:
        if self._coordinator is not None:
            self._coordinator.env.close()
        for env in self._render.values():
            env.close()
        self._render.clear()


class Service(Protocol):
    def run(self, job: Any) -> JobResult: ...

    def close(self) -> None: ...


class ServiceCache:
    """A worker's services, one per scene key, the least recently used closed past a bound.
    A job brings the recipe for its service (``make_service``); single-use jobs (an
    open-world scene with a per-demo goal) get a service of their own."""

    def __init__(self, capacity: int = MAX_SCENES_PER_WORKER) -> None:
        self.capacity = capacity
        self._services: OrderedDict[str, Service] = OrderedDict()
        self.built = 0  # how many services this worker compiled

    def run(self, job: Any) -> JobResult:
        key = job.scene_key
        service = self._services.pop(key, None)
        if service is None:
            service = job.make_service()
            self.built += 1
        self._services[key] = service
        while len(self._services) > self.capacity:
            _, old = self._services.popitem(last=False)
            old.close()
        try:
            return service.run(job)
        finally:
            if job.single_use:
                self._services.pop(key, None)
                service.close()

    def close(self) -> None:
        for service in self._services.values():
            service.close()
        self._services.clear()
