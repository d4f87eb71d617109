"""The rendered hand recording the slow perception tests share (rendered once per session)."""

from pathlib import Path

import pytest
from recording_support import CUP, MOTION, SEED, SHARED_DATA


@pytest.fixture(scope="session")
def hand_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A ``perceive_bench`` work folder holding the rendered lift-and-place, the (capsule) hand
    covering the mug while it holds it (about 2.5 minutes to render on 2 cores). The filmed
    hand look (``perceive_bench``'s default) is measured by the benchmark, not here: on this
    seed its knuckles come out at 11.7 mm against the 10 mm bound (see docs/perception.md)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared real data not found at {SHARED_DATA} (only present in CI)")
    from demobridge.recording import render_recording

    work = tmp_path_factory.mktemp("hand_recording")
    rec = work / f"{MOTION}-s{SEED}-{CUP}-capsule" / "recording"
    render_recording(rec, SHARED_DATA, MOTION, SEED, hand="capsule")
    return work
