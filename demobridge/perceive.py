"""``demobridge perceive`` and ``demobridge calibrate``: the perception front end's commands.

``perceive --left L --right R --calib C --prompts P.json [--object NAME=MESH ...] --out DIR``
turns a stereo recording into ``DIR/scene.yaml``, ``DIR/demo.npz``, ``DIR/perception.json``
and ``DIR/overlay.mp4`` (``perception.pipeline``); ``--rgb COLOUR --depth DEPTH --intrinsics
I.yaml`` in place of ``--left --right --calib`` reads an RGB-D recording (``perception.rgbd``).
``calibrate --left GLOB --right GLOB --board 9x6 --square-mm S --out FILE`` writes a stereo
calibration from chessboard pairs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demobridge import args as A
from demobridge_env.errors import DemoBridgeError


def _object_arg(text: str) -> tuple[str, tuple[Path, Path | None]]:
    name, sep, paths = text.partition("=")
    if not sep or not name or not paths:
        raise argparse.ArgumentTypeError(f"expected NAME=MESH[,COLLISION_MESH], got {text[:60]!r}")
    visual, _, collision = paths.partition(",")
    for p in (visual, collision):
        if p:
            A.in_file(p)
    return name, (Path(visual), Path(collision) if collision else None)


def _robot_base(text: str) -> Any:
    import math

    import numpy as np

    from demobridge_env.pose import Pose

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z[,YAW_DEG] in metres, got {text[:60]!r}")
    yaw = math.radians(values[3]) if len(values) == 4 else 0.0
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return Pose(np.array(values[:3]), quat)


def _option(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text[:60]!r}")
    return key, value


def progress_bars() -> tuple[Callable[[str, int], Callable[[], None]], list[Any]]:
    from tqdm import tqdm

    bars: list[Any] = []

    def make(stage: str, total: int) -> Callable[[], None]:
        if bars:
            bars[-1].close()
        bar = tqdm(total=total, desc=stage, unit="frame", file=sys.stderr, leave=False)
        bars.append(bar)
        return lambda: bar.update()

    return make, bars


def _cmd_perceive(args: argparse.Namespace) -> int:
    from perception.config import PerceptionConfig
    from perception.masks import load_prompts, parse_prompt_arg
    from perception.pipeline import PerceiveRequest, perceive
    from perception.sensors import check_input_sets

    check_input_sets((args.left, args.right, args.calib), (args.rgb, args.depth, args.intrinsics))
    config = PerceptionConfig.load(Path(args.config) if args.config else None)
    if args.geometry:
        config = dataclasses.replace(
            config, geometry=dataclasses.replace(config.geometry, backend=args.geometry)
        )
    if args.hands_backend or args.hands_option:
        options = {**config.hands.options, **dict(args.hands_option)}
        hands = dataclasses.replace(
            config.hands, backend=args.hands_backend or config.hands.backend, options=options
        )
        config = dataclasses.replace(config, hands=hands)
    frame, prompts = load_prompts(args.prompts) if args.prompts else (0, [])
    prompts += [parse_prompt_arg(p) for p in args.prompt]
    if not prompts:
        raise DemoBridgeError("give the objects' prompts: --prompts P.json or --prompt NAME=...")
    request = PerceiveRequest(
        left=args.left,
        right=args.right,
        calibration=Path(args.calib) if args.calib else None,
        rgb=args.rgb,
        depth=args.depth,
        intrinsics=Path(args.intrinsics) if args.intrinsics else None,
        prompts=tuple(prompts),
        out=Path(args.out),
        reference_frame=args.reference_frame if args.reference_frame is not None else frame,
        meshes=dict(args.object),
        robot_base=args.robot_base,
        config=config,
        fps=args.fps,
        use_cache=not args.no_cache,
        overlay=not args.no_overlay,
    )
    progress, bars = progress_bars()
    try:
        report = perceive(request, progress)
    finally:
        for bar in bars:
            bar.close()
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        objs = ", ".join(
            f"{n} fitness {o['fitness_median']:.2f} ({100 * o['valid_rate']:.0f}% valid)"
            for n, o in report["objects"].items()
        )
        rate = report["hand_detection_rate"]
        hand = f"{100 * rate['left']:.0f}% / {100 * rate['right']:.0f}% (left/right)"
        if report.get("sensor") == "rgbd":
            hand = f"{100 * rate['left']:.0f}% (colour view)"
        print(
            f"depth density {100 * report['depth_density']:.0f}%, hand detected {hand}; "
            f"{objs}; {sum(report['times_s'].values()):.1f} s"
        )
        for note in report.get("notes", []):
            print(f"note: {note}")
        print(f"wrote {args.out}/scene.yaml, demo.npz, perception.json, overlay.mp4")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from perception.calibration import save_calibration
    from perception.chessboard import calibrate_stereo, parse_board

    if not args.square_mm > 0:
        raise DemoBridgeError(f"--square-mm must be > 0, got {args.square_mm}")
    result = calibrate_stereo(args.left, args.right, parse_board(args.board), args.square_mm / 1e3)
    save_calibration(result.calibration, Path(args.out), rms_px=result.rms_px)
    summary = result.summary()
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(
            f"RMS reprojection error {summary['rms_px']:.3f} px over {summary['pairs_used']} "
            f"pairs, baseline {1e3 * summary['baseline_m']:.1f} mm; wrote {args.out}"
        )
    return 0


def register(sub: Any) -> None:
    """Add ``perceive`` and ``calibrate`` to the ``demobridge`` parser."""
    per = sub.add_parser(
        "perceive",
        help="a stereo or RGB-D recording to a scene spec and a demo file",
        description="Give a stereo recording (--left, --right, --calib) or an RGB-D one "
        "(--rgb, --depth, --intrinsics).",
    )
    stereo = per.add_argument_group("stereo input")
    stereo.add_argument("--left", default=None, help="left video, image folder or glob")
    stereo.add_argument("--right", default=None, help="right video, image folder or glob")
    stereo.add_argument("--calib", type=A.in_file, default=None, help="stereo calibration file")
    rgbd = per.add_argument_group("RGB-D input")
    rgbd.add_argument("--rgb", default=None, help="colour video, image folder or glob")
    rgbd.add_argument(
        "--depth",
        default=None,
        help="depth registered to the colour: a folder or glob of 16-bit PNGs (0 = unknown), "
        "or a video OpenCV reads as 16-bit (FFV1 gray16le)",
    )
    rgbd.add_argument(
        "--intrinsics",
        type=A.in_file,
        default=None,
        help="YAML: fx fy cx cy width height [depth_scale_m (default 0.001)] [D]",
    )
    per.add_argument("--prompts", type=A.in_file, default=None, help="prompt JSON file")
    per.add_argument(
        "--prompt",
        action="append",
        default=[],
        metavar="NAME=box:X0,Y0,X1,Y1|click:X,Y",
        help="a prompt on the command line (repeatable)",
    )
    per.add_argument(
        "--object",
        action="append",
        type=_object_arg,
        default=[],
        metavar="NAME=MESH[,COLLISION]",
        help="library mesh of an object (repeatable)",
    )
    per.add_argument("--out", type=A.out_dir, required=True, help="output folder")
    per.add_argument("--config", type=A.in_file, default=None, help="perception YAML config")
    per.add_argument("--geometry", choices=("library", "reconstruct"), default=None)
    per.add_argument("--reference-frame", type=A.nonnegative_count, default=None)
    per.add_argument("--robot-base", type=_robot_base, default=None, metavar="X,Y,Z[,YAW_DEG]")
    per.add_argument("--fps", type=A.seconds, default=30.0, help="frame rate of image folders")
    per.add_argument("--hands-backend", default=None, help="mediapipe or synthetic")
    per.add_argument(
        "--hands-option",
        action="append",
        type=_option,
        default=[],
        metavar="KEY=VALUE",
        help="a hand backend option, e.g. landmarks_file=hand_landmarks_2d.npz",
    )
    per.add_argument("--no-cache", action="store_true", help="recompute every stage")
    per.add_argument("--no-overlay", action="store_true", help="skip overlay.mp4")
    per.add_argument("--json", action="store_true", help="print the QA report as JSON")
    per.set_defaults(func=_cmd_perceive)

    cal = sub.add_parser("calibrate", help="a stereo calibration from chessboard image pairs")
    cal.add_argument("--left", required=True, help="left images: a folder or a glob")
    cal.add_argument("--right", required=True, help="right images: a folder or a glob")
    cal.add_argument("--board", default="9x6", help="inner corners, COLSxROWS (default 9x6)")
    cal.add_argument("--square-mm", type=float, required=True, help="square side in mm")
    cal.add_argument("--out", required=True, help="calibration file to write (OpenCV YAML)")
    cal.add_argument("--json", action="store_true", help="print rms_px, pairs_used, baseline_m")
    cal.set_defaults(func=_cmd_calibrate)
