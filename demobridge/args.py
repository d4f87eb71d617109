"""Checked command-line values: every argument is validated by ``argparse`` before any work.

Each ``type=`` function raises ``argparse.ArgumentTypeError`` with what was wrong and what
is valid; ``Parser.error`` prints it as ``demobridge: error: ...`` and exits 2, the same
as a ``DemoBridgeError`` raised later.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from demobridge_env.limits import limits, parse_limit

MAX_SEED = 2**32 - 1  # numpy's and gymnasium's seeds
MAX_COUNT = 1_000_000  # scenes, demos, steps, frames, repeats, episodes
MAX_MESSAGE_CHARS = 400


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors read like the project's own."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        where = self.prog.removeprefix("demobridge").strip()
        if len(message) > MAX_MESSAGE_CHARS:
            message = message[:MAX_MESSAGE_CHARS] + "..."
        self.exit(2, f"demobridge: error: {where + ': ' if where else ''}{message}\n")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None


def seed(text: str) -> int:
    value = _int(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed must be in [0, {MAX_SEED}], got {value}")
    return value


def count(text: str) -> int:
    """An integer in [1, MAX_COUNT]."""
    value = _int(text)
    if not 1 <= value <= MAX_COUNT:
        raise argparse.ArgumentTypeError(f"must be in [1, {MAX_COUNT}], got {value}")
    return value


MAX_WORKERS = 1024


def workers(text: str) -> int:
    """A worker count: 1 runs in this process, more start Ray actors."""
    value = _int(text)
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(
            f"must be a number of workers in [1, {MAX_WORKERS}] (1: in this process, "
            f"no Ray), got {value}"
        )
    return value


def nonnegative_count(text: str) -> int:
    value = _int(text)
    if not 0 <= value <= MAX_COUNT:
        raise argparse.ArgumentTypeError(f"must be in [0, {MAX_COUNT}], got {value}")
    return value


def seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text[:40]!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def image_size(text: str) -> int:
    value = _int(text)
    side = math.isqrt(limits().max_image_pixels)
    if not 16 <= value <= side:
        raise argparse.ArgumentTypeError(
            f"must be in [16, {side}] pixels (max_image_pixels), got {value}"
        )
    return value


def _writable_parent(path: Path) -> None:
    probe = path.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{path}: {probe} is not writable")


def out_dir(text: str) -> str:
    """A folder to create or write into: not an existing file, under a writable folder."""
    if not text or "\0" in text:
        raise argparse.ArgumentTypeError(f"not a usable folder name: {text[:60]!r}")
    path = Path(text)
    try:
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{text}: exists and is not a folder")
        if path.is_dir():
            if not os.access(path, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"{text}: the folder is not writable")
        else:
            _writable_parent(path)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text[:60]}: {exc.strerror or exc}") from None
    return text


def _existing(text: str, what: str, problem: Callable[[Path], str | None]) -> str:
    if not text or "\0" in text:
        raise argparse.ArgumentTypeError(f"not a usable {what} name: {text[:60]!r}")
    try:
        why = problem(Path(text))
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text[:60]}: {exc.strerror or exc}") from None
    if why:
        raise argparse.ArgumentTypeError(f"{text}: {why}")
    return text


def in_file(text: str) -> str:
    """An existing regular file to read."""

    def problem(path: Path) -> str | None:
        if not path.exists():
            return "no such file"
        return None if path.is_file() else "not a regular file"

    return _existing(text, "file", problem)


def in_dir(text: str) -> str:
    """An existing folder to read."""
    return _existing(text, "folder", lambda p: None if p.is_dir() else "no such folder")


def env_id(text: str) -> str:
    from demobridge_env.registration import ENV_IDS

    if text not in ENV_IDS:
        raise argparse.ArgumentTypeError(
            f"unknown env id {text[:60]!r}; valid: {', '.join(ENV_IDS)}"
        )
    return text


def cameras(text: str) -> list[str]:
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if not c.replace("_", "").replace("-", "").isalnum()]
    if bad:
        raise argparse.ArgumentTypeError(f"camera names are letters, digits, _ and -; got {bad}")
    return names


def limit(text: str) -> tuple[str, int | float]:
    from demobridge_env.errors import DemoBridgeError

    try:
        return parse_limit(text)
    except DemoBridgeError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
