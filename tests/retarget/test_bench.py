"""The planner benchmark: feasible-by-construction scenes, the audit, and a CLI smoke run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from demobridge_env.pose import Pose
from retarget.bench.runner import _audit
from retarget.bench.scenes import CLUTTER_KEEP_OUT_M, SHORT_SIDE_M, SceneGenerator
from retarget.planner.audit import CollisionAudit, Primitive
from retarget.planner.collision.robot import RobotSpheres
from retarget.planner.route import resample_path

GENERATOR = SceneGenerator()


@pytest.fixture(scope="module", params=[0, 1])
def scenes(request: pytest.FixtureRequest):
    index = request.param
    return GENERATOR.generate(11, index, "base"), GENERATOR.generate(11, index, "attach")


def test_witness_is_collision_free_under_the_exact_audit(scenes) -> None:
    for scene in scenes:
        assert not _audit(scene).check(scene.witness_q).collides()


def test_clutter_keeps_5cm_from_the_swept_volume(scenes) -> None:
    base, attach = scenes
    robot = RobotSpheres(Pose())
    dense = resample_path(base.witness_q, 4 * len(base.witness_q))
    sweep = robot.evaluate(dense, with_jacobians=False)
    c, r = sweep.centers.reshape(-1, 3), np.tile(sweep.radii, len(dense))
    gaps = np.linalg.norm(base.clutter_centers[:, None] - c[None], axis=-1)
    gaps -= base.clutter_radii[:, None] + r[None]
    assert gaps.min() >= CLUTTER_KEEP_OUT_M - 1e-9
    assert len(base.clutter_centers) > 20
    # The attach split keeps a subset of the base clutter, clear of the carried object.
    kept = {tuple(x) for x in base.clutter_centers}
    assert all(tuple(x) in kept for x in attach.clutter_centers)
    T_tcp, _ = robot.tcp(dense)
    local = attach.target.T_tcp_object.transform_points(attach.target.sphere_centers)
    carried = np.einsum("tij,kj->tki", T_tcp[:, :3, :3], local) + T_tcp[:, None, :3, 3]
    gaps = np.linalg.norm(attach.clutter_centers[:, None] - carried.reshape(-1, 3)[None], axis=-1)
    gaps -= attach.clutter_radii[:, None] + attach.target.sphere_radius_m
    assert gaps.min() >= CLUTTER_KEEP_OUT_M - 1e-9


def test_target_object_fits_the_gripper_only_across_its_short_side(scenes) -> None:
    target = scenes[0].target
    assert target.sphere_centers.shape == (100, 3)
    extent = np.ptp(target.T_tcp_object.transform_points(target.sphere_centers), axis=0)
    extent += 2 * target.sphere_radius_m
    assert abs(extent[1] - SHORT_SIDE_M) < 2e-3  # across the fingers (TCP y)
    assert extent[0] > 0.08  # the long side exceeds the 80 mm opening


def test_scenes_are_reproducible_bit_for_bit() -> None:
    a = SceneGenerator().generate(5, 2, "base")
    b = SceneGenerator().generate(5, 2, "base")
    np.testing.assert_array_equal(a.witness_q, b.witness_q)
    np.testing.assert_array_equal(a.clutter_centers, b.clutter_centers)
    np.testing.assert_array_equal(a.target.sphere_centers, b.target.sphere_centers)
    c = SceneGenerator().generate(6, 2, "base")
    assert not np.array_equal(a.clutter_centers, c.clutter_centers)


def test_audit_flags_a_colliding_trajectory_and_passes_a_clean_one() -> None:
    robot = RobotSpheres(Pose())
    q0 = np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785])
    q1 = q0 + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    path = np.linspace(q0, q1, 8)
    T_mid, _ = robot.tcp(path[4:5])
    in_the_way = Primitive("sphere", (0.03,), Pose(T_mid[0, :3, 3]))
    far_away = Primitive("sphere", (0.03,), Pose(np.array([-0.6, 0.6, 0.3])))
    assert CollisionAudit([in_the_way], Pose()).check(path).collides()
    assert not CollisionAudit([far_away], Pose()).check(path).collides()


@pytest.mark.slow
def test_cli_smoke_run_writes_json_table_and_plot(tmp_path: Path) -> None:
    cmd = [
        sys.executable,
        "-m",
        "demobridge",
        "bench",
        "planner",
        "--scenes",
        "2",
        "--seed",
        "3",
        "--out",
        str(tmp_path),
        "--json",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=True)
    summary = json.loads(out.stdout)
    assert summary["format_version"] == 1 and summary["scenes"] == 2 and summary["seed"] == 3
    for split in ("base", "attach"):
        assert set(summary["results"][split]["goal"]) == {"trajopt", "single", "multi"}
        assert set(summary["results"][split]["reference"]) == {
            "trajopt",
            "trajopt-seg",
            "single",
            "multi",
        }
        cell = summary["results"][split]["reference"]["multi"]
        assert set(cell) == {
            "success_rate",
            "collisions",
            "endpoint_error_mm",
            "ndtw",
            "plan_time_median_s",
            "plan_time_p90_s",
        }
        assert 0.0 <= cell["ndtw"] <= 1.0
    results = json.loads((tmp_path / "results.json").read_text())
    assert len(results["per_scene"]) == 2 * 2 * 7
    assert (tmp_path / "planner_bench.png").stat().st_size > 1000
    table = subprocess.run(
        [
            sys.executable,
            "-m",
            "demobridge",
            "bench",
            "planner",
            "--scenes",
            "1",
            "--split",
            "base",
            "--setting",
            "goal",
            "--methods",
            "multi",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    ).stdout
    assert "Goal only" in table and "multi" in table and "End. err." in table


def test_bench_scene_saves_as_scene_spec_and_reopens_as_env(tmp_path: Path) -> None:
    import gymnasium as gym

    import demobridge_env  # noqa: F401
    from demobridge_env.scene.loader import save_scene
    from retarget.bench.env import scene_spec

    scene = GENERATOR.generate(11, 0, "base")
    path = tmp_path / "bench.yaml"
    save_scene(scene_spec(scene), path)
    reopened = gym.make("demobridge/Scene-v0", scene=path).unwrapped
    direct = gym.make("demobridge/PlannerBench-v0", split="base", seed=11, index=0).unwrapped
    a, _ = reopened.reset(seed=0)
    b, _ = direct.reset(seed=0)
    np.testing.assert_allclose(a["agent_pos"], b["agent_pos"], atol=1e-6)  # the witness start
    np.testing.assert_allclose(a["environment_state"], b["environment_state"], atol=1e-6)
    np.testing.assert_allclose(b["agent_pos"][:7], scene.q_start, atol=2e-3)
