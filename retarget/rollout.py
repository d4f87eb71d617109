"""``Rollout``: the committed env steps of a retargeted demonstration, and its file format.

A rollout holds everything needed to replay and to export it: the env id and kwargs, the reset
seed and options, the full physics state after reset and after every step, the observations
(``agent_pos``, ``environment_state``), the actions, rewards and ``is_success`` flags, and the
phase each step belongs to. Images are not stored: an exporter re-renders any camera from the
physics states, which reproduce the scene exactly.

Only committed steps are in a rollout: the coordinator truncates its recorder back to the last
commit when it backtracks. ``validated`` is True only when every phase passed its checks and
the task's success predicate held at the end.

File: ``rollout.npz`` (``format_version: 1``) with a JSON ``header`` and the arrays below
(``N`` steps, ``S`` physics-state size)::

    physics            (N+1, S)  float64  MuJoCo integration state; row 0 is after reset
    agent_pos          (N+1, 8)  float64  joints (rad) and gripper opening (m)
    environment_state  (N+1, 7K) float64  object positions and wxyz quaternions, scene order
    actions            (N, 8)    float64  joint targets and gripper command in [0, 1]
    rewards            (N,)      float64
    successes          (N,)      bool     info["is_success"] after each step
    phase              (N,)      int64    index into header.phase_names
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from demobridge_env.env import DemoBridgeEnv, EnvState
from demobridge_env.errors import DemoBridgeError

ROLLOUT_FORMAT_VERSION = 1
ROLLOUT_FILE = "rollout.npz"
_ARRAYS = ("physics", "agent_pos", "environment_state", "actions", "rewards", "successes", "phase")
_HEADER_KEYS = (
    "format_version",
    "env_id",
    "env_kwargs",
    "reset_seed",
    "reset_options",
    "task_description",
    "object_names",
    "phase_names",
    "control_dt",
    "validated",
    "provenance",
)


class InvalidRolloutError(DemoBridgeError, ValueError):
    """A rollout file or value that is malformed, inconsistent or from another format."""


@dataclass(frozen=True)
class Rollout:
    env_id: str
    env_kwargs: dict[str, Any]
    reset_seed: int | None
    reset_options: dict[str, Any]  # JSON-able: q (7 floats), object_poses {name: 7 floats}
    task_description: str
    object_names: tuple[str, ...]
    phase_names: tuple[str, ...]
    control_dt: float
    physics: NDArray[np.float64]
    agent_pos: NDArray[np.float64]
    environment_state: NDArray[np.float64]
    actions: NDArray[np.float64]
    rewards: NDArray[np.float64]
    successes: NDArray[np.bool_]
    phase: NDArray[np.int64]
    validated: bool
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problems = _check(self)
        if problems:
            raise InvalidRolloutError("invalid rollout: " + "; ".join(problems))

    @property
    def num_steps(self) -> int:
        return len(self.actions)

    @property
    def success(self) -> bool:
        """Whether the task's success held at some step (the env would have terminated)."""
        return bool(self.successes.any())

    def state(self, i: int) -> EnvState:
        """The physics after step ``i`` (``i = 0``: after reset), for ``env.set_state``.

        The success-hold timer restarts from there, so use ``i = 0`` to replay exactly.
        """
        return EnvState(self.physics[i].copy(), -1.0, i)

    def make_env(self, **overrides: Any) -> gym.Env[Any, Any]:
        """A fresh env of this rollout's id and kwargs (``overrides`` add cameras etc.)."""
        from demobridge_env.registration import make

        return make(self.env_id, **{**self.env_kwargs, **overrides})


def _check(r: Rollout) -> list[str]:
    problems = []
    n = len(r.actions)
    expect = {
        "physics": (n + 1, None),
        "agent_pos": (n + 1, 8),
        "environment_state": (n + 1, 7 * len(r.object_names)),
        "actions": (n, 8),
        "rewards": (n,),
        "successes": (n,),
        "phase": (n,),
    }
    for name, shape in expect.items():
        arr = np.asarray(getattr(r, name))
        if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape, strict=False)
        ):
            problems.append(f"{name} must have shape {shape} (None: any), got {arr.shape}")
        elif arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            problems.append(f"{name} has non-finite values")
    if len(r.phase) and (r.phase.min() < 0 or r.phase.max() >= len(r.phase_names)):
        problems.append(f"phase indices must lie in [0, {len(r.phase_names)})")
    if not r.control_dt > 0:
        problems.append(f"control_dt must be > 0, got {r.control_dt}")
    return problems


class RolloutRecorder:
    """Steps an env and records each step; ``mark``/``truncate`` drop backtracked steps."""

    def __init__(
        self,
        env: DemoBridgeEnv,
        env_id: str,
        *,
        env_kwargs: dict[str, Any] | None = None,
        reset_seed: int | None = None,
        reset_options: dict[str, Any] | None = None,
    ) -> None:
        self.env = env
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.reset_seed = reset_seed
        self.reset_options = _jsonable(reset_options or {})
        self.phase_names: list[str] = []
        self._physics = [env.get_state().physics]
        obs = env.observe()
        self._agent = [np.asarray(obs["agent_pos"], np.float64)]
        self._env_state = [np.asarray(obs["environment_state"], np.float64)]
        self._actions: list[NDArray[np.float64]] = []
        self._rewards: list[float] = []
        self._successes: list[bool] = []
        self._phase: list[int] = []
        self.last_info: dict[str, Any] = {}

    def __len__(self) -> int:
        return len(self._actions)

    def step(self, action: NDArray[np.float64], phase: str) -> dict[str, Any]:
        """Step the env with ``action`` in ``phase``; returns the step's info."""
        if phase not in self.phase_names:
            self.phase_names.append(phase)
        obs, reward, _, _, info = self.env.step(np.asarray(action, np.float32))
        self._physics.append(self.env.get_state().physics)
        self._agent.append(np.asarray(obs["agent_pos"], np.float64))
        self._env_state.append(np.asarray(obs["environment_state"], np.float64))
        self._actions.append(np.asarray(action, np.float64).copy())
        self._rewards.append(float(reward))
        self._successes.append(bool(info["is_success"]))
        self._phase.append(self.phase_names.index(phase))
        self.last_info = info
        return info

    def any_success(self) -> bool:
        return any(self._successes)

    def mark(self) -> int:
        return len(self._actions)

    def truncate(self, mark: int) -> None:
        """Forget the steps after ``mark`` (the env is restored separately)."""
        if not 0 <= mark <= len(self._actions):
            raise ValueError(f"mark must be in [0, {len(self._actions)}], got {mark}")
        for items in (self._actions, self._rewards, self._successes, self._phase):
            del items[mark:]
        for items in (self._physics, self._agent, self._env_state):
            del items[mark + 1 :]

    def _object_rows(self, name: str, since: int) -> NDArray[np.float64]:
        names = [o.name for o in self.env.compiled.spec.objects]
        if name not in names:
            raise DemoBridgeError(f"no object {name!r} in the scene; objects: {names}")
        k = names.index(name)
        return np.array(self._env_state[since:])[:, 7 * k : 7 * k + 7]

    def object_positions(self, name: str, since: int = 0) -> NDArray[np.float64]:
        """The object's positions ``(M, 3)`` from step ``since`` (a ``mark``) on."""
        return self._object_rows(name, since)[:, :3]

    def object_quats(self, name: str, since: int = 0) -> NDArray[np.float64]:
        return self._object_rows(name, since)[:, 3:]

    def build(self, *, validated: bool, provenance: dict[str, Any] | None = None) -> Rollout:
        compiled = self.env.compiled
        return Rollout(
            env_id=self.env_id,
            env_kwargs=self.env_kwargs,
            reset_seed=self.reset_seed,
            reset_options=self.reset_options,
            task_description=self.env.task_spec.info.description,
            object_names=tuple(o.name for o in compiled.spec.objects),
            phase_names=tuple(self.phase_names),
            control_dt=self.env.control_dt,
            physics=np.array(self._physics),
            agent_pos=np.array(self._agent),
            environment_state=np.array(self._env_state),
            actions=np.array(self._actions).reshape(-1, 8),
            rewards=np.array(self._rewards),
            successes=np.array(self._successes, dtype=bool),
            phase=np.array(self._phase, dtype=np.int64),
            validated=validated,
            provenance=_jsonable(provenance or {}),
        )


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "as_array"):  # Pose
        return _jsonable(value.as_array())
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def save_rollout(rollout: Rollout, run_dir: str | Path) -> Path:
    """Write ``run_dir/rollout.npz`` atomically (temp file in the same folder, then rename)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    header = {
        "format_version": ROLLOUT_FORMAT_VERSION,
        "env_id": rollout.env_id,
        "env_kwargs": rollout.env_kwargs,
        "reset_seed": rollout.reset_seed,
        "reset_options": rollout.reset_options,
        "task_description": rollout.task_description,
        "object_names": list(rollout.object_names),
        "phase_names": list(rollout.phase_names),
        "control_dt": rollout.control_dt,
        "validated": rollout.validated,
        "provenance": rollout.provenance,
    }
    arrays = {name: np.asarray(getattr(rollout, name)) for name in _ARRAYS}
    target = run_dir / ROLLOUT_FILE
    fd, tmp = tempfile.mkstemp(dir=run_dir, prefix=".rollout-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, header=np.array(json.dumps(header)), **arrays)  # type: ignore[arg-type]
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def load_rollout(path: str | Path) -> Rollout:
    """Load a rollout from ``rollout.npz`` or from the run folder that holds it."""
    path = Path(path)
    if path.is_dir():
        path = path / ROLLOUT_FILE
    if not path.is_file():
        raise InvalidRolloutError(f"no rollout at {path}: run `demobridge retarget` first")
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            arrays = {name: data[name] for name in _ARRAYS}
    except (KeyError, ValueError, OSError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise InvalidRolloutError(f"{path}: not a readable rollout file ({exc})") from None
    missing = [k for k in _HEADER_KEYS if k not in header]
    if missing:
        raise InvalidRolloutError(f"{path}: header lacks {', '.join(missing)}")
    if header["format_version"] != ROLLOUT_FORMAT_VERSION:
        raise InvalidRolloutError(
            f"{path}: format_version {header['format_version']!r} is not supported; "
            f"supported: {ROLLOUT_FORMAT_VERSION}"
        )
    try:
        return Rollout(
            env_id=header["env_id"],
            env_kwargs=header["env_kwargs"],
            reset_seed=header["reset_seed"],
            reset_options=header["reset_options"],
            task_description=header["task_description"],
            object_names=tuple(header["object_names"]),
            phase_names=tuple(header["phase_names"]),
            control_dt=float(header["control_dt"]),
            validated=bool(header["validated"]),
            provenance=header["provenance"],
            physics=arrays["physics"].astype(np.float64),
            agent_pos=arrays["agent_pos"].astype(np.float64),
            environment_state=arrays["environment_state"].astype(np.float64),
            actions=arrays["actions"].astype(np.float64),
            rewards=arrays["rewards"].astype(np.float64),
            successes=arrays["successes"].astype(bool),
            phase=arrays["phase"].astype(np.int64),
        )
    except InvalidRolloutError as exc:
        raise InvalidRolloutError(f"{path}: {exc}") from None


def replay(rollout: Rollout, env: DemoBridgeEnv) -> tuple[NDArray[np.float64], list[bool]]:
    """Reset ``env`` as the rollout did, restore its initial state and replay its actions.

    Returns the replayed ``agent_pos`` ``(N+1, 8)`` and the ``is_success`` flags.
    """
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    env.set_state(rollout.state(0))
    agent = [np.asarray(env.observe()["agent_pos"], np.float64)]
    successes = []
    for action in rollout.actions:
        obs, _, _, _, info = env.step(action.astype(np.float32))
        agent.append(np.asarray(obs["agent_pos"], np.float64))
        successes.append(bool(info["is_success"]))
    return np.array(agent), successes
