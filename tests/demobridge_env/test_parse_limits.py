"""Bounded parse cost: the pathological inputs of issue 28, near the file-size limits, are
refused by a named limit (``max_yaml_nodes``, ``max_json_values``, ``max_nesting_depth``,
``max_json_file_bytes``, the zip directory) or decided by the C scanner, never parsed whole.

Their timings are printed by ``python benchmarks/parse_cost.py``, not asserted here.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from demobridge_env.demo_import import load_hamer_foundationpose
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError, InvalidSceneError, ResourceLimitError
from demobridge_env.json_safe import check_json, load_json
from demobridge_env.limits import limits, override_limits
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import load_scene
from demobridge_env.yaml_safe import parse_yaml
from perception.errors import PromptError
from perception.masks import load_prompts

HEADER = "format_version: 1\nname: big\n"
MB = 1024**2


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_4m_element_yaml_list_under_the_size_limit_is_refused_by_max_yaml_nodes(
    tmp_path: Path,
) -> None:
    path = _write(tmp_path, "scene.yaml", HEADER + "objects: [" + "1, " * 4_000_000 + "1]\n")
    assert path.stat().st_size < limits().max_scene_file_bytes
    with pytest.raises(ResourceLimitError, match=r"more than 100,000 YAML nodes.*max_yaml_nodes"):
        load_scene(path)


def test_a_block_list_is_refused_at_the_line_where_the_limit_is_passed(tmp_path: Path) -> None:
    with override_limits(max_yaml_nodes=50):
        with pytest.raises(ResourceLimitError, match=r"scene.yaml:49:\d+: more than 50 YAML"):
            load_scene(_write(tmp_path, "scene.yaml", "objects:\n" + "- 1\n" * 1000))


def test_the_node_limit_counts_every_value_list_and_mapping() -> None:
    text = "a: [1, 2]\nb: {c: 3}\n"  # the root, 2 keys, 2 lists/maps, 3 values, 1 key: 9 nodes
    with override_limits(max_yaml_nodes=9):
        assert parse_yaml(text, "x", DemoBridgeError) == {"a": [1, 2], "b": {"c": 3}}
    with override_limits(max_yaml_nodes=8), pytest.raises(ResourceLimitError, match="8 YAML"):
        parse_yaml(text, "x", DemoBridgeError)


@pytest.mark.parametrize("body", ["#" + "x" * (15 * MB) + "\n" + HEADER, "\n" * (15 * MB) + HEADER])
def test_15_mb_of_comment_or_blank_lines_is_read_through(tmp_path: Path, body: str) -> None:
    assert load_scene(_write(tmp_path, "scene.yaml", body)).name == "big"


def test_a_15_mb_scalar_is_read_then_refused_by_the_scene_checks(tmp_path: Path) -> None:
    with pytest.raises(InvalidSceneError, match="objects: must be a list"):
        load_scene(_write(tmp_path, "scene.yaml", HEADER + "objects: " + "x" * (15 * MB) + "\n"))


def test_yaml_nested_past_libyaml_depth_names_the_limit() -> None:
    with pytest.raises(ResourceLimitError, match="max_nesting_depth"):
        parse_yaml("[" * 5000 + "]" * 5000, "x", DemoBridgeError)


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("a: &x [1, *x]", "x:1:11"),
        ("&m {k: *m}", "x:1:8"),
        ("- &x [1]\n- [*x, &z {a: [*z]}]", "x:2:"),
    ],
)
def test_a_list_or_mapping_that_holds_itself_is_refused_at_the_alias(text: str, where: str) -> None:
    with pytest.raises(
        DemoBridgeError, match=f"{where}.*is inside the list or mapping it refers to"
    ):
        parse_yaml(text, "x", DemoBridgeError)


def test_aliases_to_finished_nodes_still_share_them() -> None:
    data = parse_yaml("a: &x [1, 2]\nb: *x\nc: [*x, {d: *x}]\n", "x", DemoBridgeError)
    assert data == {"a": [1, 2], "b": [1, 2], "c": [[1, 2], {"d": [1, 2]}]}


def test_json_value_count_depth_and_strings_are_checked_before_parsing() -> None:
    with pytest.raises(ResourceLimitError, match=r"JSON values .* 8,000,00\d.*max_json_values"):
        check_json("[" + "1," * 8_000_000 + "1]", "x")
    with pytest.raises(ResourceLimitError, match=r"nesting depth is 4,000,000.*max_nesting"):
        check_json("[" * 4_000_000 + "]" * 4_000_000, "x")
    with override_limits(max_json_values=4):  # the list, the string, the object and 1
        assert load_json('["[[,,", {"a": 1}]', "x") == ["[[,,", {"a": 1}]  # strings: no structure
        with pytest.raises(ResourceLimitError, match="is 5, over the limit of 4"):
            load_json('{"a": 1, "b": 2, "c": 3, "d": 4}', "x")


def test_a_prompt_file_naming_an_object_twice_is_refused(tmp_path: Path) -> None:
    twice = (
        '{"frame": 0, "objects": {"mug": {"box": [1, 2, 30, 40]}, "mug": {"box": [5, 6, 7, 8]}}}'
    )
    path = _write(tmp_path, "prompts.json", twice)
    with pytest.raises(PromptError, match="key 'mug' appears twice in one object"):
        load_prompts(path)  # json.loads alone keeps the second box, silently
    assert load_json('{"a": {"b": 1}, "c": [{"b": 2}]}', "x") == {"a": {"b": 1}, "c": [{"b": 2}]}


def test_json_refuses_nan_and_overflowing_numbers() -> None:
    for text in ("[NaN]", "[1e999]", '{"a": -Infinity}'):
        with pytest.raises(ValueError):
            load_json(text, "x")


def test_a_track_file_with_millions_of_values_or_keys_is_refused(tmp_path: Path) -> None:
    for text in ("[" + "1," * 8_000_000 + "1]", "[" + "[]," * 5_000_000 + "1]"):
        with pytest.raises(ResourceLimitError, match="max_json_values"):
            load_hamer_foundationpose(_write(tmp_path, "hand.json", text), {}, 30.0, Pose())
    keys = "{" + ",".join(f'"k{i}":1' for i in range(10)) + "}"
    with override_limits(max_json_values=5), pytest.raises(ResourceLimitError):
        load_hamer_foundationpose(_write(tmp_path, "hand.json", keys), {}, 30.0, Pose())


def test_a_track_file_over_max_json_file_bytes_is_refused_unread(tmp_path: Path) -> None:
    frames = json.dumps([{"frame": i, "keypoints_3d": None} for i in range(100)])
    hand = _write(tmp_path, "hand.json", frames)
    with override_limits(max_json_file_bytes=1000):
        with pytest.raises(ResourceLimitError, match=r"JSON track file.*max_json_file_bytes"):
            load_hamer_foundationpose(hand, {}, 30.0, Pose())


def test_prompt_files_are_read_within_the_json_limits(tmp_path: Path) -> None:
    path = tmp_path / "prompts.json"
    for text, error, match in (
        ("[" * 5000 + "]" * 5000, ResourceLimitError, "max_nesting_depth"),
        ("[" + "1," * 8_000_000 + "1]", ResourceLimitError, "max_json_values"),
        ('{"objects": {"a": {"click": [NaN, 1]}}}', PromptError, "NaN"),
        ("\xff", PromptError, "not a readable JSON prompt file"),
    ):
        path.write_text(text, encoding="latin-1")
        with pytest.raises(error, match=match):
            load_prompts(path)
    objects = {f"o{i}": {"click": [1, 1]} for i in range(limits().max_objects + 1)}
    path.write_text(json.dumps({"frame": 0, "objects": objects}))
    with pytest.raises(ResourceLimitError, match=r"objects prompted.*max_objects"):
        load_prompts(path)
    with override_limits(max_json_file_bytes=10), pytest.raises(ResourceLimitError):
        load_prompts(path)


def test_an_npz_with_20000_members_is_refused_from_its_directory_size(tmp_path: Path) -> None:
    buf = io.BytesIO()
    np.save(buf, np.zeros(1))
    path = tmp_path / "many.npz"
    with zipfile.ZipFile(path, "w") as zf:
        for i in range(20_000):
            zf.writestr(f"a{i}.npy", buf.getvalue())
    with pytest.raises(ResourceLimitError, match=r"zip directory of .* bytes.*max_objects"):
        load_demo(path)


def test_a_compressed_array_of_the_wrong_shape_or_name_is_refused_before_it_is_inflated(
    tmp_path: Path,
) -> None:
    path = tmp_path / "bomb.npz"
    rows, cols = 100_000, 630  # 504 MB of zeros in a 0.5 MB file, under every size limit
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}"
    header += " " * (63 - (len(header) + 12) % 64) + "\n"
    npy = b"\x93NUMPY\x02\x00" + len(header).to_bytes(4, "little") + header.encode()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for key in ("hand_keypoints", "extra"):
            with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                f.write(npy)
                whole, rest = divmod(rows * cols * 8, MB)
                for _ in range(whole):
                    f.write(bytes(MB))
                f.write(bytes(rest))
    with pytest.raises(DemoBridgeError) as caught:
        load_demo(path)
    text = str(caught.value)
    assert (
        "hand_keypoints: expected shape (T, 21, 3) of real numbers, the file declares shape "
        f"({rows}, {cols}) of dtype float64 (not read)"
    ) in text
    assert "extra: unknown array; valid arrays: header, t, " in text and "(not read)" in text


def test_a_track_listing_more_entries_than_max_frames_is_refused_before_they_are_checked(
    tmp_path: Path,
) -> None:
    hand = _write(tmp_path, "hand.json", "[" + "1," * 4_000_000 + "1]")
    with pytest.raises(ResourceLimitError, match=r"listed frames is 4,000,001.*max_frames"):
        load_hamer_foundationpose(hand, {}, 30.0, Pose())
