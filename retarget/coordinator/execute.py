"""Executing plans in the env: joint-target actions at the control rate, gripper commands,
settling, and checkpoints that restore the env, the recorder and the commanded targets."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from demobridge_env.env import EnvState
from retarget.coordinator.config import MotionConfig
from retarget.planner import Plan, knot_times
from retarget.rollout import RolloutRecorder

GRIPPER_OPEN, GRIPPER_CLOSED = 0.0, 1.0


@dataclass(frozen=True)
class Checkpoint:
    state: EnvState
    mark: int
    q_target: NDArray[np.float64]
    gripper: float


class Executor:
    def __init__(self, recorder: RolloutRecorder, config: MotionConfig) -> None:
        self.recorder = recorder
        self.env = recorder.env
        self.config = config
        self.q_target = self.env.robot_q()
        self.gripper = GRIPPER_OPEN
        self.incident: str | None = None

    def checkpoint(self) -> Checkpoint:
        return Checkpoint(
            self.env.get_state(), self.recorder.mark(), self.q_target.copy(), self.gripper
        )

    def restore(self, cp: Checkpoint) -> None:
        """Put the env, the recorded steps and the commanded targets back to ``cp`` exactly."""
        self.env.set_state(cp.state)
        self.recorder.truncate(cp.mark)
        self.q_target = cp.q_target.copy()
        self.gripper = cp.gripper

    def _step(self, q: NDArray[np.float64], phase: str) -> None:
        self.q_target = np.asarray(q, dtype=np.float64)
        self.recorder.step(np.append(self.q_target, self.gripper), phase)

    def hold(self, seconds: float, phase: str) -> int:
        steps = max(1, round(seconds / self.env.control_dt))
        for _ in range(steps):
            self._step(self.q_target, phase)
        return steps

    def follow(
        self,
        plan: Plan,
        phase: str,
        min_duration_s: float = 0.0,
        watch: Callable[[], str | None] | None = None,
    ) -> int:
        """Track ``plan``, re-timed knot by knot within the scaled limits (and stretched to
        at least ``min_duration_s``), then settle. ``watch`` runs after every step; the first
        text it returns is kept in ``self.incident``."""
        t = knot_times(plan.q, self.config.velocity_scale, self.config.acceleration_scale)
        if t[-1] < min_duration_s:
            t = t * (min_duration_s / max(t[-1], 1e-9))
        ts = np.arange(self.env.control_dt, t[-1] + self.env.control_dt, self.env.control_dt)
        ts = np.minimum(ts, t[-1])
        targets = np.stack([np.interp(ts, t, plan.q[:, j]) for j in range(7)], axis=1)
        for q in targets:
            self._step(q, phase)
            if watch is not None and self.incident is None:
                self.incident = watch()
        return len(targets) + self.hold(self.config.settle_s, phase)

    def set_gripper(self, command: float, seconds: float, phase: str) -> int:
        self.gripper = float(command)
        return self.hold(seconds, phase)
