"""The Ray actor: a long-lived worker that keeps one compiled service per scene.

Imported only by Ray worker processes (through :mod:`demobridge.engine.ray_pool`); the core
never imports Ray.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from demobridge.engine.jobs import Job, JobResult, ServiceCache, worker_name


class Worker:
    def __init__(self) -> None:
        self.cache = ServiceCache()
        self.jobs = 0

    def run(self, job: Job) -> JobResult:
        self.jobs += 1
        result = self.cache.run(job)
        result.worker = self.name()
        return result

    @staticmethod
    def name() -> str:
        """host:pid and the Ray node, so a cluster's store says where each run ran."""
        import ray

        node = ray.get_runtime_context().get_node_id()[:12]
        return f"{worker_name()}@node:{node}"

    def info(self) -> dict[str, object]:
        """Who this worker is and what it holds (the driver's scene affinity reads it)."""
        return {"worker": self.name(), "pid": os.getpid(), "services_built": self.cache.built,
                "jobs": self.jobs}  # fmt: skip
