"""Scene YAML files: loading, validation (every problem at once), saving and round trips."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
import yaml

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.checks import lowest_point_z
from demobridge_env.scene.loader import (
    load_scene,
    save_scene,
    scene_from_dict,
    scene_to_dict,
    validate_scene,
)
from demobridge_env.scene.spec import ObjectSpec, PartSpec, SceneSpec

VALID_SCENE = """\
format_version: 1
name: mug_on_plate
table: {size_xy_m: [1.2, 0.8], height_m: 0.1, center_xy_m: [0.45, 0.0], thickness_m: 0.05}
robot:
  base: {position: [0, 0, 0.1], quat_wxyz: [1, 0, 0, 0]}
  q_init: [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7]
objects:
  - name: mug
    shape: {type: cylinder, size: [0.04, 0.05]}
    pose: {position: [0.5, -0.1, 0.15], quat_wxyz: [0.7071068, 0, 0, 0.7071068]}
    mass_kg: 0.3
    friction: 0.8
    rgba: [0.9, 0.2, 0.2, 1.0]
  - name: shelf
    parts:
      - {type: box, size: [0.1, 0.05, 0.01], pose: {position: [0, 0, 0.01]}}
      - {type: mesh, mesh: meshes/block.obj, scale: [1.0, 2.0, 1.0], rgba: [0, 0, 1, 1]}
      - {type: mesh, mesh: meshes/block.obj, collision_mesh: meshes/block.stl, scale: 0.5,
         pose: {position: [0.0, 0.0, 0.1]}}
    pose: {position: [0.6, 0.2, 0.12]}
    graspable: false
  - name: ball
    shape: {type: sphere, size: [0.03]}
    pose: {position: [0.4, 0.25, 0.13]}
    mass_kg: 0.05
cameras:
  - {name: front, kind: mono, pose: {position: [1.4, 0, 0.6], lookat: [0.5, 0, 0.1]},
     fovy_deg: 50, width: 320, height: 240}
  - {name: stereo, kind: stereo, baseline_m: 0.12,
     pose: {position: [0.5, -0.9, 0.6], quat_wxyz: [1, 0, 0, 0]}}
"""


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    """A folder with a 4 cm cube mesh (centred) as OBJ and STL under ``meshes/``."""
    (tmp_path / "meshes").mkdir()
    block = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    block.export(tmp_path / "meshes" / "block.obj")
    block.export(tmp_path / "meshes" / "block.stl")
    return tmp_path


def _write(folder: Path, text: str, name: str = "scene.yaml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def _problems(path: Path) -> tuple[str, ...]:
    with pytest.raises(InvalidSceneError) as info:
        load_scene(path)
    assert info.value.source == str(path)
    return info.value.problems


def _flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flatten(item, f"{prefix}.{key}"))
        return out
    if isinstance(value, list):
        out = {}
        for i, item in enumerate(value):
            out.update(_flatten(item, f"{prefix}[{i}]"))
        return out
    return {prefix: value}


def assert_scenes_equal(a: SceneSpec, b: SceneSpec) -> None:
    flat_a, flat_b = _flatten(scene_to_dict(a)), _flatten(scene_to_dict(b))
    assert flat_a.keys() == flat_b.keys()
    for key, value in flat_a.items():
        if isinstance(value, float):
            assert flat_b[key] == pytest.approx(value, abs=1e-12), key
        else:
            assert flat_b[key] == value, key


def test_valid_scene_loads_with_its_values(scene_dir: Path) -> None:
    spec = load_scene(_write(scene_dir, VALID_SCENE))
    assert spec.name == "mug_on_plate"
    assert spec.table.height_m == 0.1
    assert spec.robot.q_init == (0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7)
    mug, shelf, ball = spec.objects
    assert mug.parts[0].kind == "cylinder" and mug.parts[0].size == (0.04, 0.05)
    assert mug.graspable and mug.friction == 0.8
    assert not shelf.graspable
    assert shelf.parts[1].mesh == (scene_dir / "meshes" / "block.obj").resolve()
    assert shelf.parts[1].scale == (1.0, 2.0, 1.0)
    assert shelf.parts[2].collision_mesh == (scene_dir / "meshes" / "block.stl").resolve()
    assert shelf.parts[2].scale == (0.5, 0.5, 0.5)
    assert ball.rgba == ObjectSpec.rgba
    assert [c.mujoco_names() for c in spec.cameras] == [
        ("front",),
        ("stereo_left", "stereo_right"),
    ]
    assert spec.cameras[1].baseline_m == 0.12
    assert spec.source == str(scene_dir / "scene.yaml")


def test_save_then_load_roundtrips(scene_dir: Path) -> None:
    first = load_scene(_write(scene_dir, VALID_SCENE))
    out = scene_dir / "saved.yaml"
    save_scene(first, out)
    second = load_scene(out)
    assert_scenes_equal(first, second)
    # Saving the reloaded scene again gives the same file: the format is stable.
    again = scene_dir / "again.yaml"
    save_scene(second, again)
    assert again.read_text() == out.read_text()


def test_saved_mesh_paths_are_relative_to_the_yaml_file(scene_dir: Path, tmp_path: Path) -> None:
    spec = load_scene(_write(scene_dir, VALID_SCENE))
    save_scene(spec, scene_dir / "saved.yaml")
    saved = yaml.safe_load((scene_dir / "saved.yaml").read_text())
    assert saved["objects"][1]["parts"][1]["mesh"] == "meshes/block.obj"
    # A file written elsewhere keeps absolute paths, so it still finds the meshes.
    elsewhere = tmp_path / "other" / "scene.yaml"
    save_scene(spec, elsewhere)
    moved = yaml.safe_load(elsewhere.read_text())
    assert Path(moved["objects"][1]["parts"][1]["mesh"]).is_absolute()
    assert_scenes_equal(spec, load_scene(elsewhere))


def test_many_problems_are_reported_in_one_error(scene_dir: Path) -> None:
    path = _write(
        scene_dir,
        """\
        format_version: 1
        name: broken
        table: {height_m: 0.0, colour: red}
        objects:
          - name: mug
            shape: {type: mesh, mesh: meshes/missing.obj}
            pose: {position: [0.5, 0, 0.05]}
            mass_kg: -1
          - name: cup
            shape: {type: cylinder, size: [0.03, 0.04]}
            pose: {position: [0.5, 0.2, 0.04], quat_wxyz: [1, 0, 0, 0.2]}
            mass_kg: 0.1
          - name: sunk
            shape: {type: box, size: [0.02, 0.02, 0.02]}
            pose: {position: [0.4, 0.0, 0.01]}
            mass_kg: 0.1
          - name: sunk
            shape: {type: sphere, size: [0.02]}
            pose: {position: [0.3, 0.0, 0.02]}
            mass_kg: 0.1
        """,
    )
    problems = _problems(path)
    expected = [
        "table.colour: unknown key; valid keys: size_xy_m, height_m",
        f"objects[0].shape.mesh: mesh file not found: {scene_dir.resolve()}/meshes/missing.obj",
        "objects[0].mass_kg: must be > 0, got -1",
        "objects[1].pose.quat_wxyz: must be a unit quaternion",
        "objects[2].pose.position: object 'sunk' reaches 10.0 mm below the table top",
        "objects[3].name: duplicate object name 'sunk' (also objects[2].name)",
    ]
    for fragment in expected:
        matches = [p for p in problems if fragment in p]
        assert matches, f"no problem mentions {fragment!r}; got:\n" + "\n".join(problems)
    assert len(problems) == len(expected), "\n".join(problems)
    assert all(p.startswith(f"{path}: ") for p in problems)


def test_malformed_yaml_names_the_file_and_line(tmp_path: Path) -> None:
    path = _write(tmp_path, "format_version: 1\nname: x\nobjects: [\n  - {name: a\n")
    (problem,) = _problems(path)
    assert problem.startswith(f"{path}:")
    assert "YAML syntax error" in problem
    line = int(problem[len(str(path)) + 1 :].split(":")[0])
    assert 3 <= line <= 5


def test_duplicate_yaml_key_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "format_version: 1\nname: a\nname: b\n")
    (problem,) = _problems(path)
    assert f"{path}:3:" in problem and "duplicate key 'name'" in problem


def test_top_level_must_be_a_mapping(tmp_path: Path) -> None:
    (problem,) = _problems(_write(tmp_path, "- just\n- a list\n"))
    assert "must be a mapping, got ['just', 'a list'] (list)" in problem


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("format_version: 2\n", "format_version: unsupported version 2; supported: 1"),
        ("format_version: '1'\n", "format_version: unsupported version '1'; supported: 1"),
        ("", "format_version: missing required key"),
    ],
)
def test_format_version_must_be_supported(tmp_path: Path, header: str, message: str) -> None:
    (problem,) = _problems(_write(tmp_path, header + "name: x\n"))
    assert message in problem


def test_unknown_top_level_key_lists_the_valid_keys(tmp_path: Path) -> None:
    (problem,) = _problems(_write(tmp_path, "format_version: 1\nname: x\nlights: []\n"))
    assert "lights: unknown key; valid keys: format_version, name, table, robot, objects" in problem


def test_unknown_primitive_type_lists_valid_types(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """\
        format_version: 1
        name: x
        objects:
          - {name: cone, shape: {type: cone, size: [0.1]}, pose: {position: [0.5, 0, 0.1]},
             mass_kg: 0.1}
        """,
    )
    (problem,) = _problems(path)
    assert (
        "objects[0].shape.type: unknown type 'cone'; "
        "valid types: box, cylinder, sphere, capsule, mesh" in problem
    )


@pytest.mark.parametrize(
    ("shape", "message"),
    [
        ("{type: box, size: [0.1, 0.1]}", "a box needs 3 (half extents x, y, z), got 2"),
        ("{type: cylinder, size: [0.1]}", "a cylinder needs 2 (radius, half-length), got 1"),
        ("{type: capsule, size: [0.1, 0.1, 0.1]}", "a capsule needs 2"),
        ("{type: sphere, size: [0.1, 0.2]}", "a sphere needs 1 (radius), got 2"),
        ("{type: sphere, size: [0.0]}", "every value must be > 0, got [0.0]"),
        ("{type: box}", "objects[0].shape.size: missing required key"),
        ("{type: box, size: [1, 1, 1], mesh: a.obj}", "shape.mesh: unknown key"),
        ("{size: [0.1]}", "objects[0].shape.type: missing required key"),
        ("{type: mesh, mesh: a.dae}", "unsupported mesh extension '.dae'; valid: .obj .stl"),
        ("{type: mesh, mesh: a.obj, size: [1]}", "objects[0].shape.size: unknown key"),
        ("{type: mesh, mesh: m.obj, scale: -1}", "shape.scale: every value must be > 0"),
        ("{type: mesh, mesh: m.obj, scale: [1, 2]}", "shape.scale: needs 1 or 3 values, got 2"),
    ],
)
def test_bad_part_geometry_is_reported(tmp_path: Path, shape: str, message: str) -> None:
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "m.obj")
    text = (
        "format_version: 1\nname: x\nobjects:\n"
        f"  - {{name: a, shape: {shape}, pose: {{position: [2.0, 0, 1.0]}}, mass_kg: 1.0}}\n"
    )
    problems = _problems(_write(tmp_path, text))
    assert any(message in p for p in problems), "\n".join(problems)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ("mass_kg: heavy", "objects[0].mass_kg: must be a finite number, got 'heavy' (str)"),
        ("mass_kg: true", "objects[0].mass_kg: must be a finite number, got True (bool)"),
        ("mass_kg: 1, friction: 0", "objects[0].friction: must be > 0, got 0"),
        ("mass_kg: 1, graspable: 1", "objects[0].graspable: must be true or false, got 1"),
        ("mass_kg: 1, rgba: [1, 1, 1]", "objects[0].rgba: needs 4 values (r, g, b, a), got 3"),
        ("mass_kg: 1, rgba: [2, 1, 1, 1]", "objects[0].rgba: every value must be in [0, 1]"),
        ("friction: 1", "objects[0].mass_kg: missing required key"),
    ],
)
def test_bad_object_fields_are_reported(tmp_path: Path, fields: str, message: str) -> None:
    text = (
        "format_version: 1\nname: x\nobjects:\n  - {name: a, shape: {type: sphere, size: [0.1]},"
        f" pose: {{position: [0.5, 0, 0.1]}}, {fields}}}\n"
    )
    problems = _problems(_write(tmp_path, text))
    assert any(message in p for p in problems), "\n".join(problems)


def test_static_object_needs_no_mass(tmp_path: Path) -> None:
    text = (
        "format_version: 1\nname: x\nobjects:\n  - {name: a, shape: {type: sphere, size: [0.1]},"
        " pose: {position: [0.5, 0, 0.1]}, graspable: false}\n"
    )
    assert not load_scene(_write(tmp_path, text)).objects[0].graspable


def test_object_names_may_not_clash_with_robot_bodies(tmp_path: Path) -> None:
    text = (
        "format_version: 1\nname: x\nobjects:\n  - {name: hand, shape: {type: sphere, size: "
        "[0.1]}, pose: {position: [0.5, 0, 0.1]}, mass_kg: 1}\n"
    )
    (problem,) = _problems(_write(tmp_path, text))
    assert "objects[0].name: 'hand' is taken by the robot or the scene" in problem
    assert "link0" in problem and "right_finger" in problem and "table" in problem


def test_object_geometry_is_required(tmp_path: Path) -> None:
    text = "format_version: 1\nname: x\nobjects:\n  - {name: a, pose: {position: [0, 0, 1]}}\n"
    problems = _problems(_write(tmp_path, text))
    assert any("objects[0]: missing its geometry: give 'shape'" in p for p in problems)


def test_camera_problems_are_reported(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """\
        format_version: 1
        name: x
        cameras:
          - {name: st, kind: stereo, pose: {position: [1, 0, 1]}}
          - {name: mono, baseline_m: 0.1, pose: {position: [1, 0, 1]}}
          - {name: st_left, pose: {position: [1, 0, 1]}}
          - {name: bad, kind: fisheye, pose: {position: [1, 0, 1]}, fovy_deg: 0, width: 0,
             height: 2.5}
          - {name: st, kind: stereo, baseline_m: -0.1, pose: {position: [1, 0, 1]}}
          - {name: wide, fovy_deg: 180, pose: {position: [1, 0, 1], lookat: [1, 0, 1]}}
        """,
    )
    problems = _problems(path)
    expected = [
        "cameras[0].baseline_m: missing required key (a stereo camera needs one)",
        "cameras[1].baseline_m: only a stereo camera has a baseline",
        "cameras[2].name: duplicate camera name 'st_left'; also cameras[0].name",
        "cameras[3].kind: unknown kind 'fisheye'; valid kinds: mono, stereo",
        "cameras[3].fovy_deg: must be > 0, got 0",
        "cameras[3].width: must be > 0, got 0",
        "cameras[3].height: must be an integer, got 2.5 (float)",
        "cameras[4].baseline_m: must be > 0, got -0.1",
        "cameras[5].fovy_deg: must be < 180, got 180",
        "cameras[5].pose.lookat: must differ from the position",
    ]
    for fragment in expected:
        assert any(fragment in p for p in problems), f"{fragment!r} not in:\n" + "\n".join(problems)


def test_stereo_name_expansion_clashes_with_a_mono_camera(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """\
        format_version: 1
        name: x
        cameras:
          - {name: eye_right, pose: {position: [1, 0, 1]}}
          - {name: eye, kind: stereo, baseline_m: 0.1, pose: {position: [1, 0, 1]}}
        """,
    )
    (problem,) = _problems(path)
    assert "cameras[1].name: duplicate camera name 'eye_right' (stereo 'eye' expands" in problem


@pytest.mark.parametrize(
    ("q_init", "message"),
    [
        ("[0, 0, 0, -1, 0, 1]", "robot.q_init: needs 7 values (one per arm joint), got 6"),
        ("[0, 0, 0, 0.5, 0, 1, 0]", "robot.q_init[3]: 0.5 rad is outside joint4's limits"),
        ("[3.0, 0, 0, -1, 0, 1, 0]", "robot.q_init[0]: 3 rad is outside joint1's limits"),
        ("[0, 0, 0, -1, 0, 1, x]", "robot.q_init: must be a list of numbers"),
    ],
)
def test_bad_q_init_is_reported(tmp_path: Path, q_init: str, message: str) -> None:
    text = f"format_version: 1\nname: x\nrobot: {{q_init: {q_init}}}\n"
    problems = _problems(_write(tmp_path, text))
    assert any(message in p for p in problems), "\n".join(problems)


def test_q_init_at_the_limits_is_accepted(tmp_path: Path) -> None:
    q = ", ".join(str(v) for v in pc.Q_MAX)
    spec = load_scene(_write(tmp_path, f"format_version: 1\nname: x\nrobot: {{q_init: [{q}]}}\n"))
    np.testing.assert_array_equal(spec.robot.q_init, pc.Q_MAX)


def test_object_beside_the_table_may_hang_below_its_top(tmp_path: Path) -> None:
    text = (
        "format_version: 1\nname: x\ntable: {center_xy_m: [0.45, 0], size_xy_m: [1.2, 0.8]}\n"
        "objects:\n  - {name: a, shape: {type: box, size: [0.1, 0.1, 0.1]}, "
        "pose: {position: [0.45, 0.5, -0.3]}, graspable: false}\n"
    )
    assert load_scene(_write(tmp_path, text)).objects[0].name == "a"


def test_lookat_camera_points_its_minus_z_axis_at_the_target(tmp_path: Path) -> None:
    eye, target = np.array([1.4, 0.3, 0.6]), np.array([0.5, -0.1, 0.1])
    text = (
        "format_version: 1\nname: x\ncameras:\n"
        f"  - {{name: c, pose: {{position: {eye.tolist()}, lookat: {target.tolist()}}}}}\n"
        "  - {name: down, pose: {position: [0.5, 0, 1.0], lookat: [0.5, 0, 0]}}\n"
    )
    cam, down = load_scene(_write(tmp_path, text)).cameras
    R = cam.T_world_camera.rotation_matrix()
    np.testing.assert_allclose(-R[:, 2], (target - eye) / np.linalg.norm(target - eye), atol=1e-9)
    assert abs(R[2, 0]) < 1e-9, "the image x axis stays horizontal"
    assert R[2, 1] > 0, "the image up axis points upwards"
    np.testing.assert_allclose(cam.T_world_camera.position, eye)
    R_down = down.T_world_camera.rotation_matrix()
    np.testing.assert_allclose(-R_down[:, 2], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(R_down[:, 1], [0, 1, 0], atol=1e-9)


def test_lowest_point_matches_sampled_primitive_surfaces() -> None:
    """The closed-form lowest points against trimesh's meshes of the same primitives."""
    rng = np.random.default_rng(3)
    shapes = {
        "box": ((0.03, 0.05, 0.02), trimesh.creation.box(extents=(0.06, 0.1, 0.04))),
        "sphere": ((0.04,), trimesh.creation.icosphere(subdivisions=5, radius=0.04)),
        "cylinder": ((0.03, 0.05), trimesh.creation.cylinder(0.03, 0.1, sections=512)),
        "capsule": ((0.02, 0.04), trimesh.creation.capsule(0.08, 0.02, count=[128, 128])),
    }
    for _ in range(5):
        quat = rng.normal(size=4)
        T = Pose(rng.uniform(-1, 1, 3), quat / np.linalg.norm(quat))
        for kind, (size, mesh) in shapes.items():
            expected = T.transform_points(mesh.vertices)[:, 2].min()
            got = lowest_point_z(PartSpec(kind=kind, size=size), T)  # type: ignore[arg-type]
            assert got == pytest.approx(expected, abs=2e-4), kind


def test_validate_scene_checks_specs_built_in_code() -> None:
    spec = SceneSpec(
        name="code",
        objects=(
            ObjectSpec(
                name="a",
                parts=(PartSpec(kind="sphere", size=(0.05,)),),
                T_world_object=Pose(np.array([0.5, 0.0, 0.05])),
                mass_kg=-0.2,
            ),
        ),
        source="tasks/example.py",
    )
    with pytest.raises(InvalidSceneError) as info:
        validate_scene(spec)
    assert info.value.problems == ("tasks/example.py: objects[0].mass_kg: must be > 0, got -0.2",)


def test_scene_from_dict_resolves_meshes_against_base_dir(scene_dir: Path) -> None:
    data = yaml.safe_load(VALID_SCENE)
    spec = scene_from_dict(data, "in-memory", base_dir=scene_dir)
    assert spec.objects[1].parts[1].mesh == (scene_dir / "meshes" / "block.obj").resolve()
    with pytest.raises(InvalidSceneError, match="mesh file not found"):
        scene_from_dict(data, "in-memory", base_dir=scene_dir / "elsewhere")
