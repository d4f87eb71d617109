"""The UI in a real browser: headless Chromium from the system packages (``/usr/bin/chromium``,
``scripts/install_system_deps.sh``) driven by Playwright, against ``demobridge ui``'s app
served by uvicorn on a free local port.

The store holds two real runs of ``mug_on_plate`` (run 1 validated with its video; run 2, the
demo moved 0.5 m out of reach, failed after trying every grasp option) and the synthetic
stereo recording ``rec1``. The test walks every page, plays the rollout video, clicks an
object on the prompt page and gets its mask, retargets run 1 again and finds the new run in
the list, retargets a demo that has no run yet, makes the run's Rerun recording, exports the
validated runs to a new dataset, and saves a screenshot of each page in its ``tmp_path``.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from demobridge.store import Store

CHROMIUM = Path(os.environ.get("DEMOBRIDGE_CHROMIUM", "/usr/bin/chromium"))
REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "assets" / "demos" / "mug_on_plate_synthetic_seed0.npz"
JOB_TIMEOUT_MS = 240_000

pytestmark = pytest.mark.slow


def _far_demo(path: Path) -> None:
    """The bundled demo moved 0.5 m along x: the mug is out of the arm's reach."""
    from demobridge_env.demo_io import load_demo, save_demo

    demo = load_demo(DEMO)
    poses = {k: v.copy() for k, v in demo.object_poses.items()}
    poses["mug"][:, 0] += 0.5
    moved = replace(demo, object_poses=poses, hand_keypoints=demo.hand_keypoints + [0.5, 0, 0])
    save_demo(moved, path)


def _record(store: Store, scene_id: int, name: str, demo_path: Path) -> None:
    """Retarget ``demo_path`` (the code ``demobridge retarget`` runs) as a run of the store."""
    from demobridge.retarget_run import run_retarget

    copy = store.demos_dir / f"{name}.npz"
    shutil.copyfile(demo_path, copy)
    demo_id = store.add_demo(scene_id, name, "file", copy)
    run_id, _ = store.add_run(demo_id, "retarget", 0, {"planner": {}, "coordinator": {}})
    store.start_run(run_id)
    result, _ = run_retarget("mug_on_plate", copy, Path(store.run(run_id).run_dir or ""))
    report = result.report
    status = "validated" if report.success else "failed"
    store.finish_run(
        run_id, status, stage=report.stage, failure=report.failure,
        attempts=len(report.attempts), times=report.times_s,
    )  # fmt: skip


@pytest.fixture
def browser_store(tmp_path: Path, recording_writer: Any) -> Path:
    root = tmp_path / "store"
    with Store.init(root) as store:
        scene_id = store.add_scene("mug_on_plate", "demobridge/MugOnPlate-v0")
        _record(store, scene_id, "seed0", DEMO)
        _far_demo(tmp_path / "far.npz")
        _record(store, scene_id, "far", tmp_path / "far.npz")
        assert [r.status for r in store.runs()] == ["validated", "failed"]
        spare = store.demos_dir / "spare.npz"  # a demo with no run yet
        shutil.copyfile(DEMO, spare)
        store.add_demo(scene_id, "spare", "file", spare)
    recording_writer(root / "recordings" / "rec1")
    return root


@pytest.fixture
def server(browser_store: Path) -> Iterator[str]:
    import uvicorn

    from demobridge.ui.app import create_app

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(browser_store)
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning")
    srv = uvicorn.Server(config)
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not srv.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the UI server did not start")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    thread.join(timeout=30)


@pytest.fixture
def page(server: str) -> Iterator[Any]:
    playwright_api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.is_file():
        pytest.skip(f"no Chromium at {CHROMIUM} (scripts/install_system_deps.sh installs it)")
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True)
        tab = browser.new_page(viewport={"width": 1400, "height": 1000})
        tab.errors = []
        tab.on("pageerror", lambda e: tab.errors.append(f"page error: {e}"))
        tab.on("console", lambda m: m.type == "error" and tab.errors.append(f"console: {m.text}"))

        def dialog(d: Any) -> None:
            tab.errors.append(f"alert: {d.message}")
            d.dismiss()

        tab.on("dialog", dialog)
        tab.base = server
        yield tab
        browser.close()


def _open(page: Any, path: str) -> None:
    page.goto(page.base + path)
    page.wait_for_load_state("networkidle")


# Every visible element of a card must lie inside the card (1 px of rounding allowed).
OVERFLOW_JS = """() => {
  const bad = [];
  for (const card of document.querySelectorAll('.card')) {
    const box = card.getBoundingClientRect();
    if (card.scrollWidth > card.clientWidth + 1) {
      bad.push(`${card.className}: ${card.scrollWidth} px of content in ${card.clientWidth} px`);
    }
    for (const e of card.querySelectorAll('*')) {
      const r = e.getBoundingClientRect();
      if (r.width > 0 && (r.right > box.right + 1 || r.left < box.left - 1)) {
        const at = (b) => `${Math.round(b.left)}..${Math.round(b.right)}`;
        bad.push(`${card.className} > ${e.tagName.toLowerCase()}: ${at(r)} px outside ${at(box)}`);
        break;
      }
    }
  }
  return bad;
}"""


def _shot(page: Any, out: Path, name: str) -> Path:
    path = out / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    overflowing = page.evaluate(OVERFLOW_JS)
    assert not overflowing, f"{name} page: elements spill out of their card: {overflowing}"
    return path


def test_pages_review_prompt_rerun_and_export_in_a_real_browser(
    page: Any, browser_store: Path, tmp_path: Path, truth_box: tuple[int, int, int, int]
) -> None:
    shots = tmp_path / "screenshots"
    shots.mkdir()
    started = time.perf_counter()

    # Scenes: render the scene's view (a worker), then it shows with its demos and runs.
    _open(page, "/")
    page.click("text=render view")
    page.wait_for_selector("img.view", timeout=JOB_TIMEOUT_MS)
    assert page.locator(".scene a[href='/demos/1']").inner_text() == "seed0"
    _shot(page, shots, "scenes")

    # Runs: both runs, one validated and one failed.
    _open(page, "/runs")
    page.wait_for_selector("tr[data-run='2']")
    assert "validated" in page.locator("tr[data-run='1']").inner_text()
    assert "failed" in page.locator("tr[data-run='2']").inner_text()
    _shot(page, shots, "runs")

    # The failed run: every grasp option tried, each undone before the next, and why.
    _open(page, "/runs/2")
    page.wait_for_selector("#attempt-tree")
    assert page.locator("#attempt-tree .attempt").count() >= 6
    assert page.locator("#attempt-tree .back").count() >= 5
    assert "every option failed" in page.inner_text("main")
    assert page.locator("#stages span.reached").count() == 0
    assert page.locator("#export").is_disabled()
    _shot(page, shots, "run_failed")

    # The validated run: the rollout video plays; stages, fidelity and timings are shown.
    _open(page, "/runs/1")
    page.wait_for_function("document.querySelector('#rollout').readyState >= 2", timeout=30_000)
    page.evaluate("document.querySelector('#rollout').play()")
    page.wait_for_function("document.querySelector('#rollout').currentTime > 0.5", timeout=30_000)
    assert page.evaluate("document.querySelector('#rollout').videoWidth") > 0
    assert page.locator("#stages span.reached").count() == 4
    assert page.inner_text("#stage") == "place"
    fidelity = page.inner_text("#fidelity")
    assert "nDTW against the demonstration" in fidelity and "largest deviation (m)" in fidelity
    assert "total" in page.inner_text("#timings")
    assert page.locator("#attempt-tree .s-committed").count() >= 3
    video = "document.querySelector('#rollout')"
    page.evaluate(f"{video}.pause(); {video}.currentTime = 0.45 * {video}.duration")
    page.wait_for_function(f"!{video}.seeking && {video}.currentTime > 0.4 * {video}.duration")
    _shot(page, shots, "run")

    # The Rerun recording: made by `demobridge view` on demand, then linked.
    page.click("#make-rrd")
    href = page.wait_for_selector("#rrd-link", timeout=JOB_TIMEOUT_MS).get_attribute("href")
    assert href == "/files/runs/1/run.rrd"
    assert page.request.get(page.base + href).body()[:3] == b"RRF"

    # Retarget again (another seed): a new run, which then appears in the list.
    page.fill("#seed", "7")
    page.click("#rerun")
    link = page.wait_for_selector("#rerun-result a.run-link", timeout=JOB_TIMEOUT_MS)
    new_id = int(link.inner_text().split()[-1])
    assert new_id == 3
    _open(page, "/runs")
    page.wait_for_selector(f"tr[data-run='{new_id}']")
    assert page.locator("#runs tr[data-run]").count() == 3

    # A demo with no run yet: retarget it (demobridge retarget --store) from its page.
    _open(page, "/demos/3")
    page.click("#retarget")
    link = page.wait_for_selector("#new-run a.run-link", timeout=JOB_TIMEOUT_MS)
    assert link.inner_text() == "run 4"

    # Demo: the tracks plotted over time and the detected hold on the timeline.
    _open(page, "/demos/1")
    page.wait_for_selector("#holds")
    assert "mug" in page.inner_text("#holds")
    assert page.evaluate("document.querySelector('#tracks').width") > 0
    _shot(page, shots, "demo")

    # Prompt: a click on the object gives its mask at once; the prompts are saved.
    _open(page, "/prompt/rec1")
    ref = "document.querySelector('#reference')"
    page.wait_for_function(f"{ref} && {ref}.naturalWidth > 0", timeout=120_000)
    page.fill("#object-name", "box")
    box = page.locator("#reference").bounding_box()
    natural = page.evaluate(f"[{ref}.naturalWidth, {ref}.naturalHeight]")
    x0, y0, x1, y1 = truth_box
    page.mouse.click(
        box["x"] + (x0 + x1) / 2 * box["width"] / natural[0],
        box["y"] + (y0 + y1) / 2 * box["height"] / natural[1],
    )
    page.wait_for_selector("img.mask", timeout=60_000)
    page.wait_for_function("document.querySelector('img.mask').naturalWidth > 0")
    cell = page.locator("tr[data-object='box'] td").nth(2).inner_text()
    pixels = int(cell.split()[0])
    assert 0.6 * (x1 - x0) * (y1 - y0) < pixels < 1.4 * (x1 - x0) * (y1 - y0)
    page.click("#save-prompts")
    page.wait_for_function(
        "document.querySelector('#prompt-message').textContent.includes('saved')"
    )
    saved = json.loads((browser_store / "recordings" / "rec1" / "prompts.json").read_text())
    assert list(saved["objects"]) == ["box"] and "click" in saved["objects"]["box"]
    _shot(page, shots, "prompt")

    # Dataset: export the validated runs into a new dataset; episodes link their runs.
    _open(page, "/datasets")
    page.fill("#new-dataset", "mug_v1")
    page.click("text=New dataset from the validated runs")
    page.wait_for_selector("#episodes a.run-link", timeout=JOB_TIMEOUT_MS)
    linked = {a.inner_text() for a in page.locator("#episodes a.run-link").all()}
    assert linked and linked <= {"run 1", "run 3", "run 4"}
    _shot(page, shots, "datasets")

    assert not page.errors, page.errors
    print(f"\nbrowser test: {time.perf_counter() - started:.0f} s; screenshots in {shots}")


def test_the_overflow_check_finds_content_wider_than_its_card() -> None:
    """The check every page's screenshot goes through fails on the stylesheet's old rule
    (a card may not shrink below its widest unbreakable name) and passes on the current one."""
    playwright_api = pytest.importorskip("playwright.sync_api")
    if not CHROMIUM.is_file():
        pytest.skip(f"no Chromium at {CHROMIUM}")
    css = (REPO / "demobridge/ui/static/style.css").read_text()
    name = "mug_on_plate_synthetic_seed0_variant_0012_" * 4  # no space to break at
    body = (
        '<main><div class="grid"><div class="card"><table><tr><th>demo</th><th>kind</th></tr>'
        f"<tr><td><a href='#'>{name}</a></td><td>file</td></tr></table></div>"
        '<div class="card">other</div></div></main>'
    )
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True)
        tab = browser.new_page(viewport={"width": 1400, "height": 1000})
        old = css.replace(".card { min-width: 0; overflow-wrap: anywhere; }", "")
        assert old != css
        tab.set_content(f"<style>{old}</style>{body}")
        assert tab.evaluate(OVERFLOW_JS)  # the old rule: the table spills out
        tab.set_content(f"<style>{css}</style>{body}")
        assert tab.evaluate(OVERFLOW_JS) == []
        browser.close()
