"""Pattern demos: validity, determinism, ground truth of every hold, reach and placements."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from demobridge_env.demo_io import validate_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot.reach import in_reach
from demobridge_env.scene.compiler import compile_scene
from tasks.synthetic.layout import CUP, MUG, REACH_X_M, REACH_Y_M
from tasks.synthetic.noise import NoiseModel, apply_noise_with_events
from tasks.synthetic.patterns import PATTERNS, VIEW_RADIUS_M, pattern_demo

KINDS = {"mug": MUG, "cup": CUP}
FAST = ("touchdowns", "two_objects", "regrasp", "out_of_reach", "hand_rests", "tilt130")


def _tilt_deg(poses: np.ndarray) -> np.ndarray:
    return np.array(
        [
            np.rad2deg(np.arccos(np.clip(Pose.from_array(p).rotation_matrix()[2, 2], -1.0, 1.0)))
            for p in poses
        ]
    )


def _relative(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    return np.array(
        [(Pose.from_array(a).inverse() @ Pose.from_array(b)).as_matrix()
         for a, b in zip(T_world_a, T_world_b, strict=True)]
    )  # fmt: skip


def test_the_benchmark_patterns_are_there() -> None:
    assert {"touchdowns", "two_objects", "regrasp", "out_of_reach", "fps120"} <= set(PATTERNS)


def test_unknown_pattern_error_lists_valid_patterns() -> None:
    with pytest.raises(DemoBridgeError, match="touchdowns, two_objects, regrasp"):
        pattern_demo("juggle", 0)


@pytest.mark.parametrize("pattern", FAST)
def test_pattern_demos_pass_validate_demo_and_match_their_scene(pattern: str) -> None:
    d = pattern_demo(pattern, 1)
    validate_demo(d.clean)
    validate_demo(d.demo)
    assert d.demo.fps == d.clean.fps == d.fps == 30.0
    scene = {o.name: o for o in d.scene.objects}
    assert set(scene) == set(d.clean.object_poses)
    for name, spec in scene.items():
        assert spec.graspable
        np.testing.assert_allclose(spec.T_world_object.as_array(), d.clean.object_poses[name][0])


def test_same_seed_gives_the_same_demo_and_seeds_differ() -> None:
    a, b, c = (pattern_demo("touchdowns", s) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.demo.hand_keypoints, b.demo.hand_keypoints)
    assert a.holds == b.holds and a.holds != c.holds


@pytest.mark.parametrize("pattern", FAST)
def test_objects_move_rigidly_with_the_hand_inside_each_hold_and_stand_still_outside(
    pattern: str,
) -> None:
    for seed in (0, 3):
        d = pattern_demo(pattern, seed)
        demo = d.clean
        for name, track in demo.object_poses.items():
            mine = [h for h in d.holds if h.object_name == name]
            still = np.ones(demo.num_frames, dtype=bool)
            for h in mine:
                g, r = h.grasp_frame, h.release_frame
                still[g : r + 1] = False
                T = _relative(demo.wrist_pose[g : r + 1], track[g : r + 1])
                np.testing.assert_allclose(T, np.broadcast_to(T[0], T.shape), atol=1e-6)
                assert np.linalg.norm(track[g : r + 1, :3] - track[g, :3], axis=1).max() > 0.05
                for a, b in h.touchdowns:  # resting on the table, still held
                    assert g < a < b < r
                    np.testing.assert_allclose(
                        track[a : b + 1], np.broadcast_to(track[a], (b - a + 1, 7))
                    )
                    assert abs(track[a, 2]) < 1e-9
            runs = np.split(track[still], np.flatnonzero(np.diff(np.flatnonzero(still)) > 1) + 1)
            for run in runs:  # between holds, the object does not move
                np.testing.assert_allclose(run, np.broadcast_to(run[0], run.shape), atol=1e-12)


@pytest.mark.parametrize(
    ("pattern", "expected"),
    [
        ("touchdowns", ("mug",)),
        ("two_objects", ("mug", "cup")),
        ("regrasp", ("mug", "mug")),
        ("out_of_reach", ("mug",)),
        ("tilt130", ("cup",)),
        ("fps120", ("mug",)),
    ],
)
def test_each_pattern_holds_the_objects_it_says(pattern: str, expected: tuple[str, ...]) -> None:
    for seed in range(3):
        d = pattern_demo(pattern, seed)
        assert tuple(h.object_name for h in d.holds) == expected
        assert all(
            a.release_frame < b.grasp_frame for a, b in zip(d.holds[:-1], d.holds[1:], strict=True)
        )
        n_touchdowns = len(d.holds[0].touchdowns)
        assert 2 <= n_touchdowns <= 4 if pattern == "touchdowns" else n_touchdowns == 0


@pytest.mark.parametrize("pattern", FAST)
def test_goals_are_upright_on_the_table_within_reach_and_clear_of_each_other(pattern: str) -> None:
    for seed in range(2):
        d = pattern_demo(pattern, seed)
        assert set(d.goal_poses) == {h.object_name for h in d.holds}
        final = {n: Pose.from_array(track[-1]) for n, track in d.clean.object_poses.items()}
        for name, goal in d.goal_poses.items():
            np.testing.assert_allclose(goal.as_array(), final[name].as_array(), atol=1e-12)
            x, y, z = goal.position
            assert REACH_X_M[0] <= x <= REACH_X_M[1] and REACH_Y_M[0] <= y <= REACH_Y_M[1]
            assert z == 0.0 and _tilt_deg(goal.as_array()[None])[0] < 1e-6
            for other, pose in final.items():
                if other != name:
                    gap = np.linalg.norm(goal.position[:2] - pose.position[:2])
                    assert gap > KINDS[name].footprint_m + KINDS[other].footprint_m


@pytest.mark.parametrize("pattern", [p for p in FAST if p != "out_of_reach"])
def test_carried_objects_stay_within_the_arms_reach_and_off_each_other(pattern: str) -> None:
    for seed in range(2):
        tracks = pattern_demo(pattern, seed).clean.object_poses
        for name, track in tracks.items():
            x, y, z = track[:, :3].T
            assert 0.3 <= x.min() and x.max() <= 0.7 and np.abs(y).max() < 0.35 and z.max() < 0.45
            for other, pose in tracks.items():
                if other == name:
                    continue
                low = (track[:, 2] < KINDS[other].height_m) & (pose[:, 2] < KINDS[name].height_m)
                gap = np.linalg.norm(track[low, :2] - pose[low, :2], axis=1)
                assert (gap > KINDS[name].footprint_m + KINDS[other].footprint_m).all()


def test_out_of_reach_drinks_high_and_tilted_then_sets_the_mug_down() -> None:
    for seed in range(3):
        track = pattern_demo("out_of_reach", seed).clean.object_poses["mug"]
        assert 0.85 <= track[:, 2].max() <= 1.0
        assert 95.0 <= _tilt_deg(track).max() <= 105.5


def test_tilt130_tips_the_cup_over_the_mug_without_touching_it() -> None:
    for seed in range(3):
        d = pattern_demo("tilt130", seed)
        cup, mug = d.clean.object_poses["cup"], d.clean.object_poses["mug"][0]
        tilt = _tilt_deg(cup)
        assert 120.0 <= tilt.max() <= 130.5
        pouring = tilt > 115.0
        mouth = np.array(
            [
                Pose.from_array(p).transform_points([[0.0, 0.0, CUP.height_m]])[0]
                for p in cup[pouring]
            ]
        )
        assert (np.linalg.norm(mouth[:, :2] - mug[:2], axis=1) < 0.05).all()
        assert (cup[pouring, 2] > MUG.height_m).all()  # its origin, the lowest point upright


def test_hand_rests_on_the_object_before_it_moves_and_after_it_stops() -> None:
    d = pattern_demo("hand_rests", 0)
    (hold,) = d.holds
    wrist, rate = d.clean.wrist_pose[:, :3], d.fps
    before = wrist[hold.grasp_frame - int(1.4 * rate) : hold.grasp_frame]
    after = wrist[hold.release_frame + 1 : hold.release_frame + int(1.4 * rate)]
    for rest in (before, after):
        np.testing.assert_allclose(rest, np.broadcast_to(rest[0], rest.shape), atol=1e-4)


def test_the_hand_leaves_the_view_at_the_end_and_is_unseen_there() -> None:
    demos = [pattern_demo("two_objects", seed) for seed in range(6)]
    leaving = [d for d in demos if not d.clean.hand_valid.all()]
    assert leaving and len(leaving) < len(demos)  # seeded, most of the time
    for d in leaving:
        unseen = ~d.clean.hand_valid
        first = int(np.argmax(unseen))
        assert unseen[first:].all() and first > d.holds[-1].release_frame
        far = np.linalg.norm(d.clean.wrist_pose[-1, :3] - d.goal_poses["cup"].position)
        assert 1.1 < far < 1.6
        assert np.linalg.norm(d.clean.wrist_pose[first, :3] - [0.5, 0.0, 0.0]) >= VIEW_RADIUS_M
        assert not d.demo.hand_valid[unseen].any() and np.isnan(d.demo.hand_keypoints[unseen]).all()


def test_the_same_seed_is_the_same_motion_at_every_rate() -> None:
    slow, fast = pattern_demo("fps15", 2), pattern_demo("fps240", 2)
    assert (slow.fps, fast.fps) == (15.0, 240.0)
    np.testing.assert_allclose(fast.clean.t[::16], slow.clean.t, atol=1e-9)
    for name, track in slow.clean.object_poses.items():
        np.testing.assert_allclose(fast.clean.object_poses[name][::16], track, atol=1e-9)
    (a,), (b,) = slow.holds, fast.holds
    assert abs(b.grasp_frame / 240.0 - a.grasp_frame / 15.0) <= 1 / 15.0
    assert abs(b.release_frame / 240.0 - a.release_frame / 15.0) <= 1 / 15.0
    assert pattern_demo("touchdowns", 2, fps=60.0).fps == 60.0


def test_dropped_runs_last_as_long_at_240_fps_as_at_30() -> None:
    demo = pattern_demo("fps240", 0).clean
    model = NoiseModel(gap_rate_per_s=2.0, gap_frames=(3, 6))
    noisy = apply_noise_with_events(demo, model, np.random.default_rng(0))[1]
    gap = np.zeros(demo.num_frames, dtype=bool)
    gap[noisy.gap_frames] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[0], gap.astype(int), [0]])))
    lengths = edges[1::2] - edges[::2]
    assert len(lengths) >= 5 and lengths.min() >= 3 * 8  # 3 frames at 30 fps = 24 at 240


@pytest.mark.parametrize("pattern", ["two_objects", "tilt130"])
def test_pattern_scene_compiles(pattern: str) -> None:
    d = pattern_demo(pattern, 0)
    compiled = compile_scene(d.scene)
    for name in d.clean.object_poses:
        assert mujoco.mj_name2id(compiled.model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0


def test_objects_are_in_the_robots_reach_except_at_the_drinks_peak() -> None:
    base = Pose()
    for pattern in FAST:
        d = pattern_demo(pattern, 2)
        for name, track in d.clean.object_poses.items():
            centre = track[:, :3] + [0.0, 0.0, 0.5 * KINDS[name].height_m]
            reachable = in_reach(centre, base)
            if pattern == "out_of_reach":
                assert not reachable.all() and reachable[0] and reachable[-1]
            else:
                assert reachable.all()
