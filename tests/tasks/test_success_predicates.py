"""Each task's success predicate accepts a real success and rejects near misses.

Objects are placed by reset options and the physics settles them, so 'success' here is a
physical resting state, not a hand-written observation.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import demobridge_env  # noqa: F401
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.pose import Pose
from tasks import cup_stack, mug_on_plate

OUT_OF_WAY_Q = np.array([0.0, -1.2, 0.0, -2.8, 0.0, 1.6, 0.785])


def tilted(position: list[float], angle_deg: float) -> Pose:
    half = np.deg2rad(angle_deg) / 2
    return Pose(np.array(position), np.array([np.cos(half), np.sin(half), 0.0, 0.0]))


def settle(env_id: str, poses: dict[str, Pose], steps: int = 20) -> tuple[DemoBridgeEnv, bool]:
    env: DemoBridgeEnv = gym.make(env_id).unwrapped
    env.reset(seed=0, options={"q": OUT_OF_WAY_Q, "object_poses": poses})
    action = np.append(OUT_OF_WAY_Q, 0.0).astype(np.float32)
    success = False
    for _ in range(steps):
        *_, info = env.step(action)
        success = info["is_success"]
    return env, success


PLATE_TOP = mug_on_plate.PLATE_THICKNESS_M
PLATE_XY = mug_on_plate.MugOnPlate.plate_pose.position[:2].tolist()


def test_mug_resting_on_plate_is_success() -> None:
    _, success = settle("demobridge/MugOnPlate-v0", {"mug": tilted([*PLATE_XY, PLATE_TOP], 0)})
    assert success


@pytest.mark.parametrize(
    "mug_pose",
    [
        pytest.param(tilted([*PLATE_XY, PLATE_TOP + 0.03], 90), id="lying-on-its-side"),
        pytest.param(tilted([PLATE_XY[0] + 0.14, PLATE_XY[1], 0.0], 0), id="beside-the-plate"),
        pytest.param(tilted([0.45, -0.2, 0.0], 0), id="still-at-start"),
    ],
)
def test_mug_near_misses_are_not_success(mug_pose: Pose) -> None:
    _, success = settle("demobridge/MugOnPlate-v0", {"mug": mug_pose})
    assert not success


def test_mug_falling_onto_plate_is_not_success_until_it_rests() -> None:
    # Dropped from 0.6 m: after reset's 0.25 s of settling it is still falling, upright,
    # right above the plate; it lands and comes to rest a few steps later.
    env, _ = settle("demobridge/MugOnPlate-v0", {"mug": tilted([*PLATE_XY, 0.6], 0)}, steps=0)
    assert env.view.object_speed("mug")[0] > 1.0
    assert not mug_on_plate.MugOnPlate().success_condition(env.view)


def cup_on_cup(dx: float = 0.0, tilt_deg: float = 0.0) -> dict[str, Pose]:
    small = [0.52, 0.14, 0.0]
    z = cup_stack.SMALL_HEIGHT_M + 0.001
    if tilt_deg > 90:  # upside down: the frame origin (the cup's bottom) is now on top
        z += cup_stack.LARGE_HEIGHT_M
    return {
        "cup_small": tilted(small, 0),
        "cup_large": tilted([small[0] + dx, small[1], z], tilt_deg),
    }


def test_cup_seated_on_smaller_cup_is_success() -> None:
    _, success = settle("demobridge/CupStack-v0", cup_on_cup())
    assert success


def test_cup_stack_near_misses_are_not_success() -> None:
    side_by_side = {
        "cup_small": tilted([0.52, 0.14, 0.0], 0),
        "cup_large": tilted([0.52, 0.05, 0.0], 0),
    }
    _, success = settle("demobridge/CupStack-v0", side_by_side)
    assert not success
    # Upside-down on top: axes opposed.
    _, success = settle("demobridge/CupStack-v0", cup_on_cup(tilt_deg=180))
    assert not success
