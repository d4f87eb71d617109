"""``DemoBridgeEnv``: one Gymnasium env class for every scene and task.

Observations follow LeRobot's gym convention: a Dict with ``agent_pos`` (7 joint angles and the
gripper opening in metres), ``environment_state`` (position and wxyz quaternion of every object,
in scene order) and, for ``obs_type="pixels_agent_pos"``, ``pixels`` (camera name -> HxWx3
uint8) from the scene's cameras and the Panda's ``wrist`` camera. The observation bounds are
infinite: MuJoCo's joint limits are soft, and a joint pushed hard reads past its limit.

The action (``control.py``) is, by ``control_mode``, absolute joint targets (``joint_pos``, the
default), joint-target deltas (``joint_delta``) or a TCP pose delta solved by differential IK
(``ee_delta_pose``), then a gripper command in [0, 1] (0 = open, 80 mm; 1 = closed); with
``normalize_actions`` every value is in [-1, 1]. Values outside the action space are clipped
(``info["action_clipped"]`` says when). Each 20 Hz policy step runs 25 physics steps.

The reward (``rewards.py``) is the 0/1 success (``reward_type="sparse"``, the default) or a
staged dense reward in [0, 1] (``"dense"``), its stages in ``info["reward_terms"]``.

``static_object_poses`` (name -> 7-vector) moves the task's static objects and
``extra_objects`` (scene-file object mappings or ``ObjectSpec``s) adds objects, e.g.
distractors, to the task's scene (``demobridge_env.scene.edits``); graspable objects are
placed at reset (option ``object_poses``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from demobridge_env import rewards
from demobridge_env.control import denormalize, make_controller
from demobridge_env.env_spaces import (
    available_cameras,
    camera_size,
    check_action,
    check_options,
    choose_cameras,
    observation_space,
)
from demobridge_env.errors import (
    DemoBridgeError,
    InvalidStateError,
)
from demobridge_env.pose import Pose
from demobridge_env.rendering import LazyRenderer
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.compiler import compile_scene
from demobridge_env.scene.edits import ExtraObject, PoseLike, edit_scene
from demobridge_env.scene_view import SceneView
from demobridge_env.task import Task

ObsType = Literal["state", "pixels_agent_pos"]
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
SETTLE_S = 0.25
CLIP_REPORT_TOL = 1e-6  # info["action_clipped"] ignores float32 rounding at the bounds
# q: 7 joint angles; object_poses: {name: Pose or 7-vector}; gripper_opening_m: start closed
# on an object of this width (the gripper command is then "closed").
RESET_OPTIONS = (
    "q",
    "object_poses",
    "gripper_opening_m",
)  # physics time run at reset so objects come to rest before the first observation


@dataclass(frozen=True)
class EnvState:
    """A full snapshot: MuJoCo's integration state plus the env's own episode counters."""

    physics: NDArray[np.float64]
    success_held_s: float
    elapsed_steps: int
    task_memory: tuple[float, ...] = ()  # ``Task.memory()``; empty: a fresh episode


class DemoBridgeEnv(gym.Env[dict[str, Any], NDArray[np.float32]]):
    metadata = {"render_modes": ["rgb_array", "depth_array"], "render_fps": 20}

    def __init__(
        self,
        task: Task,
        *,
        obs_type: ObsType = "state",
        cameras: Sequence[str] | None = None,
        image_size: tuple[int, int] | None = None,
        render_mode: str | None = None,
        render_camera: str | None = None,
        control_hz: int = 20,
        terminate_on_success: bool = True,
        control_mode: str = "joint_pos",
        normalize_actions: bool = False,
        reward_type: str = "sparse",
        width: int | None = None,
        height: int | None = None,
        static_object_poses: Mapping[str, PoseLike] | None = None,
        extra_objects: Sequence[ExtraObject] | None = None,
    ) -> None:
        """``image_size`` (width, height) sizes the pixel observations; ``width`` and
        ``height`` (as in Gymnasium's MuJoCo envs) size ``render()`` and, without an
        ``image_size``, the pixel observations too. Unset, a camera's own resolution is used."""
        self._init_kwargs = dict(
            task=task,
            obs_type=obs_type,
            cameras=cameras,
            image_size=image_size,
            render_mode=render_mode,
            render_camera=render_camera,
            control_hz=control_hz,
            terminate_on_success=terminate_on_success,
            control_mode=control_mode,
            normalize_actions=normalize_actions,
            reward_type=reward_type,
            width=width,
            height=height,
            static_object_poses=static_object_poses,
            extra_objects=extra_objects,
        )
        self._render_size = check_options(
            obs_type, reward_type, normalize_actions, width, height, image_size, render_mode,
            self.metadata["render_modes"],
        )  # fmt: skip
        self.task_spec = task
        self.task = task.info.name
        self.task_description = task.info.description
        self.render_mode = render_mode
        self.obs_type = obs_type
        self.terminate_on_success = terminate_on_success
        self.reward_type = reward_type
        self.normalize_actions = normalize_actions

        self.compiled = compile_scene(edit_scene(task.scene(), static_object_poses, extra_objects))
        self.model = self.compiled.model
        self.data = mujoco.MjData(self.model)
        self.view = SceneView(self.compiled, self.data)

        physics_dt = self.model.opt.timestep
        self.n_substeps = round(1.0 / (control_hz * physics_dt))
        if self.n_substeps < 1 or abs(self.n_substeps * physics_dt * control_hz - 1.0) > 1e-6:
            raise DemoBridgeError(
                f"control_hz={control_hz} must divide the physics rate {1 / physics_dt:.0f} Hz"
            )
        self.control_dt = self.n_substeps * physics_dt
        self.metadata = {**self.metadata, "render_fps": control_hz}
        self.control_mode = control_mode
        self.controller = make_controller(control_mode, self.control_dt)

        self._arm_qpos = np.array([self.model.joint(n).qposadr[0] for n in pc.JOINT_NAMES])
        self._arm_qvel = np.array([self.model.joint(n).dofadr[0] for n in pc.JOINT_NAMES])
        self._finger_qpos = np.array(
            [self.model.joint(n).qposadr[0] for n in pc.FINGER_JOINT_NAMES]
        )
        self._arm_act = np.array([self.model.actuator(n).id for n in pc.ACTUATOR_NAMES[:-1]])
        self._grip_act = self.model.actuator(pc.ACTUATOR_NAMES[-1]).id
        self.object_names = tuple(o.name for o in self.compiled.spec.objects)
        self._object_bodies = np.array(
            [self.compiled.object_body_ids[n] for n in self.object_names], dtype=int
        )

        # The scene's cameras, then the robot's own (not in a default camera choice).
        self.available_cameras = available_cameras(self.compiled)
        self.camera_names = choose_cameras(self.compiled, obs_type, cameras)
        self._renderer = LazyRenderer(self.model)
        obs_size: tuple[int | None, int | None] | None = self._render_size
        if image_size is not None:
            obs_size = (int(image_size[0]), int(image_size[1]))
        self._image_sizes = {
            name: camera_size(self.model, name, obs_size) for name in self.camera_names
        }
        self.render_camera = render_camera or (
            self.compiled.camera_names[0] if self.compiled.camera_names else None
        )
        if self.render_camera is not None and self.render_camera not in self.available_cameras:
            raise DemoBridgeError(
                f"render_camera {self.render_camera!r} is not in the scene; "
                f"cameras: {', '.join(self.available_cameras)}"
            )

        # The controller's own units; with normalize_actions, [-1, 1] mapped onto them.
        self._native_low, self._native_high = self.controller.bounds()
        if normalize_actions:
            self._action_low = -np.ones_like(self._native_low)
            self._action_high = np.ones_like(self._native_high)
        else:
            self._action_low, self._action_high = self._native_low, self._native_high
        self.action_space = spaces.Box(
            low=self._action_low.astype(np.float32),
            high=self._action_high.astype(np.float32),
            dtype=np.float32,
        )
        self.action_names = self.controller.action_names
        self.observation_space = observation_space(self._image_sizes, len(self.object_names))
        self._success_held_s = -1.0
        self._elapsed_steps = 0
        self._has_reset = False

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        options = {**self.task_spec.default_reset_options(), **(options or {})}
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise DemoBridgeError(
                f"unknown reset option(s) {sorted(unknown)}; valid: {', '.join(RESET_OPTIONS)}"
            )
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        q_init = self.compiled.spec.robot.q_init
        q = np.asarray(options.get("q", q_init if q_init is not None else pc.Q_HOME), float)
        if q.shape != (pc.NUM_JOINTS,) or not np.all(np.isfinite(q)):
            raise DemoBridgeError(f"reset option 'q' must be 7 finite angles, got {q!r}")
        data.qpos[self._arm_qpos] = q
        data.ctrl[self._arm_act] = q
        opening = options.get("gripper_opening_m")
        if opening is None:
            data.qpos[self._finger_qpos] = pc.FINGER_MAX_M
            data.ctrl[self._grip_act] = pc.FINGER_MAX_M
        else:  # start holding something this wide, the gripper squeezing
            if not 0.0 <= float(opening) <= pc.GRIPPER_MAX_OPENING_M:
                raise DemoBridgeError(
                    f"reset option 'gripper_opening_m' must be in [0, "
                    f"{pc.GRIPPER_MAX_OPENING_M}], got {opening}"
                )
            data.qpos[self._finger_qpos] = float(opening) / 2
            data.ctrl[self._grip_act] = 0.0

        poses = self.task_spec.sample_initial_poses(self.np_random)
        poses.update(options.get("object_poses", {}))
        for name, pose in poses.items():
            self._set_object_pose(name, pose if isinstance(pose, Pose) else Pose.from_array(pose))
        mujoco.mj_forward(model, data)
        mujoco.mj_step(model, data, nstep=round(SETTLE_S / model.opt.timestep))
        data.time = 0.0
        mujoco.mj_forward(model, data)

        self._success_held_s = -1.0  # < 0: the success condition does not hold
        self._elapsed_steps = 0
        self._has_reset = True
        self.task_spec.reset_memory()
        success = self._update_success(0.0)
        return self._observation(), self._info(success)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if not self._has_reset:
            raise DemoBridgeError("call reset() before step()")
        act = check_action(action, self.action_names, self.control_mode)
        clipped = np.clip(act, self._action_low, self._action_high)
        was_clipped = bool(np.any(np.abs(clipped - act) > CLIP_REPORT_TOL))
        if self.normalize_actions:
            clipped = denormalize(clipped, self._native_low, self._native_high)
        q_target = self.controller.joint_targets(clipped[:-1], self.joint_targets())
        self.data.ctrl[self._arm_act] = np.clip(q_target, pc.Q_MIN, pc.Q_MAX)
        self.data.ctrl[self._grip_act] = pc.FINGER_MAX_M * (1.0 - clipped[-1])
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
        if not np.all(np.isfinite(self.data.qpos)):
            raise DemoBridgeError(
                f"physics diverged at t={self.data.time:.3f} s (non-finite qpos); "
                "the last action may have driven the arm into an impossible contact"
            )
        self._elapsed_steps += 1
        success = self._update_success(self.control_dt)
        terminated = bool(success and self.terminate_on_success)
        info = self._info(success)
        info["action_clipped"] = was_clipped
        reward = float(success)
        if self.reward_type == "dense":
            terms = rewards.dense_terms(self.task_spec, self.view, success)
            reward = terms.total
            info["reward_terms"] = terms.as_dict()
        return self._observation(), reward, terminated, False, info

    def render(self) -> NDArray[Any] | None:
        if self.render_mode is None:
            return None
        if self.render_camera is None:
            raise DemoBridgeError(f"scene {self.compiled.spec.name!r} has no camera to render")
        size = camera_size(self.model, self.render_camera, self._render_size)
        depth = self.render_mode == "depth_array"
        return self._renderer.render(self.data, self.render_camera, size, depth=depth)

    def close(self) -> None:
        self._renderer.close()

    def observe(self) -> dict[str, Any]:
        """The current observation (as ``reset``/``step`` return it), e.g. after ``set_state``."""
        return self._observation()

    def robot_q(self) -> NDArray[np.float64]:
        """The arm's 7 joint angles (rad), full precision."""
        return self.data.qpos[self._arm_qpos].copy()

    def joint_targets(self) -> NDArray[np.float64]:
        """The arm's 7 current joint-position targets (rad): what the delta modes add to."""
        return self.data.ctrl[self._arm_act].copy()

    # ------------------------------------------------------------------ state save / restore
    def get_state(self) -> EnvState:
        """Snapshot the full physics state (for backtracking with :meth:`set_state`)."""
        size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        physics = np.empty(size)
        mujoco.mj_getState(self.model, self.data, physics, STATE_SPEC)
        return EnvState(physics, self._success_held_s, self._elapsed_steps, self.task_spec.memory())

    def set_state(self, state: EnvState) -> None:
        expected = mujoco.mj_stateSize(self.model, STATE_SPEC)
        physics = np.asarray(state.physics, dtype=np.float64)
        if physics.shape != (expected,):
            raise InvalidStateError(
                f"physics state must have shape ({expected},) for this model, got {physics.shape}"
            )
        mujoco.mj_setState(self.model, self.data, physics, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        self._success_held_s = state.success_held_s
        self._elapsed_steps = state.elapsed_steps
        if state.task_memory:
            self.task_spec.restore_memory(tuple(state.task_memory))
        else:
            self.task_spec.reset_memory()
        self._has_reset = True

    # ------------------------------------------------------------------ internals
    def _set_object_pose(self, name: str, pose: Pose) -> None:
        adr = self.compiled.object_qpos_adr.get(name)
        if adr is None:
            graspable = ", ".join(self.compiled.object_qpos_adr) or "(none)"
            raise DemoBridgeError(
                f"cannot place {name!r}: it is not a graspable object; graspable: {graspable}"
            )
        self.data.qpos[adr : adr + 7] = pose.as_array()
        vadr = self.compiled.object_qvel_adr[name]
        self.data.qvel[vadr : vadr + 6] = 0.0

    def _update_success(self, dt: float) -> bool:
        """Evaluate the task's condition and how long it has held without a break.

        The hold time counts from the first step the condition is observed, so a 1 s hold at
        20 Hz needs 21 consecutive observations.
        """
        self.task_spec.observe(self.view, dt)
        holds = self.task_spec.success_condition(self.view)
        if not holds:
            self._success_held_s = -1.0
            return False
        self._success_held_s = (
            0.0 if self._success_held_s < 0 else self._success_held_s + self.control_dt
        )
        return self._success_held_s >= self.task_spec.info.success_hold_s - 1e-9

    def _observation(self) -> dict[str, Any]:
        data = self.data
        agent_pos = np.append(data.qpos[self._arm_qpos], data.qpos[self._finger_qpos].sum())
        env_state = np.concatenate(
            [data.xpos[self._object_bodies], data.xquat[self._object_bodies]], axis=1
        ).reshape(-1)
        obs: dict[str, Any] = {
            "agent_pos": agent_pos.astype(np.float32),
            "environment_state": env_state.astype(np.float32),
        }
        if self.camera_names:
            obs["pixels"] = {
                name: self._renderer.render(data, name, self._image_sizes[name])
                for name in self.camera_names
            }
        return obs

    def _info(self, success: bool) -> dict[str, Any]:
        return {"is_success": bool(success), "success_held_s": max(self._success_held_s, 0.0)}

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": self._init_kwargs,
            "state": self.get_state() if self._has_reset else None,
            "rng": self._np_random.bit_generator.state if self._np_random is not None else None,
        }

    def __setstate__(self, saved: dict[str, Any]) -> None:
        self.__init__(**saved["kwargs"])  # type: ignore[misc]
        if saved["rng"] is not None:
            self._np_random = np.random.default_rng()
            self._np_random.bit_generator.state = saved["rng"]
        if saved["state"] is not None:
            self.set_state(saved["state"])
