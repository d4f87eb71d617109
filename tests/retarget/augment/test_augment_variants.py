"""Variant sampling: reproducible, inside the reachable table area, no overlaps, clear errors."""

from __future__ import annotations

import itertools
import json
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest
import trimesh

from demobridge_env.demo import Demo
from demobridge_env.demo_io import validate_demo
from demobridge_env.errors import DemoBridgeError, InvalidConfigError, UnknownEnvError
from demobridge_env.pose import Pose
from demobridge_env.registration import make
from demobridge_env.robot.reach import REACH_MAX_M, SHOULDER_M, in_reach
from retarget.augment import Augmenter, AugmentError, AugmentOptions, PlacementError, make_variants
from retarget.augment.footprint import object_extent
from retarget.augment.keepout import gripper_radius_m
from retarget.augment.region import base_radius_m
from retarget.augment.rigid import Rigid
from retarget.augment.transfer import plan_transfer
from tasks.registry import make_task

GAP_M = 0.03


def _radius(task: str) -> dict[str, float]:
    return {o.name: object_extent(o).radius_m for o in make_task(task).scene().objects}


def _assert_same(a: Demo, b: Demo) -> None:
    np.testing.assert_array_equal(a.hand_keypoints, b.hand_keypoints)
    np.testing.assert_array_equal(a.wrist_pose, b.wrist_pose)
    for name in a.object_poses:
        np.testing.assert_array_equal(a.object_poses[name], b.object_poses[name])


def v_copy(v, name: str) -> str:
    """The scene object a distractor copies (itself for the scene's own objects)."""
    for d in v.params["distractors"]:
        if d["name"] == name:
            return d["copy_of"]
    return name


def _height(task: str, name: str) -> float:
    return object_extent(make_task(task).scene().object(name)).height_m


def test_same_seed_same_variants_and_each_variant_regenerates_alone(noisy_demos) -> None:
    demo = noisy_demos["cup_stack"]
    options = AugmentOptions(variants=4, seed=11, move_support=True, distractors=1)
    first, again = (
        make_variants("cup_stack", demo, options),
        make_variants("cup_stack", demo, options),
    )
    for a, b in zip(first, again, strict=True):
        _assert_same(a.demo, b.demo)
        assert a.params == b.params and a.env_kwargs == b.env_kwargs and a.seed == b.seed
    alone = Augmenter("cup_stack", demo, options).variant(3)
    _assert_same(alone.demo, first[3].demo)
    assert [v.index for v in first] == [0, 1, 2, 3]
    other = make_variants("cup_stack", demo, replace(options, seed=12))
    starts = {v.params["objects"]["cup_large"]["start"][0] for v in first + other}
    assert len(starts) == 8  # every variant somewhere else


@pytest.mark.parametrize("task", ["mug_on_plate", "cup_stack", "pour_milk"])
def test_starts_lie_in_reach_on_the_table_in_front_and_never_overlap(task, noisy_demos) -> None:
    radius = _radius(task)
    options = AugmentOptions(variants=12, seed=5, move_support=True, distractors=2, min_gap_m=GAP_M)
    table = make_task(task).scene().table
    half = np.asarray(table.size_xy_m) / 2
    for v in make_variants(task, noisy_demos[task], options):
        assert set(v.moved) == set(radius)  # held and target objects alike
        names = list(v.object_poses)
        assert len(names) == len(radius) + 2
        radii = {n: radius.get(n) or radius[v_copy(v, n)] for n in names}
        for n in names:
            xy = v.object_poses[n].position[:2]
            r = radii[n]
            dz = SHOULDER_M - (table.height_m + 0.5 * _height(task, v_copy(v, n)))
            dist = float(np.hypot(*xy))
            assert base_radius_m() + r + GAP_M <= dist <= np.sqrt(REACH_MAX_M**2 - dz**2), n
            assert xy[0] >= 0.0, n  # in front of the base
            assert np.all(np.abs(xy - table.center_xy_m) <= half - r + 1e-9), n
        for a, b in itertools.combinations(names, 2):
            d = np.hypot(*(v.object_poses[a].position[:2] - v.object_poses[b].position[:2]))
            assert d >= radii[a] + radii[b] + GAP_M - 1e-9, (a, b)
        validate_demo(v.demo)


def test_yaw_stays_in_its_range_and_objects_stay_upright(noisy_demos) -> None:
    options = AugmentOptions(variants=10, seed=2, yaw_range_rad=(-0.3, 0.2))
    yaws = []
    for v in make_variants("mug_on_plate", noisy_demos["mug_on_plate"], options):
        yaws.append(v.params["objects"]["mug"]["yaw_rad"])
        R = v.object_poses["mug"].rotation_matrix()
        assert R[2, 2] > np.cos(np.deg2rad(5))
        assert not v.params["objects"]["plate"]["moved"]
    assert min(yaws) >= -0.3 - 1e-6 and max(yaws) <= 0.2 + 1e-6 and np.ptp(yaws) > 0.2


def test_pour_set_down_spot_is_kept_free(noisy_demos) -> None:
    """The carton is set down where the demo set it down (the world): nothing may stand there."""
    demo = noisy_demos["pour_milk"]
    radius = _radius("pour_milk")
    set_down = demo.object_poses["carton"][-1, :2]
    options = AugmentOptions(variants=10, seed=9, move_support=True, distractors=3)
    for v in make_variants("pour_milk", demo, options):
        for n, pose in v.object_poses.items():
            if n != "carton":
                r = radius[v_copy(v, n)]
                assert np.hypot(*(pose.position[:2] - set_down)) >= r + radius["carton"], n


def test_moved_plate_and_distractors_reach_the_env(noisy_demos) -> None:
    options = AugmentOptions(variants=1, seed=4, move_support=True, distractors=2)
    (v,) = make_variants("mug_on_plate", noisy_demos["mug_on_plate"], options)
    assert v.params["objects"]["plate"]["moved"]
    env = make("demobridge/MugOnPlate-v0", **v.env_kwargs).unwrapped
    env.reset(seed=0)
    np.testing.assert_allclose(
        env.view.object_position("plate"), v.object_poses["plate"].position, atol=1e-9
    )
    for d in v.params["distractors"]:
        got = env.view.object_position(d["name"])
        np.testing.assert_allclose(got[:2], v.object_poses[d["name"]].position[:2], atol=5e-3)
    # The demo's plate track moved with it; the scene of the variant agrees.
    np.testing.assert_allclose(
        np.nanmedian(v.demo.object_poses["plate"][:, :2], axis=0),
        v.object_poses["plate"].position[:2],
        atol=5e-3,
    )
    assert v.scene.object("plate").T_world_object.position == pytest.approx(
        v.object_poses["plate"].position
    )
    env.close()


def test_distractors_from_a_mesh_file(noisy_demos, tmp_path) -> None:
    path = tmp_path / "block.obj"
    trimesh.creation.box(extents=(0.05, 0.04, 0.06)).export(path)
    options = AugmentOptions(variants=2, seed=1, distractors=2, distractor_meshes=(path,))
    for v in make_variants("cup_stack", noisy_demos["cup_stack"], options):
        extra = v.env_kwargs["extra_objects"]
        assert [e["name"] for e in extra] == ["distractor_0", "distractor_1"]
        assert all(d["copy_of"] == str(path) for d in v.params["distractors"])
        spec = v.scene.object("distractor_0")
        assert spec.parts[0].mesh == path.resolve()
        # The block (6 cm tall, centred on its origin) stands on the table.
        lowest = spec.T_world_object.position[2] + spec.parts[0].T_object_part.position[2] - 0.03
        assert lowest == pytest.approx(0.0)
        env = make("demobridge/CupStack-v0", **v.env_kwargs).unwrapped
        assert env.object_names[-2:] == ("distractor_0", "distractor_1")
        env.close()


def test_bad_options_name_the_problem() -> None:
    with pytest.raises(InvalidConfigError, match=r"variants must be in \[1, .*got 0"):
        AugmentOptions(variants=0)
    with pytest.raises(InvalidConfigError, match="yaw_range_rad") as info:
        AugmentOptions(yaw_range_rad=(1.0, -1.0), min_gap_m=-1, distractor_meshes=("/nope.obj",))
    assert "min_gap_m" in str(info.value) and "/nope.obj" in str(info.value)
    assert issubclass(InvalidConfigError, DemoBridgeError)


def test_bad_input_errors_list_the_valid_choices(noisy_demos) -> None:
    demo = noisy_demos["mug_on_plate"]
    with pytest.raises(AugmentError, match=r"unknown object.*'bowl'.*objects in scene.*mug, plate"):
        make_variants("mug_on_plate", demo, AugmentOptions(objects=("bowl",)))
    with pytest.raises(UnknownEnvError, match="mug_on_plate, cup_stack, pour_milk"):
        make_variants("stack_blocks", demo, AugmentOptions())
    crowded = AugmentOptions(distractors=16, min_gap_m=0.1, max_tries=7)
    with pytest.raises(PlacementError, match=r"no placement of mug in 7 tries.*no free spot for a"):
        make_variants("mug_on_plate", demo, crowded)
    with pytest.raises(PlacementError, match="no reachable table area"):
        make_variants("mug_on_plate", demo, AugmentOptions(reach_margin_m=0.4))
    with pytest.raises(DemoBridgeError, match="not in the scene"):
        make_variants("cup_stack", demo, AugmentOptions())  # a mug_on_plate demo
    stack = noisy_demos["cup_stack"]
    untracked = replace(
        stack,
        object_poses={"cup_large": stack.object_poses["cup_large"]},
        object_valid={"cup_large": stack.object_valid["cup_large"]},
    )
    with pytest.raises(
        AugmentError, match=r"cannot move \['cup_small'\].*tracked objects: cup_large"
    ):
        make_variants("cup_stack", untracked, AugmentOptions(objects=("cup_small",)))


def test_a_hand_moved_out_of_reach_is_rejected(noisy_demos) -> None:
    demo = noisy_demos["cup_stack"]
    augmenter = Augmenter("cup_stack", demo, AugmentOptions(variants=1))
    start = augmenter.start["cup_large"]
    far = Pose(start.position + np.array([0.5, 0.0, 0.0]), start.quat_wxyz)
    near = Pose(start.position + np.array([0.02, 0.0, 0.0]), start.quat_wxyz)
    plan = augmenter.events.cleaned, augmenter.segments
    problem = augmenter.reach.problem(
        plan_transfer(*plan, {"cup_large": Rigid.between(start, far)})
    )
    assert problem is not None and "out of the arm's reach" in problem and "cup_large" in problem
    assert (
        augmenter.reach.problem(plan_transfer(*plan, {"cup_large": Rigid.between(start, near)}))
        is None
    )
    # Every variant it keeps has the wrist and the pinch point in reach at the grasp.
    g = augmenter.segments[0].grasp_frame
    for v in make_variants("cup_stack", demo, AugmentOptions(variants=8, seed=3)):
        hand = v.demo.hand_keypoints[g - 3 : g + 4]
        ok = v.demo.hand_valid[g - 3 : g + 4]
        assert in_reach(hand[ok][:, [4, 8]].mean(axis=1), Pose()).all()
        assert in_reach(hand[ok][:, 0], Pose()).all()


def test_a_scene_spec_or_an_env_works_like_the_task_name(noisy_demos) -> None:
    demo = noisy_demos["cup_stack"]
    options = AugmentOptions(variants=2, seed=8, move_support=True)
    by_name = make_variants("cup_stack", demo, options)
    by_spec = make_variants(make_task("cup_stack").scene(), demo, options)
    env = make("demobridge/CupStack-v0")
    by_env = make_variants(env, demo, options)
    env.close()
    for a, b, c in zip(by_name, by_spec, by_env, strict=True):
        _assert_same(a.demo, b.demo)
        _assert_same(a.demo, c.demo)
        # The variant's scene has every object where the variant starts it.
        for name, pose in b.object_poses.items():
            got = b.scene.object(name).T_world_object.position
            np.testing.assert_allclose(got, pose.position, atol=1e-12)


def test_params_and_env_kwargs_are_json(noisy_demos) -> None:
    options = AugmentOptions(variants=2, seed=6, move_support=True, distractors=2)
    for v in make_variants("mug_on_plate", noisy_demos["mug_on_plate"], options):
        assert json.loads(json.dumps(v.params)) == v.params
        kwargs = json.loads(json.dumps(v.env_kwargs))
        env = make("demobridge/MugOnPlate-v0", **kwargs).unwrapped
        assert env.object_names == ("mug", "plate", "distractor_0", "distractor_1")
        env.close()
        with pytest.raises(FrozenInstanceError):
            v.index = 3  # type: ignore[misc]


def test_distractors_keep_out_of_the_grippers_way(clean_demos) -> None:
    demo, truth = clean_demos["cup_stack"]
    g, r = truth.grasp_frame["cup_large"], truth.release_frame["cup_large"]
    radius = _radius("cup_stack")
    assert 0.1 < gripper_radius_m() < 0.2  # the Panda's hand is about 0.2 m across
    options = AugmentOptions(variants=6, seed=2, move_support=True, distractors=3)
    for v in make_variants("cup_stack", demo, options):
        pinch = v.demo.hand_keypoints[[g, r]][:, [4, 8]].mean(axis=1)
        for d in v.params["distractors"]:
            xy = v.object_poses[d["name"]].position[:2]
            gaps = np.hypot(*(pinch[:, :2] - xy).T) - radius[d["copy_of"]]
            assert gaps.min() >= gripper_radius_m(), d["name"]
