"""Mesh loading through trimesh, and convex collision hulls with their on-disk cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from demobridge_env.errors import MeshLoadError
from demobridge_env.scene import meshes
from demobridge_env.scene.meshes import HullParams, collision_hulls, load_mesh


@pytest.fixture
def box_mesh() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(0.1, 0.2, 0.3))


@pytest.fixture
def ring_mesh() -> trimesh.Trimesh:
    """A thick ring: watertight and clearly concave (its volume is 64% of its hull's)."""
    return trimesh.creation.annulus(r_min=0.03, r_max=0.05, height=0.04, sections=24)


@pytest.mark.parametrize("ext", [".obj", ".stl", ".ply", ".glb"])
def test_load_mesh_reads_each_format_with_its_bounds(tmp_path: Path, box_mesh, ext: str) -> None:
    path = tmp_path / f"box{ext}"
    box_mesh.export(path)
    mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.bounds, [[-0.05, -0.1, -0.15], [0.05, 0.1, 0.15]], atol=1e-6)
    assert len(mesh.faces) == 12


def test_load_mesh_concatenates_a_glb_scene_with_its_transforms(tmp_path: Path) -> None:
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(0.1, 0.1, 0.1)), node_name="a")
    shifted = trimesh.transformations.translation_matrix([1.0, 0.0, 0.0])
    scene.add_geometry(trimesh.creation.icosphere(radius=0.05), node_name="b", transform=shifted)
    path = tmp_path / "two.glb"
    scene.export(path)
    mesh = load_mesh(path)
    assert len(mesh.faces) == 12 + len(trimesh.creation.icosphere().faces)
    np.testing.assert_allclose(mesh.bounds[1, 0], 1.05, atol=1e-6)


def test_load_mesh_applies_uniform_and_per_axis_scale(tmp_path: Path, box_mesh) -> None:
    path = tmp_path / "box.stl"
    box_mesh.export(path)
    np.testing.assert_allclose(load_mesh(path, 2.0).extents, [0.2, 0.4, 0.6], atol=1e-6)
    np.testing.assert_allclose(load_mesh(path, (1, 2, 3)).extents, [0.1, 0.4, 0.9], atol=1e-6)


def test_load_mesh_returns_a_copy_the_caller_may_modify(tmp_path: Path, box_mesh) -> None:
    path = tmp_path / "box.obj"
    box_mesh.export(path)
    load_mesh(path).apply_translation([1.0, 0.0, 0.0])
    np.testing.assert_allclose(load_mesh(path).bounds[0, 0], -0.05, atol=1e-6)


def test_missing_mesh_raises_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.obj"
    with pytest.raises(MeshLoadError, match=r"nowhere\.obj: mesh file not found"):
        load_mesh(path)


def test_empty_mesh_raises_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.obj"
    path.write_text("# no geometry\n")
    with pytest.raises(MeshLoadError, match=r"empty\.obj"):
        load_mesh(path)


def test_unsupported_extension_lists_the_valid_ones(tmp_path: Path) -> None:
    path = tmp_path / "mesh.dae"
    path.write_text("")
    with pytest.raises(MeshLoadError, match=r"'\.dae'.*\.obj \.stl \.glb \.gltf \.ply"):
        load_mesh(path)


def test_convex_mesh_is_its_own_single_hull(tmp_path: Path, box_mesh) -> None:
    hulls = collision_hulls(box_mesh, cache_dir=tmp_path)
    assert len(hulls) == 1
    np.testing.assert_allclose(hulls[0].volume, box_mesh.volume, rtol=1e-9)
    assert not list(tmp_path.iterdir()), "convex meshes are not decomposed, so nothing is cached"


def _inside_convex(hull: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside a convex hull: behind every face plane."""
    offsets = points[:, None, :] - hull.triangles[None, :, 0, :]
    return np.all(np.einsum("pfj,fj->pf", offsets, hull.face_normals) <= 1e-9, axis=1)


def _ring_points(rng: np.random.Generator, r_lo: float, r_hi: float, n: int) -> np.ndarray:
    r = rng.uniform(r_lo, r_hi, n)
    theta = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(theta), r * np.sin(theta), rng.uniform(-0.018, 0.018, n)])


def test_concave_mesh_decomposes_into_convex_hulls_covering_it(tmp_path: Path, ring_mesh) -> None:
    hulls = collision_hulls(ring_mesh, cache_dir=tmp_path)
    assert 2 <= len(hulls) <= HullParams().max_hulls
    assert all(h.is_convex and h.volume > 0 for h in hulls)
    rng = np.random.default_rng(0)
    in_wall = _ring_points(rng, 0.032, 0.048, 300)
    in_hole = _ring_points(rng, 0.0, 0.02, 300)
    covered = np.any([_inside_convex(h, in_wall) for h in hulls], axis=0)
    filled = np.any([_inside_convex(h, in_hole) for h in hulls], axis=0)
    assert covered.mean() > 0.95, "the hulls should cover the ring's wall"
    assert filled.mean() < 0.05, "the hulls should leave the ring's hole open"


def test_decomposition_is_cached_and_reused(
    tmp_path: Path, ring_mesh, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = collision_hulls(ring_mesh, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 1

    def fail(*args, **kwargs):
        raise AssertionError("the cached decomposition should have been used")

    monkeypatch.setattr(meshes, "_decompose", fail)
    second = collision_hulls(ring_mesh, cache_dir=tmp_path)
    assert len(second) == len(first)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_allclose(a.vertices, b.vertices)


def test_cache_key_depends_on_scale_and_parameters(ring_mesh) -> None:
    base = meshes._cache_key(ring_mesh, HullParams())
    scaled = ring_mesh.copy().apply_scale(1.01)
    assert meshes._cache_key(scaled, HullParams()) != base
    assert meshes._cache_key(ring_mesh, HullParams(threshold=0.1)) != base
    assert meshes._cache_key(ring_mesh.copy(), HullParams()) == base


def test_cache_dir_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("DEMOBRIDGE_CACHE", str(tmp_path))
    assert meshes.hull_cache_dir() == tmp_path / "hulls"
    monkeypatch.delenv("DEMOBRIDGE_CACHE")
    assert meshes.hull_cache_dir() == Path.home() / ".cache" / "demobridge" / "hulls"


def test_coacd_failure_falls_back_to_the_convex_hull_with_a_warning(
    tmp_path: Path, ring_mesh, monkeypatch: pytest.MonkeyPatch
) -> None:
    import coacd

    def broken(*args, **kwargs):
        raise RuntimeError("simulated CoACD crash")

    monkeypatch.setattr(coacd, "run_coacd", broken)
    with pytest.warns(RuntimeWarning, match="simulated CoACD crash"):
        hulls = collision_hulls(ring_mesh, cache_dir=tmp_path)
    assert len(hulls) == 1
    np.testing.assert_allclose(hulls[0].volume, ring_mesh.convex_hull.volume, rtol=1e-9)


def test_hull_params_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="max_hulls must be >= 1, got 0"):
        HullParams(max_hulls=0)
    with pytest.raises(ValueError, match="threshold"):
        HullParams(threshold=0.0)


YCB_NAMES = ("mug", "plate", "bowl", "blue_cup", "yellow_cup", "pitcher")


@pytest.fixture(scope="session")
def ycb_meshes(shared_data: Path) -> Path:
    folder = shared_data / "meshes"
    if not folder.is_dir():
        pytest.skip(f"YCB meshes not found at {folder}")
    return folder


@pytest.mark.parametrize("name", YCB_NAMES)
def test_ycb_visual_and_collision_meshes_share_a_z_up_frame(name: str, ycb_meshes: Path) -> None:
    visual = load_mesh(ycb_meshes / name / "textured.obj")
    collision = load_mesh(ycb_meshes / name / "collision.obj")
    np.testing.assert_allclose(visual.bounds, collision.bounds, atol=0.004)
    # z-up: the footprint (x, y) of each scan is at least as wide as it is tall, except the
    # pitcher, which is taller than wide; both stand on their lowest z.
    extents = collision.extents
    if name == "pitcher":
        assert extents[2] == extents.max()
    else:
        assert extents[2] == extents.min()


@pytest.mark.parametrize("name", ["mug", "bowl", "blue_cup", "yellow_cup"])
def test_ycb_containers_open_upwards(name: str, ycb_meshes: Path) -> None:
    """Near the vertical axis there is a floor at the bottom and nothing at the top."""
    mesh = load_mesh(ycb_meshes / name / "textured.obj")
    v = mesh.vertices
    axis_xy = np.median(v[:, :2], axis=0)
    near_axis = v[np.linalg.norm(v[:, :2] - axis_xy, axis=1) < 0.01]
    z_lo, z_hi = v[:, 2].min(), v[:, 2].max()
    assert len(near_axis) > 0
    assert near_axis[:, 2].max() < z_lo + 0.2 * (z_hi - z_lo)
