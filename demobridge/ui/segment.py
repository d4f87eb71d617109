"""The server's side of the segmentation worker (``demobridge.ui.mask_service``).

One worker process per recording and reference frame, started on first use and kept for the
next clicks (the paper's load-once service), at most :data:`MAX_WORKERS` at a time: the
oldest is stopped when another is needed. Requests and answers are JSON lines over the
worker's stdin and stdout; its stderr is kept for the error message if it dies.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any

from demobridge_env.errors import DemoBridgeError

MAX_WORKERS = 2
START_TIMEOUT_S = 180.0
MASK_TIMEOUT_S = 60.0


class SegmentError(DemoBridgeError):
    """The segmentation worker could not start or did not answer."""


class MaskWorker:
    def __init__(self, argv: list[str], cwd: Path) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            argv, cwd=cwd, env=env, text=True, bufsize=1,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )  # fmt: skip
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.stderr: collections.deque[str] = collections.deque(maxlen=40)
        self.lock = threading.Lock()
        self.info: dict[str, Any] = {}
        threading.Thread(target=self._read, args=(self.proc.stdout,), daemon=True).start()
        threading.Thread(target=self._drain, args=(self.proc.stderr,), daemon=True).start()

    def _read(self, stream: IO[str] | None) -> None:
        for line in stream or ():
            self.lines.put(line)
        self.lines.put(None)

    def _drain(self, stream: IO[str] | None) -> None:
        for line in stream or ():
            self.stderr.append(line.rstrip())

    def _next(self, timeout_s: float) -> dict[str, Any]:
        try:
            line = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            raise SegmentError(
                f"the segmentation worker did not answer in {timeout_s:.0f} s"
            ) from None
        if line is None:
            tail = "; ".join(list(self.stderr)[-3:])
            raise SegmentError(f"the segmentation worker stopped ({tail or 'no message'})")
        message = json.loads(line)
        if not isinstance(message, dict):
            raise SegmentError(f"the segmentation worker said {line[:80]!r}")
        return message

    def wait_ready(self, timeout_s: float = START_TIMEOUT_S) -> dict[str, Any]:
        with self.lock:
            if not self.info:
                message = self._next(timeout_s)
                if not message.get("ready"):
                    raise SegmentError(str(message.get("error", "the worker did not start")))
                self.info = message
            return self.info

    def ask(self, request: dict[str, Any], timeout_s: float = MASK_TIMEOUT_S) -> dict[str, Any]:
        self.wait_ready()
        with self.lock:
            if self.proc.stdin is None or self.proc.poll() is not None:
                raise SegmentError("the segmentation worker is not running")
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
            return self._next(timeout_s)

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class MaskWorkers:
    """The running workers, by (recording folder, frame)."""

    def __init__(self, cwd: Path) -> None:
        self.cwd = cwd
        self._workers: dict[tuple[Path, int], MaskWorker] = {}
        self._lock = threading.Lock()

    def get(self, rec_dir: Path, views: tuple[str, str], calib: Path, frame: int) -> MaskWorker:
        key = (rec_dir, frame)
        with self._lock:
            worker = self._workers.get(key)
            if worker is not None and not worker.alive:
                del self._workers[key]
                worker = None
            if worker is None:
                while len(self._workers) >= MAX_WORKERS:
                    oldest = next(iter(self._workers))
                    self._workers.pop(oldest).close()
                argv = [
                    sys.executable, "-m", "demobridge.ui.mask_service", "--left", views[0],
                    "--right", views[1], "--calib", str(calib), "--frame", str(frame),
                    "--out", str(rec_dir / "ui" / f"frame{frame}"),
                ]  # fmt: skip
                worker = MaskWorker(argv, self.cwd)
                self._workers[key] = worker
        try:
            worker.wait_ready()
        except SegmentError:
            with self._lock:
                if self._workers.get(key) is worker:
                    del self._workers[key]
            worker.close()
            raise
        return worker

    def close(self) -> None:
        with self._lock:
            for worker in self._workers.values():
                worker.close()
            self._workers.clear()
