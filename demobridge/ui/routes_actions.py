"""The buttons: each POST checks its input, then starts a worker job (``demobridge.ui.jobs``)
or asks the segmentation worker; none of them builds a model in the server.

A job's reply is ``{"job": {...}}``; the page follows its progress at
``/api/jobs/ID/events``. Finished jobs that made new runs start the follow-up work those
runs need to be shown (a rollout video for runs a batch recorded without one).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse, PlainTextResponse, Response
from starlette.routing import BaseRoute, Route

from demobridge.store import RunRow
from demobridge.ui import actions, options
from demobridge.ui.jobs import Job, JobQueueFull, Prepare, Step
from demobridge.ui.paths import PathRefused, check_name
from demobridge.ui.recordings import (
    PERCEIVED,
    perceive_args,
    recording_dir,
    save_prompts,
    upload_target,
    view_spec,
    write_upload,
)
from demobridge.ui.web import UIContext, ctx, read_json, reply
from demobridge_env.paths import configs_dir


def _int(request: Request, key: str) -> int:
    return options.path_id(request.path_params, key)


def _run(c: UIContext, run_id: int) -> RunRow:
    with c.store() as store:
        return store.run(run_id)


def _started(job: Job) -> JSONResponse:
    return reply({"job": job.snapshot()}, 202)


def _last_json(job: Job) -> dict[str, Any]:
    for line in reversed((job.stdout[-1] if job.stdout else "").splitlines()):
        if line.startswith("{"):
            try:
                parsed = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(parsed, dict):
                return parsed
    return {}


def _render_new_runs(c: UIContext) -> Any:
    def then(job: Job) -> None:
        result = _last_json(job)
        for run_id in result.get("run_ids") or ([result["run_id"]] if "run_id" in result else []):
            run = _run(c, int(run_id))
            if run.run_dir and not (Path(run.run_dir) / "rollout.mp4").is_file():
                if (Path(run.run_dir) / "rollout.npz").is_file():
                    title = f"render the video of run {run.id}"
                    try:
                        c.jobs.start(title, [actions.render_video(run)])
                    except JobQueueFull as exc:  # the run is done; its video can wait
                        job.add("line", f"{title}: not started: {exc}")

    return then


async def rerun(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    seed = options.seed(body)
    planner_id, coordinator_id = options.text(body, "planner"), options.text(body, "coordinator")
    run = _run(c, _int(request, "run_id"))
    planner = actions.config_path(c.root, "planner", planner_id)
    coordinator = actions.config_path(c.root, "coordinator", coordinator_id)
    argv = actions.rerun(c.root, run, planner, coordinator, seed)
    # exit 1: the new run was recorded but not validated; that is a result, not a fault
    job = c.jobs.start(f"retarget run {run.id} again", [argv], _render_new_runs(c), (0, 1))
    return _started(job)


async def reject(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    run = _run(c, _int(request, "run_id"))
    undo = options.flag(body, "undo")
    job = c.jobs.start(
        f"{'accept' if undo else 'reject'} run {run.id}", [actions.reject(c.root, run, undo)]
    )
    return _started(job)


def _cameras(body: dict[str, Any]) -> list[str]:
    return [check_name(cam, "camera name") for cam in options.cameras(body)]


def _dataset_target(c: UIContext, body: dict[str, Any]) -> tuple[Path, str]:
    dataset_id = options.record_id(body, "dataset_id")
    if dataset_id is not None:
        with c.store() as store:
            ds = store.dataset(dataset_id)
        return Path(ds.root), ds.repo_id
    return actions.new_dataset_root(c.root, options.text(body, "name"))


async def export_run(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    run = _run(c, _int(request, "run_id"))
    if run.status != "validated" or run.rejected:
        raise PathRefused(
            f"run {run.id} is {'rejected' if run.rejected else run.status}; only validated, "
            "not rejected runs are exported"
        )
    cameras = _cameras(body)
    root, repo_id = _dataset_target(c, body)
    argv = actions.export(c.root, root, repo_id, cameras, [run.id])
    return _started(c.jobs.start(f"export run {run.id} to {repo_id}", [argv]))


async def export_dataset(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    if "dataset_id" in request.path_params:
        body["dataset_id"] = _int(request, "dataset_id")
    cameras = _cameras(body)
    root, repo_id = _dataset_target(c, body)
    argv = actions.export(c.root, root, repo_id, cameras, None)
    return _started(c.jobs.start(f"export the validated runs to {repo_id}", [argv]))


async def run_recording(request: Request) -> Response:
    c = ctx(request)
    run = _run(c, _int(request, "run_id"))
    return _started(c.jobs.start(f"Rerun recording of run {run.id}", [actions.recording_view(run)]))


async def run_video(request: Request) -> Response:
    c = ctx(request)
    run = _run(c, _int(request, "run_id"))
    return _started(c.jobs.start(f"render the video of run {run.id}", [actions.render_video(run)]))


async def render_scene(request: Request) -> Response:
    c = ctx(request)
    scene_id = _int(request, "scene_id")
    with c.store() as store:
        scene = next((s for s in store.scenes() if int(s["id"]) == scene_id), None)
    if scene is None:
        raise HTTPException(404, f"no scene {scene_id}")
    from demobridge.ui.data import SCENE_VIEWS

    out = c.root / SCENE_VIEWS / f"{check_name(scene['name'], 'scene name')}.png"
    return _started(
        c.jobs.start(f"render scene {scene['name']}", [actions.render_scene(scene, out)])
    )


async def retarget_demo(request: Request) -> Response:
    c = ctx(request)
    demo_id = _int(request, "demo_id")
    with c.store() as store:
        demo = next((d for d in store.demos() if int(d["id"]) == demo_id), None)
        if demo is None:
            raise HTTPException(404, f"no demo {demo_id}")
        scene = next(s for s in store.scenes() if int(s["id"]) == int(demo["scene_id"]))
    out = c.root / "runs" / f"demo{demo_id}-{time.strftime('%Y%m%d-%H%M%S')}"
    argv = actions.retarget_demo(c.root, demo, scene, out)
    title = f"retarget demo {demo['name']}"  # its folder is named by the time: keyed by title
    job = c.jobs.start(title, [argv], _render_new_runs(c), (0, 1), key=(title,))
    return _started(job)


async def save_config(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    path = actions.save_config(
        c.root, options.text(body, "kind"), options.text(body, "name"), options.text(body, "text")
    )
    return reply({"id": f"store:{path.name}", "label": path.name})


def config_text(request: Request) -> Response:
    """The text of a listed config (the starting point for a new one)."""
    c = ctx(request)
    config_id = request.query_params.get("id", "")
    kind = config_id.split(":", 1)[-1].split("-", 1)[0].removesuffix(".yaml")
    if kind not in actions.CONFIG_KINDS:
        raise PathRefused(f"unknown config {config_id!r}")
    path = actions.config_path(c.root, kind, config_id) or configs_dir() / f"{kind}.yaml"
    return PlainTextResponse(path.read_text())


async def new_recording(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    rec = recording_dir(c.root, options.text(body, "name"))
    rec.mkdir(parents=True, exist_ok=True)
    return reply({"name": rec.name})


async def upload(request: Request) -> Response:
    c = ctx(request)
    rec = recording_dir(c.root, request.path_params["name"])
    if not rec.is_dir():
        raise HTTPException(404, f"no recording {rec.name!r}; make it first")
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > c.max_upload_bytes:
        raise HTTPException(
            413, f"the upload is over the cap of {c.max_upload_bytes / 2**20:.0f} MiB"
        )
    target = upload_target(
        rec, request.query_params.get("slot", ""), request.query_params.get("filename", "")
    )
    size = await write_upload(request.stream(), target, c.max_upload_bytes)
    return reply({"file": str(target.relative_to(rec)), "bytes": size})


def _views(rec: Path) -> tuple[tuple[str, str], Path]:
    left, right = view_spec(rec, "left"), view_spec(rec, "right")
    if left is None or right is None or not (rec / "calib.yaml").is_file():
        raise PathRefused(f"recording {rec.name} needs both views and calib.yaml first")
    return (left, right), rec / "calib.yaml"


def reference(request: Request) -> Response:
    c = ctx(request)
    rec = recording_dir(c.root, request.path_params["name"])
    frame = options.query_count(request.query_params, "frame")
    views, calib = _views(rec)
    info = c.masks.get(rec, views, calib, frame).info
    base = f"/files/store/recordings/{rec.name}/ui/frame{frame}"
    return reply({**info, "image": f"{base}/{info['file']}", "masks": f"{base}/masks"})


async def mask(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    rec = recording_dir(c.root, request.path_params["name"])
    frame = options.frame(body)
    name = check_name(options.text(body, "name"), "object name")
    prompt: dict[str, Any] = {"name": name}
    for kind in ("box", "click"):
        if kind in body:
            prompt[kind] = body[kind]
    views, calib = _views(rec)
    from starlette.concurrency import run_in_threadpool

    def ask() -> dict[str, Any]:
        return c.masks.get(rec, views, calib, frame).ask(prompt)

    answer = await run_in_threadpool(ask)
    if answer.get("ok"):
        answer["url"] = f"/files/store/recordings/{rec.name}/ui/frame{frame}/{answer['file']}"
    return reply(answer, 200 if answer.get("ok") else 422)


async def prompts(request: Request) -> Response:
    c, body = ctx(request), await read_json(request)
    rec = recording_dir(c.root, request.path_params["name"])
    path = save_prompts(rec, options.frame(body), options.mapping(body, "objects"))
    return reply({"file": str(path.relative_to(c.root)), "prompts": json.loads(path.read_text())})


async def perceive(request: Request) -> Response:
    """``perceive`` the recording, then register its demo with a scene of its own: the scene
    spec is renamed ``<recording>-<time>.yaml`` first, since the store names a scene after
    its file (every perceive output is a ``scene.yaml``)."""
    c = ctx(request)
    rec = recording_dir(c.root, request.path_params["name"])
    out = rec / PERCEIVED
    name = f"{rec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    spec = out / f"{name}.yaml"
    steps: list[Step] = [
        actions.perceive(perceive_args(rec)),
        Prepare(f"name the scene {spec.name}", lambda: shutil.copyfile(out / "scene.yaml", spec)),
        actions.add_demo(c.root, spec, out / "demo.npz", name),
    ]
    title = f"perceive recording {rec.name}"  # its scene is named by the time: keyed by title
    return _started(c.jobs.start(title, steps, key=(title,)))


async def cancel(request: Request) -> Response:
    return reply({"cancelled": ctx(request).jobs.cancel(_int(request, "job_id"))})


def routes() -> list[BaseRoute]:
    post = ["POST"]
    return [
        Route("/api/runs/{run_id:int}/rerun", rerun, methods=post),
        Route("/api/runs/{run_id:int}/reject", reject, methods=post),
        Route("/api/runs/{run_id:int}/export", export_run, methods=post),
        Route("/api/runs/{run_id:int}/recording", run_recording, methods=post),
        Route("/api/runs/{run_id:int}/video", run_video, methods=post),
        Route("/api/datasets", export_dataset, methods=post),
        Route("/api/datasets/{dataset_id:int}/export", export_dataset, methods=post),
        Route("/api/scenes/{scene_id:int}/render", render_scene, methods=post),
        Route("/api/demos/{demo_id:int}/retarget", retarget_demo, methods=post),
        Route("/api/configs", save_config, methods=post),
        Route("/api/configs/text", config_text),
        Route("/api/recordings", new_recording, methods=post),
        Route("/api/recordings/{name}/upload", upload, methods=post),
        Route("/api/recordings/{name}/reference", reference, methods=post),
        Route("/api/recordings/{name}/mask", mask, methods=post),
        Route("/api/recordings/{name}/prompts", prompts, methods=post),
        Route("/api/recordings/{name}/perceive", perceive, methods=post),
        Route("/api/jobs/{job_id:int}/cancel", cancel, methods=post),
    ]
