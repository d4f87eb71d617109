"""Scene edits at env construction: a static object moved, extra objects added."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.registration import make
from demobridge_env.scene.edits import edit_scene
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from tasks.mug_on_plate import MugOnPlate

PLATE_POSE = [0.42, 0.27, 0.0, np.cos(0.3), 0.0, 0.0, np.sin(0.3)]
BOX = {
    "name": "box_1",
    "shape": {"type": "box", "size": [0.02, 0.02, 0.02]},
    "pose": {"position": [0.3, -0.28, 0.02]},
    "mass_kg": 0.1,
}


def test_no_edits_return_the_spec_itself() -> None:
    spec = MugOnPlate().scene()
    assert edit_scene(spec) is spec
    assert edit_scene(spec, {}, []) is spec


def test_static_object_moved_and_extra_objects_added_in_order() -> None:
    spec = MugOnPlate().scene()
    cube = ObjectSpec(
        "cube", (PartSpec("box", size=(0.01, 0.01, 0.01)),), Pose(np.array([0.3, 0.3, 0.01])), 0.05
    )
    edited = edit_scene(spec, {"plate": PLATE_POSE}, [BOX, cube])
    assert [o.name for o in edited.objects] == ["mug", "plate", "box_1", "cube"]
    np.testing.assert_allclose(edited.object("plate").T_world_object.as_array(), PLATE_POSE)
    np.testing.assert_allclose(
        edited.object("mug").T_world_object.as_array(), spec.object("mug").T_world_object.as_array()
    )
    assert edited.object("box_1").graspable and edited.object("cube").mass_kg == 0.05


def test_env_builds_the_edited_scene_and_keeps_it_through_reset_and_pickling() -> None:
    env = make(
        "demobridge/MugOnPlate-v0", static_object_poses={"plate": PLATE_POSE}, extra_objects=[BOX]
    ).unwrapped
    obs, _ = env.reset(seed=0)
    assert env.object_names == ("mug", "plate", "box_1")
    state = obs["environment_state"].reshape(-1, 7)
    np.testing.assert_allclose(state[1, :3], PLATE_POSE[:3], atol=1e-6)
    np.testing.assert_allclose(state[2, :2], BOX["pose"]["position"][:2], atol=2e-3)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.object_names == env.object_names
    np.testing.assert_allclose(clone.view.object_position("plate"), PLATE_POSE[:3], atol=1e-6)


def test_default_env_is_unchanged() -> None:
    env = make("demobridge/MugOnPlate-v0").unwrapped
    env.reset(seed=0)
    assert env.object_names == ("mug", "plate")
    np.testing.assert_allclose(
        env.view.object_position("plate"), MugOnPlate.plate_pose.position, atol=1e-9
    )


def test_bad_edits_are_all_reported_by_name() -> None:
    spec = MugOnPlate().scene()
    with pytest.raises(InvalidSceneError) as info:
        edit_scene(spec, {"mug": PLATE_POSE, "bowl": PLATE_POSE, "plate": [0.0, 1.0]})
    text = str(info.value)
    assert "'mug' is graspable" in text and "object_poses" in text
    assert "no static object 'bowl'; static objects: plate" in text
    assert "static_object_poses['plate']" in text and "7 elements" in text


def test_an_extra_object_that_clashes_or_sinks_is_an_invalid_scene() -> None:
    spec = MugOnPlate().scene()
    clash = {**BOX, "name": "mug"}
    sunk = {**BOX, "name": "sunk", "pose": {"position": [0.3, 0.3, -0.2]}}
    with pytest.raises(InvalidSceneError) as info:
        edit_scene(spec, extra_objects=[clash, sunk])
    assert "mug" in str(info.value) and "objects[3]" in str(info.value)
    with pytest.raises(InvalidSceneError, match="expected an ObjectSpec or a mapping"):
        edit_scene(spec, extra_objects=["box"])  # type: ignore[list-item]
