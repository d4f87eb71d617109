"""The demonstration as phases: rest, grasp, transport, release (one cycle per hold)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from retarget.events.contact import ContactConfig, Hold, find_holds, palm_centres, steady_speed
from retarget.events.filtering import FilterConfig, filter_demo
from retarget.events.frames import demo_rate, frames
from retarget.events.skeleton import repair_skeleton
from retarget.events.unwrap import unwrap_flips

PhaseKind = Literal["rest", "grasp", "transport", "release"]
REACH_MPS = 0.08  # the reach starts when the hand moves faster than this ...
REACH_S = 5 / 30  # ... for this long in a row


def _motion_onset(speed: NDArray[np.float64], start: int, stop: int, run: int) -> int:
    """First frame in [start, stop) that begins ``run`` frames of sustained motion."""
    fast = (speed[start:stop] > REACH_MPS).astype(np.int64)
    if len(fast) < run:
        return stop
    sustained = np.flatnonzero(np.convolve(fast, np.ones(run, dtype=np.int64), "valid") == run)
    return start + int(sustained[0]) if len(sustained) else stop


@dataclass(frozen=True)
class Phase:
    kind: PhaseKind
    start_frame: int
    end_frame: int  # inclusive
    object_name: str | None
    T_world_hand_at_contact: NDArray[np.float64] | None  # (7,) for grasp and transport
    reference: NDArray[np.float64]  # (N, 7) wrist poses over the phase


@dataclass(frozen=True)
class Events:
    phases: tuple[Phase, ...]
    holds: tuple[Hold, ...]
    cleaned: Demo  # the filtered, skeleton-repaired demonstration the events were read from
    flips_unwrapped: dict[str, int] = field(default_factory=dict)  # object -> frames turned back


def extract_events(
    demo: Demo,
    filter_config: FilterConfig | None = None,
    contact_config: ContactConfig | None = None,
) -> Events:
    """Phases of ``demo``. Raises ``DemoBridgeError`` when no object is ever grasped."""
    demo, flips = unwrap_flips(demo)  # a tracker's brief half-turn flips, before smoothing
    cleaned = filter_demo(demo, filter_config)
    keypoints, _ = repair_skeleton(cleaned.hand_keypoints)
    cleaned = replace(cleaned, hand_keypoints=keypoints)
    holds = find_holds(cleaned, demo, contact_config)
    if not holds:
        raise DemoBridgeError(
            f"no grasp found in demo {demo.source!r}: no object moves together with the hand "
            f"(objects: {', '.join(demo.object_poses) or '(none)'})"
        )
    fps = demo_rate(cleaned.t)
    speed = steady_speed(palm_centres(keypoints), cleaned.t, fps)
    run = frames(REACH_S, fps)
    phases: list[Phase] = []
    cursor = 0
    wrist = cleaned.wrist_pose
    for hold in holds:
        reach_start = _motion_onset(speed, cursor, hold.grasp_frame, run)
        if reach_start > cursor:
            phases.append(
                Phase("rest", cursor, reach_start - 1, None, None, wrist[cursor:reach_start])
            )
        phases.append(
            Phase(
                "grasp",
                reach_start,
                hold.grasp_frame,
                hold.object_name,
                hold.T_world_hand_at_grasp,
                wrist[reach_start : hold.grasp_frame + 1],
            )
        )
        phases.append(
            Phase(
                "transport",
                hold.grasp_frame,
                hold.release_frame,
                hold.object_name,
                hold.T_world_hand_at_grasp,
                wrist[hold.grasp_frame : hold.release_frame + 1],
            )
        )
        cursor = hold.release_frame + 1
    end = len(cleaned.t) - 1
    if cursor <= end:
        phases.append(
            Phase("release", cursor - 1, end, holds[-1].object_name, None, wrist[cursor - 1 :])
        )
    return Events(tuple(phases), tuple(holds), cleaned, flips)
