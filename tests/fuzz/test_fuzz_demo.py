"""Fuzzed demo files: every mutation of a valid demo either loads (and then passes
``validate_demo``) or ends in a ``DemoBridgeError``; any other exception fails.

The seed is a 60-frame ``noisy_synthetic_demo("mug_on_plate", 0)`` saved with ``save_demo``.
It is mutated at the byte level (flips, cuts, insertions anywhere, biased to the zip and
``.npy`` structures), at the member level (names, zip flags, compression methods, CRCs, sizes,
hand-made ``.npy`` headers with huge or negative shapes and odd dtypes), at the array level
(NaN, inf, huge values, wrong shapes and dtypes, 0 frames, time running backwards) and in the
header JSON (missing, extra and mistyped keys, huge numbers, deep nesting). The track-file
importer gets fuzzed JSON too. Minimal failing inputs found are kept in
``regressions/demo/`` and replayed by ``test_kept_regressions_load_or_raise_the_project_error``.

Budget: ``DEMOBRIDGE_FUZZ_EXAMPLES`` examples per test (default 200, seeded); ``make fuzz``
runs 10,000. A failure's input is written to ``$TMPDIR/demobridge-fuzz-demo-failure.*``.
"""

from __future__ import annotations

import functools
import io
import json
import os
import struct
import tempfile
import warnings
import zipfile
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from yaml_mutations import fuzz_deadline

from demobridge_env.demo import Demo
from demobridge_env.demo_import import load_hamer_foundationpose
from demobridge_env.demo_io import load_demo, save_demo, validate_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from tasks.synthetic.demos import noisy_synthetic_demo

EXAMPLES = int(os.environ.get("DEMOBRIDGE_FUZZ_EXAMPLES", "200"))
REGRESSIONS = Path(__file__).resolve().parent / "regressions" / "demo"
FAILURE = Path(tempfile.gettempdir()) / "demobridge-fuzz-demo-failure"
NUM_FRAMES = 60
FUZZ = settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=fuzz_deadline(),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
OUTCOMES: Counter[tuple[str, str]] = Counter()  # (test, outcome) -> inputs

DTYPES = ("<f8", ">f8", "<f4", "<f2", "<i8", "<i4", "|u1", "<u8", "|b1", "|i1", "<c16", "|O",
          "<U8", "|S4", "<f16", "|V8", "<m8[s]", "<M8[D]")  # fmt: skip
DESCRS = (*DTYPES, "[('a', '<f8')]", "('<f8', (3,))", "'<f8'", "None", "{}", "'<U99999999999'")
MEMBER_FLAGS = (0x1, 0x8, 0x20, 0x40, 0x800, 0xFFFF)
METHODS = (0, 8, 1, 9, 12, 14, 93, 98, 99, 0xFFFF)
BIG_INTS = (2**31, 2**63, 10**12, 10**400, -1, -(10**400))


@functools.cache
def _seed_demo() -> Demo:
    demo = noisy_synthetic_demo("mug_on_plate", 0)[0]
    cut = slice(0, NUM_FRAMES)
    return replace(
        demo,
        t=demo.t[cut],
        hand_keypoints=demo.hand_keypoints[cut],
        wrist_pose=demo.wrist_pose[cut],
        hand_valid=demo.hand_valid[cut],
        object_poses={k: v[cut] for k, v in demo.object_poses.items()},
        object_valid={k: v[cut] for k, v in demo.object_valid.items()},
    )


@functools.cache
def _seed_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "seed.npz"
        save_demo(_seed_demo(), path)
        return path.read_bytes()


def _seed_arrays() -> dict[str, Any]:
    """The seed's arrays (copies), the header parsed from JSON."""
    with np.load(io.BytesIO(_seed_bytes())) as archive:
        arrays: dict[str, Any] = {key: archive[key].copy() for key in archive.files}
    arrays["header"] = json.loads(str(arrays["header"][()]))
    return arrays


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="demobridge-fuzz-") as folder:
        yield Path(folder)
    print("\nfuzzed demo inputs (accepted / project error / other):")
    for test in sorted({test for test, _ in OUTCOMES}):
        counts = [OUTCOMES[test, outcome] for outcome in ("accepted", "project error", "other")]
        print(f"  {test}: {sum(counts)} ({' / '.join(str(n) for n in counts)})")


def _check(path: Path, load: Callable[[Path], Demo | None] | None = None) -> None:
    """The property: the file loads and validates, or the error is a DemoBridgeError."""
    test = os.environ.get("PYTEST_CURRENT_TEST", "?").split("::")[-1].split(" ")[0].split("[")[0]
    try:
        demo = load_demo(path) if load is None else load(path)
    except DemoBridgeError:
        OUTCOMES[test, "project error"] += 1
        return
    except BaseException as exc:
        OUTCOMES[test, "other"] += 1
        FAILURE.with_suffix(path.suffix).write_bytes(path.read_bytes())
        exc.add_note(f"input kept at {FAILURE.with_suffix(path.suffix)}")
        raise
    if demo is not None:
        validate_demo(demo)
        assert np.isfinite(demo.hand_keypoints).all() and np.isfinite(demo.wrist_pose).all()
    OUTCOMES[test, "accepted"] += 1


def _npy(arr: Any) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=True)
    return buf.getvalue()


def _zip(members: list[tuple[str, bytes]], compression: int) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buf, "w", compression) as zf:
        warnings.simplefilter("ignore")  # duplicate names are one of the mutations
        for name, data in members:
            zf.writestr(zipfile.ZipInfo(name), data, compress_type=compression)
    return buf.getvalue()


def _offsets(data: bytes, signature: bytes) -> list[int]:
    found, at = [], data.find(signature)
    while at >= 0:
        found.append(at)
        at = data.find(signature, at + 1)
    return found


def _write(workdir: Path, data: bytes, suffix: str = ".npz") -> Path:
    path = workdir / f"input{suffix}"
    path.write_bytes(data)
    return path


# --- bytes ----------------------------------------------------------------------------------


@st.composite
def _byte_edits(draw: st.DrawFn) -> bytes:
    data = bytearray(_seed_bytes())
    anchors = [
        at
        for signature in (b"PK\x03\x04", b"PK\x01\x02", b"PK\x05\x06", b"\x93NUMPY")
        for at in _offsets(bytes(data), signature)
    ]
    for _ in range(draw(st.integers(1, 4))):
        if not data:
            break
        near = draw(st.sampled_from(anchors)) + draw(st.integers(0, 80))
        at = draw(st.one_of(st.just(near), st.integers(0, len(data) - 1))) % max(len(data), 1)
        op = draw(st.sampled_from(["flip", "cut", "insert", "overwrite", "int"]))
        if op == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del data[at : at + draw(st.one_of(st.integers(1, 8), st.just(len(data))))]
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "overwrite":
            data[at : at + 4] = draw(st.binary(min_size=4, max_size=4))
        else:  # a 16- or 32-bit field set to an extreme
            fmt = draw(st.sampled_from(["<H", "<I"]))
            value = draw(st.sampled_from([0, 1, 0xFFFF, 0xFFFFFFFF, 2**31]))
            field = struct.pack(fmt, value % (1 << (8 * struct.calcsize(fmt))))
            data[at : at + len(field)] = field
    return bytes(data)


@FUZZ
@given(data=_byte_edits())
def test_byte_mutations_load_or_raise_the_project_error(workdir: Path, data: bytes):
    _check(_write(workdir, data))


# --- zip members ------------------------------------------------------------------------------


@st.composite
def _npy_headers(draw: st.DrawFn) -> bytes:
    """A hand-made ``.npy``: any shape, dtype descriptor and amount of data."""
    dims = st.one_of(st.integers(0, 70), st.sampled_from(BIG_INTS))
    shape = tuple(draw(st.lists(dims, max_size=draw(st.sampled_from([1, 3, 40])))))
    descr = draw(st.sampled_from(DESCRS))
    descr = descr if descr[0] in "[('{N" else repr(descr)
    fortran = draw(st.sampled_from(["False", "True", "0", "'x'"]))
    header = f"{{'descr': {descr}, 'fortran_order': {fortran}, 'shape': {shape!r}, }}"
    if draw(st.booleans()):
        header = draw(st.sampled_from(["", "{", "(" * 200, "{'descr': '<f8'}", header[:-3]]))
    version = draw(st.sampled_from([(1, 0), (2, 0), (3, 0), (9, 9)]))
    length = struct.pack("<H" if version == (1, 0) else "<I", len(header) + 1)
    size = draw(st.one_of(st.integers(0, 4096), st.just(8 * NUM_FRAMES)))
    return np.lib.format.magic(*version) + length + header.encode() + b"\n" + bytes(size)


@st.composite
def _member_edits(draw: st.DrawFn) -> bytes:
    arrays = _seed_arrays()
    arrays["header"] = np.array(json.dumps(arrays["header"]))
    members = [(f"{key}.npy", _npy(value)) for key, value in arrays.items()]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(members) - 1))
        name, blob = members[i]
        op = draw(st.sampled_from(["rename", "npy", "edit", "drop", "copy", "raw"]))
        if op == "rename":
            names = ["t", "t.npy", "", ".npy", "x/../../t.npy", "é.npy", "object_pose/.npy"]
            members[i] = (draw(st.one_of(st.sampled_from(names), st.text(max_size=12))), blob)
        elif op == "npy":
            members[i] = (name, draw(_npy_headers()))
        elif op == "edit" and blob:
            edited = bytearray(blob)
            at = draw(st.integers(0, min(len(blob), 200) - 1))
            edited[at] = draw(st.integers(0, 255))
            members[i] = (name, bytes(edited))
        elif op == "drop":
            del members[i]
        elif op == "copy":
            members.append((name, blob))
        else:
            members[i] = (name, draw(st.binary(max_size=64)))
        if not members:
            break
    data = bytearray(
        _zip(members, draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])))
    )
    for at in draw(
        st.lists(st.sampled_from(_offsets(bytes(data), b"PK\x01\x02") or [0]), max_size=2)
    ):
        field, fmt, value = draw(
            st.sampled_from(
                [(8, "<H", f) for f in MEMBER_FLAGS]
                + [(10, "<H", m) for m in METHODS]
                + [(16, "<I", 0), (20, "<I", 0xFFFFFFFF), (24, "<I", 0), (24, "<I", 2**31)]
            )
        )
        if at + field + 4 <= len(data):
            struct.pack_into(fmt, data, at + field, value)
    return bytes(data)


@FUZZ
@given(data=_member_edits())
def test_member_mutations_load_or_raise_the_project_error(workdir: Path, data: bytes):
    _check(_write(workdir, data))


# --- arrays -----------------------------------------------------------------------------------

TRACKS = ("t", "hand_keypoints", "wrist_pose", "hand_valid", "object_pose/mug",
          "object_valid/mug", "object_pose/plate", "object_valid/plate")  # fmt: skip
VALUES = (np.nan, np.inf, -np.inf, 1e300, -1e300, 1e4, 0.0, 2.0, -0.0, 5e-324)


@st.composite
def _array_edits(draw: st.DrawFn) -> dict[str, Any]:
    arrays = _seed_arrays()
    _benign_array_edits(draw, arrays)
    for _ in range(draw(st.integers(0, 4))):
        key = draw(st.sampled_from(TRACKS))
        arr = arrays.get(key)
        op = draw(st.sampled_from(["value", "frames", "all_frames", "dtype", "shape", "time",
                                   "drop", "add", "mask"]))  # fmt: skip
        if arr is None:
            continue
        arr = np.atleast_1d(arr)
        if op == "value" and arr.dtype.kind == "f" and arr.size:
            flat = arr.reshape(-1)
            with np.errstate(over="ignore"):  # 1e300 into a float32 copy
                flat[draw(st.integers(0, flat.size - 1))] = draw(st.sampled_from(VALUES))
        elif op in ("frames", "all_frames"):
            stop = draw(st.sampled_from([0, 1, 2, NUM_FRAMES - 1, NUM_FRAMES + 5]))
            keys = [key] if op == "frames" else [k for k in TRACKS if k in arrays]
            for k in keys:
                track = np.atleast_1d(arrays[k])
                reps = -(-stop // len(track)) if len(track) else 1
                arrays[k] = np.concatenate([track] * max(reps, 1))[:stop]
        elif op == "dtype":
            arrays[key] = _astype(arr, draw(st.sampled_from(DTYPES)))
        elif op == "shape":
            scalar = np.asarray(arr.flat[0]) if arr.size else np.float64(0.0)
            arrays[key] = draw(st.sampled_from([arr[..., :1], arr.reshape(-1), scalar, arr[None]]))
        elif op == "time" and "t" in arrays and np.asarray(arrays["t"]).dtype.kind in "fiu":
            t = np.atleast_1d(arrays["t"])
            with np.errstate(all="ignore"):
                edits = [t[::-1], t * 1e-6, t + 1e300, t * 1e12, np.roll(t, 1), t * 0]
            arrays["t"] = draw(st.sampled_from(edits))
        elif op == "drop":
            del arrays[key]
        elif op == "add":
            name = draw(st.sampled_from(["object_pose/cup", "object_valid/x", "extra", "t2"]))
            arrays[name] = arr
        else:
            arrays[key] = np.zeros_like(arr) if arr.dtype == bool else arr
    return arrays


def _benign_array_edits(draw: st.DrawFn, arrays: dict[str, Any]) -> None:
    """Edits a valid demo survives: other float widths, any value in untracked frames."""
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(TRACKS[1:3] + TRACKS[4:5]))
        mask = arrays["hand_valid" if key in TRACKS[1:3] else "object_valid/mug"]
        if draw(st.booleans()):
            arrays[key] = arrays[key].astype(draw(st.sampled_from(["<f4", ">f8"])))
        elif (~mask).any():
            frame = draw(st.sampled_from(np.flatnonzero(~mask).tolist()))
            arrays[key][frame] = draw(st.sampled_from(VALUES))
    if draw(st.booleans()):
        arrays["t"] = arrays["t"] + draw(st.sampled_from([-5.0, 0.0, 1e3]))


def _astype(arr: Any, dtype: str) -> Any:
    if dtype == "|O":
        return arr.astype(object)
    try:
        with np.errstate(all="ignore"):
            return arr.astype(dtype)
    except (TypeError, ValueError):
        return arr


def _savez(arrays: dict[str, Any]) -> bytes:
    arrays = dict(arrays)
    if isinstance(arrays.get("header"), dict | list | int | float | str | None):
        arrays["header"] = np.array(json.dumps(arrays["header"]))
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=True, **arrays)
    return buf.getvalue()


@FUZZ
@given(arrays=_array_edits())
def test_array_mutations_load_or_raise_the_project_error(workdir: Path, arrays: dict[str, Any]):
    _check(_write(workdir, _savez(arrays)))


# --- the header JSON --------------------------------------------------------------------------

JSON_LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(), st.sampled_from(BIG_INTS),
    st.floats(), st.text(max_size=20),
)  # fmt: skip
JSON_VALUES = st.recursive(
    JSON_LEAVES,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
HEADER_KEYS = ("format_version", "units", "keypoint_order", "keypoint_names", "frame",
               "camera_pose", "source", "fps", "objects")  # fmt: skip


@st.composite
def _header_edits(draw: st.DrawFn) -> dict[str, Any]:
    arrays = _seed_arrays()
    header: Any = arrays["header"]
    if draw(st.booleans()):  # edits a valid header survives
        header["source"] = draw(st.text(max_size=30))
        header["fps"] = draw(st.floats(min_value=0.5, max_value=10_000) | st.integers(1, 10_000))
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["delete", "set", "nested", "add", "replace", "text"]))
        key = draw(st.sampled_from(HEADER_KEYS))
        if not isinstance(header, dict):
            break
        if op == "delete":
            header.pop(key, None)
        elif op == "set":
            header[key] = draw(JSON_VALUES)
        elif op == "nested":  # a value inside camera_pose or a list
            pose = header.get("camera_pose")
            if isinstance(pose, dict):
                field = draw(st.sampled_from(["position", "quat_wxyz", "extra"]))
                pose[field] = draw(st.one_of(JSON_VALUES, st.lists(JSON_LEAVES, max_size=5)))
        elif op == "add":
            header[draw(st.text(max_size=8))] = draw(JSON_VALUES)
        elif op == "replace":
            header = draw(JSON_VALUES)
        else:
            depth = draw(st.sampled_from([10, 64, 65, 1000, 100_000]))
            text = draw(
                st.sampled_from(
                    [
                        "[" * depth + "]" * depth,
                        '{"a":' * depth + "1" + "}" * depth,
                        "[" * depth,
                        "{",
                        "",
                        "1" * 5000,
                        '"\\ud800"',
                        "NaN",
                        "[1e999]",
                        '"' + "a" * depth,
                        '{"a": "\\' + "x" * depth,
                    ]
                )
            )
            arrays["header"] = np.array(text)
            return arrays
    arrays["header"] = header
    return arrays


@FUZZ
@given(arrays=_header_edits())
def test_header_mutations_load_or_raise_the_project_error(workdir: Path, arrays: dict[str, Any]):
    _check(_write(workdir, _savez(arrays)))


# --- the track-file importer --------------------------------------------------------------------


def _good_keypoints() -> list[list[float]]:
    demo = _seed_demo()
    return demo.hand_keypoints[int(np.argmax(demo.hand_valid))].tolist()


KEYPOINTS = st.one_of(st.builds(_good_keypoints), JSON_VALUES)
WRIST = st.one_of(st.none(), st.just([0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]), JSON_VALUES)


TRACK_FRAMES = st.lists(
    st.one_of(
        st.fixed_dictionaries(
            {"frame": st.one_of(st.integers(0, 5), JSON_LEAVES)},
            optional={"keypoints_3d": KEYPOINTS, "wrist_pose": WRIST},
        ),
        JSON_VALUES,
    ),
    max_size=4,
)
FPS = st.one_of(st.floats(0.5, 240.0), st.floats(), st.sampled_from(BIG_INTS))


@FUZZ
@given(frames=TRACK_FRAMES, fps=FPS)
def test_importer_json_mutations_load_or_raise_the_project_error(
    workdir: Path, frames: list[Any], fps: Any
):
    path = _write(workdir, json.dumps(frames).encode(), ".json")
    _check(path, lambda p: load_hamer_foundationpose(p, {}, fps, Pose()))


# --- kept regressions -------------------------------------------------------------------------


KEPT = sorted(p for p in REGRESSIONS.iterdir() if p.suffix in (".npz", ".json"))


@pytest.mark.parametrize("path", KEPT, ids=[p.name for p in KEPT])
def test_kept_regressions_load_or_raise_the_project_error(path: Path):
    _check(path, None if path.suffix == ".npz" else _importer(path))


def _importer(path: Path) -> Callable[[Path], Demo | None]:
    return lambda p: load_hamer_foundationpose(p, {}, 30.0, Pose())
