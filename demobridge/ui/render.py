"""Rendering for the pages, run as a worker: the server itself never builds a MuJoCo model.

``python -m demobridge.ui.render rollout RUN_DIR`` writes ``RUN_DIR/rollout.mp4`` from the run's
``rollout.npz`` with the code ``demobridge retarget`` renders with (runs a batch recorded
without video get one this way). ``python -m demobridge.ui.render scene --env-id ID
[--spec SCENE.yaml] --out VIEW.png`` writes a scene's initial state, seen from its front
camera: a built-in task by its env id, any other scene by its spec file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, cast

from demobridge_env.errors import DemoBridgeError

CAMERA = "front"
VIEW_SIZE = (480, 360)  # width, height (px)


def video_camera(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The scene's ``front`` camera, else its first (a perceived scene has only the stereo
    pair it was seen from, which is the demonstration's own viewpoint)."""
    import mujoco

    from demobridge_env.env import DemoBridgeEnv
    from demobridge_env.registration import make

    env = cast(DemoBridgeEnv, make(env_id, **env_kwargs).unwrapped)
    kind = mujoco.mjtObj.mjOBJ_CAMERA
    names = [mujoco.mj_id2name(env.model, kind, i) for i in range(env.model.ncam)]
    env.close()
    if CAMERA in names or not names:
        return CAMERA
    return str(names[0])


def render_rollout_video(run_dir: Path) -> Path:
    """``RUN_DIR/rollout.mp4``, with the code ``demobridge retarget`` renders with when the
    scene has a front camera, else seen from :func:`video_camera`."""
    import imageio.v2 as imageio

    from demobridge.retarget_run import VIDEO_CAMERA, render_rollout
    from demobridge_env.env import DemoBridgeEnv
    from demobridge_env.registration import make
    from retarget.rollout import load_rollout

    rollout = load_rollout(run_dir)
    out = run_dir / "rollout.mp4"
    camera = video_camera(rollout.env_id, rollout.env_kwargs)
    if camera == VIDEO_CAMERA:
        return render_rollout(rollout, out)
    kwargs = {**rollout.env_kwargs, "render_mode": "rgb_array", "render_camera": camera}
    env = cast(DemoBridgeEnv, make(rollout.env_id, **kwargs).unwrapped)
    env.reset(seed=rollout.reset_seed, options=rollout.reset_options or None)
    frames: list[Any] = []
    for i in range(rollout.num_steps + 1):
        env.set_state(rollout.state(i))
        frame = env.render()
        if frame is None:
            raise DemoBridgeError(f"{rollout.env_id}: the env rendered no frame")
        frames.append(frame)
    env.close()
    tmp = out.with_name(f"tmp-{out.name}")
    imageio.mimwrite(str(tmp), frames, fps=round(1 / rollout.control_dt), macro_block_size=1)
    tmp.replace(out)
    return out


def render_scene_view(env_id: str, spec: Path | None, out: Path) -> Path:
    import imageio.v2 as imageio

    from demobridge_env.env import DemoBridgeEnv
    from demobridge_env.registration import make
    from tasks.registry import SCENE_ENV_ID

    kwargs: dict[str, object] = {"render_mode": "rgb_array", "render_camera": CAMERA}
    kwargs["width"], kwargs["height"] = VIEW_SIZE
    if env_id == SCENE_ENV_ID:
        if spec is None:
            raise DemoBridgeError(f"{env_id} needs --spec SCENE.yaml")
        kwargs["scene"] = str(spec)
    env = cast(DemoBridgeEnv, make(env_id, **kwargs).unwrapped)
    try:
        env.reset(seed=0)
        frame = env.render()
    finally:
        env.close()
    if frame is None:
        raise DemoBridgeError(f"{env_id}: the env rendered no frame")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"tmp-{out.name}")
    imageio.imwrite(tmp, frame, format="png")
    tmp.replace(out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demobridge.ui.render", description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    rollout = sub.add_parser("rollout")
    rollout.add_argument("run_dir", type=Path)
    scene = sub.add_parser("scene")
    scene.add_argument("--env-id", required=True)
    scene.add_argument("--spec", type=Path, default=None)
    scene.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        if args.what == "rollout":
            out = render_rollout_video(args.run_dir)
        else:
            out = render_scene_view(args.env_id, args.spec, args.out)
    except DemoBridgeError as exc:
        print(f"demobridge: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
