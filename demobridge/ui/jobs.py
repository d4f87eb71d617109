"""Workers: every action of the UI runs a ``demobridge`` command in a subprocess.

A :class:`Job` is one or more command lines (``python -m demobridge ...`` with an argv list,
never a shell string) run one after another; it stops at the first that fails. Between two
commands a job may hold a :class:`Prepare` step: a quick file operation of the server's own
(naming a perceived scene before it is registered), never a model. While one
runs, its stdout and stderr are read as they come and cut at ``\\n`` and ``\\r`` (tqdm redraws
its bar with ``\\r``), so the page can show the progress bar and the log live. Each job
keeps its last :data:`MAX_EVENTS` lines; what a step printed on stdout is kept whole for
reading its result (``--json``). At most ``parallel`` jobs run at once; the rest wait
(``parallel=0`` holds every job queued: nothing runs, for inspecting the queue).

One click starts one job: a job whose key (by default its title and command lines) equals
that of a job still queued or running is not started again; :meth:`JobRunner.start` returns
the live one. At most ``max_queued_jobs`` (``demobridge_env.limits``) are queued or running
at once; past that :class:`JobQueueFull` refuses the new one. Finished jobs are kept for the
Jobs page, the newest ``max_kept_jobs`` of them: starting a job drops the oldest past that, so
a server left running for weeks does not grow without bound.
"""

from __future__ import annotations

import itertools
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

from demobridge_env.errors import DemoBridgeError
from demobridge_env.limits import limit_hint, limits

MAX_EVENTS = 2000
MAX_STDOUT_CHARS = 1 << 20
_CUT = re.compile(r"[\r\n]")
Status = Literal["queued", "running", "done", "failed", "cancelled"]
PREPARE_FAILED = 255


@dataclass(frozen=True)
class Prepare:
    """A step run in the server's process between two commands."""

    label: str
    run: Callable[[], object]


Step = list[str] | Prepare
JobKey = tuple[Any, ...]


class JobQueueFull(DemoBridgeError):
    """As many jobs as ``max_queued_jobs`` are queued or running already."""


def default_key(title: str, steps: Sequence[Step]) -> JobKey:
    """What makes two jobs the same job: the title and every step's command line or label."""
    return (title, *(s.label if isinstance(s, Prepare) else tuple(s) for s in steps))


def demobridge_argv(*args: str) -> list[str]:
    """The command line that runs ``demobridge ARGS`` with this interpreter."""
    return [sys.executable, "-m", "demobridge", *args]


@dataclass
class Job:
    id: int
    title: str
    steps: list[Step]
    status: Status = "queued"
    returncode: int | None = None
    step: int = 0
    events: list[dict[str, Any]] = field(default_factory=list)
    first_event: int = 0  # the index of events[0] (older ones were dropped)
    stdout: list[str] = field(default_factory=list)  # per step
    created: float = field(default_factory=time.time)
    finished: float | None = None
    proc: subprocess.Popen[bytes] | None = None
    on_done: Callable[[Job], None] | None = None
    ok_codes: tuple[int, ...] = (0,)  # exit codes that mean the job did its work
    key: JobKey = ()  # equal keys: the same job (see JobRunner.start)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, kind: str, text: str) -> None:
        with self.lock:
            self.events.append({"kind": kind, "text": text[:2000]})
            if len(self.events) > MAX_EVENTS:
                drop = len(self.events) - MAX_EVENTS
                del self.events[:drop]
                self.first_event += drop

    def snapshot(self, since: int = 0) -> dict[str, Any]:
        """The job's state and its events from index ``since`` on."""
        with self.lock:
            start = max(since - self.first_event, 0)
            events = self.events[start:]
            return {
                "id": self.id,
                "title": self.title,
                "status": self.status,
                "returncode": self.returncode,
                "step": self.step,
                "steps": len(self.steps),
                "commands": [_describe(s) for s in self.steps],
                "events": events,
                "next": self.first_event + start + len(events),
                "created": self.created,
                "finished": self.finished,
                "result": self.stdout[-1] if self.stdout and self.status == "done" else None,
            }

    @property
    def over(self) -> bool:
        return self.status in ("done", "failed", "cancelled")


class JobRunner:
    """Starts jobs in background threads; ``parallel`` of them run at a time."""

    def __init__(self, cwd: Path, parallel: int = 1, env: dict[str, str] | None = None) -> None:
        self.cwd = cwd
        self.jobs: dict[int, Job] = {}
        self._ids = itertools.count(1)
        self._parallel = parallel
        self._slots = threading.Semaphore(parallel)
        self._lock = threading.Lock()  # one check-and-add at a time (dedup, cap)
        self._env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self._env.setdefault("MUJOCO_GL", "egl")
        self._closed = False

    def start(
        self,
        title: str,
        steps: Sequence[Step],
        on_done: Callable[[Job], None] | None = None,
        ok_codes: tuple[int, ...] = (0,),
        key: JobKey | None = None,
    ) -> Job:
        """A new job, or the live one with the same ``key`` (default: :func:`default_key`)."""
        if not steps or any(
            not isinstance(s, Prepare) and any(not isinstance(a, str) for a in s) for s in steps
        ):
            raise ValueError("a job is a non-empty list of argv lists of strings (or Prepare)")
        key = default_key(title, steps) if key is None else key
        with self._lock:
            live = [j for j in self.jobs.values() if not j.over]
            same = next((j for j in live if j.key == key), None)
            if same is not None:
                return same
            cap = limits().max_queued_jobs
            if len(live) >= cap:
                raise JobQueueFull(
                    f"{len(live)} jobs are queued or running, the most allowed at once is "
                    f"{cap} ({limit_hint('max_queued_jobs')}); wait for one or cancel one"
                )
            job = Job(next(self._ids), title, list(steps), on_done=on_done, ok_codes=ok_codes,
                      key=key)  # fmt: skip
            self._drop_finished(keep=limits().max_kept_jobs)
            self.jobs[job.id] = job
        if self._parallel > 0:
            name = f"job-{job.id}"
            threading.Thread(target=self._run, args=(job,), daemon=True, name=name).start()
        return job

    def _drop_finished(self, keep: int) -> None:
        """Forget all but the newest ``keep`` finished jobs (under ``self._lock``)."""
        over = sorted(j.id for j in self.jobs.values() if j.over)
        for job_id in over[: max(len(over) - keep, 0)]:
            del self.jobs[job_id]

    def get(self, job_id: int) -> Job | None:
        return self.jobs.get(job_id)

    def all(self) -> list[Job]:
        return sorted(self.jobs.values(), key=lambda j: j.id, reverse=True)

    def cancel(self, job_id: int) -> bool:
        job = self.jobs.get(job_id)
        if job is None or job.over:
            return False
        with job.lock:
            job.status = "cancelled"
            proc = job.proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
        return True

    def close(self) -> None:
        """Stop every running job (the server is shutting down)."""
        self._closed = True
        for job in list(self.jobs.values()):
            self.cancel(job.id)
        for job in list(self.jobs.values()):
            if job.proc is not None:
                try:
                    job.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    job.proc.kill()

    def wait(self, job_id: int, timeout_s: float) -> Job:
        """Block until the job is over (for tests and scripts)."""
        job = self.jobs[job_id]
        deadline = time.monotonic() + timeout_s
        while not job.over:
            if time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} ({job.title}) still {job.status}")
            time.sleep(0.05)
        return job

    # ------------------------------------------------------------------ the worker thread
    def _run(self, job: Job) -> None:
        with self._slots:
            for k, step in enumerate(job.steps):
                if job.status == "cancelled" or self._closed:
                    break
                with job.lock:
                    job.status, job.step = "running", k
                job.add("command", _describe(step))
                code = (
                    _prepare(job, step) if isinstance(step, Prepare) else self._run_step(job, step)
                )
                with job.lock:
                    job.returncode = code
                if code not in job.ok_codes:
                    break
            with job.lock:
                if job.status != "cancelled":
                    job.status = "done" if job.returncode in job.ok_codes else "failed"
                job.finished = time.time()
        if job.on_done is not None and job.status == "done":
            try:
                job.on_done(job)
            except Exception as exc:  # report on the page; the server keeps serving
                job.add("line", f"after the job: {type(exc).__name__}: {exc}")
                with job.lock:
                    job.status = "failed"

    def _run_step(self, job: Job, argv: list[str]) -> int:
        try:
            proc = subprocess.Popen(
                argv,
                cwd=self.cwd,
                env=self._env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
        except OSError as exc:
            job.add("line", f"could not start {argv[0]}: {exc}")
            return 127
        with job.lock:
            job.proc = proc
        out: list[str] = []
        if proc.stdout is None or proc.stderr is None:  # cannot happen with PIPE
            raise RuntimeError("the worker's output pipes are missing")
        readers = [
            threading.Thread(target=_pump, args=(proc.stdout, job, out), daemon=True),
            threading.Thread(target=_pump, args=(proc.stderr, job, None), daemon=True),
        ]
        for r in readers:
            r.start()
        code = proc.wait()
        for r in readers:
            r.join(timeout=5)
        job.stdout.append("".join(out)[-MAX_STDOUT_CHARS:])
        return code


def _describe(step: Step) -> str:
    """A step as the page shows it: the command after ``python -m``, or the label."""
    return step.label if isinstance(step, Prepare) else " ".join(step[2:])


def _prepare(job: Job, step: Prepare) -> int:
    try:
        step.run()
    except Exception as exc:  # the page shows why, and the job stops here
        job.add("line", f"{step.label}: {type(exc).__name__}: {exc}")
        return PREPARE_FAILED
    return 0


def _pump(stream: IO[bytes], job: Job, keep: list[str] | None) -> None:
    """Read ``stream`` as it comes. A piece of text after a ``\\r`` is a progress update
    (tqdm redraws its bar as ``\\r<bar>``); after a ``\\n`` or at the start, a log line."""
    pending, after = "", "\n"
    read = getattr(stream, "read1", stream.read)
    while True:
        chunk = read(4096)
        if not chunk:
            break
        text = chunk.decode("utf-8", "replace")
        if keep is not None:
            keep.append(text)
        pending += text
        while (m := _CUT.search(pending)) is not None:
            piece, sep, pending = pending[: m.start()], m.group(), pending[m.end() :]
            if piece.strip():
                job.add("progress" if after == "\r" else "line", piece.rstrip())
            after = sep
    if pending.strip():
        job.add("progress" if after == "\r" else "line", pending.rstrip())
