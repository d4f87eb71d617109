"""Reading untrusted JSON (track files, prompt files, a demo's header, request bodies) within
the documented resource limits.

``check_json`` sizes a document up before ``json.loads`` sees it: with the strings cut out
(one linear regex), it counts the brackets' nesting depth (``max_nesting_depth``) and bounds
the number of values from above by the commas and opening brackets (``max_json_values``).
Both are C-speed scans (``str.translate``, ``str.count``, one ``numpy.cumsum``), so a 16 MB
document of nothing but brackets is refused in a fraction of a second, and ``json.loads``
never recurses past the depth limit or builds millions of objects from a short file.
``read_json_file`` adds the file checks: a regular file of at most ``max_json_file_bytes``,
UTF-8 text. NaN, Infinity and numbers that overflow a float are refused as well.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from demobridge_env.errors import ResourceLimitError
from demobridge_env.limits import check_file_size, limit_hint, limits

_STRING = re.compile(r'"(?:[^"\\]++|\\.)*+"', re.DOTALL)  # possessive: linear time
_NOT_BRACKETS = bytes(c for c in range(256) if c not in b"[]{}")


def _over(source: str, what: str, value: int, limit_name: str) -> ResourceLimitError:
    limit = getattr(limits(), limit_name)
    return ResourceLimitError(
        f"{source}: {what} is {value:,}, over the limit of {limit:,} ({limit_hint(limit_name)})"
    )


def check_json(text: str, source: str) -> None:
    """Refuse ``text`` if it nests deeper than ``max_nesting_depth`` or could hold more than
    ``max_json_values`` values; both are decided before any parsing."""
    bare = _STRING.sub("0", text)  # a string is one value and holds no structure
    values_bound = 1 + bare.count(",") + bare.count("[") + bare.count("{")
    if values_bound > limits().max_json_values:
        what = "the number of JSON values (bounded by its commas and brackets)"
        raise _over(source, what, values_bound, "max_json_values")
    brackets = bare.encode("utf-8", "replace").translate(None, _NOT_BRACKETS)
    if not brackets:
        return
    codes = np.frombuffer(brackets, dtype=np.uint8)
    opens = (codes == ord("[")) | (codes == ord("{"))
    deepest = int(np.cumsum(opens.astype(np.int32) * 2 - 1).max())
    if deepest > limits().max_nesting_depth:
        raise _over(source, "the JSON nesting depth", deepest, "max_nesting_depth")


def load_json(text: str, source: str, key: str = "") -> Any:
    """``json.loads`` after ``check_json``, refusing NaN, Infinity, overflow and an object
    that names one key twice (which ``json.loads`` would keep the last of, silently).

    Raises ``ResourceLimitError`` for a limit and ``ValueError`` (``json.JSONDecodeError``
    among them) for anything else.
    """
    check_json(text, f"{source}: {key}" if key else source)
    return json.loads(
        text, parse_constant=_refuse_constant, parse_float=_finite_float,
        object_pairs_hook=_unique_keys,
    )  # fmt: skip


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key[: limits().max_value_chars]!r} appears twice in one object")
        out[key] = value
    return out


def read_json_file(path: Path, what: str) -> Any:
    """A JSON file's value, read within ``max_json_file_bytes`` and checked as ``load_json``.

    Raises ``ResourceLimitError`` over a limit, ``OSError`` if it cannot be read (missing,
    not a regular file), ``ValueError`` for text that is no UTF-8 or no valid JSON.
    """
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise IsADirectoryError(f"{path}: not a regular file; a {what} is one")
    check_file_size(path, info.st_size, "max_json_file_bytes", f"the {what}")
    with open(path, "rb") as handle:
        data = handle.read(limits().max_json_file_bytes + 1)  # it may have grown since
    check_file_size(path, len(data), "max_json_file_bytes", f"the {what}")
    return load_json(data.decode("utf-8"), str(path))


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[: limits().max_value_chars]!r} is out of range")
    return value
