"""Hostile demo files end in a DemoBridgeError naming the file and the array: one test per
failure found in the hardening review (issue 13), plus the resource bounds."""

from __future__ import annotations

import io
import json
import os
import struct
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demobridge_env.demo import Demo
from demobridge_env.demo_import import load_hamer_foundationpose
from demobridge_env.demo_io import demo_header, load_demo, save_demo, validate_demo
from demobridge_env.errors import InvalidDemoError, ResourceLimitError
from demobridge_env.limits import limits, override_limits
from demobridge_env.pose import Pose

NUM_FRAMES = 16


def _demo(num_frames: int = NUM_FRAMES) -> Demo:
    rng = np.random.default_rng(0)
    pose = np.tile([0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0], (num_frames, 1))
    ones = np.ones(num_frames, dtype=bool)
    return Demo(
        t=np.arange(num_frames) / 30.0,
        hand_keypoints=rng.uniform(-0.5, 0.5, size=(num_frames, 21, 3)),
        wrist_pose=pose,
        object_poses={"mug": pose.copy()},
        hand_valid=ones,
        object_valid={"mug": ones.copy()},
        source="synthetic:hardening",
        fps=30.0,
    )


def _arrays() -> dict[str, Any]:
    """A valid demo's arrays, the header as a dict."""
    demo = _demo()
    arrays: dict[str, Any] = {
        "header": demo_header(demo),
        "t": demo.t,
        "hand_keypoints": demo.hand_keypoints,
        "wrist_pose": demo.wrist_pose,
        "hand_valid": demo.hand_valid,
        "object_pose/mug": demo.object_poses["mug"],
        "object_valid/mug": demo.object_valid["mug"],
    }
    return arrays


def _npy(arr: Any) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=True)
    return buf.getvalue()


def _npy_header(descr: str, shape: tuple[int, ...]) -> bytes:
    buf = io.BytesIO()
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()


def _members(arrays: dict[str, Any]) -> dict[str, bytes]:
    members = {}
    for key, value in arrays.items():
        if key == "header" and isinstance(value, dict):
            value = np.array(json.dumps(value))
        members[f"{key}.npy"] = value if isinstance(value, bytes) else _npy(value)
    return members


def _write(path: Path, members: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _patch_directory(data: bytes, name: str, offset: int, fmt: str, value: int) -> bytes:
    """Overwrite one field of ``name``'s central directory entry."""
    at = data.index(b"PK\x01\x02")
    while data[at + 46 : at + 46 + len(name)] != name.encode():
        at = data.index(b"PK\x01\x02", at + 4)
    out = bytearray(data)
    struct.pack_into(fmt, out, at + offset, value)
    return bytes(out)


def _demo_file(tmp_path: Path, name: str = "demo.npz", **changes: Any) -> Path:
    arrays = _arrays()
    arrays.update(changes)
    return _write(tmp_path / name, _members(arrays))


def _problems(path: Path) -> str:
    with pytest.raises(InvalidDemoError) as info:
        load_demo(path)
    assert all(line.startswith(f"{path}: ") for line in info.value.problems)
    return "\n".join(info.value.problems)


def test_the_test_demo_file_loads_and_validates(tmp_path: Path):
    validate_demo(load_demo(_demo_file(tmp_path)))


# --- the failures found -------------------------------------------------------------------


def test_a_demo_of_zero_frames_is_an_invalid_demo(tmp_path: Path):
    arrays = {k: (v if k == "header" else v[:0]) for k, v in _arrays().items()}
    text = _problems(_write(tmp_path / "empty.npz", _members(arrays)))
    assert "t: a demo needs at least 2 frames, got 0" in text
    assert "hand_valid: no valid frame" in text


def test_a_zip_member_without_the_npy_suffix_is_named(tmp_path: Path):
    members = _members(_arrays())
    del members["t.npy"]
    members["t"] = b"raw bytes, not an array"  # numpy would hand these back as bytes
    text = _problems(_write(tmp_path / "raw.npz", members))
    assert "t: not an .npy array" in text


def test_an_encrypted_zip_member_is_refused(tmp_path: Path):
    path = _demo_file(tmp_path)
    path.write_bytes(_patch_directory(path.read_bytes(), "t.npy", 8, "<H", 0x1))
    assert "t: the zip member is encrypted" in _problems(path)


def test_an_unknown_compression_method_is_refused(tmp_path: Path):
    path = _demo_file(tmp_path)
    path.write_bytes(_patch_directory(path.read_bytes(), "wrist_pose.npy", 10, "<H", 99))
    assert "wrist_pose: zip compression method 99 is not supported" in _problems(path)


def test_an_npy_header_claiming_a_huge_shape_is_refused_before_allocation(tmp_path: Path):
    members = _members(_arrays())
    members["hand_keypoints.npy"] = _npy_header("<f8", (10**12, 21, 3))  # 458 TiB, no data
    path = _write(tmp_path / "huge.npz", members)
    with pytest.raises(
        ResourceLimitError, match="hand_keypoints: the frame count is 1,000,000,000,000"
    ):
        load_demo(path)


def test_a_header_nested_100000_deep_is_refused(tmp_path: Path):
    path = _demo_file(tmp_path, header=np.array("[" * 100_000 + "]" * 100_000))
    with pytest.raises(
        ResourceLimitError, match=r"header: the JSON nesting depth is 100,000.*max_nesting_depth"
    ):
        load_demo(path)


def test_an_fps_of_ten_to_the_400_is_an_invalid_demo(tmp_path: Path):
    header = json.dumps(_arrays()["header"]).replace('"fps": 30.0', '"fps": 1' + "0" * 400)
    text = _problems(_demo_file(tmp_path, header=np.array(header)))
    (line,) = [line for line in text.splitlines() if "header.fps" in line]
    assert "must be at most 10000 frames per second" in line
    assert len(line) < len(str(tmp_path)) + 200  # the 401 digits are shortened


def test_a_camera_position_of_ten_to_the_400_is_an_invalid_demo(tmp_path: Path):
    header = _arrays()["header"]
    header["camera_pose"]["position"] = [10**400, 0, 0]
    text = _problems(_demo_file(tmp_path, header=header))
    assert "header.camera_pose.position: every value must be within +-10000" in text


def test_a_path_over_255_characters_is_an_invalid_demo(tmp_path: Path):
    path = tmp_path / ("d" * 300 + ".npz")
    with pytest.raises(InvalidDemoError, match="cannot read the file"):
        load_demo(path)


def test_unsigned_times_that_wrap_around_are_not_increasing(tmp_path: Path):
    t = (np.arange(NUM_FRAMES) + 250).astype(np.uint8)  # 250 ... 255, 0, 1, ...: np.diff wraps
    text = _problems(_demo_file(tmp_path, t=t))
    assert "t: must be strictly increasing; it is not at 1 frame(s), first 6" in text


def test_a_demo_over_max_frames_is_refused_before_its_arrays_are_read(tmp_path: Path):
    with override_limits(max_frames=NUM_FRAMES - 1):
        with pytest.raises(ResourceLimitError, match="over the limit of 15"):
            load_demo(_demo_file(tmp_path))
        with pytest.raises(InvalidDemoError, match="16 frames, over the limit of 15"):
            validate_demo(_demo())  # in memory, e.g. before retargeting
    members = _members(_arrays())
    members["t.npy"] = _npy_header("<f8", (1_000_000,))  # a header without its 8 MB of data
    path = _write(tmp_path / "long.npz", members)
    with pytest.raises(ResourceLimitError, match=r"t: the frame count is 1,000,000.*max_frames"):
        load_demo(path)


# --- the bounds ---------------------------------------------------------------------------


def test_a_device_is_refused_without_reading_it(tmp_path: Path):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(InvalidDemoError, match="is not a regular file"):
        load_demo("/dev/zero")


def test_a_pipe_is_refused_without_blocking(tmp_path: Path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no named pipes")
    os.mkfifo(tmp_path / "pipe.npz")
    with pytest.raises(InvalidDemoError, match="is not a regular file"):
        load_demo(tmp_path / "pipe.npz")


def test_a_file_over_max_demo_file_bytes_is_refused(tmp_path: Path):
    path = _demo_file(tmp_path)
    with override_limits(max_demo_file_bytes=1000):
        with pytest.raises(ResourceLimitError, match="max_demo_file_bytes"):
            load_demo(path)


def test_declared_array_bytes_over_the_limit_are_refused(tmp_path: Path):
    path = _demo_file(tmp_path)
    with override_limits(max_demo_array_bytes=4096):
        with pytest.raises(ResourceLimitError, match="max_demo_array_bytes"):
            load_demo(path)


def test_a_member_that_inflates_past_its_declared_size_is_refused(tmp_path: Path):
    """A decompression bomb: a tiny header in front of 64 MiB of zeros, compressed."""
    members = _members(_arrays())
    members["t.npy"] = _npy(np.arange(NUM_FRAMES) / 30.0) + bytes(64 * 1024**2)
    path = _write(tmp_path / "bomb.npz", members, zipfile.ZIP_DEFLATED)
    assert path.stat().st_size < 1024**2
    assert "t: the zip member holds 67,109," in _problems(path)


@pytest.mark.parametrize(
    ("arr", "expected"),
    [
        (np.array([object()] * NUM_FRAMES, dtype=object), "dtype object is not a plain"),
        (np.zeros(NUM_FRAMES, dtype=[("a", "<f8")]), "dtype [('a', '<f8')] is not a plain"),
        (np.zeros(NUM_FRAMES, dtype=np.complex128), "dtype complex128 is not a plain"),
        (np.array(["x"] * NUM_FRAMES), "dtype <U1 is not a plain"),
    ],
    ids=["object", "structured", "complex", "strings"],
)
def test_arrays_that_are_not_plain_numbers_are_refused(tmp_path: Path, arr: Any, expected: str):
    text = _problems(_demo_file(tmp_path, t=arr))
    assert f"t: cannot read the array: {expected}" in text


def test_a_truncated_member_names_the_array(tmp_path: Path):
    members = _members(_arrays())
    members["wrist_pose.npy"] = members["wrist_pose.npy"][:-100]
    assert "wrist_pose: the zip member holds" in _problems(_write(tmp_path / "cut.npz", members))


def test_header_json_with_nan_or_an_out_of_range_float_is_refused(tmp_path: Path):
    for i, literal in enumerate(["NaN", "1e400", "-Infinity"]):
        header = json.dumps(_arrays()["header"]).replace('"fps": 30.0', f'"fps": {literal}')
        text = _problems(_demo_file(tmp_path, f"nan{i}.npz", header=np.array(header)))
        assert "header: not valid JSON" in text


@pytest.mark.parametrize(
    "text", ['"' + "a" * 100_000, '{"a": "' + "\\a" * 50_000, '"' * 100_001, "[" * 64 + "]" * 64]
)
def test_header_json_is_scanned_in_linear_time(tmp_path: Path, text: str):
    path = _demo_file(tmp_path, header=np.array(text))
    start = time.perf_counter()
    with pytest.raises(InvalidDemoError, match="header: "):
        load_demo(path)
    assert time.perf_counter() - start < 1.0  # a backtracking string scan took minutes


def test_problems_are_capped_and_values_shortened(tmp_path: Path):
    header = _arrays()["header"]
    header["objects"] = ["bad name " + "x" * 1000] * limits().max_objects
    with pytest.raises(InvalidDemoError) as info:
        load_demo(_demo_file(tmp_path, header=header))
    problems = info.value.problems
    assert len(problems) == limits().max_problems_listed + 1
    assert problems[-1].endswith("more problem(s) (max_problems_listed)")
    assert max(len(p) for p in problems) < len(str(tmp_path)) + 250


def test_more_objects_than_max_objects_are_refused(tmp_path: Path):
    header = _arrays()["header"]
    header["objects"] = [f"o{i}" for i in range(100_000)]  # a duplicate check was quadratic
    with pytest.raises(
        ResourceLimitError, match=r"header.objects: the object count is 100,000.*max_objects"
    ):
        load_demo(_demo_file(tmp_path, header=header))


def test_frames_far_from_the_origin_and_too_close_in_time_are_invalid(tmp_path: Path):
    keypoints = _arrays()["hand_keypoints"].copy()
    keypoints[3, 0, 0] = 1e300
    t = np.arange(NUM_FRAMES) * 1e-6
    text = _problems(_demo_file(tmp_path, hand_keypoints=keypoints, t=t))
    assert "hand_keypoints: positions beyond 10000 m in 1 valid frame(s), first 3" in text
    assert "t: frames must be at least 0.0001 s apart" in text


def test_integer_times_are_read_as_seconds(tmp_path: Path):
    demo = load_demo(_demo_file(tmp_path, t=np.arange(NUM_FRAMES, dtype=np.int64)))
    assert demo.t.dtype == np.float64 and demo.t[-1] == NUM_FRAMES - 1
    validate_demo(demo)


def test_bool_bytes_other_than_one_read_as_true(tmp_path: Path):
    data = bytearray(_npy(np.ones(NUM_FRAMES, dtype=bool)))
    data[-1] = 2  # numpy's own reader would keep the raw byte
    members = _members(_arrays())
    members["hand_valid.npy"] = bytes(data)
    demo = load_demo(_write(tmp_path / "bool.npz", members))
    np.testing.assert_array_equal(demo.hand_valid.view(np.uint8), 1)


def test_a_long_demo_loads_in_well_under_a_second(tmp_path: Path):
    demo = _demo(10_000)
    save_demo(demo, tmp_path / "long.npz")
    start = time.perf_counter()
    loaded = load_demo(tmp_path / "long.npz")
    assert time.perf_counter() - start < 0.5
    np.testing.assert_array_equal(loaded.hand_keypoints, demo.hand_keypoints)


def test_a_long_target_name_saves(tmp_path: Path):
    path = tmp_path / ("d" * 240 + ".npz")  # the temp file beside it must not be longer
    save_demo(_demo(), path)
    validate_demo(load_demo(path))


# --- the importer's track files -------------------------------------------------------------


def _hand_json(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "hand.json"
    path.write_text(text)
    return path


def test_importer_refuses_deep_json_and_huge_frame_indices(tmp_path: Path):
    with pytest.raises(ResourceLimitError, match="max_nesting_depth"):
        load_hamer_foundationpose(_hand_json(tmp_path, "[" * 100_000), {}, 30.0, Pose())
    hand = _hand_json(tmp_path, json.dumps([{"frame": 10**12, "keypoints_3d": None}]))
    with pytest.raises(ResourceLimitError, match="max_frames"):
        load_hamer_foundationpose(hand, {}, 30.0, Pose())


def test_importer_reports_huge_numbers_and_a_huge_fps(tmp_path: Path):
    keypoints = [[10**400, 0, 0]] * 21
    hand = _hand_json(tmp_path, json.dumps([{"frame": 0, "keypoints_3d": keypoints}]))
    with pytest.raises(InvalidDemoError) as info:
        load_hamer_foundationpose(hand, {}, 10**400, Pose())
    text = "\n".join(info.value.problems)
    assert "fps: must be a number in (0, 10000]" in text
    assert "keypoints_3d: values beyond 10000" in text
    assert max(len(p) for p in info.value.problems) < len(str(tmp_path)) + 250


def test_importer_reads_object_npz_through_the_bounded_reader(tmp_path: Path):
    hand = _hand_json(tmp_path, json.dumps([{"frame": 0, "keypoints_3d": None}]))
    track = _write(tmp_path / "mug.npz", {"poses.npy": _npy_header("<f8", (10**9, 4, 4))})
    with pytest.raises(ResourceLimitError, match="poses: the frame count is 1,000,000,000"):
        load_hamer_foundationpose(hand, {"mug": track}, 30.0, Pose())
    raw = _write(tmp_path / "raw.npz", {"poses": b"raw"})
    with pytest.raises(InvalidDemoError, match=r"poses: not an \.npy array"):
        load_hamer_foundationpose(hand, {"mug": raw}, 30.0, Pose())
