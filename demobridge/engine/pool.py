"""Where jobs run: in this process (``--workers 1``) or on Ray workers.

Both pools take an iterable of :class:`~demobridge.engine.jobs.Job` and yield their results
in order of completion. :class:`LocalPool` is today's in-process loop. :class:`RayPool`
(``demobridge.engine.ray_pool``, imported only when asked for) keeps one long-lived actor per
worker, each holding the compiled services of the scenes it has been sent.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Protocol

from demobridge.engine.jobs import Job, JobResult, ServiceCache
from demobridge_env.errors import DemoBridgeError


class Pool(Protocol):
    workers: int

    def imap(self, jobs: Iterable[Job]) -> Iterator[JobResult]: ...

    def close(self) -> None: ...


class LocalPool:
    """Runs every job here, one after the other, reusing one service per scene."""

    workers = 1

    def __init__(self) -> None:
        self.cache = ServiceCache()

    def imap(self, jobs: Iterable[Job]) -> Iterator[JobResult]:
        for job in jobs:
            yield self.cache.run(job)

    def close(self) -> None:
        self.cache.close()


def check_workers(workers: int) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise DemoBridgeError(
            f"--workers must be a whole number >= 1 (1: in this process, no Ray), got {workers!r}"
        )
    return workers


def make_pool(workers: int = 1, ray_address: str | None = None) -> Pool:
    """``workers`` 1 and no address: in-process; otherwise Ray (a local instance, or the
    cluster at ``ray_address``)."""
    check_workers(workers)
    if workers == 1 and ray_address is None:
        return LocalPool()
    from demobridge.engine.ray_pool import RayPool

    return RayPool(workers, ray_address)
