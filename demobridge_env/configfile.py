"""Load YAML mappings into (nested) frozen dataclasses, rejecting unknown keys.

Every problem in the file is collected and reported in one InvalidConfigError.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from demobridge_env.errors import InvalidConfigError

T = TypeVar("T")


def _build[T](cls: type[T], data: Any, where: str, problems: list[str]) -> T | None:
    if not isinstance(data, dict):
        problems.append(f"{where}: expected a mapping, got {type(data).__name__}")
        return None
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields) - {"format_version"})
    for key in unknown:
        problems.append(f"{where}.{key}: unknown key; valid keys: {', '.join(fields)}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        if name not in fields:
            continue
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            built = _build(hint, value, f"{where}.{name}", problems)  # type: ignore[arg-type]
            if built is not None:
                kwargs[name] = built
        elif hint in (int, float) and (
            isinstance(value, bool) or not isinstance(value, int | float)
        ):
            problems.append(f"{where}.{name}: expected a number, got {value!r}")
        elif hint is int and not float(value).is_integer():
            problems.append(f"{where}.{name}: expected an integer, got {value!r}")
        elif hint is bool and not isinstance(value, bool):
            problems.append(f"{where}.{name}: expected true or false, got {value!r}")
        else:
            kwargs[name] = int(value) if hint is int else value
    if problems:
        return None
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        problems.append(f"{where}: {exc}")
        return None


def dataclass_from_mapping[T](cls: type[T], data: Any, source: str) -> T:
    problems: list[str] = []
    result = _build(cls, data, source, problems)
    if result is None or problems:
        raise InvalidConfigError(
            f"invalid config {source}:\n" + "\n".join(f"  - {p}" for p in problems)
        )
    return result


def load_dataclass[T](cls: type[T], path: Path, format_version: int = 1) -> T:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise InvalidConfigError(f"config file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise InvalidConfigError(f"config file {path} is not valid YAML: {exc}") from None
    if isinstance(data, dict) and data.get("format_version") != format_version:
        raise InvalidConfigError(
            f"{path}: format_version must be {format_version}, got {data.get('format_version')!r}"
        )
    return dataclass_from_mapping(cls, data, str(path))
