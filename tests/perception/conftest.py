"""The rendered hand recording the slow perception tests share (rendered once per session)."""

from pathlib import Path

import pytest
from recording_support import CUP, MOTION, SEED, SHARED_DATA


@pytest.fixture(scope="session")
def hand_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A ``perceive_bench`` work folder holding the rendered lift-and-place, the hand covering
    the mug while it holds it (about 2.5 minutes to render on 2 cores)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared real data not found at {SHARED_DATA} (only present in CI)")
    from demobridge.recording import render_recording

    work = tmp_path_factory.mktemp("hand_recording")
    render_recording(work / f"{MOTION}-s{SEED}-{CUP}" / "recording", SHARED_DATA, MOTION, SEED)
    return work
