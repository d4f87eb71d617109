"""Hand keypoints to Panda TCP poses: the palm, an approach axis and a thumb-to-index closing axis.

The keypoints are in MediaPipe order (``demobridge_env.demo.HAND_KEYPOINT_NAMES``). For each
frame:

- the palm centre is the mean of the wrist and the four MCP joints (reported beside the TCP);
- the palm normal is ``(index_mcp - wrist) x (pinky_mcp - wrist)`` for a right hand (negated
  for a left one); it points out of the palm, the side the fingers flex to;
- the closing axis (TCP y) runs from the thumb tip to the index tip. When the two tips are
  closer than ``min_pinch_separation_m`` it is undefined, and the palm's lateral axis (index
  MCP to pinky MCP, the direction the thumb-index axis mostly takes in a pinch) is used;
- the approach axis (TCP z) is the bisector of the finger direction (wrist to the mean of the
  MCPs) and the wrist-to-grasp-point direction, orthogonalised against the closing axis;
  where it lies within ~11.5 deg of the closing axis, the palm normal is used instead. The
  finger direction alone tilts with the pinch posture (on the synthetic hand it points
  ~36 deg down in a side grasp) and the wrist-to-grasp direction alone leans towards the palm
  (~37 deg off vertical in a top grasp); the bisector is within ~25 deg in both;
- the TCP origin is the grasp point: the midpoint of the thumb and index tips.

The result is then composed with the calibration offset of ``HandGripperConfig``. TCP frame
convention as in ``demobridge_env.robot.kinematics``: z is the approach, y the finger closing
axis, and the origin sits between the finger pads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from demobridge_env.configfile import load_dataclass
from demobridge_env.demo import NUM_HAND_KEYPOINTS
from demobridge_env.errors import InvalidDemoError
from demobridge_env.paths import configs_dir
from demobridge_env.pose import Pose

WRIST, THUMB_TIP, INDEX_MCP, INDEX_TIP, PINKY_MCP = 0, 4, 5, 8, 17
MCP_KEYPOINTS = (5, 9, 13, 17)
PALM_KEYPOINTS = (WRIST, *MCP_KEYPOINTS)
MIN_APPROACH_SINE = 0.2  # fingers within ~11.5 deg of the closing axis: approach from the palm
HANDEDNESS = ("right", "left")
_DEGENERATE_NORM = 1e-6


def _vec3(name: str, value: object) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _rotvec_matrix(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K)


@dataclass(frozen=True)
class HandGripperConfig:
    """How hand keypoints map to the TCP. ``load()`` reads ``configs/hand_gripper.yaml``.

    ``offset_position_m`` and ``offset_rotvec_rad`` are ``T_mapped_tcp``: the TCP in the frame
    built from the hand, as a translation and a rotation vector.
    """

    handedness: Literal["right", "left"] = "right"
    offset_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_rotvec_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    min_pinch_separation_m: float = 0.005

    def __post_init__(self) -> None:
        if self.handedness not in HANDEDNESS:
            raise ValueError(
                f"handedness must be one of {', '.join(HANDEDNESS)}, got {self.handedness!r}"
            )
        object.__setattr__(
            self, "offset_position_m", _vec3("offset_position_m", self.offset_position_m)
        )
        object.__setattr__(
            self, "offset_rotvec_rad", _vec3("offset_rotvec_rad", self.offset_rotvec_rad)
        )
        if not self.min_pinch_separation_m > 0:
            raise ValueError(
                f"min_pinch_separation_m must be > 0, got {self.min_pinch_separation_m}"
            )

    @classmethod
    def load(cls, path: Path | None = None) -> HandGripperConfig:
        return load_dataclass(cls, path or configs_dir() / "hand_gripper.yaml")

    def T_mapped_tcp(self) -> NDArray[np.float64]:
        """The calibration offset as a 4x4 transform."""
        T = np.eye(4)
        T[:3, :3] = _rotvec_matrix(np.array(self.offset_rotvec_rad))
        T[:3, 3] = self.offset_position_m
        return T


@dataclass(frozen=True)
class GripperTrack:
    """TCP poses mapped from hand keypoints, one per frame.

    ``T_world_tcp`` is ``(T, 4, 4)``; ``palm_center`` ``(T, 3)`` (world, m);
    ``pinch_width_m`` ``(T,)`` is the thumb-index tip
    distance; ``closing_fallback`` / ``approach_fallback`` ``(T,)`` mark frames where an axis
    came from the palm instead (see the module docstring).
    """

    T_world_tcp: NDArray[np.float64]
    palm_center: NDArray[np.float64]
    pinch_width_m: NDArray[np.float64]
    closing_fallback: NDArray[np.bool_]
    approach_fallback: NDArray[np.bool_]

    def pose(self, frame: int) -> Pose:
        return Pose.from_matrix(self.T_world_tcp[frame])


def _unit(v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    norm = np.linalg.norm(v, axis=-1)
    return v / np.maximum(norm, _DEGENERATE_NORM)[..., None], norm


def _orthogonal_part(v: NDArray[np.float64], axis: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(v - np.sum(v * axis, axis=-1, keepdims=True) * axis)


def hand_to_gripper(keypoints: ArrayLike, config: HandGripperConfig | None = None) -> GripperTrack:
    """Map keypoints ``(T, 21, 3)`` or ``(21, 3)`` (world frame, m) to TCP poses.

    A single frame gives a track of length 1. Raises ``InvalidDemoError`` listing the frames
    that hold NaN or infinite values.
    """
    cfg = config or HandGripperConfig()
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.ndim == 2:
        kp = kp[None]
    if kp.ndim != 3 or kp.shape[1:] != (NUM_HAND_KEYPOINTS, 3):
        raise InvalidDemoError(
            "hand keypoints", [f"expected shape (T, 21, 3) or (21, 3), got {np.shape(keypoints)}"]
        )
    bad = np.flatnonzero(~np.all(np.isfinite(kp), axis=(1, 2)))
    if bad.size:
        shown = ", ".join(str(i) for i in bad[:10]) + (", ..." if bad.size > 10 else "")
        raise InvalidDemoError(
            "hand keypoints",
            [f"{bad.size} frame(s) hold NaN or infinite values (frames {shown}); "
             "fill or mask tracking gaps first (retarget.events cleans a demo)"],
        )  # fmt: skip

    palm_center = kp[:, PALM_KEYPOINTS].mean(axis=1)
    sign = 1.0 if cfg.handedness == "right" else -1.0
    normal = np.cross(kp[:, INDEX_MCP] - kp[:, WRIST], kp[:, PINKY_MCP] - kp[:, WRIST])
    palm_normal, _ = _unit(sign * np.asarray(normal, dtype=np.float64))
    lateral, _ = _unit(kp[:, PINKY_MCP] - kp[:, INDEX_MCP])
    grasp_point = 0.5 * (kp[:, THUMB_TIP] + kp[:, INDEX_TIP])

    y, pinch = _unit(kp[:, INDEX_TIP] - kp[:, THUMB_TIP])
    closing_fallback = pinch < cfg.min_pinch_separation_m
    y = np.where(closing_fallback[:, None], lateral, y)

    # The bisector of the finger direction and the wrist-to-grasp direction (see the docstring).
    fingers, _ = _unit(kp[:, MCP_KEYPOINTS].mean(axis=1) - kp[:, WRIST])
    to_grasp, _ = _unit(grasp_point - kp[:, WRIST])
    approach, approach_norm = _unit(fingers + to_grasp)
    z, z_norm = _unit(_orthogonal_part(approach, y))
    # An approach (nearly) along the closing axis leaves no direction: use the palm normal.
    approach_fallback = (z_norm < MIN_APPROACH_SINE) | (approach_norm < _DEGENERATE_NORM)
    z_palm, _ = _unit(_orthogonal_part(palm_normal, y))
    z = np.where(approach_fallback[:, None], z_palm, z)
    x = np.cross(y, z)

    T = np.zeros((kp.shape[0], 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = x, y, z, grasp_point
    T[:, 3, 3] = 1.0
    return GripperTrack(
        T_world_tcp=np.asarray(T @ cfg.T_mapped_tcp()),
        palm_center=palm_center,
        pinch_width_m=pinch,
        closing_fallback=closing_fallback,
        approach_fallback=approach_fallback,
    )
