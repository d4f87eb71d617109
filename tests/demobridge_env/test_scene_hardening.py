"""Hostile scene specs: every bad input ends in a DemoBridgeError that names it, quickly and
within the documented limits; no other exception, no hang, no unbounded message."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
import trimesh
import yaml

from demobridge_env.errors import (
    DemoBridgeError,
    InvalidSceneError,
    MeshLoadError,
    ResourceLimitError,
)
from demobridge_env.limits import limits, override_limits
from demobridge_env.pose import Pose
from demobridge_env.scene.compiler import compile_scene
from demobridge_env.scene.loader import load_scene, save_scene
from demobridge_env.scene.meshes import load_mesh
from demobridge_env.scene.spec import CameraSpec, SceneSpec

HEADER = "format_version: 1\nname: hostile\n"
BALL = "{type: sphere, size: [0.03]}"


def _write(folder: Path, text: str, name: str = "scene.yaml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _object(shape: str = BALL, position: str = "[0.5, 0, 0.05]", extra: str = "") -> str:
    return (
        f"objects:\n  - {{name: ball, shape: {shape}, pose: {{position: {position}}}, "
        f"mass_kg: 0.1{extra}}}\n"
    )


def _mesh_scene(folder: Path, mesh: str, scale: str = "1.0") -> Path:
    return _write(folder, HEADER + _object(f"{{type: mesh, mesh: {mesh}, scale: {scale}}}"))


def _problems(path: Path) -> str:
    with pytest.raises(InvalidSceneError) as info:
        load_scene(path)
    return "\n".join(info.value.problems)


def test_unhashable_yaml_key_is_a_scene_error(tmp_path: Path) -> None:
    problems = _problems(_write(tmp_path, HEADER + "? [a]\n: 1\n"))
    assert "unhashable key" in problems


@pytest.mark.parametrize("where", ["mass", "position"])
def test_integer_literal_of_hundreds_of_digits_is_a_scene_error(tmp_path: Path, where: str) -> None:
    huge = "9" * 400
    text = _object(extra=f", friction: {huge}") if where == "mass" else _object(
        position=f"[{huge}, 0, 0.05]")  # fmt: skip
    problems = _problems(_write(tmp_path, HEADER + text))
    key = "objects[0].friction" if where == "mass" else "objects[0].pose.position"
    assert f"{key}: " in problems and "within ±10000" in problems
    assert len(problems) < 500  # the value is shown shortened


@pytest.mark.parametrize(("width", "height"), [(2**31, 224), (30000, 30000)])
def test_camera_resolution_over_the_pixel_limit_is_refused(
    tmp_path: Path, width: int, height: int
) -> None:
    text = (
        HEADER + f"cameras:\n  - {{name: cam, pose: {{position: [1, 0, 1], lookat: [0, 0, 0]}}, "
        f"width: {width}, height: {height}}}\n"
    )
    with pytest.raises(ResourceLimitError, match=r"cameras\[0\].*max_camera_pixels"):
        load_scene(_write(tmp_path, text))


def test_camera_built_in_code_over_the_pixel_limit_is_refused_before_building_the_env() -> None:
    from demobridge_env.env import DemoBridgeEnv
    from demobridge_env.task import SceneOnlyTask

    cam = CameraSpec(name="cam", T_world_camera=Pose(), width=30000, height=30000)
    spec = SceneSpec(name="big_camera", cameras=(cam,))
    with pytest.raises(ResourceLimitError, match="max_camera_pixels"):
        DemoBridgeEnv(SceneOnlyTask(spec), obs_type="pixels_agent_pos")


def test_offscreen_buffer_of_a_wide_and_a_tall_camera_is_refused(tmp_path: Path) -> None:
    side = limits().max_camera_pixels // 480
    text = (
        HEADER + "cameras:\n"
        f"  - {{name: wide, pose: {{position: [1, 0, 1]}}, width: {side}, height: 1}}\n"
        f"  - {{name: tall, pose: {{position: [1, 0, 1]}}, width: 1, height: {side}}}\n"
    )
    with pytest.raises(ResourceLimitError, match="offscreen buffer"):
        load_scene(_write(tmp_path, text))


def test_far_lookat_and_huge_positions_are_scene_errors(tmp_path: Path) -> None:
    text = (
        HEADER
        + _object(position="[1.0e+300, 0, 0.05]")
        + "cameras:\n  - {name: cam, pose: {position: [1, 0, 1], lookat: [1.0e+200, 0, 0]}}\n"
    )
    problems = _problems(_write(tmp_path, text))
    assert "objects[0].pose.position: every value must be within ±10000" in problems
    assert "cameras[0].pose.lookat: every value must be within ±10000" in problems


def test_tiny_sphere_and_tiny_mesh_scale_are_scene_errors(tmp_path: Path) -> None:
    trimesh.creation.box(extents=(0.04, 0.04, 0.04)).export(tmp_path / "block.obj")
    sphere = _problems(_write(tmp_path, HEADER + _object("{type: sphere, size: [1.0e-300]}")))
    assert "objects[0].shape.size: every value must be at least 1e-06" in sphere
    mesh = _problems(_mesh_scene(tmp_path, "block.obj", scale="1.0e-12"))
    assert "objects[0].shape.scale: every value must be at least 1e-06" in mesh


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "encloses no volume"),
        ("v 0.1 0.1 0.1\nv 0.1 0.1 0.1\nv 0.1 0.1 0.1\nf 1 2 3\n", "flat.obj"),
    ],
    ids=["one_triangle", "three_identical_vertices"],
)
def test_degenerate_collision_mesh_is_a_mesh_error(tmp_path: Path, obj: str, message: str) -> None:
    (tmp_path / "flat.obj").write_text(obj)
    with pytest.raises(DemoBridgeError, match=message) as info:
        compile_scene(load_scene(_mesh_scene(tmp_path, "flat.obj", scale="0.05")))
    assert isinstance(info.value, MeshLoadError | InvalidSceneError)


@pytest.mark.parametrize("kind", ["symlink_loop", "long_name", "nul_byte"])
def test_unusable_mesh_path_is_a_scene_error(tmp_path: Path, kind: str) -> None:
    if kind == "symlink_loop":
        os.symlink(tmp_path / "b.obj", tmp_path / "a.obj")
        os.symlink(tmp_path / "a.obj", tmp_path / "b.obj")
        mesh = "a.obj"
    else:
        mesh = "x" * 300 + ".obj" if kind == "long_name" else '"a\\0b.obj"'
    problems = _problems(_mesh_scene(tmp_path, mesh))
    assert "objects[0].shape.mesh: " in problems


def test_mesh_loader_refuses_unusable_paths(tmp_path: Path) -> None:
    os.symlink(tmp_path / "b.obj", tmp_path / "a.obj")
    os.symlink(tmp_path / "a.obj", tmp_path / "b.obj")
    for path in (tmp_path / "a.obj", tmp_path / ("x" * 300 + ".obj"), f"{tmp_path}/a\0.obj"):
        with pytest.raises(MeshLoadError):
            load_mesh(path)


def test_yaml_nested_a_thousand_deep_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, HEADER + "table: " + "[" * 1000 + "]" * 1000 + "\n")
    with pytest.raises(ResourceLimitError, match="max_nesting_depth"):
        load_scene(path)


def test_dev_zero_is_refused_fast() -> None:
    start = time.monotonic()
    with pytest.raises(DemoBridgeError, match="/dev/zero"):
        load_scene("/dev/zero")
    assert time.monotonic() - start < 2.0


def test_scene_file_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, HEADER + "#" * 200 + "\n")
    with override_limits(max_scene_file_bytes=100), pytest.raises(
        ResourceLimitError, match="max_scene_file_bytes"
    ):  # fmt: skip
        load_scene(path)


def test_billion_laughs_is_refused_fast_with_a_short_message(tmp_path: Path) -> None:
    lines = ['a0: &a0 ["lol"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
    path = _write(tmp_path, HEADER + "\n".join(lines) + "\n")
    assert path.stat().st_size < 1024
    start = time.monotonic()
    with pytest.raises(ResourceLimitError, match="max_yaml_aliases") as info:
        load_scene(path)
    assert time.monotonic() - start < 2.0
    assert len(str(info.value)) < 500


def test_alias_of_a_large_value_is_shown_shortened(tmp_path: Path) -> None:
    lines = ["format_version: 1", 'a0: &a0 ["lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}]" for i in range(1, 6)]
    path = _write(tmp_path, "\n".join([*lines, "name: *a5"]) + "\n")  # 972 strings
    with pytest.raises(InvalidSceneError) as info:
        load_scene(path)
    (problem,) = [p for p in info.value.problems if ": name: must be a name" in p]
    assert len(problem) < len(str(path)) + 200


def test_long_string_value_is_shown_shortened(tmp_path: Path) -> None:
    problems = _problems(_write(tmp_path, "format_version: 1\nname: '" + "é" * 100_000 + "'\n"))
    assert len(problems) < 300


def test_problems_listed_are_capped_with_a_count_of_the_rest(tmp_path: Path) -> None:
    keys = ", ".join(f"k{i}: 1" for i in range(200))
    path = _write(tmp_path, HEADER + f"table: {{{keys}}}\n")
    with override_limits(max_problems_listed=10), pytest.raises(InvalidSceneError) as info:
        load_scene(path)
    assert len(info.value.problems) == 11
    assert info.value.problems[-1] == "... and 190 more problem(s) (max_problems_listed)"
    assert str(info.value).startswith(f"invalid scene spec {path}: 200 problem(s)\n")


def test_format_version_must_be_the_integer_one(tmp_path: Path) -> None:
    for version in ("1.0", "true"):
        problems = _problems(_write(tmp_path, f"format_version: {version}\nname: x\n"))
        assert "format_version: unsupported version" in problems


@pytest.mark.parametrize("value", ["2001-02-30", "!!int abc", "!!float x", "!!bool maybe"])
def test_value_yaml_cannot_construct_is_a_scene_error(tmp_path: Path, value: str) -> None:
    problems = _problems(_write(tmp_path, HEADER + f"table: {{height_m: {value}}}\n"))
    assert "scene.yaml:3:" in problems and "cannot read this" in problems


def test_object_and_part_counts_over_the_limits_are_refused(tmp_path: Path) -> None:
    objects = "".join(
        f"  - {{name: b{i}, shape: {BALL}, pose: {{position: [0.5, 0, 0.05]}}, mass_kg: 0.1}}\n"
        for i in range(3)
    )
    with override_limits(max_objects=2), pytest.raises(ResourceLimitError, match="max_objects"):
        load_scene(_write(tmp_path, HEADER + "objects:\n" + objects))
    parts = ", ".join([BALL] * 3)
    text = HEADER + _object().replace(f"shape: {BALL}", f"parts: [{parts}]")
    with override_limits(max_parts=2), pytest.raises(ResourceLimitError, match="max_parts"):
        load_scene(_write(tmp_path, text))


def test_mesh_over_the_vertex_or_size_limit_is_refused(tmp_path: Path) -> None:
    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "ball.obj")
    with override_limits(max_mesh_vertices=100), pytest.raises(
        ResourceLimitError, match="max_mesh_vertices"
    ):  # fmt: skip
        load_mesh(tmp_path / "ball.obj", scale=0.77)  # a scale not cached by another test
    with override_limits(max_mesh_file_bytes=100), pytest.raises(
        ResourceLimitError, match="max_mesh_file_bytes"
    ):  # fmt: skip
        load_mesh(tmp_path / "ball.obj")


def test_mesh_outside_the_scene_folder_is_refused_only_when_asked(tmp_path: Path) -> None:
    scene_dir = tmp_path / "scene"
    scene_dir.mkdir()
    trimesh.creation.box(extents=(0.04, 0.04, 0.04)).export(tmp_path / "outside.obj")
    os.symlink(tmp_path / "outside.obj", scene_dir / "link.obj")
    for mesh in ("../outside.obj", str(tmp_path / "outside.obj"), "link.obj"):
        path = _mesh_scene(scene_dir, mesh)
        assert load_scene(path).objects[0].parts[0].mesh == (tmp_path / "outside.obj").resolve()
        with pytest.raises(InvalidSceneError, match="outside the scene's folder"):
            load_scene(path, allow_outside_paths=False)
    trimesh.creation.box(extents=(0.04, 0.04, 0.04)).export(scene_dir / "inside.obj")
    assert load_scene(_mesh_scene(scene_dir, "inside.obj"), allow_outside_paths=False)


def test_failed_save_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "scene.yaml"
    save_scene(SceneSpec(name="old"), path)
    before = path.read_text()

    def fail(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        save_scene(SceneSpec(name="new"), path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["scene.yaml"]
    assert yaml.safe_load(before)["name"] == "old"
