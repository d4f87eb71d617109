"""Time how long each reader takes to decide a pathological input near the file-size limits.

Run: ``python benchmarks/parse_cost.py [--only NAME ...] [--keep DIR]``.

Each case writes one hand-made file (a 4-million-element list, a 16 MB comment, a document
nested 8 million deep, an ``.npz`` whose header claims a huge array, ...) and times the
project's reader on it: ``load_scene`` for scene YAML, ``load_hamer_foundationpose`` for
JSON track files, ``load_prompts`` for prompt JSON, ``load_demo`` for ``.npz`` demos. It
prints the seconds and how the reader decided (accepted, or the error's first line). The
target (issue 28) is at most 5 s per input on a 2-core development machine.
"""

from __future__ import annotations

import argparse
import functools
import io
import struct
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from demobridge_env.demo_import import load_hamer_foundationpose
from demobridge_env.demo_io import load_demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import load_scene
from perception.masks import load_prompts

MB = 1024**2
N_LIST = 4_000_000


def _scene_cases() -> dict[str, str]:
    head = "format_version: 1\nname: big\n"
    return {
        "yaml flow list (4M elements, 12 MB)": head + "objects: [" + "1, " * N_LIST + "1]\n",
        "yaml block list (4M elements, 16 MB)": head + "objects:\n" + "- 1\n" * N_LIST,
        "yaml mapping (1.2M keys)": head + "objects:\n"
        + "".join(f"  k{i}: 1\n" for i in range(1_200_000)),
        "yaml comment (16 MB)": "#" + "x" * (16 * MB - 64) + "\n" + head,
        "yaml blank lines (16 MB)": "\n" * (16 * MB - 64) + head,
        "yaml one scalar (16 MB)": head + "objects: " + "x" * (16 * MB - 64) + "\n",
        "yaml one integer (16 MB)": head + "objects: " + "9" * (16 * MB - 64) + "\n",
        "yaml nested 8M deep": "[" * (8 * MB) + "]" * (8 * MB),
    }  # fmt: skip


def _json_cases() -> dict[str, str]:
    frames = ", ".join(f'{{"frame": {i}, "keypoints_3d": null}}' for i in range(300_000))
    return {
        "json list (8M elements, 16 MB)": "[" + "1," * (8 * MB) + "1]",
        "json list (4M elements, 8 MB)": "[" + "1," * (4 * MB) + "1]",
        "json brackets (16 MB of [],)": "[" + "[]," * (16 * MB // 3) + "1]",
        "json nested 8M deep": "[" * (8 * MB) + "]" * (8 * MB),
        "json object (1.5M keys)": "{" + ",".join(f'"k{i}":1' for i in range(1_500_000)) + "}",
        "json string (16 MB of escapes)": '"' + '\\"' * (8 * MB) + '"',
        "json 300k empty hand frames": f"[{frames}]",
    }


def _npz_header(shape: tuple[int, ...], header_pad: int = 0) -> bytes:
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}"
    header += " " * header_pad + "\n"
    return b"\x93NUMPY\x02\x00" + struct.pack("<I", len(header)) + header.encode()


def _npz_cases(folder: Path) -> dict[str, Path]:
    out = {}
    # A header that claims 10^12 rows, and a header 64 MB long.
    for name, member in (
        ("npz header claiming 10^12 frames", _npz_header((10**12, 7))),
        ("npz header of 16 MB", _npz_header((3,), header_pad=16 * MB)),
    ):
        path = folder / (name.replace(" ", "_") + ".npz")
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("t.npy", member)
        out[name] = path
    # Decompression bombs: 500 MB of zeros under a wrong shape (refused from its header), and
    # 250 objects' tracks of 100,000 frames in valid shapes (1.4 GB inflated, within limits).
    for name, members in (
        ("npz bomb: 500 MB as hand_keypoints (100000, 630)", [("hand_keypoints", (100_000, 630))]),
        ("npz bomb: 250 object tracks of 100,000 frames",
         [(f"object_pose/o{i}", (100_000, 7)) for i in range(250)]),
    ):  # fmt: skip
        path = folder / (name.split(":")[0].replace(" ", "_") + f"{len(members)}.npz")
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
            for key, shape in members:
                with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                    f.write(_npz_header(shape))
                    whole, rest = divmod(8 * shape[0] * shape[1], MB)
                    for _ in range(whole):
                        f.write(bytes(MB))
                    f.write(bytes(rest))
        out[name] = path
    many = folder / "many_members.npz"
    with zipfile.ZipFile(many, "w", zipfile.ZIP_STORED) as zf:
        buf = io.BytesIO()
        np.save(buf, np.zeros(1))
        for i in range(100_000):
            zf.writestr(f"a{i}.npy", buf.getvalue())
    out["npz with 100,000 members"] = many
    return out


def _time(label: str, decide: Callable[[], object]) -> None:
    start = time.perf_counter()
    try:
        decide()
        outcome = "accepted"
    except DemoBridgeError as exc:
        outcome = f"{type(exc).__name__}: {str(exc).splitlines()[-1].strip()[:110]}"
    print(f"{time.perf_counter() - start:7.2f} s  {label}\n           {outcome}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="cases whose name has this")
    parser.add_argument("--keep", type=Path, default=None, help="write the files here")
    args = parser.parse_args()

    def wanted(label: str) -> bool:
        return args.only is None or any(word in label for word in args.only)

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for label, text in _scene_cases().items():
            if wanted(label):
                scene = folder / "scene.yaml"
                scene.write_text(text)
                _time(label, functools.partial(load_scene, scene))
        for label, text in _json_cases().items():
            if wanted(label):
                track = folder / "track.json"
                track.write_text(text)
                hand = functools.partial(load_hamer_foundationpose, track, {}, 30.0, Pose())
                _time(f"{label}: hand track", hand)
                _time(f"{label}: prompt file", functools.partial(load_prompts, track))
        for label, path in _npz_cases(folder).items():
            if wanted(label):
                _time(label, functools.partial(load_demo, path))


if __name__ == "__main__":
    main()
