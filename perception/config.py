"""Perception settings: ``configs/perception.yaml`` loaded into frozen dataclasses.

Each section picks one stage's backend by name and holds its parameters. Lengths are metres,
disparities pixels, densities kg/m^3. An unknown key or an out-of-range value is an
``InvalidConfigError`` naming it (``demobridge_env.configfile``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from demobridge_env.configfile import load_dataclass
from demobridge_env.paths import configs_dir


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")


def _unit(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value}")


@dataclass(frozen=True)
class DepthConfig:
    """Stereo matching (``backend``: sgbm, or mccnn with the ``stereo`` extra).
    ``lr_max_diff_px`` is the left-right check; the ``mccnn_*`` fields are mccnn's alone."""

    backend: Literal["sgbm", "mccnn"] = "sgbm"
    num_disparities: int = 128
    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window_px: int = 100
    speckle_range_px: int = 2
    lr_max_diff_px: int = 1
    wls: bool = False
    wls_lambda: float = 8000.0
    wls_sigma: float = 1.5
    min_depth_m: float = 0.1
    max_depth_m: float = 5.0
    min_texture: float = 0.0  # grey-level std over the block; below it, no disparity
    mccnn_model: Literal["fast_dw", "fast_int8"] = "fast_dw"  # the wheel's ONNX MC-CNN
    mccnn_p1: float = 0.4  # SGM penalties on the MC-CNN cost (1 - cosine, in [0, 2]) ...
    mccnn_p2: float = 2.0  # ... for a 1 px and a larger disparity change between neighbours
    mccnn_paths: int = 8  # SGM aggregation paths: 4 or 8

    def __post_init__(self) -> None:
        _positive("mccnn_p1", self.mccnn_p1)
        if self.mccnn_p2 < self.mccnn_p1:
            raise ValueError(f"mccnn_p2 ({self.mccnn_p2}) must be >= mccnn_p1 ({self.mccnn_p1})")
        if self.mccnn_paths not in (4, 8):
            raise ValueError(f"mccnn_paths must be 4 or 8, got {self.mccnn_paths}")
        if self.min_texture < 0:
            raise ValueError(f"min_texture must be >= 0, got {self.min_texture}")
        if self.num_disparities < 16 or self.num_disparities % 16:
            raise ValueError(
                f"num_disparities must be a positive multiple of 16, got {self.num_disparities}"
            )
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {self.block_size}")
        if self.lr_max_diff_px < 0:
            raise ValueError(f"lr_max_diff_px must be >= 0, got {self.lr_max_diff_px}")
        _positive("min_depth_m", self.min_depth_m)
        if self.max_depth_m <= self.min_depth_m:
            raise ValueError(
                f"max_depth_m ({self.max_depth_m}) must exceed min_depth_m ({self.min_depth_m})"
            )


@dataclass(frozen=True)
class TableConfig:
    """RANSAC plane fit: ``inlier_m`` is the point-to-plane distance of an inlier."""

    iterations: int = 400
    inlier_m: float = 0.004
    max_points: int = 20000
    seed: int = 0
    size_xy_m: tuple[float, float] = (1.2, 0.8)

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")
        _positive("inlier_m", self.inlier_m)


@dataclass(frozen=True)
class MaskConfig:
    """GrabCut seeded by the prompt; ``depth_edge_m`` cuts the mask at depth jumps."""

    backend: Literal["grabcut"] = "grabcut"
    iterations: int = 5
    click_box_px: int = 60
    depth_edge_m: float = 0.03
    min_pixels: int = 50

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")
        _positive("depth_edge_m", self.depth_edge_m)


@dataclass(frozen=True)
class GeometryConfig:
    """Object meshes: ``library`` fits a given mesh, ``reconstruct`` builds one from depth."""

    backend: Literal["library", "reconstruct"] = "library"
    density_kg_m3: float = 400.0
    yaw_steps: int = 36
    icp_iterations: int = 30
    max_correspondence_m: float = 0.02
    max_mesh_extent_m: float = 2.0
    round_ratio: float = 0.8
    model_points: int = 3000
    rest_tolerance_m: float = 0.015  # a fit this close to the table is standing on it

    def __post_init__(self) -> None:
        _positive("density_kg_m3", self.density_kg_m3)
        _positive("rest_tolerance_m", self.rest_tolerance_m)
        _positive("max_correspondence_m", self.max_correspondence_m)
        _unit("round_ratio", self.round_ratio)
        if self.yaw_steps < 1:
            raise ValueError(f"yaw_steps must be >= 1, got {self.yaw_steps}")


@dataclass(frozen=True)
class TrackingConfig:
    """Frame-to-frame ICP with a gate: below ``min_fitness`` or above ``max_residual_m`` the
    frame is invalid; after ``lost_after`` invalid frames the object is re-detected."""

    icp_iterations: int = 15
    max_correspondence_m: float = 0.015
    min_fitness: float = 0.5
    max_residual_m: float = 0.008
    hand_clearance_m: float = 0.03
    lost_after: int = 3
    min_points: int = 30
    search_radius_m: float = 0.15
    rotation_sigma_deg: float = 3.0  # prior on a frame's rotation, against ...
    point_sigma_m: float = 0.003  # ... one depth point's noise
    max_rotation_step_deg: float = 25.0  # a larger turn from the prediction is rejected
    touch_m: float = 0.05  # a hand keypoint this near the surface may be moving the object
    rest_tolerance_m: float = 0.015  # untouched and this near the table: standing on it
    max_violation: float = 0.3  # a pose the camera sees through this much is rejected
    violation_weight: float = 1.0  # the free-space violation's weight against the ICP cost
    bridge_s: float = 1.0  # at most this long a held object follows the hand unseen
    hand_silhouette: bool = True  # drop the pixels the hand's 2D silhouette covers
    hand_colour: bool = True  # ... and, where the detector misses the hand, its skin's colour

    def __post_init__(self) -> None:
        _unit("max_violation", self.max_violation)
        if self.violation_weight < 0:
            raise ValueError(f"violation_weight must be >= 0, got {self.violation_weight}")
        if self.bridge_s < 0:
            raise ValueError(f"bridge_s must be >= 0, got {self.bridge_s}")
        _positive("rotation_sigma_deg", self.rotation_sigma_deg)
        _positive("point_sigma_m", self.point_sigma_m)
        _positive("max_rotation_step_deg", self.max_rotation_step_deg)
        _positive("touch_m", self.touch_m)
        _positive("rest_tolerance_m", self.rest_tolerance_m)
        _unit("min_fitness", self.min_fitness)
        _positive("max_residual_m", self.max_residual_m)
        _positive("max_correspondence_m", self.max_correspondence_m)


@dataclass(frozen=True)
class HandsConfig:
    """The hand tracker backend (``perception.hands``) and its options."""

    backend: str = "mediapipe"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.options, dict):
            raise ValueError(f"options must be a mapping, got {type(self.options).__name__}")


@dataclass(frozen=True)
class PerceptionConfig:
    depth: DepthConfig = field(default_factory=DepthConfig)
    table: TableConfig = field(default_factory=TableConfig)
    masks: MaskConfig = field(default_factory=MaskConfig)
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    hands: HandsConfig = field(default_factory=HandsConfig)

    @classmethod
    def load(cls, path: Path | None = None) -> PerceptionConfig:
        return load_dataclass(cls, path or configs_dir() / "perception.yaml")
