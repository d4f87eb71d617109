"""The sensing backends of ``perception.pipeline``: a stereo pair or an RGB-D camera.

Each gives the pipeline the same things: the colour frames of the camera everything is
measured in (the rectified left view, or the RGB-D colour stream), a depth map per frame
(SGBM on the rectified pair, or the depth stream read and converted to metres), the K of
that camera, the projections the hand tracker lifts with (no right one for RGB-D: the hand is
found in the colour view and lifted with the depth map) and the camera of the scene spec.
``open_sensor`` picks the backend from the request and checks all its inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.scene.spec import CameraSpec
from perception import stages
from perception.cache import file_identity, make_key
from perception.calibration import Rectifier, load_calibration
from perception.errors import CalibrationError, RecordingError
from perception.outputs import mono_camera, stereo_camera
from perception.recording import StereoRecording, open_recording
from perception.rgbd import RGBDRecording, open_rgbd

if TYPE_CHECKING:
    from perception.request import PerceiveRequest, Run

Frames = list[NDArray[np.uint8]]
STEREO_FLAGS = ("--left", "--right", "--calib")
RGBD_FLAGS = ("--rgb", "--depth", "--intrinsics")


@dataclass(frozen=True)
class StereoSensor:
    recording: StereoRecording
    rectifier: Rectifier
    calibration: Path
    kind = "stereo"
    frames_stage = "rectify"

    @property
    def K(self) -> NDArray[np.float64]:
        return self.rectifier.geometry.K

    @property
    def projections(self) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        return self.rectifier.geometry.P_left, self.rectifier.geometry.P_right

    def base_key(self, fps: float) -> str:
        rec = self.recording
        inputs = [Path(p) for p in (*rec.left.images, *rec.right.images)]
        inputs += [p for p in (rec.left.video, rec.right.video) if p is not None]
        return make_key(file_identity([*inputs, self.calibration]), fps)

    def read(self, run: Run) -> tuple[Frames, Frames | None]:
        tick = run.progress("rectify", self.recording.num_frames)
        left, right = [], []
        for a, b in self.recording.pairs():
            ra, rb = self.rectifier.rectify(a, b)
            left.append(ra)
            right.append(rb)
            tick()
        return left, right

    def depth(self, run: Run, key: str, left: Frames, right: Frames | None) -> NDArray[np.float16]:
        geo = self.rectifier.geometry
        assert right is not None
        return stages.depth_stage(run, key, left, right, geo.focal_px, geo.baseline_m)

    def camera(self, T_world_cam: Pose) -> CameraSpec:
        return stereo_camera(T_world_cam, self.rectifier.geometry)


@dataclass(frozen=True)
class RGBDSensor:
    recording: RGBDRecording
    intrinsics_file: Path
    kind = "rgbd"
    frames_stage = "read"

    @property
    def K(self) -> NDArray[np.float64]:
        return self.recording.intrinsics.K

    @property
    def projections(self) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        return np.hstack([self.K, np.zeros((3, 1))]), None

    def base_key(self, fps: float) -> str:
        files = file_identity([*self.recording.files(), self.intrinsics_file])
        return make_key("rgbd", files, fps)

    def read(self, run: Run) -> tuple[Frames, Frames | None]:
        tick = run.progress("read", self.recording.num_frames)
        left = []
        for frame in self.recording.colour_frames():
            left.append(frame)
            tick()
        return left, None

    def depth(self, run: Run, key: str, left: Frames, right: Frames | None) -> NDArray[np.float16]:
        return stages.rgbd_depth_stage(run, key, self.recording)

    def camera(self, T_world_cam: Pose) -> CameraSpec:
        return mono_camera(T_world_cam, self.K, self.recording.size, "rgbd")


Sensor = StereoSensor | RGBDSensor


def input_mode(request: PerceiveRequest) -> str:
    """``stereo`` or ``rgbd``; ``RecordingError`` unless exactly one full input set is given."""
    return check_input_sets(
        (request.left, request.right, request.calibration),
        (request.rgb, request.depth, request.intrinsics),
    )


def check_input_sets(stereo: Sequence[object], rgbd: Sequence[object]) -> str:
    """``stereo`` or ``rgbd`` from the values given for ``--left --right --calib`` and for
    ``--rgb --depth --intrinsics``; ``RecordingError`` names the valid choices otherwise."""
    have_stereo = [f for f, v in zip(STEREO_FLAGS, stereo, strict=True) if v]
    have_rgbd = [f for f, v in zip(RGBD_FLAGS, rgbd, strict=True) if v]
    choices = (
        f"give either a stereo recording ({', '.join(STEREO_FLAGS)}) or an RGB-D recording "
        f"({', '.join(RGBD_FLAGS)})"
    )
    if have_stereo and have_rgbd:
        raise RecordingError(f"{choices}, not both (got {', '.join(have_stereo + have_rgbd)})")
    if not have_stereo and not have_rgbd:
        raise RecordingError(f"no recording: {choices}")
    if have_stereo:
        flags, given, name, mode = STEREO_FLAGS, have_stereo, "a stereo", "stereo"
    else:
        flags, given, name, mode = RGBD_FLAGS, have_rgbd, "an RGB-D", "rgbd"
    missing = [f for f in flags if f not in given]
    if missing:
        raise RecordingError(
            f"{name} recording needs {', '.join(flags)}; missing {', '.join(missing)}"
        )
    return mode


def open_sensor(request: PerceiveRequest) -> Sensor:
    """Open and check the request's recording (every input, before any stage runs)."""
    if input_mode(request) == "rgbd":
        assert request.rgb and request.depth and request.intrinsics
        rgbd = open_rgbd(request.rgb, request.depth, request.intrinsics, request.fps)
        return RGBDSensor(rgbd, Path(request.intrinsics))
    assert request.left and request.right and request.calibration
    recording = open_recording(request.left, request.right, request.fps)
    calib = load_calibration(request.calibration)
    if recording.size != calib.size:
        (cw, ch), (w, h) = calib.size, recording.size
        raise CalibrationError(
            f"{request.calibration} is for {cw}x{ch} px images, but the recording's frames "
            f"are {w}x{h} px"
        )
    return StereoSensor(recording, Rectifier(calib), Path(request.calibration))


def source_name(request: PerceiveRequest) -> str:
    """The colour input (the left view or the RGB-D colour stream), for names and headers."""
    return str(request.left or request.rgb)
