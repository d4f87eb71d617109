"""Detected holds against true ones: frame errors of the matched pairs, missed and extra holds.

A true hold and a detected hold of the same object match when their frame windows overlap;
pairs are taken greedily, largest overlap first, each hold at most once. A true hold left
without a partner is missed (its errors are ``inf``); a detected one is extra.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol


class HoldWindow(Protocol):
    """What scoring needs of a hold, true or detected."""

    @property
    def object_name(self) -> str: ...
    @property
    def grasp_frame(self) -> int: ...
    @property
    def release_frame(self) -> int: ...


@dataclass(frozen=True)
class EventError:
    """Detected minus true event frames of one true hold (``inf`` when it was missed)."""

    object_name: str
    grasp_frames: float  # |detected grasp frame - true grasp frame|
    release_frames: float  # |detected release frame - true release frame|


def match_holds(
    detected: Sequence[HoldWindow], true: Sequence[HoldWindow]
) -> dict[int, int]:  # fmt: skip
    """``{true index: detected index}`` of the matched pairs."""
    pairs = []
    for i, t in enumerate(true):
        for j, d in enumerate(detected):
            if d.object_name != t.object_name:
                continue
            overlap = min(d.release_frame, t.release_frame) - max(d.grasp_frame, t.grasp_frame)
            if overlap >= 0:
                pairs.append((overlap, -i, -j))
    matched: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in sorted(pairs, reverse=True):
        if -i not in matched and -j not in used:
            matched[-i] = -j
            used.add(-j)
    return matched


def score_holds(
    detected: Sequence[HoldWindow], true: Sequence[HoldWindow], fps: float = 30.0
) -> tuple[tuple[EventError, ...], int, int]:
    """Per true hold its grasp and release frame errors, then the numbers of missed and of
    extra holds. Errors are in frames at 30 fps (frames times ``30 / fps``)."""
    matched = match_holds(detected, true)
    to_30 = 30.0 / fps
    errors = []
    for i, t in enumerate(true):
        if i not in matched:
            errors.append(EventError(t.object_name, math.inf, math.inf))
            continue
        d = detected[matched[i]]
        errors.append(
            EventError(
                t.object_name,
                abs(d.grasp_frame - t.grasp_frame) * to_30,
                abs(d.release_frame - t.release_frame) * to_30,
            )
        )
    return tuple(errors), len(true) - len(matched), len(detected) - len(matched)
