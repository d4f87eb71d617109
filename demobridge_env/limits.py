"""Documented resource limits on everything read from a file or a command line.

Inputs from an untrusted source must not exhaust the machine, so every reader checks its
input against these bounds before it allocates or loops, and refuses with
``ResourceLimitError`` (a ``DemoBridgeError``) naming the limit and how to raise it.

Override a limit for one process with an environment variable ``DEMOBRIDGE_LIMIT_<NAME>``
(e.g. ``DEMOBRIDGE_LIMIT_MAX_FRAMES=500000``), on the command line with
``demobridge --limit max_frames=500000 ...``, or in code with ``override_limits(...)``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Iterator
from dataclasses import dataclass, fields

from demobridge_env.errors import InvalidConfigError, ResourceLimitError

ENV_PREFIX = "DEMOBRIDGE_LIMIT_"


@dataclass(frozen=True)
class Limits:
    max_scene_file_bytes: int = 16 * 1024**2  # a scene spec YAML
    max_config_file_bytes: int = 1024**2  # a config YAML
    max_demo_file_bytes: int = 4 * 1024**3  # a demo .npz on disk
    max_demo_array_bytes: int = 4 * 1024**3  # all arrays of one demo, uncompressed
    max_mesh_file_bytes: int = 256 * 1024**2
    max_yaml_aliases: int = 1000  # alias (*ref) uses in one YAML file
    max_yaml_nodes: int = 100_000  # values, lists and mappings in one YAML file
    max_nesting_depth: int = 64  # nested mappings / lists in a YAML or JSON document
    max_json_file_bytes: int = 64 * 1024**2  # a JSON track or prompt file
    max_json_values: int = 8_000_000  # values in one JSON document (~80,000 hand-track frames)
    max_frames: int = 100_000  # frames of one demo (about 55 min at 30 fps)
    max_objects: int = 256  # objects (and cameras) in one scene; the planner benchmark uses 121
    max_parts: int = 256  # parts of one object
    max_mesh_vertices: int = 2_000_000
    max_camera_pixels: int = 4096 * 4096  # width x height of one camera
    max_image_pixels: int = 2048 * 2048  # width x height of a rendered observation
    max_problems_listed: int = 50  # problems shown in one error message
    max_value_chars: int = 80  # characters of a bad value shown in a message
    max_queued_jobs: int = 32  # UI jobs queued or running at once (``demobridge ui``)
    max_kept_jobs: int = 200  # finished UI jobs kept for the Jobs page; older ones dropped
    retarget_timeout_s: float = 3600.0  # wall time of one retarget (``--timeout``)
    batch_lease_s: float = 60.0  # a batch's lease on a run, renewed every sixth of it

    def __post_init__(self) -> None:
        bad = [f"{f.name} must be > 0, got {getattr(self, f.name)}" for f in fields(self)
               if not getattr(self, f.name) > 0]  # fmt: skip
        if bad:
            raise InvalidConfigError("invalid limits: " + "; ".join(bad))


def _from_environment() -> Limits:
    values: dict[str, int | float] = {}
    for f in fields(Limits):
        raw = os.environ.get(ENV_PREFIX + f.name.upper())
        if raw is None:
            continue
        values[f.name] = _parse(f.name, raw, f.type)
    return Limits(**values)  # type: ignore[arg-type]


def _parse(name: str, raw: str, kind: object) -> int | float:
    try:
        value = float(raw) if kind in (float, "float") else int(raw)
    except ValueError:
        raise InvalidConfigError(f"limit {name}: expected a number, got {raw[:40]!r}") from None
    if not value > 0:
        raise InvalidConfigError(f"limit {name}: must be > 0, got {raw[:40]!r}")
    return value


_current: Limits | None = None


def limits() -> Limits:
    """The limits in force (the defaults, with any environment overrides)."""
    global _current
    if _current is None:
        _current = _from_environment()
    return _current


def set_limits(**overrides: int | float) -> Limits:
    """Change limits for the rest of the process; unknown names are an error."""
    global _current
    valid = [f.name for f in fields(Limits)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise InvalidConfigError(f"unknown limit(s) {unknown}; valid: {', '.join(valid)}")
    _current = dataclasses.replace(limits(), **overrides)  # type: ignore[arg-type]
    return _current


def parse_limit(text: str) -> tuple[str, int | float]:
    """``NAME=VALUE`` (the CLI's ``--limit``) to a checked pair."""
    name, sep, raw = text.partition("=")
    kinds = {f.name: f.type for f in fields(Limits)}
    if not sep or name not in kinds:
        raise InvalidConfigError(
            f"--limit expects NAME=VALUE with NAME one of {', '.join(kinds)}; got {text[:60]!r}"
        )
    return name, _parse(name, raw, kinds[name])


@contextlib.contextmanager
def override_limits(**overrides: int | float) -> Iterator[Limits]:
    """Temporarily changed limits (for tests and embedding code)."""
    global _current
    before = limits()
    try:
        yield set_limits(**overrides)
    finally:
        _current = before


def limit_hint(name: str) -> str:
    """How to raise a limit, for the end of a ``ResourceLimitError`` message."""
    return f"{name}; raise it with --limit {name}=N or {ENV_PREFIX}{name.upper()}"


def check_file_size(path: object, size: int, limit_name: str, what: str) -> None:
    """Raise ``ResourceLimitError`` if ``size`` exceeds the named limit."""
    limit = getattr(limits(), limit_name)
    if size > limit:
        raise ResourceLimitError(
            f"{path}: {what} is {size:,} bytes, over the limit of {limit:,} "
            f"({limit_hint(limit_name)})"
        )
