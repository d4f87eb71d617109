"""Load YAML mappings into (nested) frozen dataclasses, rejecting unknown keys.

Every problem in the file is collected and reported in one InvalidConfigError (the first
``max_problems_listed`` of them, values shortened to ``max_value_chars``). Files are read
with ``demobridge_env.yaml_safe`` within ``max_config_file_bytes``, the alias and the nesting
limits. Values are checked against the field's type before the dataclass sees them: ``int``
(within int64), ``float`` (finite), ``bool``, ``str``, ``Literal[...]``, ``tuple[float, ...]``
and fixed-length tuples of numbers; a nested dataclass is a nested mapping.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import typing
from pathlib import Path
from typing import Any, TypeVar

from demobridge_env.errors import InvalidConfigError
from demobridge_env.yaml_safe import cap_problems, read_yaml, shorten

T = TypeVar("T")
_INT64_MAX = 2**63 - 1


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_number(hint: Any, value: Any) -> str | None:
    """Why ``value`` does not fit an ``int`` or ``float`` field, or ``None`` if it does."""
    if not _is_number(value):
        return f"expected a number, got {shorten(value)}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"expected a finite number, got {shorten(value)}"
    if hint is int and isinstance(value, float) and not value.is_integer():
        return f"expected an integer, got {shorten(value)}"
    if hint is int and not -_INT64_MAX <= value <= _INT64_MAX:
        return f"expected an integer within +/-2^63, got {shorten(value)}"
    if not -sys.float_info.max <= value <= sys.float_info.max:
        return f"expected a number within the float range, got {shorten(value)}"
    return None


def _convert(hint: Any, value: Any) -> tuple[Any, str | None]:
    """``value`` converted to ``hint``'s type, or a problem; unknown hints pass it through."""
    if hint in (int, float):
        problem = _check_number(hint, value)
        return (None, problem) if problem else (int(value) if hint is int else float(value), None)
    if hint is bool:
        ok = isinstance(value, bool)
        return (value, None) if ok else (None, f"expected true or false, got {shorten(value)}")
    if hint is str:
        ok = isinstance(value, str)
        return (value, None) if ok else (None, f"expected a string, got {shorten(value)}")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        if not any(type(value) is type(a) and value == a for a in args):
            valid = ", ".join(repr(a) for a in args)
            return None, f"expected one of {valid}, got {shorten(value)}"
        return value, None
    if origin is tuple and args and all(a in (int, float) for a in args if a is not Ellipsis):
        return _convert_tuple(args, value)
    return value, None


def _convert_tuple(args: tuple[Any, ...], value: Any) -> tuple[Any, str | None]:
    if not isinstance(value, list | tuple):
        return None, f"expected a list of numbers, got {shorten(value)}"
    variadic = len(args) == 2 and args[1] is Ellipsis
    if not variadic and len(value) != len(args):
        return None, f"expected {len(args)} numbers, got {len(value)}"
    items = [args[0]] * len(value) if variadic else list(args)
    converted = []
    for i, (item_hint, item) in enumerate(zip(items, value, strict=True)):
        result, problem = _convert(item_hint, item)
        if problem:
            return None, f"[{i}]: {problem}"
        converted.append(result)
    return tuple(converted), None


def _build[T](cls: type[T], data: Any, where: str, problems: list[str]) -> T | None:
    if not isinstance(data, dict):
        problems.append(f"{where}: expected a mapping, got {type(data).__name__}")
        return None
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = [key for key in data if key not in fields and key != "format_version"]
    for key in unknown:
        shown = key if isinstance(key, str) and key.isidentifier() else shorten(key)
        problems.append(f"{where}.{shown}: unknown key; valid keys: {', '.join(fields)}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        if name not in fields:
            continue
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            built = _build(hint, value, f"{where}.{name}", problems)  # type: ignore[arg-type]
            if built is not None:
                kwargs[name] = built
            continue
        converted, problem = _convert(hint, value)
        if problem:
            problems.append(f"{where}.{name}: {problem}")
        else:
            kwargs[name] = converted
    if problems:
        return None
    try:
        return cls(**kwargs)
    except (ValueError, TypeError, KeyError, IndexError, ArithmeticError) as exc:
        problems.append(f"{where}: {str(exc)[:300]}")
        return None


def dataclass_from_mapping[T](cls: type[T], data: Any, source: str) -> T:
    problems: list[str] = []
    result = _build(cls, data, source, problems)
    if result is None or problems:
        raise InvalidConfigError(
            f"invalid config {source}:\n" + "\n".join(f"  - {p}" for p in cap_problems(problems))
        )
    return result


def load_dataclass[T](cls: type[T], path: Path, format_version: int = 1) -> T:
    path = Path(path)
    data = read_yaml(path, "max_config_file_bytes", "the config file", _config_error(path))
    if isinstance(data, dict):
        version = data.get("format_version")
        if type(version) is not int or version != format_version:
            raise InvalidConfigError(
                f"{path}: format_version must be the integer {format_version}, "
                f"got {shorten(version)}"
            )
    return dataclass_from_mapping(cls, data, str(path))


def _config_error(path: Path) -> typing.Callable[[str], InvalidConfigError]:
    def error(message: str) -> InvalidConfigError:
        return InvalidConfigError(f"config file {message}")

    return error
