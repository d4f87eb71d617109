"""Fuzzed object prompts: a prompt JSON file (``demobridge perceive --prompts``) and a
``--prompt NAME=box:...`` argument either give prompts inside the image or raise the project's
own error (a ``DemoBridgeError``), never another exception, each decided within 5 s.

The seeds are valid prompt files (the bundled recording's among them). They are mutated in
their structure (wrong types, missing and extra keys, huge, negative and non-finite numbers,
deep nesting, huge arrays, many objects, odd object names, boxes outside the image) and in
their bytes (truncated, random or non-UTF-8 bytes, a BOM, UTF-16, JSON pieces such as NaN,
1e400 or a 5,000-digit integer, an empty file, padding to megabytes). An accepted file is then
checked against a 640x480 image (``check_prompts``), as ``perceive`` does before any stage.
Kept inputs in ``regressions/prompts/`` are replayed by ``test_kept_prompt_files``.

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples per test (default 200, seeded); ``make fuzz``
runs 10,000. ``-s`` prints the slowest decision of each target.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from yaml_mutations import DecisionTimes, fuzz_deadline, fuzz_examples, mutated_data

from demobridge_env.errors import DemoBridgeError, ResourceLimitError
from demobridge_env.limits import limits, override_limits
from demobridge_env.scene.fields import MAX_NAME_CHARS, NAME_PATTERN
from perception.errors import PromptError
from perception.masks import Prompt, check_prompts, load_prompts, parse_prompt_arg

EXAMPLES = fuzz_examples(200)
REGRESSIONS = Path(__file__).resolve().parent / "regressions" / "prompts"
BUNDLED = Path(__file__).resolve().parents[2] / "assets" / "recordings" / "mug_lift"
IMAGE_SIZE = (640, 480)
DECISION_S = 5.0
MAX_MESSAGE_CHARS = 20_000
FUZZ = settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SEEDS: dict[str, dict[str, Any]] = {
    "bundled": json.loads((BUNDLED / "prompts.json").read_text()),
    "box and click": {
        "frame": 0,
        "objects": {"mug": {"box": [210, 150, 330, 260]}, "plate": {"click": [400, 300]}},
    },
    "fractional, later frame": {
        "frame": 7,
        "objects": {"cup_1.b-2": {"box": [0.4, 1.6, 639, 479]}},
    },
}
# JSON pieces parsers trip on, spliced into the text.
JSON_SNIPPETS = (
    "NaN", "Infinity", "-Infinity", "1e400", "-1e400", "9" * 5000, "-" + "9" * 4400, "1" * 300,
    "[" * 100, "]" * 100, "{" * 70, '"\\ud800"', '"\\u0000"', '"a\\', "\\", "tru", "nul",
    '{"objects": 1}', '"objects": {}', ', "mug": {"box": [1, 2, 3, 4]}', ',', ':', '""', "0x10",
    "1_000", "01", ".5", "+1", "-", "1e", '"' + "x" * 300 + '"', "\t\n\r ", "/* c */", "\x00",
)  # fmt: skip
NAMES = st.one_of(
    st.text(max_size=10),
    st.sampled_from(
        ["", " mug", "mug ", "a/b", "../up", "é", "a" * 200, "a" * 201, "x" * 5000, "\x00",
         "mug", "plate", "1", "-", ".", "a\nb", "名前"]
    ),
)  # fmt: skip
COORDS = st.one_of(
    st.integers(-10, 700),
    st.floats(-1e4, 1e4),
    st.sampled_from([-1, 0, 639, 640, 479, 480, 2**31, -(2**63), 10**20, 1e308, -0.0, 0.5]),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
)
_timed = DecisionTimes("prompt", DECISION_S)


@pytest.fixture(scope="module", autouse=True)
def _report_slowest() -> Iterator[None]:
    yield
    _timed.report()


def check_prompt_file(path: Path, target: str = "prompt file") -> str:
    """Load and check one prompt file; the outcome (any other exception fails the test)."""
    try:
        frame, prompts = _timed(target, lambda: load_prompts(path))
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS, f"{len(str(exc)):,}-character message"
        return f"load: {type(exc).__name__}"
    assert isinstance(frame, int) and frame >= 0
    assert prompts and all(_well_formed(p) for p in prompts)
    try:
        _timed(target, lambda: check_prompts(prompts, IMAGE_SIZE))
    except PromptError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS, f"{len(str(exc)):,}-character message"
        return "check: PromptError"
    return "accepted"


def _well_formed(p: Prompt) -> bool:
    points = [p.box] if p.box is not None else [p.click]
    return (
        (p.box is None) != (p.click is None)
        and bool(NAME_PATTERN.fullmatch(p.name))
        and len(p.name) <= MAX_NAME_CHARS
        and all(type(v) is int for pt in points if pt is not None for v in pt)
    )


@st.composite
def prompt_data(draw: st.DrawFn, seed: dict[str, Any]) -> Any:
    """``seed`` after generic structural mutations and prompt-specific ones."""
    data = draw(mutated_data(seed)) if draw(st.booleans()) else copy.deepcopy(seed)
    objects = data.get("objects") if isinstance(data, dict) else None
    for _ in range(draw(st.integers(0, 3)) if isinstance(objects, dict) and objects else 0):
        assert isinstance(objects, dict)
        name = draw(st.sampled_from(sorted(objects)))
        op = draw(st.sampled_from(["rename", "coords", "kind", "many", "huge", "deep", "both"]))
        if op == "rename":
            new = draw(st.one_of(NAMES, st.just("x" * 100_000)))
            objects[new] = objects.pop(name)
        elif op == "coords":
            objects[name] = {draw(st.sampled_from(["box", "click"])): draw(st.lists(COORDS))}
        elif op == "kind":
            kinds = st.sampled_from(["box", "click", "Box", "mask", "", "points"])
            objects[name] = {draw(kinds): objects[name].get("box", [1, 2, 3, 4])
                             if isinstance(objects[name], dict) else objects[name]}  # fmt: skip
        elif op == "many":  # around the max_objects limit (256)
            count = draw(st.sampled_from([255, 256, 257, 1000]))
            objects.update({f"o{i}": {"click": [i % 640, 1]} for i in range(count)})
        elif op == "huge":
            objects[name] = {"box": [1] * draw(st.sampled_from([5, 1000, 200_000]))}
        elif op == "deep":
            leaf: Any = [1, 2, 3, 4]
            for _ in range(draw(st.integers(1, 80))):
                leaf = [leaf]
            objects[name] = {"box": leaf}
        elif op == "both":
            objects[name] = {"box": [1, 2, 3, 4], "click": [1, 2]}
    return data


@st.composite
def hostile_json(draw: st.DrawFn, seed: dict[str, Any]) -> bytes:
    """A prompt file's bytes: the seed mutated, dumped, then maybe mutated as bytes."""
    data = draw(prompt_data(seed))
    raw = json.dumps(data, allow_nan=True).encode("utf-8")
    for _ in range(draw(st.integers(0, 3)) if draw(st.booleans()) else 0):
        op = draw(
            st.sampled_from(
                ["truncate", "bytes", "snippet", "bom", "utf16", "latin1", "empty", "pad"]
            )
        )
        at = draw(st.integers(0, len(raw)))
        if op == "truncate":
            raw = raw[:at]
        elif op == "bytes":
            raw = raw[:at] + draw(st.binary(min_size=1, max_size=8)) + raw[at:]
        elif op == "snippet":
            raw = raw[:at] + draw(st.sampled_from(JSON_SNIPPETS)).encode() + raw[at:]
        elif op == "bom":
            raw = b"\xef\xbb\xbf" + raw
        elif op == "utf16":
            raw = raw.decode("utf-8", "replace").encode("utf-16")
        elif op == "latin1":
            raw = raw[:at] + "é".encode("latin-1") + raw[at:]
        elif op == "empty":
            raw = b""
        elif op == "pad":  # whitespace is valid JSON padding: a big file that is still valid
            raw += b" " * draw(st.sampled_from([1, 4096, 4 * 1024**2]))
    return raw


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_the_seeds_are_accepted(tmp_path: Path, name: str) -> None:
    path = tmp_path / "prompts.json"
    path.write_text(json.dumps(SEEDS[name]))
    assert check_prompt_file(path) == "accepted"


@FUZZ
@given(data=st.data())
def test_mutated_prompt_file_gives_prompts_or_a_project_error(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(sorted(SEEDS)), label="seed")
    path = tmp_path_factory.getbasetemp() / "fuzzed_prompts.json"
    path.write_bytes(data.draw(hostile_json(SEEDS[name]), label="json"))
    event(check_prompt_file(path))


NUMBER_TEXT = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e400", "1e308", "-0", "0x10", "1_000", "", " 1",
                     "9" * 5000, "١٢", "1e-400", "infinity", "NaN"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.text(max_size=6),
)  # fmt: skip


@FUZZ
@given(
    name=st.one_of(st.from_regex(r"[A-Za-z0-9_.\-]{1,12}", fullmatch=True), NAMES),
    sep=st.sampled_from(["="] * 6 + ["", "==", ":"]),
    kind=st.sampled_from(["box"] * 3 + ["click"] * 3 + ["", "Box", "mask"]),
    colon=st.sampled_from([":"] * 6 + ["", "::"]),
    numbers=st.one_of(
        st.lists(st.integers(0, 700).map(str), min_size=2, max_size=2),
        st.lists(st.integers(0, 700), min_size=4, max_size=4, unique=True).map(
            lambda v: [str(x) for x in sorted(v)]  # x0 < x1 and y0 < y1
        ),
        st.lists(COORDS.map(str), min_size=2, max_size=4),
        st.lists(NUMBER_TEXT, max_size=6),
    ),
)
def test_prompt_argument_gives_a_prompt_or_a_project_error(
    name: str, sep: str, kind: str, colon: str, numbers: list[str]
) -> None:
    text = f"{name}{sep}{kind}{colon}{','.join(numbers)}"
    try:
        prompt = _timed("--prompt argument", lambda: parse_prompt_arg(text))
    except DemoBridgeError as exc:
        assert len(str(exc)) < MAX_MESSAGE_CHARS
        event(f"{type(exc).__name__}")
        return
    assert _well_formed(prompt)
    event("accepted")


# Plain regression tests for what the fuzzing found (and the limits it leans on).


@pytest.mark.parametrize(
    "text", ["mug=box:nan,0,10,10", "mug=box:0,0,inf,10", "mug=click:1e400,3", "mug=click:-inf,3"]
)
def test_a_non_finite_prompt_argument_is_a_prompt_error(text: str) -> None:
    with pytest.raises(PromptError, match="finite"):
        parse_prompt_arg(text)


def test_a_huge_object_name_is_refused_with_a_short_message(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"objects": {"m" * 1_000_000: {"click": [1, 2]}}}))
    with pytest.raises(PromptError, match=f"at most {MAX_NAME_CHARS} characters") as info:
        load_prompts(path)
    assert len(str(info.value)) < 1000


def test_a_huge_bad_box_is_refused_with_a_short_message(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"objects": {"mug": {"box": [1.5] * 2_000_000}}}))
    with pytest.raises(PromptError, match="expected 4 numbers") as info:
        load_prompts(path)
    assert len(str(info.value)) < 1000


def test_many_far_prompts_give_a_capped_message() -> None:
    prompts = [Prompt(f"o{i}", box=(-(10**300), 0, 10**300, 1)) for i in range(256)]
    with pytest.raises(PromptError, match="outside the 640x480 px image") as info:
        check_prompts(prompts, IMAGE_SIZE)
    assert len(str(info.value)) < MAX_MESSAGE_CHARS


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (b"", "not a readable JSON prompt file"),
        (b"\xef\xbb\xbf" + json.dumps(SEEDS["box and click"]).encode(), "not a readable JSON"),
        (b'{"objects": {"mug": {"box": [1, 2, 3, NaN]}}}', "NaN is not a JSON number"),
        (b'{"objects": {"mug": {"click": [1e400, 2]}}}', "out of range"),
        (b'{"objects": {"caf\xe9": {"click": [1, 2]}}}', "not a readable JSON"),
        (b"[" * 100 + b"]" * 100, "max_nesting_depth"),
    ],
)
def test_unreadable_prompt_files_name_the_problem(tmp_path: Path, raw: bytes, message: str) -> None:
    path = tmp_path / "p.json"
    path.write_bytes(raw)
    with pytest.raises(DemoBridgeError, match=message):
        load_prompts(path)


def test_a_prompt_file_over_the_size_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "big.json"
    with path.open("wb") as f:  # sparse: the size is checked before anything is read
        f.truncate(limits().max_json_file_bytes + 1)
    with pytest.raises(ResourceLimitError, match="max_json_file_bytes"):
        _timed("big files", lambda: load_prompts(path))
    with override_limits(max_json_file_bytes=1024), pytest.raises(ResourceLimitError):
        load_prompts(_padded(tmp_path / "small.json", 2048))


def test_a_16_mb_prompt_file_is_decided_quickly(tmp_path: Path) -> None:
    path = _padded(tmp_path / "p.json", 16 * 1024**2)
    assert check_prompt_file(path, "big files") == "accepted"
    for values in (7_000_000, 8 * 1024**2):  # under and over max_json_values
        path.write_text('{"objects": {"mug": {"box": [' + "1," * (values - 1) + "1]}}}")
        assert check_prompt_file(path, "big files").startswith("load:")


def _padded(path: Path, size: int) -> Path:
    text = json.dumps(SEEDS["box and click"])
    path.write_text(text + " " * (size - len(text)))
    return path


@pytest.mark.parametrize("path", sorted(REGRESSIONS.glob("*.json")), ids=lambda p: p.name)
def test_kept_prompt_files(path: Path) -> None:
    assert (check_prompt_file(path, "kept files") == "accepted") == path.name.startswith("ok_")


def test_the_kept_corpus_is_not_empty() -> None:
    assert len(list(REGRESSIONS.glob("*.json"))) >= 10


def test_frame_values_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    for frame in (-1, 1.5, True, "0", None, math.pi):
        path.write_text(json.dumps({"frame": frame, "objects": {"mug": {"click": [1, 2]}}}))
        with pytest.raises(PromptError, match="frame must be an integer >= 0"):
            load_prompts(path)
