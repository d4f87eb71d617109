"""A request's options, checked by the same rules as the command line's before any job starts.

A value that becomes a command-line argument goes through the ``argparse`` type function the
CLI declares for that flag (:mod:`demobridge.args`: ``seed`` for ``--seed``, ``count`` for a
run or dataset id, ``cameras`` for ``--cameras``), so the page cannot queue a job that the
command would refuse. A bad value is a :class:`BadRequest` (HTTP 400) naming the option, what
it got and what is valid.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from typing import Any

from demobridge import args as A
from demobridge_env.errors import DemoBridgeError

MAX_SHOWN_CHARS = 60


class BadRequest(DemoBridgeError):
    """A request's option has the wrong type or a value the command would refuse."""


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= MAX_SHOWN_CHARS else text[: MAX_SHOWN_CHARS - 3] + "..."


def cli_value[T](key: str, value: Any, check: Callable[[str], T]) -> T:
    """``value`` (an integer or a string) through the CLI's type function ``check``."""
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise BadRequest(f"{key}: expected an integer or a string, got {_shown(value)}")
    try:
        return check(str(value))
    except argparse.ArgumentTypeError as exc:
        raise BadRequest(f"{key}: {exc}") from None


def optional[T](
    body: Mapping[str, Any], key: str, check: Callable[[str], T], default: T | None = None
) -> T | None:
    """``body[key]`` through ``check``, or ``default`` when it is absent, null or empty."""
    value = body.get(key)
    if value is None or value == "":
        return default
    return cli_value(key, value, check)


def seed(body: Mapping[str, Any]) -> int | None:
    """``--seed``: an integer in [0, 2**32 - 1], or None."""
    return optional(body, "seed", A.seed)


def record_id(body: Mapping[str, Any], key: str) -> int | None:
    """A run's or dataset's id as the CLI takes it (``count``: at least 1), or None."""
    return optional(body, key, A.count)


def frame(body: Mapping[str, Any]) -> int:
    """A frame index (``nonnegative_count``), 0 when absent."""
    return optional(body, "frame", A.nonnegative_count) or 0


def path_id(params: Mapping[str, Any], key: str) -> int:
    """A run, demo, scene, dataset or job id in the URL, as the CLI takes a run id."""
    return cli_value(key, params[key], A.count)


def query_count(params: Mapping[str, str], key: str) -> int:
    """A query parameter that is a count (a frame, an event index), 0 when absent."""
    return optional(params, key, A.nonnegative_count) or 0


def text(body: Mapping[str, Any], key: str, default: str = "") -> str:
    """A string option (a name, a kind, a config's text)."""
    value = body.get(key, default)
    if value is None:
        return default
    if not isinstance(value, str):
        raise BadRequest(f"{key}: expected a string, got {_shown(value)}")
    return value


def flag(body: Mapping[str, Any], key: str) -> bool:
    """A ``true``/``false`` option, false when absent."""
    value = body.get(key, False)
    if not isinstance(value, bool):
        raise BadRequest(f"{key}: expected true or false, got {_shown(value)}")
    return value


def cameras(body: Mapping[str, Any]) -> list[str]:
    """``--cameras``: a non-empty list of camera names, ``["front"]`` when absent."""
    value = body.get("cameras")
    if value is None or value == []:
        return ["front"]
    if not isinstance(value, list) or not all(isinstance(c, str) and c for c in value):
        raise BadRequest(f"cameras: expected a list of camera names, got {_shown(value)}")
    return cli_value("cameras", ",".join(value), A.cameras)


def mapping(body: Mapping[str, Any], key: str) -> dict[str, Any]:
    """A JSON object option, ``{}`` when absent."""
    value = body.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise BadRequest(f"{key}: expected a JSON object, got {_shown(value)}")
    return value
