"""The objects stage of ``perceive``: every object tracked over the recording, with the hand's
silhouette, its rigid motion and the depth map as the camera saw it (``perception.tracking``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from perception.config import TrackingConfig
from perception.depth import backproject
from perception.geometry.icp import ObjectModel
from perception.hand_mask import hand_silhouette
from perception.hand_motion import hand_frames
from perception.skin import SkinModel
from perception.tracking import ObjectTrack, track_object
from perception.visibility import FrameView

Progress = Callable[[str, int], Callable[[], None]]


class FrameSource:
    """Per frame: the hand's silhouette, the depth points outside it, and the camera's view."""

    def __init__(
        self,
        depth: NDArray[np.float16],
        K: NDArray[np.float64],
        T_world_cam: Pose,
        hands: Mapping[str, Any],
        use_silhouette: bool,
        stride: int = 2,
        images: Sequence[NDArray[np.uint8]] | None = None,
    ) -> None:
        self.depth, self.K, self.stride = depth, K, stride
        self.T = T_world_cam.as_matrix()
        self.T_cam_world = np.asarray(np.linalg.inv(self.T), np.float64)
        self.hands, self.use_silhouette = hands, use_silhouette
        self.images = images  # the left colour frames, for the hand's colour
        self.skin: SkinModel | None = None  # set before the first frame is asked for
        self.focus: str | None = None  # the object tracked now, whose colours stay its own
        self.hidden = lru_cache(maxsize=4)(self._hidden)
        self.view = lru_cache(maxsize=4)(self._view)

    def landmarks(self, i: int) -> NDArray[np.float64] | None:
        """The hand's 2D landmarks ``(21, 2)`` in the left image at frame ``i``, or None."""
        if self.hands["left_detected"][i]:
            return np.asarray(self.hands["left_2d"][i], np.float64)
        kp = np.asarray(self.hands["keypoints_cam"][i], np.float64)
        if self.hands["valid"][i] and np.isfinite(kp).all():  # seen in the right view only
            uvw = kp @ self.K.T
            return np.asarray(uvw[:, :2] / uvw[:, 2:])
        return None

    def _hidden(self, i: int) -> NDArray[np.bool_] | None:
        """The hand's pixels: its silhouette from the landmarks, or, where the detector
        missed it, its colour (``perception.skin``)."""
        if not self.use_silhouette:
            return None
        uv = self.landmarks(i)
        if uv is not None:
            h, w = self.depth.shape[1:]
            return hand_silhouette(uv, (h, w))
        if self.skin is not None and self.images is not None:
            return self.skin.mask(self.images[i], self.focus)
        return None

    def _view(self, i: int) -> FrameView:
        return FrameView(
            np.asarray(self.depth[i], np.float32), self.K, self.T_cam_world, self.hidden(i)
        )

    def track(self, name: str) -> None:
        """Ask for ``name``'s frames from now on: the hand's colour spares that object's."""
        self.focus = name
        self.hidden.cache_clear()
        self.view.cache_clear()

    def points(self, i: int) -> NDArray[np.float64]:
        """Frame ``i``'s depth points (world frame, every ``stride``-th pixel) outside the
        hand's silhouette."""
        s = self.stride
        d = np.full(self.depth.shape[1:], np.nan, np.float32)
        d[::s, ::s] = self.depth[i, ::s, ::s]
        hidden = self.hidden(i)
        if hidden is not None:
            d[hidden] = np.nan
        return np.asarray(backproject(d, self.K) @ self.T[:3, :3].T + self.T[:3, 3])


VISIT_M = 0.12


def visit_order(
    models: Mapping[str, ObjectModel],
    first: Mapping[str, NDArray[np.float64]],
    hand_world: NDArray[np.float64],
) -> list[str]:
    """The objects by the number of frames the hand comes within ``VISIT_M`` of where each
    first stood, most first (ties keep the given order)."""
    visits = {}
    for name, model in models.items():
        centre = first[name][:3, :3] @ model.points.mean(axis=0) + first[name][:3, 3]
        with np.errstate(invalid="ignore"):
            d = np.linalg.norm(hand_world - centre, axis=-1)
        visits[name] = int((np.nanmin(np.where(np.isfinite(d), d, np.inf), axis=1) < VISIT_M).sum())
    return sorted(models, key=lambda n: -visits[n])


def track_all(
    models: Mapping[str, ObjectModel],
    first: Mapping[str, NDArray[np.float64]],
    source: FrameSource,
    hand_world: NDArray[np.float64],
    config: TrackingConfig,
    table_inlier_m: float,
    reference_frame: int,
    fps: float,
    progress: Progress,
) -> dict[str, ObjectTrack]:
    """Track every object in turn; the ones tracked already are dropped from the others'
    points at their tracked poses, the rest at their first poses. The objects the hand
    visits most go first (``visit_order``): a cup carried over a standing mug is tracked
    before the mug, so its points are dropped from the mug's where it really is."""
    n = len(hand_world)
    frames = hand_frames(hand_world)
    tracks: dict[str, ObjectTrack] = {}

    def others_of(name: str) -> Callable[[int], list[tuple[ObjectModel, NDArray[np.float64]]]]:
        def at(i: int) -> list[tuple[ObjectModel, NDArray[np.float64]]]:
            return [
                (m, tracks[k].T_world_object[i] if k in tracks else first[k])
                for k, m in models.items()
                if k != name
            ]

        return at

    for name in visit_order(models, first, hand_world):
        model = models[name]
        source.track(name)
        tracks[name] = track_object(
            model,
            first[name],
            reference_frame,
            n,
            source.points,
            lambda i: hand_world[i],
            config,
            table_inlier_m,
            progress(f"track {name}", n),
            others_of(name),
            view_at=source.view,
            hand_frames=frames,
            fps=fps,
        )
    return tracks
