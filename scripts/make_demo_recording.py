"""Write the stereo recording that ``make demo`` perceives (assets/recordings/mug_lift/).

Run: ``python scripts/make_demo_recording.py`` (about 3 minutes on 2 cores). It renders the
``lift_place`` motion (a mug lifted and put down, the hand resting on it while it holds it) for
seed 5 at 15 frames/s with the project's own mug and cup meshes
(``demobridge.recording.meshes``; the scanned YCB meshes the tests use may not be shipped),
then encodes each view as H.264 (4:4:4, CRF 20) to keep the bundle under 5 MB. It keeps what a
user's recording has (two videos, the calibration, the prompts, the object meshes) and the 2D
hand keypoints that the synthetic hand backend reads in place of MediaPipe.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import av
import cv2
import numpy as np

from demobridge.recording.meshes import write_meshes
from demobridge.recording.render import render_recording
from demobridge_env.paths import assets_dir

MOTION, SEED, FPS, CRF = "lift_place", 5, 15, "20"
OUT = assets_dir() / "recordings" / "mug_lift"
KEEP = ("calib.yaml", "prompts.json", "hand_landmarks_2d.npz")


def encode(frames: list[Path], path: Path, fps: int) -> None:
    first = cv2.imread(str(frames[0]))
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.height, stream.width = first.shape[:2]
        stream.pix_fmt = "yuv444p"  # no chroma subsampling: colour edges stay where they are
        stream.options = {"crf": CRF, "preset": "slow"}
        for f in frames:
            rgb = np.ascontiguousarray(cv2.imread(str(f))[:, :, ::-1])
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        data = write_meshes(Path(tmp) / "data")
        rec = Path(tmp) / "recording"
        truth = render_recording(rec, data, MOTION, SEED, cup_mesh="cup", hand="capsule", fps=FPS)
        shutil.rmtree(OUT, ignore_errors=True)
        OUT.mkdir(parents=True)
        for view in ("left", "right"):
            encode(sorted((rec / view).glob("*.png")), OUT / f"{view}.mp4", FPS)
        for name in KEEP:
            shutil.copyfile(rec / name, OUT / name)
        for name in truth.meshes:
            shutil.copytree(data / "meshes" / name, OUT / "meshes" / name)
    size = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"wrote {OUT} ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
