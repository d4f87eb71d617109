"""What an augmentation run varies, and the errors it raises on bad input."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demobridge_env.errors import DemoBridgeError, InvalidConfigError

MAX_VARIANTS = 100_000
MAX_DISTRACTORS = 16


class AugmentError(DemoBridgeError):
    """The demonstration or the scene cannot be augmented as asked (e.g. an unknown object)."""


class PlacementError(AugmentError):
    """No placement of the objects satisfied every constraint within the bounded tries."""


@dataclass(frozen=True)
class AugmentOptions:
    """How to make variants of one demonstration (lengths in m, angles in rad).

    - ``variants``, ``seed``: how many, and the seed they are drawn from (variant ``i`` uses
      its own stream from ``(seed, i)``, so one variant can be regenerated alone).
    - ``yaw_range_rad``: each moved object turns about its vertical axis by an angle drawn
      from this interval.
    - ``objects``: the objects to move; None: every graspable object the demo tracks that
      nothing is placed on or poured into, plus (``move_support``) those targets too, static
      ones included (a plate).
    - ``distractors``: how many extra objects to stand on the table, copies of the scene's
      graspable objects or, with ``distractor_meshes``, of these mesh files (OBJ/STL/...).
    - ``min_gap_m``: the least gap between any two footprints.
    - ``max_azimuth_rad``: spots lie within this angle of the robot's forward axis.
    - ``reach_margin_m``: the reachable annulus is shrunk by this at both edges.
    - ``max_tries``: placements tried per variant before ``PlacementError``.
    - ``match_env``: draw the start poses from the built-in task's own reset distribution
      (``Task.sample_initial_poses``) instead of the reachable region, and move exactly the
      objects the env randomises. The variants then cover the states a policy meets in
      ``env.reset()``; ``yaw_range_rad``, ``objects`` and ``move_support`` do not apply.
    - ``approach_m``: the last part of a reach within this distance of the grasp keeps its pose
      relative to the object, as it was demonstrated (the approach).
    - ``settle_m``: a held object within this horizontal distance of where it was picked up
      (the lift) or put down (the lowering) keeps its pose relative to that place, and a
      pour lasts while the held object's top stays this near where it paused.
    """

    variants: int = 10
    seed: int = 0
    yaw_range_rad: tuple[float, float] = (-np.pi, np.pi)
    objects: tuple[str, ...] | None = None
    move_support: bool = False
    distractors: int = 0
    distractor_meshes: tuple[Path, ...] = ()
    min_gap_m: float = 0.02
    max_azimuth_rad: float = np.pi / 2
    reach_margin_m: float = 0.0
    max_tries: int = 200
    match_env: bool = False
    approach_m: float = 0.10
    settle_m: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "distractor_meshes", tuple(Path(p) for p in self.distractor_meshes)
        )
        object.__setattr__(self, "yaw_range_rad", tuple(float(v) for v in self.yaw_range_rad))
        if self.objects is not None:
            object.__setattr__(self, "objects", tuple(self.objects))
        problems = []
        if not 1 <= self.variants <= MAX_VARIANTS:
            problems.append(f"variants must be in [1, {MAX_VARIANTS}], got {self.variants}")
        if len(self.yaw_range_rad) != 2 or not (
            -np.pi <= self.yaw_range_rad[0] <= self.yaw_range_rad[1] <= np.pi
        ):
            problems.append(
                f"yaw_range_rad must be (low, high) with -pi <= low <= high <= pi, "
                f"got {self.yaw_range_rad}"
            )
        if not 0 <= self.distractors <= MAX_DISTRACTORS:
            problems.append(
                f"distractors must be in [0, {MAX_DISTRACTORS}], got {self.distractors}"
            )
        for name in ("min_gap_m", "reach_margin_m", "approach_m", "settle_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                problems.append(f"{name} must be finite and >= 0, got {value}")
        if not 0 < self.max_azimuth_rad <= np.pi:
            problems.append(f"max_azimuth_rad must be in (0, pi], got {self.max_azimuth_rad}")
        if self.max_tries < 1:
            problems.append(f"max_tries must be >= 1, got {self.max_tries}")
        missing = [str(p) for p in self.distractor_meshes if not p.is_file()]
        if missing:
            problems.append(f"distractor_meshes: no such file(s): {', '.join(missing)}")
        if problems:
            raise InvalidConfigError("invalid augment options: " + "; ".join(problems))
