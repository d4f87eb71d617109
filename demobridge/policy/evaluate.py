"""Closed-loop evaluation in a task's env, and the success rate's 95% interval.

Every episode starts from ``env.reset(seed=s)`` for an evaluation seed ``s``; the seeds come
from their own range (``eval_seeds``), which nothing that makes training data draws from, so a
policy is never scored on a start it was trained on. An episode succeeds when the env's own
success condition holds for the task's hold time (the env then terminates); a failed one is
classified by the phase it reached (``demobridge.policy.outcomes``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from demobridge.policy.outcomes import OutcomeTracker, outcome_counts

EVAL_SEED_BASE = 10_000_000  # evaluation starts: EVAL_SEED_BASE + 1000 * seed + i
Z95 = 1.959963984540054


class Actor(Protocol):
    def reset(self) -> None: ...

    def act(self, obs: dict[str, Any]) -> NDArray[np.float32]: ...


def eval_seeds(seed: int, episodes: int) -> list[int]:
    return [EVAL_SEED_BASE + 1000 * seed + i for i in range(episodes)]


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate (sound at 0/n and n/n too)."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + Z95**2 / trials
    centre = (p + Z95**2 / (2 * trials)) / denom
    half = Z95 * math.sqrt(p * (1 - p) / trials + Z95**2 / (4 * trials**2)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class EvalResult:
    seeds: list[int]
    successes: list[bool] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    outcomes: list[str] = field(default_factory=list)

    @property
    def rate(self) -> float:
        return sum(self.successes) / len(self.successes) if self.successes else 0.0

    def as_dict(self) -> dict[str, Any]:
        k, n = sum(self.successes), len(self.successes)
        low, high = wilson_interval(k, n)
        return {
            "successes": k,
            "episodes": n,
            "success_rate": round(self.rate, 4),
            "ci95": [round(low, 4), round(high, 4)],
            "median_steps": int(np.median(self.steps)) if self.steps else 0,
            "seeds": [self.seeds[0], self.seeds[-1]] if self.seeds else [],
            "outcomes": outcome_counts(self.outcomes),
        }


def evaluate(
    make_env: Callable[[], Any],
    actor_for: Callable[[int], Actor],
    seeds: Iterable[int],
    on_episode: Callable[[int, bool], None] | None = None,
) -> EvalResult:
    """Run ``actor_for(i)`` closed loop from ``reset(seed=seeds[i])`` until the env ends the
    episode (success, or its time limit)."""
    seeds = list(seeds)
    result = EvalResult(seeds)
    env = make_env()
    try:
        tracker = OutcomeTracker.for_env(env)
        for i, seed in enumerate(seeds):
            actor = actor_for(i)
            actor.reset()
            obs, info = env.reset(seed=seed)
            tracker.start()
            steps, done = 0, False
            while not done:
                obs, _, terminated, truncated, info = env.step(actor.act(obs))
                tracker.step()
                steps += 1
                done = terminated or truncated
            result.successes.append(bool(info["is_success"]))
            result.outcomes.append(tracker.outcome(result.successes[-1]))
            result.steps.append(steps)
            if on_episode is not None:
                on_episode(i, result.successes[-1])
    finally:
        env.close()
    return result


class Replay:
    """Open-loop replay of a recorded action sequence, the last action held after it ends:
    the floor a closed-loop policy has to beat."""

    def __init__(self, actions: NDArray[np.float32]) -> None:
        self.actions = np.asarray(actions, np.float32)
        self._t = 0

    def reset(self) -> None:
        self._t = 0

    def act(self, obs: dict[str, Any]) -> NDArray[np.float32]:
        action = self.actions[min(self._t, len(self.actions) - 1)]
        self._t += 1
        return action
