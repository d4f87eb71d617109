"""Why a closed-loop episode failed: the phase it got to, from the simulator's own state.

A success rate alone does not say whether the data or the learner is at fault. The phase each
failed episode reached does: a policy that never grasps did not learn the approach; one that
knocks the object over before grasping moves through it; one that grasps and drops learned
the approach but not the carry; one that puts the object down off target learned everything
but the goal. Per episode, for each graspable object of the scene:

    success       the env's success condition held for the task's hold time
    knocked       never grasped, and the object was pushed (> 2 cm) or tipped (> 30 deg)
    no_grasp      never grasped, the object left where it was
    held_at_end   grasped, and still held when the episode ran out of time
    dropped       grasped, then let go (or lost) in the air: after the release it fell
                  more than 2 cm (an object set down on a stack or a shelf does not)
    misplaced     grasped and released at rest, but not where the task wants it
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

PUSHED_M = 0.02
TIPPED_RAD = np.deg2rad(30.0)
FELL_M = 0.02  # below the height it was released at
OUTCOMES = ("success", "knocked", "no_grasp", "held_at_end", "dropped", "misplaced")


class OutcomeTracker:
    """Follows one episode of a ``DemoBridgeEnv``; call ``start`` after reset, ``step`` after
    every env step, then ``outcome``."""

    def __init__(self, view: Any, objects: list[str]) -> None:
        """``view``: a ``SceneView`` (or anything with its ``object_position``,
        ``object_z_axis`` and ``is_grasped``); ``objects``: the graspable objects' names."""
        self.view, self.objects = view, list(objects)

    @classmethod
    def for_env(cls, env: Any) -> OutcomeTracker:
        inner = env.unwrapped
        return cls(inner.view, [o.name for o in inner.compiled.spec.objects if o.graspable])

    def start(self) -> None:
        self.start_pos = {n: self.view.object_position(n) for n in self.objects}
        self.grasped = dict.fromkeys(self.objects, False)
        self.disturbed = dict.fromkeys(self.objects, False)
        self.dropped = dict.fromkeys(self.objects, False)
        self.held_now = dict.fromkeys(self.objects, False)
        self.released_z: dict[str, float | None] = dict.fromkeys(self.objects, None)

    def step(self) -> None:
        for name in self.objects:
            pos = self.view.object_position(name)
            held = self.view.is_grasped(name)
            if held:
                self.grasped[name] = True
                self.released_z[name] = None
            elif self.held_now[name]:
                self.released_z[name] = float(pos[2])  # just let go (or slipped)
            released = self.released_z[name]
            if released is not None and pos[2] < released - FELL_M:
                self.dropped[name] = True
            if not self.grasped[name]:
                moved = float(np.linalg.norm(pos[:2] - self.start_pos[name][:2])) > PUSHED_M
                z = self.view.object_z_axis(name)
                tipped = float(np.arccos(np.clip(z[2], -1.0, 1.0))) > TIPPED_RAD
                self.disturbed[name] |= moved or tipped
            self.held_now[name] = held

    def outcome(self, success: bool) -> str:
        if success:
            return "success"
        if not any(self.grasped.values()):
            return "knocked" if any(self.disturbed.values()) else "no_grasp"
        if any(self.held_now.values()):
            return "held_at_end"
        if any(self.dropped.values()):
            return "dropped"
        return "misplaced"


def outcome_counts(outcomes: list[str]) -> dict[str, int]:
    """Every outcome's count (zeros included, in ``OUTCOMES`` order)."""
    counts = Counter(outcomes)
    return {name: int(counts.get(name, 0)) for name in OUTCOMES}
