"""A rollout's executed actions written in any control mode (``demobridge_env.control``).

A rollout records joint-position targets (``joint_pos``). What the env executed is each target
as the recorder stepped it (float32) and clipped to the joint limits, starting from the targets
the reset left in ``ctrl``. From those, exactly:

``joint_pos``      the executed targets ``a_t``;
``joint_delta``    ``a_t - a_{t-1}``, with ``a_{-1}`` the targets after reset;
``ee_delta_pose``  the TCP pose change from ``FK(a_{t-1})`` to ``FK(a_t)`` (translation and
                   rotation vector, robot base frame), as ``control.ee_delta_between`` gives it;

then the gripper command, and with ``normalize`` everything mapped onto [-1, 1]. Replaying
the result in an env of that ``control_mode`` reproduces the rollout: exactly up to float32
rounding for the joint modes, and for ``ee_delta_pose`` up to the IK tolerance, with the arm's
null-space posture (its elbow) free to differ, since a TCP pose does not fix it.

A step whose change exceeds the mode's bounds (e.g. a scripted IK flipping the elbow by
0.6 rad in one step, past ``DQ_MAX * control_dt``) cannot be written: ``convert_actions``
raises ``ActionConversionError`` listing every such step.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import NDArray

from demobridge_env.control import (
    EeDeltaPose,
    ee_delta_between,
    make_controller,
    normalize,
)
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.robot import panda_constants as pc
from export.errors import ExportError
from retarget.rollout import Rollout

BOUND_TOL = 1e-9
MAX_STEPS_LISTED = 10
NORMALIZED_SUFFIX = "_normalized"


class ActionConversionError(ExportError, ValueError):
    """A rollout's actions cannot be written in the asked control mode (steps listed)."""


def action_names(control_mode: str, normalized: bool = False) -> tuple[str, ...]:
    """The names of the action's values in ``control_mode`` (suffixed when normalised)."""
    names = make_controller(control_mode, 1.0).action_names
    return tuple(n + NORMALIZED_SUFFIX for n in names) if normalized else names


def initial_joint_targets(
    rollout: Rollout, env: DemoBridgeEnv | None = None
) -> NDArray[np.float64]:
    """The joint targets (7,) in the rollout's state after reset (MuJoCo's ``ctrl``)."""
    own = env is None
    if env is None:
        env = cast(DemoBridgeEnv, rollout.make_env(obs_type="state").unwrapped)
    try:
        env.set_state(rollout.state(0))
        return env.joint_targets()
    finally:
        if own:
            env.close()


def executed_targets(rollout: Rollout) -> NDArray[np.float64]:
    """The joint targets the env executed, ``(N, 7)``: float32 as stepped, within the limits."""
    stepped = rollout.actions[:, : pc.NUM_JOINTS].astype(np.float32).astype(np.float64)
    return np.clip(stepped, pc.Q_MIN, pc.Q_MAX)


def convert_actions(
    rollout: Rollout,
    control_mode: str,
    *,
    normalized: bool = False,
    env: DemoBridgeEnv | None = None,
) -> NDArray[np.float64]:
    """The rollout's actions in ``control_mode``, ``(N, D)``; ``env`` (of the rollout's id and
    kwargs) is used to read the targets after reset, else one is made."""
    controller = make_controller(control_mode, rollout.control_dt)
    targets = executed_targets(rollout)
    gripper = np.clip(rollout.actions[:, -1].astype(np.float32).astype(np.float64), 0.0, 1.0)
    if control_mode == "joint_pos":
        arm = targets
    else:
        previous = np.vstack([initial_joint_targets(rollout, env), targets[:-1]])
        if control_mode == "joint_delta":
            arm = targets - previous
        else:
            ee = cast(EeDeltaPose, controller)
            arm = np.array(
                [
                    ee_delta_between(ee.tcp_pose(q_from), ee.tcp_pose(q_to))
                    for q_from, q_to in zip(previous, targets, strict=True)
                ]
            ).reshape(-1, 6)
    actions = np.column_stack([arm, gripper])
    low, high = controller.bounds()
    _check_bounds(actions, low, high, controller.action_names, control_mode)
    return normalize(actions, low, high) if normalized else actions


def _check_bounds(
    actions: NDArray[np.float64],
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    names: tuple[str, ...],
    control_mode: str,
) -> None:
    outside = (actions < low - BOUND_TOL) | (actions > high + BOUND_TOL)
    steps = np.flatnonzero(outside.any(axis=1))
    if not len(steps):
        return
    lines = []
    for t in steps[:MAX_STEPS_LISTED]:
        bad = ", ".join(
            f"{names[j]} = {actions[t, j]:.4g} outside [{low[j]:.4g}, {high[j]:.4g}]"
            for j in np.flatnonzero(outside[t])
        )
        lines.append(f"step {t}: {bad}")
    more = (
        f"; and {len(steps) - MAX_STEPS_LISTED} more step(s)"
        if len(steps) > MAX_STEPS_LISTED
        else ""
    )
    raise ActionConversionError(
        f"cannot write this rollout's actions in control_mode={control_mode!r}: "
        f"{len(steps)} step(s) exceed the mode's bounds: " + "; ".join(lines) + more
    )
