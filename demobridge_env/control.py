"""Control modes: how an action becomes the arm's joint-position targets.

Every mode ends in the same place: targets for the 7 joint position servos, clipped to the
joint limits, held for one control step. The last action value is always the gripper command
in [0, 1] (0 open, 1 closed). The arm part of the action is, by mode:

``joint_pos`` (7)
    absolute joint targets (rad), within ``[Q_MIN, Q_MAX]``.
``joint_delta`` (7)
    a change of the joint targets (rad) from the previous step's targets (at reset: the joint
    angles), at most ``DQ_MAX * control_dt`` per joint: what each joint can follow in one step.
``ee_delta_pose`` (6)
    a change of the TCP target pose from the TCP pose of the previous step's joint targets:
    a translation (m, at most ``EE_MAX_TRANSLATION_M`` per axis) and a rotation vector (rad, at
    most ``EE_MAX_ROTATION_RAD`` per component), both in the robot base frame (body ``link0``);
    the rotation turns the TCP about its own origin. mink's differential IK solves for the joint
    targets, iterated from the previous targets until the TCP error is below ``IK_TOL_M`` and
    ``IK_TOL_RAD`` (or after ``IK_MAX_ITERATIONS``: an unreachable target gets the nearest pose
    the joint limits allow).

The deltas are taken from the *targets*, not the measured joint angles (ManiSkill calls this
``pd_joint_target_delta_pos`` and ``pd_ee_target_delta_pose``): a joint that lags its target in
contact (1.2 rad behind in one retargeted pour) does not make the deltas unbounded, and a
rollout converts to deltas that sum back to its exact targets. The targets live in MuJoCo's
``ctrl``, so they are part of every ``get_state`` snapshot.

With ``normalize_actions`` the action space is ``[-1, 1]`` in every dimension, mapped affinely
onto the bounds above (and onto [0, 1] for the gripper).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import mink
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_panda_model

EE_MAX_TRANSLATION_M = 0.1  # per control step and axis (ManiSkill's pd_ee_delta_pose bound)
EE_MAX_ROTATION_RAD = 0.5  # per control step and rotation-vector component (robosuite's OSC)
IK_TOL_M = 1e-6
IK_TOL_RAD = 1e-6
IK_MAX_ITERATIONS = 20
IK_DAMPING = 1e-8  # solve_ik's damping on the joint step (the task adds its own LM damping)
GRIPPER_NAME = "gripper_command"


class Controller(ABC):
    """Maps the arm part of an action to joint targets."""

    name: ClassVar[str]
    arm_names: ClassVar[tuple[str, ...]]  # one name per arm action value

    def __init__(self, control_dt_s: float) -> None:
        self.control_dt_s = control_dt_s

    @abstractmethod
    def arm_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(low, high) of the arm part of the (unnormalised) action."""

    @abstractmethod
    def joint_targets(
        self, arm_action: NDArray[np.float64], q_target: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The new joint targets (7,) from a clipped arm action and the current targets."""

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(low, high) of the whole unnormalised action, the gripper command last."""
        low, high = self.arm_bounds()
        return np.append(low, 0.0), np.append(high, 1.0)

    @property
    def action_names(self) -> tuple[str, ...]:
        return (*self.arm_names, GRIPPER_NAME)


class JointPosition(Controller):
    name = "joint_pos"
    arm_names = tuple(f"{j}_target" for j in pc.JOINT_NAMES)

    def arm_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return pc.Q_MIN.copy(), pc.Q_MAX.copy()

    def joint_targets(
        self, arm_action: NDArray[np.float64], q_target: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        return np.asarray(arm_action, dtype=np.float64).copy()


class JointDelta(Controller):
    name = "joint_delta"
    arm_names = tuple(f"{j}_delta" for j in pc.JOINT_NAMES)

    def arm_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        max_delta = pc.DQ_MAX * self.control_dt_s
        return -max_delta, max_delta

    def joint_targets(
        self, arm_action: NDArray[np.float64], q_target: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        return np.clip(q_target + arm_action, pc.Q_MIN, pc.Q_MAX)


class EeDeltaPose(Controller):
    name = "ee_delta_pose"
    arm_names = ("tcp_dx", "tcp_dy", "tcp_dz", "tcp_drx", "tcp_dry", "tcp_drz")

    def __init__(self, control_dt_s: float) -> None:
        super().__init__(control_dt_s)
        # The standalone Panda: its world frame is the robot base frame (link0).
        self.model = load_panda_model()
        self.configuration = mink.Configuration(self.model)
        self.tcp_task = mink.FrameTask(
            pc.TCP_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-6
        )
        self.limits: list[mink.Limit] = [mink.ConfigurationLimit(self.model)]
        self._arm = np.array([self.model.joint(n).qposadr[0] for n in pc.JOINT_NAMES])
        self._q = self.model.qpos0.copy()
        for name in pc.FINGER_JOINT_NAMES:
            self._q[self.model.joint(name).qposadr[0]] = pc.FINGER_MAX_M
        self.last_iterations = 0  # IK steps taken by the last joint_targets call

    def arm_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        high = np.array([EE_MAX_TRANSLATION_M] * 3 + [EE_MAX_ROTATION_RAD] * 3)
        return -high, high

    def tcp_pose(self, q: NDArray[np.float64]) -> mink.SE3:
        """``T_base_tcp`` at joint angles ``q`` (7,), from the MJCF (as the servos see it)."""
        self._set(q)
        return self.configuration.get_transform_frame_to_world(pc.TCP_SITE, "site")

    def joint_targets(
        self, arm_action: NDArray[np.float64], q_target: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        T_base_tcp = self.tcp_pose(q_target)
        self.tcp_task.set_target(apply_ee_delta(T_base_tcp, arm_action))
        self.last_iterations = 0
        while self.last_iterations < IK_MAX_ITERATIONS:
            error = self.tcp_task.compute_error(self.configuration)
            if np.linalg.norm(error[:3]) < IK_TOL_M and np.linalg.norm(error[3:]) < IK_TOL_RAD:
                break
            self.last_iterations += 1
            step = mink.solve_ik(
                self.configuration,
                [self.tcp_task],
                1.0,  # dt = 1: the "velocity" is the joint step itself
                solver="daqp",
                damping=IK_DAMPING,
                limits=self.limits,
            )
            self.configuration.integrate_inplace(step, 1.0)
        return np.clip(self.configuration.q[self._arm], pc.Q_MIN, pc.Q_MAX)

    def _set(self, q: NDArray[np.float64]) -> None:
        self._q[self._arm] = q
        self.configuration.update(self._q)


def apply_ee_delta(T_base_tcp: mink.SE3, delta: NDArray[np.float64]) -> mink.SE3:
    """The TCP pose moved by ``delta`` = (translation (3,), rotation vector (3,)), base frame."""
    delta = np.asarray(delta, dtype=np.float64)
    rotation = mink.SO3.exp(delta[3:]) @ T_base_tcp.rotation()
    return mink.SE3.from_rotation_and_translation(rotation, T_base_tcp.translation() + delta[:3])


def ee_delta_between(T_from: mink.SE3, T_to: mink.SE3) -> NDArray[np.float64]:
    """The ``delta`` (6,) with ``apply_ee_delta(T_from, delta) == T_to``."""
    rotation = T_to.rotation() @ T_from.rotation().inverse()
    return np.concatenate([T_to.translation() - T_from.translation(), rotation.log()])


CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (JointPosition, JointDelta, EeDeltaPose)
}
CONTROL_MODES: tuple[str, ...] = tuple(CONTROLLERS)


def make_controller(control_mode: str, control_dt_s: float) -> Controller:
    """The controller of ``control_mode``; an unknown mode lists the valid ones."""
    if control_mode not in CONTROLLERS:
        raise DemoBridgeError(
            f"control_mode must be one of {', '.join(CONTROL_MODES)}, got {control_mode!r}"
        )
    return CONTROLLERS[control_mode](control_dt_s)


def normalize(
    action: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``action`` in ``[low, high]`` mapped affinely onto ``[-1, 1]``."""
    return 2.0 * (np.asarray(action, dtype=np.float64) - low) / (high - low) - 1.0


def denormalize(
    action: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The inverse of :func:`normalize`: ``[-1, 1]`` onto ``[low, high]``."""
    return low + (np.asarray(action, dtype=np.float64) + 1.0) * 0.5 * (high - low)
