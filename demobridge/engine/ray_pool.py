"""Jobs on Ray: one long-lived actor per worker, scene affinity, bounded retries.

Each actor (``ray_worker.Worker``) keeps one compiled service per scene it has been sent (the
paper's load-once service), so jobs of a scene go to actors that already hold it: an actor
that has the scene and a free slot is preferred, then the least loaded one. Every actor has
at most ``PER_ACTOR`` jobs in flight. A killed actor is restarted by Ray
(``max_restarts``) and its in-flight jobs are retried (``max_task_retries``); a job that
outlives its retries comes back as a result with ``error`` set, and the batch goes on.

Without an address a local Ray instance is started with ``workers`` CPUs and a bounded object
store; with one, the driver joins that cluster (checked to be reachable first, so a wrong
address fails in seconds with the address in the message).
"""

from __future__ import annotations

import itertools
import os
import socket
from collections.abc import Iterable, Iterator
from typing import Any

from demobridge.engine.jobs import Job, JobResult
from demobridge_env.errors import DemoBridgeError

PER_ACTOR = 2  # jobs in flight per actor: one running, one queued behind it
MAX_RESTARTS = 3
MAX_TASK_RETRIES = 2
OBJECT_STORE_BYTES = 1_000_000_000
CONNECT_TIMEOUT_S = 10.0
_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DEMOBRIDGE_CACHE")


class RayUnavailableError(DemoBridgeError):
    """Ray is not installed, or the cluster address cannot be reached."""


def check_address(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fail fast on an address nobody answers at (``ray.init`` would retry for minutes)."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise RayUnavailableError(
            f"bad Ray address {address!r}; give HOST:PORT (e.g. 127.0.0.1:6379) or 'auto'"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RayUnavailableError(
            f"cannot reach the Ray cluster at {address} ({exc}); start one with "
            f"`ray start --head`, or leave out --ray-address to run a local instance"
        ) from exc


class RayPool:
    def __init__(self, workers: int, address: str | None = None) -> None:
        try:
            import ray
        except ImportError as exc:  # pragma: no cover - the extra is installed by make setup
            raise RayUnavailableError(
                "--workers > 1 needs Ray: pip install 'demobridge[ray]'"
            ) from exc
        self.ray = ray
        self.workers = workers
        env_vars = {k: os.environ[k] for k in _ENV if k in os.environ}
        kwargs: dict[str, Any] = {
            "runtime_env": {"env_vars": env_vars},
            "log_to_driver": False,
            "ignore_reinit_error": True,
        }
        self.owns_instance = address is None and not ray.is_initialized()
        if address is not None:
            check_address(address)
            ray.init(address=address, **kwargs)
        elif not ray.is_initialized():
            ray.init(  # "local": a new instance, never a cluster `ray start` left running
                address="local",
                num_cpus=workers,
                include_dashboard=False,
                object_store_memory=OBJECT_STORE_BYTES,
                **kwargs,
            )
        from demobridge.engine.ray_worker import Worker

        actor: Any = ray.remote(
            num_cpus=1, max_restarts=MAX_RESTARTS, max_task_retries=MAX_TASK_RETRIES
        )(Worker)
        self.actors: list[Any] = [actor.remote() for _ in range(workers)]
        self.held: list[set[str]] = [set() for _ in range(workers)]  # scene keys per actor

    def info(self) -> list[dict[str, Any]]:
        return list(self.ray.get([a.info.remote() for a in self.actors]))

    def _pick(self, key: str, load: list[int]) -> int | None:
        free = [i for i in range(self.workers) if load[i] < PER_ACTOR]
        if not free:
            return None
        holding = [i for i in free if key in self.held[i]]
        return min(holding or free, key=lambda i: (load[i], i))

    def imap(self, jobs: Iterable[Job]) -> Iterator[JobResult]:
        ray = self.ray
        source = iter(jobs)  # pulled only when a worker has room: a batch claims a run's
        queue = list(itertools.islice(source, 1))  # lease just before it goes out
        load = [0] * self.workers
        pending: dict[Any, tuple[int, Job]] = {}
        while queue or pending:
            while queue:
                index = self._pick(queue[0].scene_key, load)
                if index is None:
                    break
                job = queue.pop(0)
                pending[self.actors[index].run.remote(job)] = (index, job)
                load[index] += 1
                self.held[index].add(job.scene_key)
                queue.extend(itertools.islice(source, 1))
            if not pending:
                break
            done, _ = ray.wait(list(pending), num_returns=1)
            index, job = pending.pop(done[0])
            load[index] -= 1
            try:
                result = ray.get(done[0])
            except ray.exceptions.RayActorError as exc:
                self.held[index].clear()  # a restarted actor holds nothing
                result = JobResult(
                    job.run_id, None, error=f"worker lost after {MAX_TASK_RETRIES} retries: "
                    f"{_first_line(exc)}", lost=True,
                )  # fmt: skip
            except ray.exceptions.RayTaskError as exc:
                result = JobResult(job.run_id, None, error=f"worker raised: {_first_line(exc)}")
            yield result

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)
        self.actors = []
        if self.owns_instance:
            self.ray.shutdown()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[-1] if text else type(exc).__name__
