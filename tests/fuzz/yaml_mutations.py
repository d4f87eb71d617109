"""Hypothesis strategies that mutate a valid YAML document (a parsed mapping) into hostile ones.

Structural mutations work on the parsed data (drop, replace, wrap or add a key; replace a value
with a random scalar, a huge integer, NaN, a long string, a list or deep nesting); text
mutations work on the dumped YAML (duplicate a line, truncate, splice in random bytes or a YAML
construct such as an alias, a tag or an unhashable key). The budget comes from
``DEMOBRIDGE_FUZZ_EXAMPLES`` so ``make fuzz`` can run the same tests for longer.
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable
from datetime import timedelta
from typing import Any

import yaml
from hypothesis import strategies as st

# Raw YAML pieces that parsers trip on: tags, aliases, dates, huge or odd numbers, keys.
YAML_SNIPPETS = (
    "*undefined", "&a [*a]", "!!binary '@@@'", "!!int abc", "!!float x", "!!bool maybe",
    "!!timestamp x", "!!python/object:os.system {}", "2001-02-30", "1:2:3:4", "0x" + "f" * 300,
    "9" * 600, "-" + "9" * 5000, "1e400", ".nan", "-.inf", "0o777", "0b102", "~", "{? [a]: 1}",
    "{[a]: 1}", "[" * 200 + "]" * 200, "'" + "é" * 300 + "'", '"\\0"', "\t", "- a\n- b",
    "{<<: {a: 1}}", "!!set {a, b}", "!!omap [a: 1]", "&x 1", "|\n  x", ">-\n x",
)  # fmt: skip


def fuzz_examples(default: int) -> int:
    """The number of examples for one fuzz test: ``$DEMOBRIDGE_FUZZ_EXAMPLES`` or ``default``."""
    return int(os.environ.get("DEMOBRIDGE_FUZZ_EXAMPLES", default))


class DecisionTimes:
    """The slowest decision per fuzz target (printed by :meth:`report`), each call checked to
    decide within ``bound_s``: ``times(target, call)`` returns what ``call()`` returns."""

    def __init__(self, label: str, bound_s: float) -> None:
        self.label, self.bound_s = label, bound_s
        self.slowest: dict[str, float] = {}

    def __call__(self, target: str, call: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        try:
            return call()
        finally:
            took = time.perf_counter() - start
            self.slowest[target] = max(self.slowest.get(target, 0.0), took)
            assert took < self.bound_s, f"{target}: decided in {took:.1f} s"

    def report(self) -> None:
        for name, seconds in sorted(self.slowest.items()):
            print(f"\nslowest {self.label} decision, {name}: {seconds:.3f} s")


def _nested(depth: int, leaf: Any) -> Any:
    for _ in range(depth):
        leaf = [leaf]
    return leaf


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.sampled_from([0, -1, 1, 2**31, 2**63, 10**20, 1e-300, 1e300, 1e200, -0.0, 1.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["", "mesh", "stereo", "a.obj", "/dev/zero", "x" * 300 + ".obj", "a\0b"]),
)
# Numbers near and far from sane ones: what a leaf number is perturbed to.
numbers = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(-1e5, 1e5),
    st.sampled_from([0.0, -0.0, 1e-7, 1e-5, 1e-3, 179.9, 180.0, 9999.0, 10001.0, 4096, 5000]),
    st.integers(-3, 5000),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=8),
    st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=8),
    st.dictionaries(st.text(max_size=6), scalars, max_size=4),
    st.builds(_nested, st.integers(1, 120), scalars),
)


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path in nested dicts and lists (the root is ``()``)."""
    found = [prefix]
    if isinstance(data, dict):
        for key, value in data.items():
            found += _paths(value, (*prefix, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found += _paths(value, (*prefix, i))
    return found


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _parent(data: Any, path: tuple[Any, ...]) -> Any:
    for key in path[:-1]:
        data = data[key]
    return data


@st.composite
def mutated_data(draw: st.DrawFn, seed: dict[str, Any]) -> Any:
    """``seed`` (a parsed YAML mapping) after one to four structural mutations."""
    data = copy.deepcopy(seed)
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(data)
        numeric = [p for p in paths if p and _is_number(_parent(data, p)[p[-1]])]
        path = draw(st.sampled_from(numeric if numeric and draw(st.booleans()) else paths))
        ops = ["replace", "drop", "add", "wrap", "duplicate_item", "perturb", "perturb"]
        op = draw(st.sampled_from(ops))
        if not path:
            if op == "replace":
                data = draw(values)
            continue
        parent, key = _parent(data, path), path[-1]
        if op == "replace":
            parent[key] = draw(values)
        elif op == "perturb":  # a number nudged or pushed to an edge; the rest stays valid
            if _is_number(parent[key]):
                parent[key] = draw(numbers)
        elif op == "drop":
            del parent[key]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "name", "pose", "size", "", "mesh"]))] = draw(
                values
            )
        elif op == "wrap":
            parent[key] = [parent[key]] if draw(st.booleans()) else {"value": parent[key]}
        elif op == "duplicate_item" and isinstance(parent, list):
            parent.extend([copy.deepcopy(parent[key])] * draw(st.integers(1, 3)))
        if not isinstance(data, dict | list):
            break
    return data


@st.composite
def mutated_text(draw: st.DrawFn, text: str) -> bytes:
    """YAML text after zero to three text mutations, as the bytes of a file."""
    raw = text.encode("utf-8")
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["truncate", "bytes", "snippet", "dup_line", "swap_lines"]))
        lines = raw.split(b"\n")
        if op == "truncate":
            raw = raw[: draw(st.integers(0, len(raw)))]
        elif op == "bytes":
            at = draw(st.integers(0, len(raw)))
            raw = raw[:at] + draw(st.binary(min_size=1, max_size=8)) + raw[at:]
        elif op == "snippet":
            at = draw(st.integers(0, len(raw)))
            raw = raw[:at] + draw(st.sampled_from(YAML_SNIPPETS)).encode() + raw[at:]
        elif op == "dup_line" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            raw = b"\n".join([*lines[: i + 1], lines[i], *lines[i + 1 :]])
        elif op == "swap_lines" and len(lines) > 1:
            i = draw(st.integers(0, len(lines) - 2))
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
            raw = b"\n".join(lines)
    return raw


@st.composite
def hostile_yaml(draw: st.DrawFn, seed: dict[str, Any]) -> bytes:
    """A file's bytes: the seed mutated structurally, dumped, then maybe mutated as text."""
    data = draw(mutated_data(seed)) if draw(st.integers(0, 4)) else copy.deepcopy(seed)
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return draw(mutated_text(text)) if draw(st.booleans()) else text.encode("utf-8")


def fuzz_deadline() -> timedelta | None:
    """The per-input time limit: ``$DEMOBRIDGE_FUZZ_DEADLINE_S`` seconds (``make fuzz`` sets
    10), or none (the default suite, on a shared machine, checks outcomes only)."""
    raw = os.environ.get("DEMOBRIDGE_FUZZ_DEADLINE_S")
    return timedelta(seconds=float(raw)) if raw else None
