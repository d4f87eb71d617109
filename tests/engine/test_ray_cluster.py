"""Ray as the engine: the same outcomes as in-process, scene affinity, and a 2-node cluster
started on this machine (``ray start --head`` plus a second ``ray start --address``)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from demobridge.engine.jobs import Job, default_config
from demobridge.engine.pool import LocalPool
from demobridge.store import Store
from export.provenance import load_provenance
from tasks.registry import RETARGET_ENV_KWARGS
from tasks.synthetic.demos import noisy_synthetic_demo

RAY = str(Path(sys.executable).with_name("ray"))
START_TIMEOUT_S = 120
BATCH_TIMEOUT_S = 600


def _jobs(n: int) -> list[Job]:
    config = default_config()
    return [
        Job(i, "demobridge/MugOnPlate-v0", dict(RETARGET_ENV_KWARGS),
            noisy_synthetic_demo("mug_on_plate", 500 + i)[0], 500 + i, config)
        for i in range(n)
    ]  # fmt: skip


def _summary(results) -> dict[int, tuple[bool, str | None, int]]:
    return {
        r.run_id: (r.result.report.success, r.result.report.stage, r.result.rollout.num_steps)
        for r in results
    }


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_ray_workers_give_the_in_process_outcomes_and_keep_one_service_per_scene() -> None:
    from demobridge.engine.ray_pool import RayPool

    jobs = _jobs(4)
    local = LocalPool()
    try:
        expected = _summary(list(local.imap(jobs)))
    finally:
        local.close()
    pool = RayPool(2)
    try:
        got = list(pool.imap(jobs))
        info = pool.info()
    finally:
        pool.close()
    assert _summary(got) == expected  # same seeds, same rollouts, in any worker
    assert sorted(r.run_id for r in got) == [0, 1, 2, 3]
    assert [i["services_built"] for i in info] == [1, 1]  # compiled once per worker
    assert sum(int(i["jobs"]) for i in info) == 4 and all(i["jobs"] for i in info)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_a_two_node_ray_cluster_on_this_machine(tmp_path: Path) -> None:
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus=1", "--disable-usage-stats"]
    try:
        subprocess.run([RAY, "start", "--head", f"--port={port}", "--include-dashboard=false",
                        "--node-ip-address=127.0.0.1", *common],
                       check=True, timeout=START_TIMEOUT_S, capture_output=True)  # fmt: skip
        second = [RAY, "start", f"--address={address}", "--node-ip-address=127.0.0.1", *common]
        subprocess.run(second, check=True, timeout=START_TIMEOUT_S, capture_output=True)
        project = tmp_path / "project"
        Store.init(project).close()
        done = subprocess.run(
            [sys.executable, "-m", "demobridge", "generate", "--task", "mug_on_plate",
             "--demos", "4", "--store", str(project), "--root", str(project / "ds"),
             "--cameras", "front", "--image-size", "48", "--workers", "2",
             "--ray-address", address],
            timeout=BATCH_TIMEOUT_S, capture_output=True, text=True,
        )  # fmt: skip
        assert done.returncode in (0, 1), done.stderr[-3000:]
        listed = subprocess.run(
            [sys.executable, "-m", "demobridge", "store", "list", "--store", str(project),
             "--json"], capture_output=True, text=True, check=True, timeout=60,
        )  # fmt: skip
        runs = json.loads(listed.stdout)
        assert len(runs) == 4 and all(r["status"] in ("validated", "failed") for r in runs)
        nodes = {r["worker"].rpartition("@node:")[2] for r in runs}
        assert len(nodes) == 2, [r["worker"] for r in runs]  # one actor on each node
        validated = [r for r in runs if r["status"] == "validated"]
        assert len(load_provenance(project / "ds")) == len(validated) >= 3
    finally:
        subprocess.run([RAY, "stop", "--force"], timeout=START_TIMEOUT_S, capture_output=True)


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_bench_tasks_on_workers_gives_the_serial_table() -> None:
    from demobridge.engine.bench_jobs import run_task_bench_parallel
    from retarget.bench.tasks import run_task_bench

    def key(rows):  # everything but the wall time
        return [(r.task, r.method, r.demo_seed, r.stages, r.reason, r.event_frame_error)
                for r in rows]  # fmt: skip

    serial = run_task_bench(["mug_on_plate"], ["ours", "yoto"], 2, 3)
    parallel = run_task_bench_parallel(["mug_on_plate"], ["ours", "yoto"], 2, 3, workers=2)
    assert key(parallel) == key(serial)
